"""Layer 0, linear time-invariant numerics: the :class:`SS` state-space pytree and its
algebra (``_ss``), small dense linear algebra without LAPACK (``_smallla``), (re, im) pair
arithmetic (``_pairs``), Hessenberg-form frequency responses (``_hessfr``), peak search over
frequency (``_peak``) and the Riccati equations (``_riccati``).

May import: nothing else from jaxmode (only jax, numpy, scipy). Everything above builds on it.
"""
