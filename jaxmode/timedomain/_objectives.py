"""The five time-domain objectives of the paper (eq. 34), computed from one step response.

Time-domain objectives
----------------------
Each candidate controller is judged on the response of the closed loop (plant + 2-DOF
controller ``u = K2dof [y; r]``) to a pitch reference step of ``r0 = 0.2`` rad (Figure 4) from
rest (all states zero), with no disturbance. The five objectives of eq. 34, all minimized, are:

1. ``ts_theta`` [s]: 2 % settling time of θ. ``θ∞`` is the EXACT final value of the stable
   loop, ``θ∞ = G_rθ(0) r0`` from the closed-loop DC gain (final-value theorem), not the last
   sample. ``ts_theta`` is the first time after which ``|θ(t) - θ∞| <= 0.02 |θ∞|`` holds to the
   end of the horizon (the textbook band, relative to the final value; Ogata, *Modern Control
   Engineering*, Sec. 5-3). The crossing is interpolated linearly between the last sample
   outside the band and the next one.
2. ``os_theta`` [%]: percentage overshoot, ``100 max(0, max_t s (θ(t) - θ∞)) / |θ∞|`` with
   ``s = sign(θ∞)`` (the overshoot beyond the final value, in the direction of travel).
   Peaks (here and in 5.) are refined by the parabola through the largest sample and its two
   neighbours, so they are not biased low by the sampling.
3. ``ess_theta`` [rad]: steady-state error ``|r0 - θ∞|`` (absolute, in the reference's units).
   A 2-DOF controller with a DC-scaled feedforward makes it zero on the nominal plant; it is
   nonzero on perturbed plants.
4. ``ts_offaxis`` [s]: the largest settling time of the off-axis states (u, w, q). Their final
   values ``z∞`` (exact, from the DC gain) are often zero or tiny, so a band relative to ``z∞``
   is meaningless; each state's band is 2 % of its own peak excursion from its final value,
   ``max_t |z(t) - z∞|``, floored at an absolute tolerance ``offaxis_atol`` (default 1e-6 in
   the state's units, m/s or rad/s: far below any sensor, it only keeps a state that does not
   move at all from being judged on rounding noise). Raise ``offaxis_atol`` to make a
   negligible coupling count as settled.
5. ``max_du`` [N for the UUV]: the largest thruster command ``max_t max_i |δT_i(t)|``.

Every objective is read on the simulation grid, 0 to 20 s by default, graded so that the fast
controller modes right after the step are resolved: 100 steps of 0.1 ms, 90 of 1 ms, 1990 of
10 ms (2181 samples; exact zero-order-hold discretization makes the step size an accuracy
choice only, never a stability one). A response that is still outside its band at the end of
the horizon gets the horizon as its settling time and ``settled = False``: lengthen the last
segment (``SimSettings(segments=...)``) when slow candidates matter.

An unstable closed loop (largest pole real part ``>= -1e-6`` 1/s, judged without an eigenvalue
routine, see :func:`jaxmode.simulate`) or any non-finite number gives all five objectives
``+inf``, ``feasible = False`` and a status code (1 unstable, 2 non-finite); other candidates of
a batch are not affected. For every stable, finite response the objectives are finite.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import control
import jax
import jax.numpy as jnp

from ..lti import _smallla
from ..lti._eager import eager_jit
from ..lti._ss import SS, as_ss
from ._simulate import (
    STATUS_NONFINITE,
    STATUS_OK,
    closed_loop,
    simulate_segments,
)

Array = jax.Array

OBJECTIVE_NAMES = ("ts_theta", "os_theta", "ess_theta", "ts_offaxis", "max_du")


class SimSettings(NamedTuple):
    """Static settings of the objective evaluation (hashable: pass it as a static argument).

    Attributes
    ----------
    r_amplitude : float
        Reference step [rad] (Figure 4: 0.2 rad).
    segments : tuple of (step [s], count)
        The graded grid; the horizon is ``sum(h * n)``. Default 0.1 ms x 100, 1 ms x 90,
        10 ms x 1990: 20 s, 2181 samples.
    settle_frac : float
        Settling band as a fraction (0.02 = 2 %).
    offaxis_atol : float
        Absolute floor of the off-axis bands (state units).
    tracked_state : int
        Plant state index of the tracked variable (UUV: θ = 3).
    offaxis_states : tuple of int
        Plant state indices of the off-axis states (UUV: u, w, q = 0, 1, 2).
    reference_channel : int
        Which reference input of ``K2dof`` receives the step (others stay 0).
    stab_tol : float
        Stable means every closed-loop pole has ``Re < -stab_tol`` [1/s].
    n_squarings : int
        Squarings of the spectral-radius estimate.

    Examples
    --------
    >>> s = SimSettings(segments=((1e-3, 1000), (1e-2, 1900)))
    >>> s.horizon, s.n_samples
    (20.0, 2901)
    """

    r_amplitude: float = 0.2
    segments: tuple[tuple[float, int], ...] = ((1e-4, 100), (1e-3, 90), (1e-2, 1990))
    settle_frac: float = 0.02
    offaxis_atol: float = 1e-6
    tracked_state: int = 3
    offaxis_states: tuple[int, ...] = (0, 1, 2)
    reference_channel: int = 0
    stab_tol: float = 1e-6
    n_squarings: int = 50

    @property
    def horizon(self) -> float:
        return float(round(sum(h * n for h, n in self.segments), 12))

    @property
    def n_samples(self) -> int:
        return 1 + sum(int(n) for _, n in self.segments)

    def validated(self, n_states: int | None = None, n_ref: int | None = None) -> SimSettings:
        """Return ``self`` after checking every field (raises ``ValueError`` naming it)."""
        if not self.r_amplitude != 0 or not math.isfinite(self.r_amplitude):
            raise ValueError(f"r_amplitude must be finite and nonzero, got {self.r_amplitude}")
        if len(self.segments) == 0:
            raise ValueError("segments must hold at least one (step, count) pair")
        for seg in self.segments:
            if len(seg) != 2 or not seg[0] > 0 or int(seg[1]) != seg[1] or seg[1] < 1:
                raise ValueError(f"segments entries must be (step > 0, count >= 1), got {seg}")
        if not 0 < self.settle_frac < 1:
            raise ValueError(f"settle_frac must lie in (0, 1), got {self.settle_frac}")
        if not self.offaxis_atol >= 0:
            raise ValueError(f"offaxis_atol must be >= 0, got {self.offaxis_atol}")
        if not self.stab_tol >= 0:
            raise ValueError(f"stab_tol must be >= 0, got {self.stab_tol}")
        if int(self.n_squarings) != self.n_squarings or not 1 <= self.n_squarings <= 200:
            raise ValueError(f"n_squarings must be an integer in [1, 200], got {self.n_squarings}")
        if n_states is not None:
            for name, idx in [("tracked_state", self.tracked_state)] + [
                ("offaxis_states", i) for i in self.offaxis_states
            ]:
                if not 0 <= idx < n_states:
                    raise ValueError(
                        f"{name} index {idx} is not a state of the {n_states}-state plant"
                    )
        if n_ref is not None and not 0 <= self.reference_channel < n_ref:
            raise ValueError(
                f"reference_channel {self.reference_channel} is not one of K2dof's {n_ref} "
                "reference inputs"
            )
        return self


#: The defaults (the paper's UUV case): 0.2 rad step, 20 s graded grid, 2 % bands.
DEFAULT_SETTINGS = SimSettings()


class Objectives(NamedTuple):
    """Objectives of one candidate (leading batch axes when vmapped).

    Attributes
    ----------
    F : Array  # [5]: ts_theta, os_theta, ess_theta, ts_offaxis, max_du (+inf when infeasible)
    feasible : Array  # bool: stable and finite
    status : Array  # int: 0 ok, 1 unstable, 2 non-finite
    settled : Array  # [2] bool: θ and all off-axis states inside their bands at the horizon
    theta_final : Array  # exact final value θ∞ (+inf when infeasible)
    abscissa : Array  # estimated max Re(closed-loop poles) [1/s]
    """

    F: Array
    feasible: Array
    status: Array
    settled: Array
    theta_final: Array
    abscissa: Array


def settling_time(t: Array, err: Array, band: Array) -> tuple[Array, Array]:
    """First time after which ``err <= band`` to the end of the grid, and whether it settled.

    ``err`` is ``|z(t_k) - z∞|`` on the grid ``t`` (``[N]``). The crossing between the last
    sample outside the band and the next sample is interpolated linearly. Never inside the
    band at the last sample: ``(t[-1], False)``; never outside: ``(t[0], True)``.

    Examples
    --------
    >>> t = jnp.linspace(0.0, 1.0, 11)
    >>> ts, ok = settling_time(t, jnp.exp(-5.0 * t), 0.02)
    >>> bool(ok), round(float(ts), 2)  # interpolated between 0.7 and 0.8; exactly ln(50)/5 = 0.782
    (True, 0.79)
    """
    out = err > band
    N = err.shape[0]
    k = N - 1 - jnp.argmax(out[::-1])  # last index outside the band (if any)
    k1 = jnp.minimum(k + 1, N - 1)
    ek, ek1 = err[k], err[k1]
    denom = jnp.where(ek - ek1 > 0, ek - ek1, 1.0)
    frac = jnp.clip((ek - band) / denom, 0.0, 1.0)
    t_cross = t[k] + (t[k1] - t[k]) * frac
    settled = ~out[-1]
    ts = jnp.where(jnp.any(out), jnp.where(settled, t_cross, t[-1]), t[0])
    return ts, settled


def refined_max(t: Array, v: Array) -> Array:
    """``max_t v(t)`` from samples, refined by the parabola through the largest sample and its
    neighbours (non-uniform grids allowed).

    An interior sample maximum of a smooth signal lies within a step of the true one; the
    vertex of the interpolating parabola cuts the error from O(h^2) to O(h^3). At either end
    of the grid, or where the three samples are not concave, the sample maximum is returned.

    Examples
    --------
    >>> t = jnp.linspace(0.0, 3.0, 31)
    >>> round(float(refined_max(t, jnp.sin(t))), 5)  # the sample maximum: 0.999574
    1.0
    """
    N = v.shape[0]
    k = jnp.argmax(v)
    km, kp = jnp.maximum(k - 1, 0), jnp.minimum(k + 1, N - 1)
    t0, t1, t2 = t[km], t[k], t[kp]
    v0, v1, v2 = v[km], v[k], v[kp]
    interior = (k > 0) & (k < N - 1)
    h0 = jnp.where(interior, t1 - t0, 1.0)
    h1 = jnp.where(interior, t2 - t1, 1.0)
    # Newton form: p(t) = v1 + b (t - t1) + c (t - t1)^2 through the three samples
    d0, d1 = (v1 - v0) / h0, (v2 - v1) / h1
    c = (d1 - d0) / (h0 + h1)
    b = d0 + c * h0
    concave = interior & (c < 0)
    vertex = v1 - b * b / (4.0 * jnp.where(concave, c, -1.0))
    return jnp.where(concave, jnp.maximum(vertex, v1), v1)


@eager_jit(static_argnames=("settings",))
def step_objectives(plant: SS, K2dof: SS, settings: SimSettings = DEFAULT_SETTINGS) -> Objectives:
    """The five objectives (eq. 34) of ONE candidate; traceable, vmap it over candidates.

    See the module docstring for the exact definitions. ``settings`` must be static.

    Examples
    --------
    >>> import jaxmode as jm
    >>> P = jm.ss([[0.0]], [[1.0]], [[1.0]])          # integrator; u = 2 (r - y)
    >>> K = jm.static_gain(jnp.array([[-2.0, 2.0]]))
    >>> s = SimSettings(r_amplitude=1.0, segments=((1e-3, 4000),), tracked_state=0,
    ...                 offaxis_states=())
    >>> round(float(step_objectives(P, K, s).F[0]), 4)  # -ln(0.02) / 2
    1.956
    """
    cl = closed_loop(plant, K2dof)
    dtype = cl.sys.A.dtype
    w = jnp.zeros(cl.sys.ninputs, dtype).at[settings.reference_channel].set(settings.r_amplitude)
    z0 = jnp.zeros(cl.sys.nstates, dtype)
    res = simulate_segments(cl, settings.segments, w, z0, settings.stab_tol, settings.n_squarings)
    # exact steady state of a stable loop: 0 = Acl z∞ + Bcl w  (final-value theorem)
    A, B, C, D = cl.sys
    z_inf = -_smallla.solve(A, B @ w)
    x_inf = (C @ z_inf + D @ w)[: cl.n_x]

    r0 = settings.r_amplitude
    i = settings.tracked_state
    th, th_inf = res.x[:, i], x_inf[i]
    abs_inf = jnp.abs(th_inf)
    ts_th, settled_th = settling_time(res.t, jnp.abs(th - th_inf), settings.settle_frac * abs_inf)
    excess = refined_max(res.t, jnp.sign(th_inf) * (th - th_inf))
    os_th = jnp.where(
        abs_inf > 0, 100.0 * jnp.maximum(excess, 0.0) / jnp.where(abs_inf > 0, abs_inf, 1.0), 0.0
    )
    ess = jnp.abs(r0 - th_inf)

    if settings.offaxis_states:
        idx = jnp.asarray(settings.offaxis_states)
        err = jnp.abs(res.x[:, idx] - x_inf[idx])  # [N, n_off]
        peak = jax.vmap(refined_max, in_axes=(None, 1))(res.t, err)
        band = jnp.maximum(settings.settle_frac * peak, settings.offaxis_atol)
        ts_off, settled_off = jax.vmap(settling_time, in_axes=(None, 1, 0))(res.t, err, band)
        ts_off, settled_off = jnp.max(ts_off), jnp.all(settled_off)
    else:
        ts_off, settled_off = jnp.zeros((), dtype), jnp.asarray(True)
    # the largest |δT_i| sample picks the channel; its peak is refined like the overshoot's
    absu = jnp.abs(res.u)
    ch = jnp.argmax(jnp.max(absu, axis=0))
    max_du = refined_max(res.t, absu[:, ch])

    F = jnp.stack([ts_th, os_th, ess, ts_off, max_du])
    finite = jnp.all(jnp.isfinite(F)) & jnp.isfinite(th_inf)
    status = jnp.where((res.status == STATUS_OK) & ~finite, STATUS_NONFINITE, res.status)
    feasible = status == STATUS_OK
    return Objectives(
        F=jnp.where(feasible, F, jnp.inf),
        feasible=feasible,
        status=status.astype(jnp.int32),
        settled=jnp.stack([settled_th, settled_off]) & feasible,
        theta_final=jnp.where(feasible, th_inf, jnp.inf),
        abscissa=res.abscissa,
    )


def _coerce(sys, name: str) -> SS:
    if isinstance(sys, SS):
        return SS(*(jnp.asarray(M, jnp.float64) for M in sys))
    if isinstance(sys, control.StateSpace | control.TransferFunction):
        return as_ss(sys)
    raise TypeError(
        f"{name} must be a jaxmode.SS or a control.StateSpace, got {type(sys).__name__}"
    )


_evaluate_one = jax.jit(step_objectives, static_argnames=("settings",))


def _evaluate_batched(plant, K2dof, settings, plant_axis):
    return jax.vmap(step_objectives, in_axes=(plant_axis, 0, None))(plant, K2dof, settings)


_evaluate_batched_jit = jax.jit(_evaluate_batched, static_argnames=("settings", "plant_axis"))


def _chunked(plant, K2dof, settings, plant_axis, batch_size):
    """Host loop over equal chunks (the last one padded by repeating a row): one compiled
    shape, memory bounded by the chunk."""
    n = K2dof.A.shape[0]
    n_pad = -(-n // batch_size) * batch_size
    pad = lambda a: jnp.concatenate([a, jnp.repeat(a[-1:], n_pad - n, axis=0)])  # noqa: E731
    K2dof = jax.tree.map(pad, K2dof)
    if plant_axis is not None:
        plant = jax.tree.map(pad, plant)
    parts = []
    for i in range(0, n_pad, batch_size):
        sl = lambda a, i=i: a[i : i + batch_size]  # noqa: E731
        P_i = plant if plant_axis is None else jax.tree.map(sl, plant)
        parts.append(_evaluate_batched_jit(P_i, jax.tree.map(sl, K2dof), settings, plant_axis))
    return jax.tree.map(lambda *a: jnp.concatenate(a)[:n], *parts)


def evaluate_objectives(
    plant, K2dof, settings: SimSettings = DEFAULT_SETTINGS, batch_size: int | None = 500
) -> Objectives:
    """Objectives of one controller or a batch (jitted; the batch is one vmapped call).

    Parameters
    ----------
    plant : SS or control.StateSpace
        One plant, or a batch (``A`` ``[pop, n, n]``) with one plant per controller.
    K2dof : SS or control.StateSpace
        One 2-DOF controller (inputs ``[y; r]``, output ``u``) or a batch ``[pop, ...]``.
    settings : SimSettings
        Static; a new value compiles a new kernel.
    batch_size : int or None
        Evaluate a batch in vmapped chunks of at most this size (a host loop; one compiled
        shape, the last chunk padded). It bounds memory, since the kernel keeps every
        trajectory of a chunk (``batch_size * n_samples * n_states`` floats: 0.14 GB for 500
        UUV loops). ``None``: the whole batch in one call.

    Returns
    -------
    Objectives
        With a leading ``[pop]`` axis for a batch.

    Raises
    ------
    TypeError, ValueError
        For an unsupported type, inconsistent shapes or invalid settings.

    Examples
    --------
    >>> import jaxmode as jm
    >>> P = jm.ss([[-1.0]], [[1.0]], [[1.0]])
    >>> Ks = jm.SS(*(jnp.stack([M, M]) for M in jm.static_gain(jnp.array([[-4.0, 5.0]]))))
    >>> s = SimSettings(r_amplitude=1.0, tracked_state=0, offaxis_states=())
    >>> evaluate_objectives(P, Ks, s).F.shape
    (2, 5)
    """
    if not isinstance(settings, SimSettings):
        raise TypeError(f"settings must be a SimSettings, got {type(settings).__name__}")
    plant, K2dof = _coerce(plant, "plant"), _coerce(K2dof, "K2dof")
    n_y = plant.noutputs
    settings.validated(plant.nstates, K2dof.ninputs - n_y)
    if K2dof.A.ndim == 2:
        if plant.A.ndim != 2:
            raise ValueError("a batch of plants needs a batch of controllers of the same size")
        return _evaluate_one(plant, K2dof, settings)
    if K2dof.A.ndim != 3:
        raise ValueError(f"K2dof must be one system or a 1-D batch, got A of shape {K2dof.A.shape}")
    if batch_size is not None and (int(batch_size) != batch_size or batch_size < 1):
        raise ValueError(f"batch_size must be a positive integer, got {batch_size}")
    plant_axis = None
    if plant.A.ndim == 3:
        if plant.A.shape[0] != K2dof.A.shape[0]:
            raise ValueError(
                f"plant batch ({plant.A.shape[0]}) and K2dof batch ({K2dof.A.shape[0]}) differ"
            )
        plant_axis = 0
    if batch_size is not None and K2dof.A.shape[0] > batch_size:
        return _chunked(plant, K2dof, settings, plant_axis, int(batch_size))
    return _evaluate_batched_jit(plant, K2dof, settings, plant_axis)
