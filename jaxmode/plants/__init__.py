"""Layer 2, embedded plants: the paper's squid-like UUV pitch model with its ±30 % parametric
uncertainty (``uuv``), and any future embedded case.

May import: :mod:`jaxmode.lti`, :mod:`jaxmode.robust`, :mod:`jaxmode.timedomain`.
"""
