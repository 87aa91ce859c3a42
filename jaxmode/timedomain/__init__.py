"""Layer 1, time domain: exact zero-order-hold closed-loop simulation (``_simulate``), test
signals — pitch steps, square waves, the wave disturbance (``_signals``) — and the paper's five
time-domain objectives (``_objectives``).

May import: :mod:`jaxmode.lti` only.
"""
