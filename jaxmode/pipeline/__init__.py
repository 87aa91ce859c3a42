"""Layer 3, the design pipeline: the batched :class:`Problem` (``_problem``) and its TOML
configuration (``_config``), the design loop (``_design``) with checkpoints
(``_checkpoint``) and population sharding (``_sharding``), gradient refinement on smooth
surrogates (``_refine``, ``_surrogates``), and validation, report and figures (``_report``,
``_plots``).

May import: every layer below (:mod:`jaxmode.lti`, :mod:`jaxmode.robust`,
:mod:`jaxmode.timedomain`, :mod:`jaxmode.moo`, :mod:`jaxmode.plants`).
"""
