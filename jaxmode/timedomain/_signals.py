"""Reference and disturbance signals of the paper's validation (Section V, Figures 4 and 6-9).

Every signal is sampled on a time grid ``t`` (``[n_steps]``) and is meant to be HELD constant over
each step ``[t_k, t_{k+1})``: that is the zero-order hold under which
:func:`jaxmode.simulate` is exact. A step and a square wave are genuinely piecewise constant
(their switching instants land on grid points when the grid contains them); the sinusoid of the
wave disturbance is sampled and held, an O(dt) approximation of the smooth signal.

The wave disturbance (paper eq. 37) is a forward velocity. It enters the UUV model as a
current: the hydrodynamic forces depend on the velocity relative to the water, ``u - V_w``, so
the linearized dynamics become ``dx = A x + B δ - A[:, 0] V_w`` (column 0 of ``A`` holds the
hydrodynamic derivatives with respect to ``u``: X_u, Z_u, M_u, and 0 for θ). The disturbance
input matrix is therefore ``-A[:, 0]`` (:func:`current_input_matrix`). With this model an
uncontrolled vehicle drifts with a steady current (``u -> V_w``), as it must, and the
disturbance is dimensionally a velocity, as eq. 37 writes it. Adding ``V_w`` directly to ``du/dt``
would treat a velocity as an acceleration.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

Array = jax.Array

#: International foot [m] (exact by definition). Eq. 37 gives the gust amplitude in ft/s.
FT_TO_M = 0.3048

#: Sample time [s] at which the paper's noise variance is read: Simulink's Random Number and
#: Band-Limited White Noise blocks default to 0.1 s, and the paper's model is a Simulink model
#: (Figure 5). See :func:`wave_disturbance` for how the variance scales with the step.
NOISE_REFERENCE_DT = 0.1


def time_grid(dt: float, n_steps: int) -> Array:
    """Uniform grid ``t_k = k dt``, ``k = 0..n_steps-1`` (float64).

    Examples
    --------
    >>> time_grid(0.01, 3)
    Array([0.  , 0.01, 0.02], dtype=float64)
    """
    if not dt > 0:
        raise ValueError(f"dt must be positive, got {dt}")
    if int(n_steps) != n_steps or n_steps < 2:
        raise ValueError(f"n_steps must be an integer >= 2, got {n_steps}")
    return jnp.arange(int(n_steps), dtype=jnp.float64) * dt


def pitch_step(t: Array, amplitude: float = 0.2, t0: float = 0.0) -> Array:
    """Pitch reference step of ``amplitude`` rad at ``t0`` (Figure 4: 0.2 rad), ``[n_steps, 1]``.

    Examples
    --------
    >>> pitch_step(jnp.array([0.0, 1.0]), 0.2)[:, 0].tolist()
    [0.2, 0.2]
    """
    t = jnp.asarray(t, dtype=jnp.float64)
    return jnp.where(t >= t0, amplitude, 0.0)[:, None]


def square_pitch(
    t: Array,
    amplitude_deg: float = 10.0,
    frequency_hz: float = 0.05,
    bipolar: bool = False,
) -> Array:
    """Square pitch command of Figures 6-7 in rad, ``[n_steps, 1]``.

    Starts high at ``t = 0``; each half period is ``1 / (2 f)`` (10 s at the default 0.05 Hz).
    ``bipolar=False`` switches between 0 and ``amplitude_deg`` (a 10° pitch command from level
    flight); ``bipolar=True`` between ``±amplitude_deg``.

    Examples
    --------
    >>> r = square_pitch(jnp.array([0.0, 9.99, 10.0]))
    >>> [round(float(v), 4) for v in r[:, 0]]
    [0.1745, 0.1745, 0.0]
    """
    if not frequency_hz > 0:
        raise ValueError(f"frequency_hz must be positive, got {frequency_hz}")
    t = jnp.asarray(t, dtype=jnp.float64)
    a = np.deg2rad(amplitude_deg)
    # phase index of the half period; a small relative slack puts a switching instant that lands
    # on a grid point (t = 10.0 computed as 1000 * 0.01) into the new half period.
    half = jnp.floor(t * (2.0 * frequency_hz) * (1.0 + 1e-12) + 1e-12)
    high = jnp.mod(half, 2.0) == 0.0
    low = -a if bipolar else 0.0
    return jnp.where(high, a, low)[:, None]


def wave_disturbance(
    key: Array,
    t: Array,
    variance: float = 0.7,
    amplitude_ftps: float = 3.3,
    omega: float = 0.628,
    mean: float = 0.0,
    reference_dt: float = NOISE_REFERENCE_DT,
) -> Array:
    """The wave disturbance of eq. 37 in m/s: white noise plus a sinusoidal gust, ``[n_steps, 1]``.

    ``V_w(t_k) = 0.3048 * (n_k + amplitude_ftps * sin(omega * t_k))`` m/s with eq. 37's values
    (noise mean 0, variance 0.7 (ft/s)^2, gust 3.3 ft/s at 0.628 rad/s). The paper gives the
    units in ft/s; the model (eqs. 19-20) is in SI, so the signal is converted with the exact
    foot, 0.3048 m (the noise variance with its square).

    White noise in continuous time has no finite variance; a variance belongs to samples taken
    at some period. We read eq. 37's 0.7 (ft/s)^2 as the per-sample variance at
    ``reference_dt`` (0.1 s, the default sample time of Simulink's noise blocks) and keep the
    noise POWER SPECTRAL DENSITY ``variance * reference_dt`` fixed: the sample drawn for a step of
    length ``h_k = t_{k+1} - t_k`` has variance ``variance * reference_dt / h_k`` (the
    Band-Limited White Noise convention). The response of the low-pass vehicle to the noise is
    then the same whatever the step size; with per-sample variance fixed instead, halving the
    step would halve the noise the vehicle sees. Pass ``reference_dt = h`` to get the literal
    per-sample variance at a uniform step ``h``. The last step length is reused for the last
    sample.

    Parameters
    ----------
    key : jax.random key
        Seeds the noise: the same key and grid give the same bits.
    t : Array  # [n_steps], increasing
    variance, amplitude_ftps, omega, mean : float
        Eq. 37's parameters (ft/s units, as in the paper).
    reference_dt : float
        Sample time [s] at which ``variance`` holds.

    Returns
    -------
    Array  # [n_steps, 1], m/s

    Examples
    --------
    >>> import jax
    >>> t = time_grid(0.01, 2000)
    >>> vw = wave_disturbance(jax.random.key(0), t)
    >>> vw.shape
    (2000, 1)
    """
    if not variance >= 0:
        raise ValueError(f"variance must be >= 0, got {variance}")
    if not reference_dt > 0:
        raise ValueError(f"reference_dt must be positive, got {reference_dt}")
    t = jnp.asarray(t, dtype=jnp.float64)
    if t.ndim != 1 or t.shape[0] < 2:
        raise ValueError(f"t must be a 1-D grid of at least 2 points, got shape {t.shape}")
    h = jnp.diff(t)
    h = jnp.concatenate([h, h[-1:]])
    std = jnp.sqrt(variance * reference_dt / h)
    noise = mean + std * jax.random.normal(key, t.shape, dtype=jnp.float64)
    return (FT_TO_M * (noise + amplitude_ftps * jnp.sin(omega * t)))[:, None]


def current_input_matrix(A: Array, velocity_state: int = 0) -> Array:
    """Disturbance input matrix of a current on one velocity state: ``-A[:, velocity_state]``.

    The hydrodynamic terms see the relative velocity ``u - V_w``:
    ``A x  ->  A x - A[:, i] V_w``. For the UUV (state ``u`` is index 0) this is how the
    wave disturbance of eq. 37 enters (see the module docstring). Returns ``[n, 1]``.

    Examples
    --------
    >>> from jaxmode import uuv
    >>> current_input_matrix(uuv.A_PAPER)[:, 0]
    Array([ 0.6122,  0.0019, -0.057 , -0.    ], dtype=float64)
    """
    A = jnp.asarray(A, dtype=jnp.float64)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"A must be a square matrix, got shape {A.shape}")
    if not 0 <= velocity_state < A.shape[0]:
        raise ValueError(f"velocity_state must index a state of A, got {velocity_state}")
    return -A[:, velocity_state : velocity_state + 1]
