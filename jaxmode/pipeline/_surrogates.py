"""Smooth surrogates of the five objectives (eq. 34) and two constraints, for gradient refinement.

The true objectives of :meth:`jaxmode.Problem.evaluate` are piecewise: a settling time jumps
when an oscillation peak leaves the 2 % band, the overshoot and the thruster peak are maxima
over samples, e_ss and the ν-gap are maxima over the 64 perturbed plants. Their gradients,
where they exist, describe one sample or one plant only. The surrogates below replace every
``max``, ``argmax`` and indicator by a smooth counterpart, so that they are differentiable with
respect to θ everywhere in the interior of the feasible set — through the shaping, the two
Riccati equations of the synthesis, the exact ZOH discretization and the simulation — while
staying close to (and ordered like) the true values:

* ``ts_theta`` → a soft LAST-EXIT time. With ``o(t) = σ(log(e²/band²)/κ)`` the smooth
  indicator of ``e = |θ(t) − θ∞|`` lying outside the 2 % band,
  ``T = ∫ (1 − exp(−λ ∫_t^T o(s) ds)) dt``: the time during which some excursion outside the
  band is still to come (a hazard-rate smoothing). If ``o`` is the indicator of ``[0, T*]``
  this is ``T* − (1 − e^{−λT*})/λ``; an excursion of length ``δ`` counts ``1 − e^{−λδ}``, so a
  peak that barely touches the band moves ``T`` continuously instead of making it jump. Below
  the band ``o ≈ (e/band)^{2/κ}``, so a settled tail adds nothing. It plays the role of the
  classical ITAE criterion ``∫ t |e| dt`` (Graham & Lathrop 1953) but keeps the settling time's
  units and band, so it ranks candidates like the true objective (within ~0.1 s on the UUV).
* ``os_theta`` → ``τ · log(1 + Σ_k exp(x_k/τ))`` with ``x_k = 100 s (θ_k − θ∞)/|θ∞|`` [%], a
  log-sum-exp soft maximum with temperature ``τ`` [% points] whose extra ``1`` is the soft
  ``max(0, ·)`` (softplus).
* ``ess_theta`` → a smooth maximum over the perturbed plants: the ``p``-norm
  ``(Σ_i v_i^p)^{1/p}`` (= ``exp((1/p) logsumexp(p log v))``, a log-sum-exp with temperature
  ``1/p`` on ``log v``), scale free and an upper bound of the maximum (by at most a factor
  ``n^{1/p}``: 1.033 for 64 plants and ``p = 128``).
* max ν-gap → the exact value of the fast kernel (:func:`jaxmode.shaped_nugap_max`) with the
  envelope-theorem derivative: only the worst plant's chordal distance around its peak
  frequency is differentiated (:func:`_nugap_worst`); a plant that fails the winding test
  counts 1, with no tangent.
* ``ts_offaxis`` → the soft last-exit time of each off-axis state (band 2 % of a smooth peak
  excursion, floored smoothly by ``sqrt(b² + atol²)``), soft-maxed over the states with the
  same ``β``.
* ``max_du`` → the generalized mean ``(mean_k,i |δT_i(t_k)|^p)^{1/p}`` over samples and
  thrusters (a lower bound of the peak, within ``N^{-1/p}``: smooth and scale free).
* constraints → ``z1 = log(γ_max/γ_min)`` and ``z2 = log(b(Ps, K∞)/ν̃)``, feasible when ``> 0``
  (``ν̃`` the max ν-gap above). :func:`barrier` is the log-barrier ``−log z`` extended
  linearly below ``z0`` (the "log-barrier extension" of Kervadec, Dolz, Yuan, Desrosiers, Granger
  & Ben Ayed, *Constrained deep networks: Lagrangian optimization via log-barrier extensions*,
  EUSIPCO 2022), so it is finite for every θ and pushes infeasible iterates back.

The margin ``b`` and ``γ_min`` are the synthesis's own values (:func:`jaxmode.synthesize`):
``γ_min = sqrt(1 + λ_max(XZ))`` is smooth where the top eigenvalue is simple; the margin is a
supremum over frequency found by a grid and zoom search; its derivative is the partial
derivative at the peak (the envelope theorem), which :func:`jaxmode.margin_b` supplies as a
custom JVP instead of tracing tangents through the search.

How it is differentiated
------------------------
The Riccati solver, the stability test and the margin search run ``lax.while_loop`` /
``fori_loop`` iterations, through which reverse mode does not go. Forward mode does:
:func:`make_value_and_jacobian` is ``jax.jacfwd`` of :func:`surrogates` (12 tangents, one per
parameter). Two kernels supply their own tangent instead of having it traced through their
iterations: the Riccati solver differentiates its solution implicitly (one Lyapunov solve per
tangent with the converged closed-loop matrix, :func:`jaxmode.lti._riccati.care`), the margin by
the envelope theorem (above); the Jacobian agrees with central finite differences to ~1e-7
(tests/pipeline/test_refine.py; the Riccati tangent alone: tests/lti/test_riccati.py). A third
kernel needed help: the closed-form 3×3 eigenvalue of :func:`jaxmode.chordal_distance` has NaN
tangents where its two smaller eigenvalues coincide (the shaped UUV plants at low frequency),
so the ν-gap peak is re-evaluated with a first-order eigenvalue perturbation formula
(:func:`_chordal_smooth`) at the three grid points around each plant's peak.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..lti import _smallla
from ..lti._ss import SS
from ..robust._lsdp import synthesize
from ..robust._nugap import chordal_distance, shaped_nugap_max
from ..timedomain._simulate import closed_loop, simulate_segments
from ._problem import Problem, ProblemData

Array = jax.Array


class SurrogateSettings(NamedTuple):
    """Smoothing parameters (static, hashable).

    Attributes
    ----------
    rate : float
        Rate ``λ`` [1/s] of the soft last-exit time: an excursion outside the band of length
        ``δ`` counts with weight ``1 − e^{−λδ}`` (default 10/s: 0.1 s outside counts 63 %).
    band_softness : float
        Width ``κ`` of the band indicator in ``log(e²/band²)`` (0.1: the indicator goes from
        0.12 to 0.88 between 0.9 and 1.1 band; below the band it decays like
        ``(e/band)^{2/κ}``, so a settled tail leaks nothing into the time).
    beta : float
        Soft-max temperature [1/s] over the off-axis states' settling times.
    os_tau : float
        Overshoot soft-max temperature [% points].
    p_time : float
        Exponent of the generalized means over time samples (thruster and off-axis peaks).
    p_plants : float
        Exponent of the smooth maxima over the perturbed plants (e_ss, ν-gap).
    """

    rate: float = 10.0
    band_softness: float = 0.1
    beta: float = 4.0
    os_tau: float = 0.1
    p_time: float = 64.0
    p_plants: float = 128.0


class Surrogates(NamedTuple):
    """Smooth surrogates of ONE candidate (leading axes under vmap).

    Attributes
    ----------
    S : Array  # [5] surrogate objectives, same units as Evaluation.F (s, %, rad, s, N)
    z : Array  # [2] log(γ_max/γ_min), log(b/ν̃): feasible when > 0
    ok : Array  # bool: synthesis succeeded, closed loop stable and everything finite
    """

    S: Array
    z: Array
    ok: Array


def _pmean_log(log_v: Array, p: float, mean: bool) -> Array:
    """``log((Σ or mean) v^p)^{1/p}`` from ``log v`` (a log-sum-exp, overflow free)."""
    n = log_v.size
    lse = jax.nn.logsumexp(p * log_v.reshape(-1))
    return (lse - (jnp.log(n) if mean else 0.0)) / p


def _log_abs2(x: Array) -> Array:
    """``log |x|`` from ``x²`` (smooth at ``x = 0``, no ``-inf`` at exact zeros)."""
    return 0.5 * jnp.log(x * x + 1e-300)


def soft_exit_time(t: Array, e2: Array, band2: Array, rate: float, kappa: float) -> Array:
    """Soft last time at which ``e² > band²`` on the grid ``t`` (see the module docstring).

    ``T = Σ_k Δt_k (1 − exp(−λ Σ_{j≥k} Δt_j o_j))`` with the smooth outside-indicator
    ``o = σ(log(e²/band²)/κ)`` and left-rectangle weights ``Δt_k = t_{k+1} − t_k`` (the last
    sample weighs like its predecessor). With ``o`` the indicator of ``[0, T*]`` it is
    ``T* − (1 − e^{−λT*})/λ``: the last exit time less a constant ``1/λ``.
    """
    dt = jnp.diff(t)
    dt = jnp.concatenate([dt, dt[-1:]])
    o = jax.nn.sigmoid((jnp.log(e2 + 1e-300) - jnp.log(band2)) / kappa)
    future = jnp.cumsum((rate * dt * o)[::-1])[::-1]  # λ ∫_t^T o
    return jnp.sum(dt * -jnp.expm1(-future))


def barrier(z: Array, z0: float = 1e-3) -> Array:
    """``−log z`` for ``z ≥ z0``, continued linearly (C¹) below: finite for every ``z``."""
    zs = jnp.maximum(z, z0)
    return jnp.where(z >= z0, -jnp.log(zs), -jnp.log(z0) - (z - z0) / z0)


def _inv_small(M: Array) -> Array:
    """Inverse of a 1×1, 2×2 or 3×3 (complex) matrix by its adjugate (elementwise, no LAPACK);
    larger sizes use ``jnp.linalg.inv``."""
    n = M.shape[-1]
    if n == 1:
        return 1.0 / M
    if n == 2:
        a, b, c, d = M[0, 0], M[0, 1], M[1, 0], M[1, 1]
        return jnp.array([[d, -b], [-c, a]]) / (a * d - b * c)
    if n == 3:
        m = M
        cof = lambda i, j: (  # noqa: E731
            m[(i + 1) % 3, (j + 1) % 3] * m[(i + 2) % 3, (j + 2) % 3]
            - m[(i + 1) % 3, (j + 2) % 3] * m[(i + 2) % 3, (j + 1) % 3]
        )
        adj = jnp.array([[cof(j, i) for j in range(3)] for i in range(3)])
        det = m[0, 0] * cof(0, 0) + m[0, 1] * cof(0, 1) + m[0, 2] * cof(0, 2)
        return adj / det
    return _smallla.inv(M)


def _chordal_smooth(G1: Array, G2: Array, kappa: Array, n_power: int = 30) -> Array:
    """``κ(G1, G2)`` at ONE frequency with a tangent that exists where the top eigenvalue is
    simple (its value is ``kappa``, the fast kernel's :func:`jaxmode.chordal_distance`).

    ``κ² = λ_max`` of the Hermitian-definite pencil ``(A, C)``, ``A = Δ*(I + G2 G2*)⁻¹Δ``,
    ``C = I + G1* G1``, ``Δ = G2 − G1`` (Vinnicombe 2001, eq. 3.6). Its derivative is
    ``dλ = u*(dA − λ dC)u / (u* C u)`` for the top eigenvector ``u`` (first-order perturbation
    of a simple eigenvalue; e.g. Golub & Van Loan, *Matrix Computations*, 4th ed., §8.1.2),
    here the Rayleigh quotient with ``u`` from power iteration held constant
    (``stop_gradient``). The fast kernel's closed-form cubic has NaN tangents where the two
    SMALLER eigenvalues coincide (the shaped UUV plants at low frequency, where W1's
    integrator makes one input direction dominate).
    """
    m = G1.shape[-1]
    eye_m = jnp.eye(m, dtype=jnp.complex128)
    D = G2 - G1
    R2 = _inv_small(jnp.eye(G2.shape[0], dtype=jnp.complex128) + G2 @ G2.conj().T)
    A = D.conj().T @ R2 @ D
    C = eye_m + G1.conj().T @ G1
    Ci_A = jax.lax.stop_gradient(_inv_small(C) @ A)

    def power(_, u):
        u = Ci_A @ u
        return u / jnp.sqrt(jnp.sum(jnp.abs(u) ** 2))

    u0 = jnp.ones(m, jnp.complex128) + 0.1j * jnp.arange(m)
    u = jax.lax.stop_gradient(jax.lax.fori_loop(0, n_power, power, u0))
    rq = jnp.real(u.conj() @ A @ u) / jnp.real(u.conj() @ C @ u)
    k0 = jax.lax.stop_gradient(kappa)
    # value kappa, tangent dλ / (2κ)
    return kappa + (rq - jax.lax.stop_gradient(rq)) / (2.0 * jnp.maximum(k0, 1e-12))


def _parabolic_peak(x: Array, y: Array, k: Array) -> Array:
    """Peak of ``y(x)`` at grid index ``k`` refined by the parabola through ``k − 1, k, k + 1``.

    The refinement of :func:`jaxmode.nugap_frd` (vertex of the interpolating parabola, kept
    between the sample and ``y_k + (y_k − min(neighbours))``; ends are not refined); ``y`` holds
    only the three values ``[y_{k-1}, y_k, y_{k+1}]`` (clamped at the ends).
    """
    n = x.shape[0]
    km, kp = jnp.maximum(k - 1, 0), jnp.minimum(k + 1, n - 1)
    x0, x1, x2 = x[km], x[k], x[kp]
    y0, y1, y2 = y[0], y[1], y[2]
    d01 = (y1 - y0) / jnp.where(x1 > x0, x1 - x0, 1.0)
    d12 = (y2 - y1) / jnp.where(x2 > x1, x2 - x1, 1.0)
    a = (d12 - d01) / jnp.where(x2 > x0, x2 - x0, 1.0)
    b = d01 - a * (x0 + x1)
    inner = (k > 0) & (k < n - 1) & (a < 0.0)
    a_safe = jnp.where(inner, a, -1.0)
    xv = jnp.clip(-b / (2.0 * a_safe), x0, x2)
    yv = y1 + a_safe * (xv - x1) ** 2 + (2.0 * a_safe * x1 + b) * (xv - x1)
    yv = jnp.clip(yv, y1, y1 + (y1 - jnp.minimum(y0, y2)))
    return jnp.where(inner, yv, y1)


def _nugap_worst(theta: Array, problem: Problem, data: ProblemData) -> Array:
    """``max_i δν(Ps, Ps_i)`` with the envelope-theorem tangent (differentiable a.e.).

    The value is the dense kernel's on ``data.omega`` (:func:`jaxmode.shaped_nugap_max`, on
    constants), not the ν-gap stage's zoom grid: within 2.2e-4 of it where δν < 0.5 on the
    UUV, and refinement re-evaluates every accepted step with the stage (tracing the zoom's
    fine peak instead would need its frequency, which the stage does not return). The
    derivative of a maximum over plants and frequencies is the derivative of the maximized
    function at the maximizer (Danskin), so only the worst plant's chordal distance at the
    three grid points around its peak is traced — with :func:`_chordal_smooth`'s tangent —
    and refined like ``nugap_frd`` does. A failed winding test gives the constant 1. As the
    stage, κ is also taken at the limits beyond the grid (``ZOOM_ENDS``, every plant); where
    one of them is the larger, it is the value and its tangent is that point's.
    """

    def shaper(om):
        if hasattr(problem.weights, "freqresp_diag"):
            w1, w2 = problem.weights.freqresp_diag(theta, om)
            if w2.ndim == 1:
                w2 = jnp.broadcast_to(w2, (w1.shape[0], w2.shape[0]))
            fn = lambda G, j=slice(None): w2[j, :, None] * (G * w1[j, None, :])  # noqa: E731
            return fn, jax.lax.stop_gradient((w1, w2))
        W1, W2 = problem.weights.freqresp(theta, om)
        return (lambda G, j=slice(None): W2[j] @ G @ W1[j]), jax.lax.stop_gradient((W1, W2))

    shape, (W1c, W2c) = shaper(data.omega)
    value, i = shaped_nugap_max(
        data.P_jw, data.Pi_jw, data.omega, data.counts_nom, data.counts_pert, W1c, W2c
    )
    value, i = jax.lax.stop_gradient((value, i))
    Pi = data.Pi_jw[i]
    Ps, Psi = shape(data.P_jw), shape(Pi)
    kap = chordal_distance(jax.lax.stop_gradient(Ps), jax.lax.stop_gradient(Psi))
    n = data.omega.shape[0]
    k = jnp.argmax(jnp.where(jnp.isfinite(kap), kap, 1.0))
    j = jnp.clip(k + jnp.arange(-1, 2), 0, n - 1)
    y = jax.vmap(_chordal_smooth)(Ps[j], Psi[j], kap[j])
    v = _parabolic_peak(jnp.log(data.omega), y, k)
    # the traced value equals the kernel's (same grid, same refinement); keep the kernel's
    # where the winding test failed (value 1, no tangent)
    out = jnp.where((value < 1.0) & jnp.all(jnp.isfinite(y)), v, value)
    if data.omega_e is None:
        return out
    shape_e, _ = shaper(data.omega_e)
    Pse, Psie = shape_e(data.P_e), shape_e(data.Pi_e)  # [n_e, p, m], [n_pert, n_e, p, m]
    ke = chordal_distance(jax.lax.stop_gradient(Pse), jax.lax.stop_gradient(Psie))
    ke = jnp.where(jnp.isfinite(ke), ke, 1.0)  # non-finite counts 1, as in the stage
    ie, je = jnp.divmod(jnp.argmax(ke), ke.shape[1])
    ye = _chordal_smooth(Pse[je], Psie[ie, je], ke[ie, je])
    ye = jnp.where(jnp.isfinite(ye), ye, ke[ie, je])
    return jnp.where((value < 1.0) & (ke[ie, je] > value), ye, out)


def surrogates(
    theta: Array, problem: Problem, data: ProblemData, settings: SurrogateSettings
) -> Surrogates:
    """The smooth surrogates of ONE parameter vector ``theta [n_params]`` (traceable).

    ``problem`` supplies the static parts (weights, factor, tracking, simulation settings);
    ``data`` is ``problem.data`` passed as an argument so that it is not baked into the
    compiled program as constants.
    """
    P = data.plant
    sim = problem.sim
    syn = synthesize(P, problem.weights, theta, problem.factor, problem.track)
    K2 = syn.K2dof

    # --- nominal step response (the same loop and grid as step_objectives) -----------------
    cl = closed_loop(P, K2)
    A, B, C, D = cl.sys
    w = jnp.zeros(cl.sys.ninputs, A.dtype).at[sim.reference_channel].set(sim.r_amplitude)
    z0 = jnp.zeros(cl.sys.nstates, A.dtype)
    res = simulate_segments(cl, sim.segments, w, z0, sim.stab_tol, sim.n_squarings)
    z_inf = -_smallla.solve(A, B @ w)
    x_inf = (C @ z_inf + D @ w)[: cl.n_x]
    t = res.t
    i = sim.tracked_state
    th_inf = x_inf[i]
    dth = res.x[:, i] - th_inf
    band2 = (sim.settle_frac * th_inf) ** 2
    ts_th = soft_exit_time(t, dth * dth, band2, settings.rate, settings.band_softness)
    # overshoot in % of |θ∞| in the direction of travel; softplus(logsumexp) = soft max(0, max)
    x_os = 100.0 * jnp.sign(th_inf) * dth / jnp.abs(th_inf)
    tau = settings.os_tau
    os_th = tau * jax.nn.logsumexp(jnp.concatenate([jnp.zeros(1, t.dtype), x_os / tau]))

    if sim.offaxis_states:
        idx = jnp.asarray(sim.offaxis_states)
        err = res.x[:, idx] - x_inf[idx]  # [N, n_off]
        peak = jnp.exp(
            jax.vmap(lambda e: _pmean_log(_log_abs2(e), settings.p_time, mean=False), 1)(err)
        )
        bnd2 = (sim.settle_frac * peak) ** 2 + sim.offaxis_atol**2
        ts_i = jax.vmap(
            lambda e, b2: soft_exit_time(t, e * e, b2, settings.rate, settings.band_softness),
            in_axes=(1, 0),
        )(err, bnd2)
        ts_off = jax.nn.logsumexp(settings.beta * ts_i) / settings.beta
    else:
        ts_off = jnp.zeros((), t.dtype)
    du = jnp.exp(_pmean_log(_log_abs2(res.u), settings.p_time, mean=True))

    # --- worst steady-state error over the perturbed plants (as robust_ess) ----------------
    def ess_one(Ai, Bi):
        cli = closed_loop(SS(Ai, Bi, P.C, P.D), K2)
        zi = -_smallla.solve(cli.sys.A, cli.sys.B @ w)
        xi = (cli.sys.C @ zi + cli.sys.D @ w)[i]
        return sim.r_amplitude - xi

    e_i = jax.vmap(ess_one)(data.pert_A, data.pert_B)
    ess = jnp.exp(_pmean_log(_log_abs2(e_i), settings.p_plants, mean=False))

    # --- ν-gap to every perturbed shaped plant, smooth max --------------------------------
    nu = _nugap_worst(theta, problem, data)

    S = jnp.stack([ts_th, os_th, ess, ts_off, du])
    zc = jnp.stack(
        [
            jnp.log(problem.gamma_max) - jnp.log(syn.gamma_min),
            jnp.log(jnp.maximum(syn.margin, 1e-300)) - jnp.log(nu),
        ]
    )
    ok = syn.ok & (res.status == 0) & jnp.all(jnp.isfinite(S)) & jnp.all(jnp.isfinite(zc))
    return Surrogates(S=jnp.where(ok, S, jnp.inf), z=jnp.where(ok, zc, -jnp.inf), ok=ok)


class SurrogateJacobian(NamedTuple):
    """Values and forward-mode Jacobians of :class:`Surrogates` (leading ``[pop]`` axis).

    Attributes
    ----------
    S : Array  # [pop, 5]
    z : Array  # [pop, 2]
    dS : Array  # [pop, 5, n_params]  ∂S/∂θ (zeros where not ok)
    dz : Array  # [pop, 2, n_params]
    ok : Array  # [pop] bool
    """

    S: Array
    z: Array
    dS: Array
    dz: Array
    ok: Array


def _clean(M: Array, ok: Array) -> Array:
    okb = ok.reshape(ok.shape + (1,) * (M.ndim - ok.ndim))
    return jnp.where(okb & jnp.isfinite(M), M, 0.0)


def make_value_and_jacobian(problem: Problem, settings: SurrogateSettings | None = None):
    """A jitted ``theta [pop, n] -> SurrogateJacobian`` (values and ∂/∂θ in one pass).

    ``jax.jacfwd`` (forward mode: 12 tangents pushed through the synthesis and simulation)
    with the value as an auxiliary output, vmapped over the batch. Call it on batches of at
    a few candidates (the XLA CPU runtime of jaxlib 0.10.2 hung here on 8 at once); use
    :func:`chunked`. Cached per ``(problem, settings)``: one compilation per problem, however
    the settings are spelled (``None``, the defaults, by keyword).
    """
    return _value_and_jacobian(problem, settings or SurrogateSettings())


@functools.lru_cache(maxsize=8)
def _value_and_jacobian(problem: Problem, settings: SurrogateSettings):
    def one(th, data):
        def f(x):
            s = surrogates(x, problem, data, settings)
            return (s.S, s.z), s

        (dS, dz), s = jax.jacfwd(f, has_aux=True)(th)
        return SurrogateJacobian(S=s.S, z=s.z, dS=_clean(dS, s.ok), dz=_clean(dz, s.ok), ok=s.ok)

    return jax.jit(jax.vmap(one, in_axes=(0, None)))


def chunked(fn, theta: Array, data: ProblemData, chunk: int):
    """Apply a batched ``fn(theta_chunk, data)`` over ``theta [pop, n]`` in chunks of
    ``chunk`` rows (the last one padded by repeating its first row), each awaited."""
    theta = jnp.asarray(theta, jnp.float64)
    pop = theta.shape[0]
    total = -(-pop // chunk) * chunk
    pad = jnp.broadcast_to(theta[:1], (total - pop, theta.shape[1]))
    theta = jnp.concatenate([theta, pad])
    parts = [jax.block_until_ready(fn(theta[c : c + chunk], data)) for c in range(0, total, chunk)]
    return jax.tree_util.tree_map(lambda *xs: np.asarray(jnp.concatenate(xs)[:pop]), *parts)


__all__ = [
    "SurrogateJacobian",
    "SurrogateSettings",
    "Surrogates",
    "barrier",
    "make_value_and_jacobian",
    "soft_exit_time",
    "surrogates",
]
