"""Hypervolume of a front: exact on the host (moocore), and a Monte Carlo estimate in JAX.

The hypervolume (Zitzler & Thiele 1999) of a set of points for minimization is the Lebesgue
measure of the region they dominate and that dominates the reference point ``ref``. The exact
value comes from moocore (López-Ibáñez et al.; HV4D+ up to 4 objectives, the recursive
algorithm with 4-D base case beyond), called on the host: it is the number reported by tests
and benchmarks. Inside a jitted MODE generation, where a host call is not allowed, the
hypervolume is estimated by Monte Carlo on a fixed set of uniform samples of the box
[ideal, ref].
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

Array = jax.Array


def hypervolume(F, ref, valid=None) -> float:
    """Exact hypervolume of the points ``F`` with respect to ``ref`` (host, moocore).

    Parameters
    ----------
    F : array_like  # [n, n_obj]
        Objective vectors (minimized). Rows that are not valid, not finite or that do not
        strictly dominate ``ref`` in every objective contribute nothing and are dropped.
    ref : array_like  # [n_obj] or scalar
        Reference point.
    valid : array_like of bool  # [n], optional
        Row mask (e.g. ``state.archive.valid``).

    Returns
    -------
    float
        The hypervolume; ``0.0`` for an empty set.

    Raises
    ------
    ValueError
        If ``F`` is not 2-D, or ``ref`` / ``valid`` do not match it, or ``ref`` is not finite.

    Examples
    --------
    >>> import jaxmode as jm
    >>> jm.hypervolume([[0.0, 1.0], [1.0, 0.0]], ref=[2.0, 2.0])
    3.0
    """
    F = np.asarray(F, dtype=np.float64)
    if F.ndim != 2 or F.shape[1] == 0:
        raise ValueError(f"F must be a 2-D array [n, n_obj], got shape {F.shape}")
    m = F.shape[1]
    ref = np.broadcast_to(np.asarray(ref, dtype=np.float64), (m,)) if np.ndim(ref) == 0 else ref
    ref = np.asarray(ref, dtype=np.float64)
    if ref.shape != (m,):
        raise ValueError(f"ref must have shape ({m},), got {ref.shape}")
    if not np.all(np.isfinite(ref)):
        raise ValueError("ref must be finite")
    keep = np.all(np.isfinite(F), axis=1) & np.all(F < ref, axis=1)
    if valid is not None:
        valid = np.asarray(valid, dtype=bool)
        if valid.shape != (F.shape[0],):
            raise ValueError(f"valid must have shape ({F.shape[0]},), got {valid.shape}")
        keep &= valid
    if not np.any(keep):
        return 0.0
    import moocore  # imported lazily: only the host-side metric needs it

    return float(moocore.hypervolume(F[keep], ref=ref))


def hypervolume_mc(F: Array, valid: Array, ref: Array, u: Array) -> Array:
    """Monte Carlo hypervolume estimate, jittable (no host call).

    With ``lo`` the ideal point of the valid rows (clipped to ``ref``), the dominated region
    lies in the box ``[lo, ref]``; the estimate is the box volume times the fraction of the
    samples ``z = lo + u (ref - lo)`` that some valid point weakly dominates. Its relative
    standard error is ``sqrt((1 - p) / (p n_mc))`` for a dominated fraction ``p``.

    Parameters
    ----------
    F : Array  # [n, n_obj]
    valid : Array  # [n] bool
    ref : Array  # [n_obj]
    u : Array  # [n_mc, n_obj], uniform in [0, 1) (fixed: the same samples every generation
        make generation-to-generation changes less noisy)

    Returns
    -------
    Array  # scalar; 0 when no valid point dominates ``ref``

    Examples
    --------
    >>> import jax, jax.numpy as jnp
    >>> u = jax.random.uniform(jax.random.key(0), (20000, 2))
    >>> F = jnp.array([[0.0, 1.0], [1.0, 0.0]])
    >>> v = hypervolume_mc(F, jnp.array([True, True]), jnp.array([2.0, 2.0]), u)
    >>> bool(abs(v - 3.0) < 0.05)
    True
    """
    ok = valid & jnp.all(jnp.isfinite(F), axis=1)
    Fv = jnp.where(ok[:, None], F, jnp.inf)
    lo = jnp.minimum(jnp.min(jnp.where(ok[:, None], F, ref), axis=0), ref)
    z = lo + u * (ref - lo)  # [n_mc, m]
    dom = jnp.any(jnp.all(Fv[None, :, :] <= z[:, None, :], axis=-1), axis=1)  # [n_mc]
    box = jnp.prod(ref - lo)
    return jnp.where(jnp.any(ok), box * jnp.mean(dom.astype(jnp.float64)), 0.0)
