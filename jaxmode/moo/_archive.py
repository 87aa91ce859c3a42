"""Constraint domination, the non-dominated archive, spherical pruning and front reduction.

Everything here is a jittable kernel on fixed-size arrays with a validity mask, so the archive
of the MODE engine (``_mode.py``) keeps one shape for the whole run and fits in ``lax.scan``.

Conventions (the engine's): objectives ``F [n, n_obj]`` are minimized, constraints
``G [n, n_con]`` are satisfied when ``G <= 0``. A point whose objectives or constraints are not
all finite is infeasible with violation ``+inf``; it never enters the archive.

Spherical pruning follows Reynoso-Meza, Sanchis, Blasco & Martínez, "Multiobjective design of
continuous controllers using differential evolution and spherical pruning" (EvoApplications
2010), the spMODE algorithm the paper's ref. [22] builds on: normalize the objectives of the
non-dominated set to [0, 1], map each point to hyperspherical angles, split the range of each
angle into ``alpha`` sectors and keep, in each sector, the point nearest the ideal point.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

Array = jax.Array


def pairwise_sum(F: Array, term) -> Array:
    """``S[j, i] = Σ_k term(F[j, k], F[i, k])`` as an ``[n, n]`` array, one objective at a time.

    Written as a Python loop over the (few, static) objectives instead of an ``[n, n, m]``
    tensor reduced over its last axis: XLA's CPU backend vectorizes a reduction over a short
    minor axis badly (squared distances of 280 points in 5 objectives: 0.89 ms as one
    ``[n, n, m]`` reduction, 0.10 ms one objective at a time; one core, 2026-12-22). The sums
    differ from the tensor form by rounding only (the order of the additions).

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> F = jnp.array([[0.0, 0.0], [3.0, 4.0]])
    >>> pairwise_sum(F, lambda a, b: (a - b) ** 2).tolist()
    [[0.0, 25.0], [25.0, 0.0]]
    """
    acc = None
    for k in range(F.shape[1]):
        c = F[:, k]
        t = term(c[:, None], c[None, :])
        acc = t if acc is None else acc + t
    return acc


# --------------------------------------------------------------------------- domination


def violation(F: Array, G: Array) -> Array:
    """Total constraint violation ``sum_c max(G_c, 0)`` of each point; ``+inf`` if non-finite.

    Parameters
    ----------
    F : Array  # [n, n_obj]
    G : Array  # [n, n_con]  (``n_con`` may be 0: then every finite point is feasible)

    Returns
    -------
    Array  # [n], ``0`` exactly for feasible points

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> violation(jnp.array([[1.0], [jnp.nan]]), jnp.array([[-1.0, 2.0], [0.0, 0.0]]))
    Array([ 2., inf], dtype=float64)
    """
    finite = jnp.all(jnp.isfinite(F), axis=-1) & jnp.all(jnp.isfinite(G), axis=-1)
    v = jnp.sum(jnp.maximum(jnp.where(jnp.isfinite(G), G, 0.0), 0.0), axis=-1)
    return jnp.where(finite, v, jnp.inf)


def dominates(fa: Array, fb: Array) -> Array:
    """Pareto dominance for minimization: ``fa <= fb`` everywhere and ``<`` somewhere."""
    return jnp.all(fa <= fb, axis=-1) & jnp.any(fa < fb, axis=-1)


def dominance_matrix(F: Array) -> Array:
    """``dom[j, i]``: point ``j`` Pareto-dominates point ``i`` (``[n, n]`` bool).

    Equal to ``dominates(F[:, None], F[None, :])``, built one objective at a time as
    :func:`pairwise_sum` is: the ``[n, n, m]`` form reduces over a short minor axis, which
    XLA's CPU backend vectorizes badly (160 points in 5 objectives: the engine's rank took
    0.18 ms with it).
    """
    if F.shape[1] == 0:  # no objective: nothing is better anywhere
        return jnp.zeros((F.shape[0], F.shape[0]), bool)
    le = lt = None
    for k in range(F.shape[1]):
        c = F[:, k]
        a, b = c[:, None], c[None, :]
        le = (a <= b) if le is None else le & (a <= b)
        lt = (a < b) if lt is None else lt | (a < b)
    return le & lt


def stable_partition(keep: Array, size: int) -> Array:
    """The first ``size`` of the indices of ``keep``'s True entries, in order, followed by its
    False entries, in order: ``jnp.argsort(~keep, stable=True)[:size]`` without a sort.

    XLA's CPU sort of several operands (an argsort is one) calls a comparator per comparison:
    for 280 points it took 44 µs, this prefix-sum and scatter 12 µs (one core, 2026-12-24).

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> stable_partition(jnp.array([False, True, False, True]), 3).tolist()
    [1, 3, 0]
    """
    n = keep.shape[0]
    idx = jnp.arange(n)  # the default integer type, as an argsort returns
    if n == 0:
        return idx
    kept = jnp.cumsum(keep, dtype=jnp.int32)
    other = jnp.cumsum(~keep, dtype=jnp.int32)
    pos = jnp.where(keep, kept - 1, kept[-1] + other - 1)  # a permutation of 0 … n − 1
    return jnp.zeros_like(idx).at[pos].set(idx, unique_indices=True)[:size]


def stable_rank(key: Array) -> Array:
    """Position of each entry of ``key`` in its stable ascending order (the inverse of
    ``jnp.argsort(key, stable=True)``, NaN last), by counting pairs: ``O(n²)`` comparisons,
    which for the engine's pools of a few hundred points cost less than XLA's CPU argsort."""
    idx = jnp.arange(key.shape[0])
    before = _precedes(key[:, None], idx[:, None], key[None, :], idx[None, :])
    return jnp.sum(before, axis=0, dtype=jnp.int32)


def constraint_dominates(fa: Array, va: Array, fb: Array, vb: Array) -> Array:
    """Deb's constraint domination of ``a`` over ``b`` (violations ``va, vb``, 0 = feasible).

    A feasible point beats an infeasible one; of two infeasible points the one with the smaller
    total violation wins; of two feasible points Pareto dominance decides (Deb, "An efficient
    constraint handling method for genetic algorithms", CMAME 2000, the rule spMODE and GDE3 use).
    Broadcasts over leading axes.
    """
    fa_ok, fb_ok = va == 0.0, vb == 0.0
    return (fa_ok & ~fb_ok) | (~fa_ok & ~fb_ok & (va < vb)) | (fa_ok & fb_ok & dominates(fa, fb))


def nondominated_mask(F: Array, mask: Array, tradeoff: float = 0.0) -> Array:
    """Members of ``mask`` that no other member of ``mask`` dominates.

    Parameters
    ----------
    F : Array  # [n, m], finite where ``mask``
    mask : Array  # [n] bool
    tradeoff : float
        ``0`` (default): Pareto dominance. ``t > 0``: α-domination of Ikeda, Kita & Kobayashi
        ("Failure of Pareto-based MOEAs: does non-dominated really mean near to optimal?",
        CEC 2001) on objectives normalized over ``mask``: ``p`` dominates ``q`` when
        ``g_i = (1 − t) ΔF_i + t Σ_j ΔF_j <= 0`` for every i (``<`` for one), ΔF = F_p − F_q.
        A loss in one objective is then outweighed by ``t/(1 − t)`` times the gains in the
        others, which removes "dominance-resistant" points — far from the front but
        non-dominated thanks to a tiny edge in one objective — that plague Pareto archives in
        many objectives. Static.

    Duplicated objective vectors do not dominate each other, so all copies survive here;
    spherical pruning later keeps one of them.
    """
    if tradeoff == 0.0:
        dom = dominance_matrix(F)  # dom[j, i]: j dominates i
    else:
        Fn = normalize(F, mask)
        d = Fn[:, None, :] - Fn[None, :, :]  # d[j, i] = F_j - F_i
        g = (1.0 - tradeoff) * d + tradeoff * jnp.sum(d, axis=-1, keepdims=True)
        dom = jnp.all(g <= 0.0, axis=-1) & jnp.any(g < 0.0, axis=-1)
        # under jit XLA may recompute Fn per use, so d[i, i] can be ±1e-17 instead of 0: a
        # point must never dominate itself
        dom = dom & ~jnp.eye(F.shape[0], dtype=bool)
    return mask & ~jnp.any(dom & mask[:, None], axis=0)


def nondominated_rank(F: Array, v: Array, mask: Array) -> Array:
    """Non-domination rank under constraint domination (0 = first front) of ``mask`` members.

    Feasible points are peeled front by front (NSGA-II's fast non-dominated sort, written as a
    ``while_loop`` over fronts). Infeasible points come after every feasible front, ordered by
    violation: under Deb's rule they form a chain, one point per front. Points outside
    ``mask`` get rank ``n`` (after everything).
    """
    n = F.shape[0]
    feas = mask & (v == 0.0)
    Ff = jnp.where(feas[:, None], F, 0.0)
    dom = dominance_matrix(Ff) & feas[:, None] & feas[None, :]

    def cond(c):
        remaining, _, _ = c
        return jnp.any(remaining)

    def body(c):
        remaining, rank, r = c
        front = remaining & ~jnp.any(dom & remaining[:, None], axis=0)
        return remaining & ~front, jnp.where(front, r, rank), r + 1

    _, rank, n_fronts = jax.lax.while_loop(cond, body, (feas, jnp.full(n, n, jnp.int32), 0))
    infeas = mask & ~feas
    # position of each infeasible point in the violation order (stable in the index)
    pos = stable_rank(jnp.where(infeas, v, jnp.inf))
    return jnp.where(infeas, n_fronts + pos, rank).astype(jnp.int32)


def crowding_distance(F: Array, rank: Array, mask: Array) -> Array:
    """NSGA-II crowding distance of each ``mask`` member within its own front.

    Per objective, the front is sorted and each point scores the normalized gap between its two
    neighbours; the end points of every front score ``+inf`` (Deb et al., IEEE TEC 2002, §III-B).
    Non-members score 0.
    """
    n, m = F.shape
    Fm = jnp.where(mask[:, None] & jnp.isfinite(F), F, 0.0)
    r = jnp.where(mask, rank, n)
    dist = jnp.zeros(n)
    for k in range(m):  # m is static and small
        order = jnp.lexsort((Fm[:, k], r))  # by front, then by objective k
        fs, rs = Fm[order, k], r[order]
        same_prev = jnp.concatenate([jnp.array([False]), rs[1:] == rs[:-1]])
        same_next = jnp.concatenate([rs[1:] == rs[:-1], jnp.array([False])])
        fmax = jax.ops.segment_max(fs, rs, num_segments=n + 1)
        fmin = jax.ops.segment_min(fs, rs, num_segments=n + 1)
        span = fmax[rs] - fmin[rs]
        gap = jnp.concatenate([fs[2:] - fs[:-2], jnp.zeros(2)])
        gap = jnp.roll(gap, 1)  # gap[i] = fs[i+1] - fs[i-1]
        contrib = jnp.where(same_prev & same_next, gap / jnp.where(span > 0, span, 1.0), jnp.inf)
        dist = dist.at[order].add(contrib)
    return jnp.where(mask, dist, 0.0)


# --------------------------------------------------------------------------- pruning


def normalize(F: Array, mask: Array) -> Array:
    """Scale objectives to [0, 1] over the ``mask`` members (ideal → 0, nadir → 1).

    An objective that is constant over the members keeps scale 1. Non-members map to 0; they
    must be masked out by the caller.
    """
    Fz = jnp.where(mask[:, None], F, 0.0)
    lo = jnp.min(jnp.where(mask[:, None], F, jnp.inf), axis=0)
    hi = jnp.max(jnp.where(mask[:, None], F, -jnp.inf), axis=0)
    lo = jnp.where(jnp.isfinite(lo), lo, 0.0)
    span = jnp.where(hi > lo, hi - lo, 1.0)
    return jnp.where(mask[:, None], (Fz - lo) / span, 0.0)


def hyperspherical_angles(Fn: Array) -> Array:
    """Angles ``φ_j = atan2(‖f_{j+1:}‖₂, f_j)``, j = 1..m-1, of points in the positive orthant.

    Each angle lies in [0, π/2]; together with the radius they locate a point uniquely, so a
    grid on the angles is a grid of cones from the ideal point (spMODE's "spherical grid").
    """
    m = Fn.shape[-1]
    # tail[:, j] = ‖f_{j+1:}‖₂ via a reversed cumulative sum of squares
    sq = Fn**2
    tail = jnp.sqrt(jnp.cumsum(sq[:, ::-1], axis=1)[:, ::-1])
    return jnp.arctan2(tail[:, 1:m], Fn[:, : m - 1])


def spherical_sectors(Fn: Array, mask: Array, alpha) -> Array:
    """Integer sector coordinates ``[n, m-1]`` of normalized points, ``alpha`` per angle.

    The sector width of angle j is (max φ_j − min φ_j)/α over the ``mask`` members, as in
    Reynoso-Meza et al. (2010): the grid adapts to the extent of the current front. ``alpha``
    may be traced (the capacity cap below scans several values).
    """
    phi = hyperspherical_angles(Fn)
    lo = jnp.min(jnp.where(mask[:, None], phi, jnp.inf), axis=0)
    hi = jnp.max(jnp.where(mask[:, None], phi, -jnp.inf), axis=0)
    width = (hi - lo) / alpha
    ok = jnp.isfinite(width) & (width > 0)
    s = jnp.floor((phi - jnp.where(ok, lo, 0.0)) / jnp.where(ok, width, 1.0))
    s = jnp.where(ok, jnp.clip(s, 0, alpha - 1), 0.0)
    return s.astype(jnp.int32)


def _pnorm(Fn: Array, norm: float) -> Array:
    if norm == 2.0:
        return jnp.sqrt(jnp.sum(Fn**2, axis=-1))
    if norm == 1.0:
        return jnp.sum(jnp.abs(Fn), axis=-1)
    if norm == jnp.inf:
        return jnp.max(jnp.abs(Fn), axis=-1)
    raise ValueError(f"norm must be 1, 2 or inf, got {norm}")


_EXTREME_EPS = 1e-2


def _extreme_index(Fn: Array, mask: Array) -> Array:
    """Index ``[m]`` of the member of ``mask`` best in each objective (see :func:`_extremes`)."""
    tot = jnp.sum(Fn, axis=1, keepdims=True)
    score = (1.0 - _EXTREME_EPS) * Fn + _EXTREME_EPS * tot  # [n, m]
    return jnp.argmin(jnp.where(mask[:, None], score, jnp.inf), axis=0)


def _extremes(Fn: Array, mask: Array) -> Array:
    """The member of ``mask`` best in each objective, as a mask.

    "Best in f_k" is the least ``f̂_k + ε Σ_{j≠k} f̂_j`` (ε = 1e-2, normalized objectives), an
    augmented weighted sum as used for NSGA-III's extreme points: a bare ``argmin f_k`` would
    often pick a dominance-resistant point — barely better in ``f_k``, far off the front in
    the others — or an arbitrary one of many ties (clipped bounds make ``f_k = 0`` common).
    Ties go to the lower index.
    """
    return jnp.zeros(Fn.shape[0], bool).at[_extreme_index(Fn, mask)].set(True) & mask


def _sector_winners(Fn: Array, mask: Array, r: Array, alpha, alpha_max: int) -> Array:
    """Members of ``mask`` of least ``r`` in their sector (ties: lower index), and the extremes.

    The best point of each objective is always kept: in its sector a point of smaller norm
    would otherwise replace it, and the front would shrink away from its ends. ``alpha`` may
    be traced; ``alpha_max >= alpha`` (static) sizes the integer sector key.
    """
    n, m = Fn.shape
    if _int_keys_fit(alpha_max, m):
        # one int64 key per sector, sorted: O(n log n) instead of comparing all pairs. A
        # sector's id is the first sorted position of its key; its winner is the member of
        # least r, then least index (segment minima). The same points as taking the first of
        # each sector in (key, r, index) order, but XLA's CPU sort of one int64 array costs a
        # tenth of a sort of several operands, which calls a comparator per comparison (280
        # points: 35–42 µs against 73–127 µs, one core, 2026-12-24)
        key = _sector_key(Fn, mask, alpha, alpha_max)
        g = jnp.searchsorted(jnp.sort(key), key, side="left")
        idx = jnp.arange(n)

        def seg_min(x):
            return jax.ops.segment_min(x, g, num_segments=n)[g]

        # NaN sorts last, as in the sort: a sector's NaN norms compete only when it has
        # nothing else (a normalization that overflowed, inf/inf), and then tie
        nan = jnp.isnan(r)
        pool = ~nan | (seg_min(nan.astype(jnp.int32)) == 1)
        rr = jnp.where(pool, jnp.where(nan, 0.0, r), jnp.inf)
        at_min = pool & (rr == seg_min(rr))
        win = idx == seg_min(jnp.where(at_min, idx, n))
    else:  # too many sectors for an int64 key: compare all pairs
        sec = spherical_sectors(Fn, mask, alpha)  # [n, m-1]
        idx = jnp.arange(n)
        same = jnp.all(sec[:, None, :] == sec[None, :, :], axis=-1)  # same[j, i]
        better = _precedes(r[:, None], idx[:, None], r[None, :], idx[None, :])
        better = better & (idx[:, None] != idx)  # never beaten by itself (r may be recomputed)
        win = mask & ~jnp.any(same & better & mask[:, None], axis=0)
    return (win & mask) | _extremes(Fn, mask)


def _precedes(r_j: Array, j: Array, r_i: Array, i: Array) -> Array:
    """Whether ``j`` comes before ``i`` in the stable ascending order of ``r`` (by value, then
    index), NaN last and NaNs tied: the order of a stable sort, which :func:`stable_rank` and
    the sector winners and count replace. In a sector a NaN norm (a normalization that
    overflowed, inf/inf) then loses to every other member; compared by ``<`` and ``==`` alone
    it was never beaten (2026-12-24)."""
    nan_j, nan_i = jnp.isnan(r_j), jnp.isnan(r_i)
    a, b = jnp.where(nan_j, 0.0, r_j), jnp.where(nan_i, 0.0, r_i)
    same_class = nan_j == nan_i
    return (~nan_j & nan_i) | (same_class & ((a < b) | ((a == b) & (j < i))))


def _int_keys_fit(alpha_max: int, m: int) -> bool:
    """Whether ``alpha_max^(m-1)`` sectors can be numbered by one int64 key (static)."""
    return float(alpha_max) ** (m - 1) < 2.0**62


def _first_of_sector(ks: Array) -> Array:
    """For sorted sector keys: True at the first point of each sector (members only)."""
    return jnp.concatenate([jnp.array([True]), ks[1:] != ks[:-1]]) & (ks >= 0)


def _sector_key(Fn: Array, mask: Array, alpha, alpha_max: int) -> Array:
    """One int64 key per sector (``-1`` outside ``mask``); needs ``alpha_max^(m-1) < 2^62``."""
    m = Fn.shape[1]
    sec = spherical_sectors(Fn, mask, alpha)  # [n, m-1]
    weights = jnp.asarray([alpha_max**j for j in range(m - 1)], dtype=jnp.int64)
    return jnp.where(mask, jnp.sum(sec.astype(jnp.int64) * weights, axis=1), -1)


def _sector_count(Fn: Array, mask: Array, r: Array, alpha, alpha_max: int) -> Array:
    """``sum(_sector_winners(Fn, mask, r, alpha, alpha_max))`` without finding the winners:
    the number of occupied sectors, plus the extremes that do not win their sector."""
    n, m = Fn.shape
    key = _sector_key(Fn, mask, alpha, alpha_max)
    occupied = jnp.sum(_first_of_sector(jnp.sort(key)))
    best = _extreme_index(Fn, mask)
    idx = jnp.arange(n)
    extra = jnp.zeros((), jnp.int32)
    for j in range(m):  # m is static and small
        e = best[j]
        # e wins its sector unless a member of the same sector precedes it in (r, index),
        # NaN last as in _sector_winners
        ahead = mask & (key == key[e]) & _precedes(r, idx, r[e], e)
        new = mask[e] & jnp.all(best[:j] != e) & jnp.any(ahead)
        extra = extra + new.astype(jnp.int32)
    return occupied.astype(jnp.int32) + extra


def spherical_prune(F: Array, mask: Array, alpha: int, norm: float = 2.0) -> Array:
    """Keep, in each spherical sector, the ``mask`` member of least ``norm`` (spMODE pruning).

    Parameters
    ----------
    F : Array  # [n, m], finite where ``mask``
    mask : Array  # [n] bool, the (non-dominated) candidates
    alpha : int
        Sectors per hyperspherical angle.
    norm : float
        ``p`` of the p-norm of the normalized objectives that ranks points in a sector
        (1, 2 or ``inf``; static). With 2 the kept point is the one nearest the ideal point.
        Ties go to the lower index, so existing archive members (listed first) are kept.

    Returns
    -------
    Array  # [n] bool, a subset of ``mask``: one member per occupied sector, plus the best
        point of each objective (kept so that the front does not shrink from its ends)

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> F = jnp.array([[0.0, 1.0], [0.3, 0.6], [0.31, 0.58], [1.0, 0.0]])
    >>> spherical_prune(F, jnp.ones(4, bool), alpha=2).tolist()
    [True, False, True, True]
    """
    Fn = normalize(F, mask)
    return _sector_winners(Fn, mask, _pnorm(Fn, norm), alpha, alpha)


def alpha_ladder(alpha: int, n_obj: int, cap: int) -> np.ndarray:
    """Decreasing sector counts tried by :func:`spherical_prune_capped` (static, host).

    Geometric from ``alpha`` down to 1 with ratio about 0.8, plus every integer below
    ``2 cap^(1/(m-1))`` (near the count where ``alpha^(m-1)`` sectors hold ``cap`` points the
    number of survivors jumps most, so the ladder is dense there).
    """
    vals = {int(alpha), 1}
    a = float(alpha)
    while a > 1.0:
        vals.add(max(1, int(round(a))))
        a *= 0.8
    dense = int(np.ceil(2.0 * cap ** (1.0 / max(n_obj - 1, 1))))
    vals.update(range(1, min(dense, int(alpha)) + 1))
    return np.array(sorted(vals, reverse=True), dtype=np.int32)


def spherical_prune_capped(F: Array, mask: Array, alpha: int, cap: int, norm: float = 2.0) -> Array:
    """Spherical pruning with ``alpha`` sectors, then cut down to at most ``cap`` points.

    If more than ``cap`` sectors are occupied, the grid is coarsened: among the sector counts
    of :func:`alpha_ladder` the finest whose survivors fit (``<= cap``) gives the base set,
    which is then filled up to ``cap`` from the survivors of the next finer count by greedy
    max-min distance (:func:`greedy_maxmin`, the point farthest from those kept first).
    Coarsening keeps the pruning's two aims — one representative per region of the front, and
    in each region the point nearest the ideal point — where cutting by distance alone would
    favour isolated, poorly converged points (in many objectives those are the
    "dominance-resistant" ones far from the front); the max-min fill then spreads the rest.

    Returns
    -------
    Array  # [n] bool, at most ``cap`` members of ``mask``
    """
    n, m = F.shape
    Fn = normalize(F, mask)
    r = _pnorm(Fn, norm)
    ladder = jnp.asarray(alpha_ladder(alpha, m, cap))
    if _int_keys_fit(alpha, m):
        # only the survivor COUNT of each sector count is needed to pick one (a sort of one
        # int64 key each, no 3-key lexsort); the winners are then found for the two used
        counts = jax.vmap(lambda a: _sector_count(Fn, mask, r, a, alpha))(ladder)
        k = jnp.argmax(counts <= cap)  # finest that fits (alpha = 1 always fits: one sector)
        base = _sector_winners(Fn, mask, r, ladder[k], alpha)
        finer = _sector_winners(Fn, mask, r, ladder[jnp.maximum(k - 1, 0)], alpha) & ~base
    else:
        masks = jax.vmap(lambda a: _sector_winners(Fn, mask, r, a, alpha))(ladder)  # [K, n]
        k = jnp.argmax(jnp.sum(masks, axis=1) <= cap)
        base = masks[k]
        finer = masks[jnp.maximum(k - 1, 0)] & ~base
    # with k == 0 nothing is finer: the fill adds nothing and the α-grid survivors stand
    return greedy_maxmin(Fn, base | finer, cap, None, preselected=base)


def greedy_maxmin(
    Fn: Array, mask: Array, k: int, start: str | None = "extremes", preselected=None
) -> Array:
    """Select up to ``k`` members of ``mask`` by greedy max-min distance (farthest-point order).

    Parameters
    ----------
    Fn : Array  # [n, m], normalized objectives
    mask : Array  # [n] bool
    k : int
        Size of the selection (static). If ``mask`` has ``<= k`` members, all are selected.
    start : {'extremes', 'compromise', None}
        Seeds (static). ``'extremes'``: first the best point of each objective (the ends of
        the front, which hold its extent and its hypervolume); ``'compromise'``: first the
        point of least 2-norm, nearest the ideal point; ``None``: no seed. Then, repeatedly,
        the member farthest (Euclidean) from everything selected so far. Ties go to the lower
        index.
    preselected : Array  # [n] bool, optional
        Members taken before any seed (they count towards ``k``).

    Returns
    -------
    Array  # [n] bool, the selection
    """
    if start not in ("extremes", "compromise", None):
        raise ValueError(f"start must be 'extremes', 'compromise' or None, got {start!r}")
    n, m = Fn.shape
    n_seed = {"extremes": m, "compromise": 1, None: 0}[start]
    r = jnp.sqrt(jnp.sum(Fn**2, axis=1))
    dist = lambda j: jnp.sqrt(jnp.sum((Fn - Fn[j]) ** 2, axis=1))  # noqa: E731
    if preselected is None:
        sel0, d0 = jnp.zeros(n, bool), jnp.full(n, jnp.inf)
    else:
        sel0 = preselected & mask
        dall = jnp.sqrt(pairwise_sum(Fn, lambda a, b: (a - b) ** 2))
        d0 = jnp.min(jnp.where(sel0[:, None], dall, jnp.inf), axis=0)

    def body(carry):
        t, sel, d = carry
        free = mask & ~sel
        far = jnp.argmax(jnp.where(free, d, -1.0))
        if start == "extremes":
            col = Fn[:, jnp.minimum(t, m - 1)]
            seed = jnp.argmin(jnp.where(mask, col, jnp.inf))
        else:
            seed = jnp.argmin(jnp.where(mask, r, jnp.inf))
        # a seed already chosen (one point is the best in two objectives) falls back to far
        use_seed = (t < n_seed) & free[seed]
        j = jnp.where(use_seed, seed, far)
        sel = sel.at[j].set(True)
        return t + 1, sel, jnp.minimum(d, dist(j))

    def cond(carry):
        _, sel, _ = carry
        # stop at k picks or when nothing is left: as many iterations as picks, not k
        return (jnp.sum(sel) < k) & jnp.any(mask & ~sel)

    _, sel, _ = jax.lax.while_loop(cond, body, (jnp.zeros((), jnp.int32), sel0, d0))
    return sel


# --------------------------------------------------------------------------- archive


class Archive(NamedTuple):
    """Fixed-capacity set of feasible, mutually non-dominated points.

    Slots with ``valid == False`` are empty: their ``x`` is 0 and their ``F``, ``G`` are
    ``+inf`` (so a careless ``min`` still ignores them). Valid entries are always finite.
    """

    x: Array  # [cap, n_var]
    F: Array  # [cap, n_obj]
    G: Array  # [cap, n_con]
    valid: Array  # [cap] bool


def archive_empty(cap: int, n_var: int, n_obj: int, n_con: int) -> Archive:
    """An archive with ``cap`` empty slots (strongly typed float64, as the updates return)."""
    return Archive(
        x=jnp.zeros((cap, n_var), jnp.float64),
        F=jnp.full((cap, n_obj), jnp.inf, jnp.float64),
        G=jnp.full((cap, n_con), jnp.inf, jnp.float64),
        valid=jnp.zeros(cap, bool),
    )


def archive_update(
    archive: Archive,
    x: Array,
    F: Array,
    G: Array,
    alpha: int,
    norm: float = 2.0,
    tradeoff: float = 0.0,
) -> Archive:
    """Merge new points into the archive: filter, dominance, spherical pruning, capacity cap.

    1. The pool is the archive followed by the new points; a new point is a candidate only if
       ``x``, ``F``, ``G`` are finite and it is feasible (``G <= 0``).
    2. Non-dominated filtering (all candidates are feasible): Pareto dominance, or
       α-domination with trade-off bound ``tradeoff`` (:func:`nondominated_mask`).
    3. Spherical pruning with ``alpha`` sectors per angle and the ``norm`` of the normalized
       objectives, coarsened if more than ``cap`` sectors are occupied
       (:func:`spherical_prune_capped`).

    Survivors keep their pool order (old members first), so repeated updates are stable.

    Returns
    -------
    (archive, accepted) : (Archive, Array  # [n] bool)
        The new archive, and which of the new points entered it.
    """
    cap = archive.valid.shape[0]
    ok = (
        jnp.all(jnp.isfinite(x), axis=1)
        & (violation(F, G) == 0.0)
        & jnp.all(jnp.isfinite(F), axis=1)
    )
    px = jnp.concatenate([archive.x, jnp.where(ok[:, None], x, 0.0)])
    pF = jnp.concatenate([archive.F, jnp.where(ok[:, None], F, jnp.inf)])
    pG = jnp.concatenate([archive.G, jnp.where(ok[:, None], G, jnp.inf)])
    cand = jnp.concatenate([archive.valid, ok])
    Fsafe = jnp.where(cand[:, None], pF, 0.0)
    keep = nondominated_mask(Fsafe, cand, tradeoff)
    keep = spherical_prune_capped(Fsafe, keep, alpha, cap, norm)
    order = stable_partition(keep, cap)
    valid = keep[order]
    new = Archive(
        x=jnp.where(valid[:, None], px[order], 0.0),
        F=jnp.where(valid[:, None], pF[order], jnp.inf),
        G=jnp.where(valid[:, None], pG[order], jnp.inf),
        valid=valid,
    )
    return new, keep[cap:]


# --------------------------------------------------------------------------- reduction


def _reduce_kernel(F: Array, valid: Array, k: int) -> tuple[Array, Array]:
    Fsafe = jnp.where(valid[:, None], F, 0.0)
    sel = greedy_maxmin(normalize(Fsafe, valid), valid, k, "compromise")
    # the chosen rows in index order (deterministic), padding rows after them
    order = stable_partition(sel, k)
    return order, sel[order]


_reduce_jit = jax.jit(_reduce_kernel, static_argnums=2)


def reduce_front(F, k: int = 5, valid=None) -> tuple[np.ndarray, np.ndarray]:
    """Reduce a front to ``k`` representatives (the paper's "neighbourhood metric", 50 → 5).

    A deterministic filter that removes solutions close to one another: objectives are
    normalized to [0, 1] over the valid points; the first representative is the point nearest
    the ideal point (least 2-norm, the best compromise), and each next one is the valid point
    farthest (Euclidean, in normalized objective space) from those already chosen — greedy
    max-min selection, the classic 2-approximation of the k-centre problem (Gonzalez 1985).
    Every discarded point is therefore a near neighbour of a kept one.

    Parameters
    ----------
    F : array_like  # [n, n_obj]
        Objectives (minimized). Rows that are not valid are ignored.
    k : int
        Number of representatives (``>= 1``).
    valid : array_like of bool  # [n], optional
        Which rows are real points (e.g. ``state.archive.valid``); default: rows with all
        ``F`` finite.

    Returns
    -------
    (idx, ok) : (np.ndarray  # [k] int, np.ndarray  # [k] bool)
        Row indices of the representatives in increasing order; ``ok[i]`` is False for padding
        when fewer than ``k`` valid points exist (then ``idx[i]`` is a non-selected row).

    Raises
    ------
    ValueError
        If ``F`` is not 2-D or ``valid`` / ``k`` do not fit it.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 1, 50)
    >>> idx, ok = reduce_front(np.stack([t, 1 - t], 1), k=3)
    >>> idx.tolist(), ok.tolist()
    ([0, 24, 49], [True, True, True])
    """
    F = np.asarray(F, dtype=np.float64)
    if F.ndim != 2 or F.shape[0] == 0 or F.shape[1] == 0:
        raise ValueError(f"F must be a non-empty 2-D array [n, n_obj], got shape {F.shape}")
    if valid is None:
        valid = np.all(np.isfinite(F), axis=1)
    valid = np.asarray(valid, dtype=bool)
    if valid.shape != (F.shape[0],):
        raise ValueError(f"valid must have shape ({F.shape[0]},), got {valid.shape}")
    if not isinstance(k, int | np.integer) or k < 1:
        raise ValueError(f"k must be a positive integer, got {k!r}")
    valid = valid & np.all(np.isfinite(F), axis=1)
    k = int(min(k, F.shape[0]))
    idx, ok = _reduce_jit(jnp.asarray(F), jnp.asarray(valid), k)
    return np.asarray(idx), np.asarray(ok)
