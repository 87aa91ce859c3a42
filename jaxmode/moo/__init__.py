"""Layer 1, multiobjective optimization, independent of control: the functional ask/tell
MODE engine (``_mode``) and its survival selection (``_survival``), the Pareto archive with
constraint domination and pruning (``_archive``), hypervolume (``_hypervolume``), decision
rules that pick one design from a front (``_select``) and standard test problems
(``problems``).

May import: :mod:`jaxmode.lti` only (today it needs nothing from it).
"""
