"""Environmental selection of the default engine: (μ + λ) survival by rank, then niching.

The pool is the population followed by its trials (``2 pop`` points); ``pop`` survive. Points
are ranked by constraint domination (:func:`jaxmode.moo._archive.nondominated_rank`: feasible
fronts first, then the infeasible ones in order of violation, Deb's rules). Whole fronts are
taken while they fit; the front that does not fit is cut by a niching rule:

- 2 objectives: the points of least exclusive hypervolume contribution are removed one at a
  time (the SMS-EMOA rule of Beume, Naujoks & Emmerich, EJOR 181, 2007, applied to a whole
  generation as in its (μ + μ) variant). In 2-D the contribution of a point of a
  non-dominated set sorted by f1 is ``(f1[i+1] − f1[i]) (f2[i−1] − f2[i])``; the two extremes
  count ``+inf`` (they hold the front's extent).
- 3 or more objectives, default (``niching="sde"``, since 2026-12-22): SPEA2's truncation
  with the shift-based density of SPEA2+SDE (Li, Yang & Liu, IEEE TEC 18(3), 2014): the point
  whose nearest neighbour, shifted to be nowhere better than it, is closest is removed, one
  at a time (:func:`_niche_sde`). Measured on the issue-16 suite against the niching below
  (26 problems with 3 or 5 objectives, 5 seeds, README): DTLZ3 with 5 objectives 0.815 →
  0.986 of the best peer, DTLZ5 with 5 objectives 0.836 → 0.952, WFG3 0.947 → 0.980, WFG9
  0.998 → 1.127; 20 of the 26 won instead of 15; the UUV design's HV 0.6811 / 0.6810 / 0.6831
  → 0.6832 / 0.6837 / 0.6848 (seeds 0 / 1 / 2). Since 2026-12-24 the default engine scores
  each point by its three nearest shifted neighbours instead of the nearest (``sde_k = 3``):
  25 of the 31 problems won over 10 seeds instead of 22.
- 3 or more objectives, ``niching="refdirs"``: NSGA-III niching (Deb & Jain, IEEE TEC 18(4),
  2014, Alg. 3–4) on Das–Dennis reference directions: objectives translated by the ideal point
  and scaled by the nadir of the first front, each point associated with the reference line of
  least perpendicular distance, then the least crowded niche repeatedly receives a point: its
  nearest to the reference line while the niche is empty, afterwards (where Algorithm 4 draws at
  random) its point whose direction is farthest from those of all points selected before
  (max–min distance between unit vectors of the normalized objectives), one crowding level per
  vectorized round. On degenerate fronts, where many points share the few niches near the front,
  this spreads them along it; measured on the issue-16 suite (``python -m benchmarks.suite``, 5
  seeds, README): DTLZ5 with 3 objectives 0.952 → 0.996 of the best peer, with 5 objectives
  0.676 → 0.836, the worst DTLZ3 seed (3 objectives) HV 0.0 → 0.715 (NSGA-III's median 0.728);
  DTLZ3 with 5 objectives 0.882 → 0.815.

Everything is a jittable kernel on fixed shapes (masks, ``while_loop``), so it vmaps over runs
and runs inside ``lax.scan``.
"""

from __future__ import annotations

import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np

from ._archive import nondominated_rank, pairwise_sum, stable_partition

Array = jax.Array


def das_dennis(n_obj: int, n_partitions: int) -> np.ndarray:
    """Das–Dennis simplex-lattice directions: all ``w >= 0``, ``Σ w = 1``, ``w_i = k_i / H``.

    Das & Dennis, "Normal-boundary intersection", SIAM J. Optim. 8(3), 1998; the count is
    ``C(H + m − 1, m − 1)``. Rows in lexicographic order of ``k`` (descending first entry).

    Examples
    --------
    >>> das_dennis(3, 2).tolist()
    [[1.0, 0.0, 0.0], [0.5, 0.5, 0.0], [0.5, 0.0, 0.5], [0.0, 1.0, 0.0], [0.0, 0.5, 0.5], [0.0, 0.0, 1.0]]
    """  # noqa: E501
    if n_obj < 1 or n_partitions < 1:
        raise ValueError(f"need n_obj >= 1 and n_partitions >= 1, got {n_obj}, {n_partitions}")
    rows = [
        k
        for k in itertools.product(range(n_partitions, -1, -1), repeat=n_obj)
        if sum(k) == n_partitions
    ]
    return np.asarray(rows, dtype=np.float64) / n_partitions


def reference_directions(n_obj: int, pop_size: int) -> np.ndarray:
    """The finest Das–Dennis lattice with at most ``pop_size`` directions (at least ``H = 1``).

    NSGA-III sizes its population to the number of directions; here the population is given, so
    the lattice is the largest that does not exceed it (each niche can then hold one point).
    """
    h = 1
    while math.comb(h + 1 + n_obj - 1, n_obj - 1) <= pop_size:
        h += 1
    return das_dennis(n_obj, h)


def _cut(rank: Array, pop: int) -> tuple[Array, Array, Array]:
    """Points of the fronts that fit (``sel``), the front that is cut (``last``), and how many
    of ``last`` are still needed."""
    r_star = jnp.sort(rank)[pop - 1]
    sel = rank < r_star
    last = rank == r_star
    return sel, last, pop - jnp.sum(sel)


def _niche_hv2(F: Array, last: Array, need: Array) -> Array:
    """Keep ``need`` points of ``last`` (mutually non-dominated) by removing the least
    exclusive-hypervolume contributor one at a time.

    The points are sorted by f1 once and kept in a doubly linked list; removing one changes
    only its two neighbours' contributions, so each step is an argmin and two updates (no
    re-sort). Extremes contribute ``+inf``; with two points left both are extremes.
    """
    n = F.shape[0]
    f1 = jnp.where(last, F[:, 0], jnp.inf)
    f2 = jnp.where(last, F[:, 1], jnp.inf)
    order = jnp.lexsort((f2, f1, ~last))  # the members first, by f1 (then f2)
    a1, a2 = f1[order], f2[order]
    k = jnp.sum(last)
    pos = jnp.arange(n)
    prv = pos - 1  # -1: none
    nxt = jnp.where(pos + 1 < k, pos + 1, n)  # n: none

    def contrib(i, prv, nxt):
        p, q = prv[i], nxt[i]
        inner = (p >= 0) & (q < n)
        c = (a1[jnp.minimum(q, n - 1)] - a1[i]) * (a2[jnp.maximum(p, 0)] - a2[i])
        return jnp.where(inner, c, jnp.inf)

    c0 = jax.vmap(contrib, in_axes=(0, None, None))(pos, prv, nxt)
    alive0 = pos < k

    def cond(cr):
        return jnp.sum(cr[0]) > need

    def body(cr):
        alive, c, prv, nxt = cr
        # least contributor among the alive (ties and all-inf: the first in f1 order)
        j = jnp.argmin(jnp.where(alive, c, jnp.inf))
        j = jnp.where(alive[j], j, jnp.argmax(alive))
        p, q = prv[j], nxt[j]
        nxt = jnp.where(p >= 0, nxt.at[jnp.maximum(p, 0)].set(q), nxt)
        prv = jnp.where(q < n, prv.at[jnp.minimum(q, n - 1)].set(p), prv)
        alive = alive.at[j].set(False)
        c = c.at[j].set(jnp.inf)
        for t in (p, q):
            ok = (t >= 0) & (t < n)
            tt = jnp.clip(t, 0, n - 1)
            c = jnp.where(ok, c.at[tt].set(contrib(tt, prv, nxt)), c)
        return alive, c, prv, nxt

    alive, _, _, _ = jax.lax.while_loop(cond, body, (alive0, c0, prv, nxt))
    return jnp.zeros(n, bool).at[order].set(alive)


def _normalized(F: Array, feas: Array, rank: Array, pts: Array) -> tuple[Array, Array]:
    """Objectives of the feasible points among ``pts`` translated by their ideal point and
    scaled by the nadir of their first front (Deb & Jain 2014, §IV-C, simplified; a
    degenerate span keeps scale 1), zeros elsewhere; and that mask."""
    n = F.shape[0]
    use = pts & feas
    Fz = jnp.where(use[:, None], F, 0.0)
    ideal = jnp.min(jnp.where(use[:, None], F, jnp.inf), axis=0)
    ideal = jnp.where(jnp.isfinite(ideal), ideal, 0.0)
    first = use & (rank == jnp.min(jnp.where(use, rank, n)))
    nadir = jnp.max(jnp.where(first[:, None], F, -jnp.inf), axis=0)
    span = nadir - ideal
    span = jnp.where(jnp.isfinite(span) & (span > 1e-12), span, 1.0)
    return jnp.where(use[:, None], (Fz - ideal) / span, 0.0), use


#: The cut-front rules for 3 or more objectives (:func:`survive`'s ``niching``).
NICHINGS = ("sde", "refdirs")

#: Rows whose nearest distance one pass of the SDE truncation recomputes (more take more passes).
_SDE_ROWS = 8


def _niche_sde(
    F: Array, feas: Array, rank: Array, sel: Array, last: Array, need, k: int = 1
) -> Array:
    """SPEA2+SDE truncation: keep ``need`` points of ``last`` by removing, one at a time, the
    point whose ``k`` shifted nearest neighbours are closest (least sum of their distances).

    Li, Yang & Liu, "Shift-based density estimation for Pareto-based algorithms in
    many-objective optimization", IEEE TEC 18(3), 2014, with SPEA2's truncation (Zitzler,
    Laumanns & Thiele, TIK report 103, 2001). The distance from ``p`` to ``q`` is that from
    ``p`` to ``q`` shifted to be nowhere better than ``p``: ``‖max(q − p, 0)‖`` in normalized
    objectives. A point that is good in some objectives and poor in others has neighbours
    close by after the shift, so it looks crowded: the density carries the convergence
    pressure that Pareto rank loses in many objectives, and it needs no reference directions,
    so it does not assume a full-dimensional front (DTLZ5's and WFG3's are curves). The points
    of the fronts already selected count as neighbours; of equal scores (duplicates) the
    first point in pool order goes.

    ``k = 1`` is SPEA2's rule on the nearest neighbour alone. SPEA2 breaks its ties by the
    second nearest, and so on; the shifted distance is not symmetric, so exact ties hardly
    occur, and of the two points of the closest pair the one removed is decided by the
    shift's asymmetry, not by which of them sits in the denser neighbourhood. With ``k > 1``
    the point removed is the one crowded on several sides. The default engine uses ``k = 3``
    (since 2026-12-24), chosen by measurement on the issue-16 suite (31 problems, pymoo's
    peers; README "Suite"): of 10 seeds, ``k`` = 1 / 2 / 3 / 4 won 22 / 24 / 25 / 24 problems
    and reached at least 0.953 / 0.980 / 0.981 / 0.965 of the best peer everywhere. More
    neighbours weaken the pull towards the front that the shift gives: DTLZ3 with 5
    objectives (multimodal) is the problem that loses first.

    Each point's ``k`` nearest living distances are kept (their sum and the ``k``-th) and,
    after a removal, recomputed only for the points the removed one was among the ``k``
    nearest of (in batches of :data:`_SDE_ROWS` rows): a removal costs O(n) instead of the
    O(n²) of recomputing every row (``k = 1``, a pool of 160 points in 5 objectives cut to
    80: 1.21 → 0.81 ms; of 2 000 cut to 1 000: 4.07 s → 108 ms; one core, 2026-12-22). The
    shifted distances are summed one objective at a time
    (:func:`jaxmode.moo._archive.pairwise_sum`): the whole :func:`survive` of 160 points
    then takes 0.77 ms instead of 1.08 ms.
    """
    n = F.shape[0]
    Fn, use = _normalized(F, feas, rank, sel | last)
    # D[p, q] = ‖max(Fn[q] − Fn[p], 0)‖; +inf on the diagonal and to points not in the pool
    D = jnp.sqrt(pairwise_sum(Fn, lambda p, q: jnp.maximum(q - p, 0.0) ** 2))
    big = jnp.asarray(jnp.inf, Fn.dtype)
    idx = jnp.arange(n)
    D = jnp.where((idx[:, None] == idx[None, :]) | ~use[None, :], big, D)

    def nearest(Dr):
        """Sum of the ``k`` smallest entries of each row, and the ``k``-th (+inf where a row
        has fewer than ``k`` finite entries: its +inf entries are among the ``k``)."""
        if k == 1:
            d = jnp.min(Dr, axis=-1)
            return d, d
        # k passes over the distinct smallest values, each taken as often as it occurs (up to
        # k in all): min reductions only (with XLA's CPU top_k the suite ran 3.5× longer). A
        # row has n > k entries (sde_k <= pop < n), so the k passes always take k of them
        total = jnp.zeros(Dr.shape[:-1], Dr.dtype)
        kth = jnp.full(Dr.shape[:-1], big)
        got = jnp.zeros(Dr.shape[:-1], jnp.int32)
        prev = jnp.full(Dr.shape[:-1], -big)
        for _ in range(k):
            d = jnp.min(jnp.where(Dr > prev[..., None], Dr, big), axis=-1)
            take = jnp.minimum(k - got, jnp.sum(Dr == d[..., None], axis=-1, dtype=jnp.int32))
            total = total + jnp.where(take > 0, take * d, 0.0)
            kth = jnp.where((got < k) & (got + take >= k), d, kth)
            got, prev = got + take, d
        return total, kth

    def body(c):
        alive, keep, score, dk = c
        j = jnp.argmin(jnp.where(keep, score, big))
        j = jnp.where(keep[j], j, jnp.argmax(keep))  # all +inf: the first kept point
        alive, keep = alive.at[j].set(False), keep.at[j].set(False)

        def refresh(c):
            """Recompute the nearest living distances of up to ``_SDE_ROWS`` rows in ``todo``."""
            score, dk, todo = c
            rows = jnp.nonzero(todo, size=_SDE_ROWS, fill_value=n)[0]  # n: no row, dropped
            s_new, d_new = nearest(jnp.where(alive[None, :], D[jnp.minimum(rows, n - 1)], big))
            return (
                score.at[rows].set(s_new, mode="drop"),
                dk.at[rows].set(d_new, mode="drop"),
                todo.at[rows].set(False, mode="drop"),
            )

        todo = keep & (D[:, j] <= dk)  # the points j was among the k nearest living of
        score, dk, _ = jax.lax.while_loop(lambda c: jnp.any(c[2]), refresh, (score, dk, todo))
        return alive, keep, score, dk

    init = (use, last & feas, *nearest(D))
    _, keep, _, _ = jax.lax.while_loop(lambda c: jnp.sum(c[1]) > need, body, init)
    return keep


def _niche_refdirs(F: Array, feas: Array, rank: Array, sel: Array, last: Array, need, W):
    """NSGA-III niching: ``need`` points of ``last`` by least-crowded reference direction."""
    n = F.shape[0]
    Fn, _ = _normalized(F, feas, rank, sel | last)
    # perpendicular distance of each point to each unit reference line (Alg. 3)
    Wu = W / jnp.linalg.norm(W, axis=1, keepdims=True)  # [H, m]
    proj = Fn @ Wu.T  # [n, H]
    d2 = jnp.sum(Fn**2, axis=1, keepdims=True) - proj**2
    d = jnp.sqrt(jnp.maximum(d2, 0.0))
    niche = jnp.argmin(d, axis=1)
    dist = jnp.take_along_axis(d, niche[:, None], axis=1)[:, 0]
    n_dirs = W.shape[0]
    rho = jnp.zeros(n_dirs, jnp.int32).at[niche].add(sel.astype(jnp.int32))
    # Alg. 4 repeatedly gives the least crowded niche that still has free candidates (ties:
    # the lowest index) one of them: the member nearest to its reference line when the niche
    # is empty (rho_j = 0), a random member otherwise. Here "otherwise" takes the member whose
    # direction is farthest from those of all points selected so far, which is deterministic
    # and spreads the members a niche receives. That matters where many candidates share few
    # niches: a degenerate front (a curve, as DTLZ5's and WFG3's) meets only the reference
    # lines near it, and nearest-to-the-line stacked each niche's members on one point.
    # Directions (unit vectors of the normalized objectives), not points: a candidate far out
    # along a selected point's direction is not diverse (with point distances, DTLZ3 with 5
    # objectives collapsed). Alg. 4's picks come in rounds, one per crowding level: every
    # niche at the lowest level takes one member, in index order (the last round only as many
    # as are still needed), so a round is one vectorized step; the distances a round uses are
    # to the points selected before it (a pick in another niche of the same round, in another
    # part of the simplex, does not move them).
    cand = last & feas
    big = jnp.asarray(jnp.inf, Fn.dtype)
    nrm = jnp.linalg.norm(Fn, axis=1, keepdims=True)
    U = Fn / jnp.where(nrm > 0, nrm, 1.0)
    # niche membership as a one-hot [n, H] mask: the per-niche maxima and minima below are
    # masked reductions over it (no scatters)
    M = niche[:, None] == jnp.arange(n_dirs)[None, :]
    idx = jnp.arange(n)
    imax = jnp.iinfo(jnp.int32).max

    uu = jnp.sum(U * U, axis=1)

    def sqdist(P, valid):
        """Squared distances [n] from every direction to the nearest of the rows of ``P``
        [k, m] marked ``valid`` (``|u|² + |p|² − 2 u·p``: one matrix product)."""
        d = jnp.maximum(uu[:, None] + jnp.sum(P * P, axis=1)[None, :] - 2.0 * (U @ P.T), 0.0)
        return jnp.min(jnp.where(valid[None, :], d, big), axis=1)

    def cond(c):
        free, _, _, _, left = c
        return (left > 0) & jnp.any(free)

    def body(c):
        free, chosen, rho, dmin, left = c
        has = jnp.any(M & free[:, None], axis=0)
        level = jnp.min(jnp.where(has, rho, imax))
        elig = has & (rho == level)
        take = elig & (jnp.cumsum(elig) <= left)  # the first `left` niches of the round
        ok = free & jnp.any(M & take[None, :], axis=1)
        score = jnp.where(ok, jnp.where(rho[niche] == 0, -dist, dmin), -big)
        Mo = M & ok[:, None]
        best = jnp.max(jnp.where(Mo, score[:, None], -big), axis=0)  # [H]
        first = jnp.min(jnp.where(Mo & (score[:, None] == best[None, :]), idx[:, None], n), axis=0)
        pick = ok & (idx == first[niche])
        dmin = jnp.minimum(dmin, sqdist(U[jnp.minimum(first, n - 1)], first < n))
        rho = rho + take.astype(rho.dtype)
        return free & ~pick, chosen | pick, rho, dmin, left - jnp.sum(pick, dtype=left.dtype)

    d_sel = sqdist(U, sel)
    init = (cand, jnp.zeros(n, bool), rho, d_sel, jnp.asarray(need, jnp.int32))
    _, chosen, _, _, _ = jax.lax.while_loop(cond, body, init)
    return chosen


def survive(
    F: Array,
    v: Array,
    pop: int,
    ref_dirs: np.ndarray | None,
    niching: str = "sde",
    sde_k: int = 1,
) -> Array:
    """Indices of the ``pop`` survivors of a pool (in pool order).

    Parameters
    ----------
    F : Array  # [n, m], objectives (``+inf`` where not finite)
    v : Array  # [n], total violation (0 feasible, ``+inf`` non-finite)
    pop : int
        Survivors (static, ``<= n``).
    ref_dirs : ndarray [H, m], optional
        Reference directions for ``m >= 3`` with ``niching="refdirs"`` (static); ``None``
        otherwise.
    niching : {'sde', 'refdirs'}
        The cut front's rule for ``m >= 3`` (static): SPEA2+SDE truncation (the default) or
        NSGA-III reference-direction niching.
    sde_k : int
        Neighbours in the SDE density (static, ``>= 1``): the point removed is the one with
        the least sum of its ``sde_k`` nearest shifted distances (:func:`_niche_sde`).

    Returns
    -------
    Array  # [pop] int, indices into the pool

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> F = jnp.array([[0.0, 1.0], [0.5, 0.5], [0.51, 0.49], [1.0, 0.0], [2.0, 2.0]])
    >>> survive(F, jnp.zeros(5), 3, None).tolist()  # (0.51, 0.49) adds the least HV: 0.0049
    [0, 1, 3]
    """
    n, m = F.shape
    mask = jnp.ones(n, bool)
    rank = nondominated_rank(jnp.where(jnp.isfinite(F), F, 0.0), v, mask)
    sel, last, need = _cut(rank, pop)
    feas = v == 0.0
    # an infeasible front is a single point (Deb's rules order infeasible points in a chain),
    # so niching only ever cuts a feasible front
    if niching not in NICHINGS:
        raise ValueError(f"niching must be one of {NICHINGS}, got {niching!r}")
    if m == 2:
        chosen = _niche_hv2(jnp.where(feas[:, None], F, 0.0), last & feas, need)
    elif niching == "sde":
        chosen = _niche_sde(F, feas, rank, sel, last, need, sde_k)
    else:
        chosen = _niche_refdirs(F, feas, rank, sel, last, need, jnp.asarray(ref_dirs))
    chosen = jnp.where(jnp.any(last & feas), chosen, last)
    keep = sel | chosen
    return stable_partition(keep, pop)
