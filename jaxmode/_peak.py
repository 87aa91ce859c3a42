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

from ._lti import SS, evalfr

Array = jax.Array

_INVPHI = 0.6180339887498949  # 1 / golden ratio


def sup_over_frequency(
    f: Callable[[Array], Array], omega: Array, n_refine: int = 40
) -> tuple[Array, Array]:
    """``sup_ω f(ω)`` for a scalar function of ω ≥ 0, and the ω where it is reached.

    Parameters
    ----------
    f : callable
        Jittable, ``f(omega_scalar) -> real scalar``. Non-finite values count as ``+inf``
        (a pole on the axis means an unbounded peak).
    omega : Array  # [n_grid], positive and increasing (e.g. ``jnp.logspace``)
        The coarse grid. ω = 0 may be the first point; refinement then works in linear ω on
        the first interval.
    n_refine : int
        Golden-section iterations (static). 40 shrink the bracket by 0.618^40 ≈ 4e-9.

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
    vals = jax.vmap(f)(omega)
    vals = jnp.where(jnp.isfinite(vals), vals, jnp.inf)
    k = jnp.argmax(vals)
    n = omega.shape[0]
    lo = omega[jnp.maximum(k - 1, 0)]
    hi = omega[jnp.minimum(k + 1, n - 1)]
    # log-spaced search unless the bracket touches ω = 0
    use_log = lo > 0
    to_u = lambda w: jnp.where(use_log, jnp.log(jnp.maximum(w, 1e-300)), w)  # noqa: E731
    from_u = lambda u: jnp.where(use_log, jnp.exp(u), u)  # noqa: E731
    g = lambda u: -jnp.where(jnp.isfinite(f(from_u(u))), f(from_u(u)), jnp.inf)  # noqa: E731

    a, b = to_u(lo), to_u(hi)
    c = b - _INVPHI * (b - a)
    d = a + _INVPHI * (b - a)
    fc, fd = g(c), g(d)

    def body(_, carry):
        a, b, c, d, fc, fd = carry
        left = fc < fd  # minimum of g (maximum of f) lies in [a, d]
        a2 = jnp.where(left, a, c)
        b2 = jnp.where(left, d, b)
        c2 = jnp.where(left, b2 - _INVPHI * (b2 - a2), d)
        d2 = jnp.where(left, c, a2 + _INVPHI * (b2 - a2))
        fnew = g(jnp.where(left, c2, d2))
        fc2 = jnp.where(left, fnew, fd)
        fd2 = jnp.where(left, fc, fnew)
        return a2, b2, c2, d2, fc2, fd2

    a, b, c, d, fc, fd = jax.lax.fori_loop(0, n_refine, body, (a, b, c, d, fc, fd))
    refined = jnp.where(fc < fd, -fc, -fd)
    w_ref = from_u(jnp.where(fc < fd, c, d))
    better = refined > vals[k]
    return jnp.where(better, refined, vals[k]), jnp.where(better, w_ref, omega[k])


def sigma_max(M: Array) -> Array:
    """Largest singular value of a (complex) matrix."""
    return jnp.linalg.svd(M, compute_uv=False)[..., 0]


def hinfnorm_grid(G: SS, omega: Array, n_refine: int = 40) -> tuple[Array, Array]:
    """``‖G‖∞`` of a STABLE system by :func:`sup_over_frequency` of ``σ_max(G(jω))``.

    The caller is responsible for stability (the norm of an unstable system is infinite; this
    returns the supremum of the frequency response only). Returns ``(norm, omega_peak)``.
    """
    return sup_over_frequency(lambda w: sigma_max(evalfr(G, 1j * w)), omega, n_refine)
