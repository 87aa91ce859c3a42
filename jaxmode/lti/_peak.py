"""Suprema over frequency: a coarse grid, then golden-section refinement around the peak.

The H∞ norm, the generalized stability margin b(P, K) and the ν-gap are all suprema over ω of a
pointwise quantity. Reading them off a fixed grid misses narrow resonance peaks; here the grid
locates the peak and a golden-section search in log ω between the grid neighbours of the best
point refines it. Everything is jittable and written for one function; vmap at the edge.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

from . import _smallla
from ._carry import batched_like
from ._ss import SS, evalfr

Array = jax.Array


def _unbounded_as_inf(v: Array) -> Array:
    """NaN and +inf as +inf; −inf (no value) and finite values unchanged."""
    return jnp.where(jnp.isnan(v), jnp.inf, v)


def sup_over_frequency(
    f: Callable[[Array], Array],
    omega: Array,
    n_refine: int = 40,
    *,
    rounds: int = 4,
    points: int = 24,
    vectorized: bool = False,
    like=(),
) -> tuple[Array, Array]:
    """``sup_ω f(ω)`` for a scalar function of ω ≥ 0, and the ω where it is reached.

    The coarse grid locates the peak; then ``rounds`` zoom rounds each evaluate ``points``
    new frequencies, evenly spaced (in log ω) over the bracket between the current best
    point's neighbours, and keep the best; a parabola through the final best point and its
    neighbours refines the value. Each round shrinks the bracket by ``(points + 1)/2``
    (12.5× by default, 2.4e4× after 4 rounds) and its evaluations are ONE vectorized batch,
    so a refinement costs ``rounds`` sequential steps instead of a golden-section search's
    ~40 (which, batched over a population of small systems, was all per-step overhead).
    Like golden section, it assumes the peak is unimodal between the grid neighbours.

    Parameters
    ----------
    f : callable
        Jittable, ``f(omega_scalar) -> real scalar``. NaN and ``+inf`` count as ``+inf`` (a
        pole on the axis means an unbounded peak); ``−inf`` means "no value at this
        frequency" and never wins (:func:`jaxmode.margin_b` marks so the isolated frequencies
        where it cannot evaluate a bounded function).
    omega : Array  # [n_grid], positive and increasing (e.g. ``jnp.logspace``)
        The coarse grid. ω = 0 may be the first point; refinement then works in linear ω on
        the first interval.
    n_refine : int
        0 turns the refinement off (grid maximum only); any other value refines (kept for
        compatibility with the golden-section version, whose iteration count it was).
    rounds, points : int
        Zoom rounds and frequencies per round (static).
    vectorized : bool
        ``f`` maps a vector of frequencies ``[k]`` to ``[k]`` values itself (static); by
        default it takes one frequency and is vmapped. A kernel that keeps the frequencies
        as the last axis of its intermediates vectorizes better on the CPU than its vmap
        (:func:`jaxmode.lti._hessfr.solve_jw`).
    like : array or tuple of arrays
        Values ``f`` depends on (the system it evaluates): under ``vmap`` the search's loop
        carries start batched like them, so its body, ``f`` included, is traced once instead
        of twice (:mod:`jaxmode.lti._carry`; the same values).

    Returns
    -------
    (value, omega_peak) : (Array, Array)  # scalars
        The refined supremum is never below the grid maximum.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> f = lambda w: 1.0 / jnp.abs(1.0 - w**2 + 0.02j * w)  # peak 50 at ω ≈ 1
    >>> v, w = sup_over_frequency(f, jnp.logspace(-2, 2, 50))
    >>> bool(jnp.abs(v - 50.0025) < 1e-3)
    True
    """
    omega = jnp.asarray(omega)
    fv = f if vectorized else jax.vmap(f)
    n = omega.shape[0]
    if n_refine == 0 or rounds == 0:
        vals = _unbounded_as_inf(fv(omega))
        k = jnp.argmax(vals)
        return vals[k], omega[k]
    if points < 2:
        raise ValueError(f"sup_over_frequency: points must be >= 2, got {points}")
    n_grid = -(-n // points)  # grid passes of ``points`` frequencies (the last one padded)
    last = n_grid + rounds  # the extra pass for the parabola's two points
    t = jnp.linspace(0.0, 1.0, points + 2)[1:-1]
    pad = jnp.zeros(points, t.dtype)
    lanes = jnp.arange(points)

    def to_u(w, use_log):  # log-spaced search unless the bracket touches ω = 0
        return jnp.where(use_log, jnp.log(jnp.maximum(w, 1e-300)), w)

    def from_u(u, use_log):
        return jnp.where(use_log, jnp.exp(u), u)

    # ONE loop body evaluates ``points`` frequencies per pass: the coarse grid in
    # ``n_grid`` passes, then every zoom round, then the parabola's two points (padded to the
    # same width). ``f`` is traced and compiled once, not once for the grid and once for the
    # rounds: the UUV synthesis stage (whose margin b(Ps, K∞) is such a supremum) traced in
    # 9.2 → 6.8 s and compiled in 51.7 → 40.1 s (80 candidates, the two versions side by side
    # on the two cores, 2026-12-16), with bit-identical γ_min, margins, ν-gaps and objectives.
    def body(r, carry):
        a, b, u_best, best_v, vm, vp, k = carry
        in_grid = r < n_grid
        lo, hi = omega[jnp.maximum(k - 1, 0)], omega[jnp.minimum(k + 1, n - 1)]
        use_log = lo > 0
        # the first zoom round brackets the grid's best point by its neighbours
        first = r == n_grid
        a = jnp.where(first, to_u(lo, use_log), a)
        b = jnp.where(first, to_u(hi, use_log), b)
        u_best = jnp.where(first, to_u(omega[k], use_log), u_best)
        idx = jnp.minimum(r * points + lanes, n - 1)  # padding repeats the last grid point
        h_par = 0.25 * (b - a)  # parabola points at u_best ± h/2, h = (b − a)/2
        u_par = pad.at[0].set(u_best - h_par).at[1].set(u_best + h_par).at[2:].set(u_best)
        u = jnp.where(r == last, u_par, a + (b - a) * t)
        v = fv(jnp.where(in_grid, omega[idx], from_u(u, use_log)))
        v = _unbounded_as_inf(v)
        j = jnp.argmax(v)
        # strictly better only: the first of equal maxima wins, as an argmax over the grid
        better = (v[j] > best_v) & (r != last)
        k = jnp.where(better & in_grid, idx[j], k)
        zoom = ~in_grid & (r != last)
        # the new bracket: neighbours of the best point among {a, u..., b, previous best}
        h = (b - a) / (points + 1)
        u_best = jnp.where(better & zoom, u[j], u_best)
        best_v = jnp.where(better, v[j], best_v)
        a2, b2 = jnp.maximum(a, u_best - h), jnp.minimum(b, u_best + h)
        a, b = jnp.where(zoom, a2, a), jnp.where(zoom, b2, b)
        vm, vp = jnp.where(r == last, v[0], vm), jnp.where(r == last, v[1], vp)
        return a, b, u_best, best_v, vm, vp, k

    like = like if isinstance(like, tuple | list) else (like,)
    # one value that depends on every ref, and each carry on it
    zero = batched_like(jnp.zeros((), jnp.result_type(float)), *like)
    ninf = batched_like(jnp.asarray(-jnp.inf, zero.dtype), zero)
    init = (zero, zero, zero, ninf, zero, zero, batched_like(jnp.asarray(0), zero))
    a, b, u_best, best_v, vm, vp, k = jax.lax.fori_loop(0, last + 1, body, init)
    use_log = omega[jnp.maximum(k - 1, 0)] > 0
    h = 0.5 * (b - a)
    um, up = u_best - 0.5 * h, u_best + 0.5 * h
    curv = vm + vp - 2.0 * best_v
    ok = jnp.isfinite(curv) & (curv < 0) & jnp.isfinite(best_v)
    du = jnp.where(ok, 0.25 * h * (vm - vp) / jnp.where(ok, curv, -1.0), 0.0)
    du = jnp.clip(du, -0.5 * h, 0.5 * h)
    v_par = best_v - (vp - vm) ** 2 / (8.0 * jnp.where(ok, curv, -1.0))
    v_par = jnp.clip(v_par, best_v, best_v + jnp.abs(best_v - jnp.minimum(vm, vp)))
    side_v, side_u = jnp.where(vm > vp, vm, vp), jnp.where(vm > vp, um, up)
    u_best = jnp.where(ok, u_best + du, jnp.where(side_v > best_v, side_u, u_best))
    best_v = jnp.where(ok, v_par, jnp.maximum(best_v, side_v))
    # on the first interval (linear in ω) the parabola's vertex can fall below ω = 0 (a peak
    # at ω = 0 of a real system, whose response is symmetric there): −7.9e-9 rad/s was reported
    u_best = jnp.where(use_log, u_best, jnp.maximum(u_best, 0.0))
    return best_v, from_u(u_best, use_log)


def hinfnorm_grid(G: SS, omega: Array, n_refine: int = 40) -> tuple[Array, Array]:
    """``‖G‖∞`` of a STABLE system by :func:`sup_over_frequency` of ``σ_max(G(jω))``.

    The caller is responsible for stability (the norm of an unstable system is infinite; this
    returns the supremum of the frequency response only). Returns ``(norm, omega_peak)``.
    """
    return sup_over_frequency(lambda w: _smallla.sigma_max(evalfr(G, 1j * w)), omega, n_refine)
