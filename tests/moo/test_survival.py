"""Survival selection of the default engine against independent references.

- Das–Dennis directions: pymoo's ``get_reference_directions("das-dennis", ...)``.
- 2-objective niching: removing least exclusive hypervolume contributors one at a time, each
  contribution computed by moocore as HV(S) − HV(S \\ {i}) at a far reference point (where the
  extremes' contributions are huge, matching the kernel's +inf).
- reference-direction niching: a plain loop over NSGA-III's Algorithm 4 (Deb & Jain 2014)
  written here: the least crowded niche takes its member nearest to the reference line when
  it is empty, else its member farthest from every point selected so far.
- SDE truncation: a plain loop of SPEA2's truncation with the shifted distance of Li, Yang &
  Liu (IEEE TEC 18(3), 2014), written here: repeatedly remove the candidate whose nearest
  living neighbour, shifted to be nowhere better than it, is closest.
- fronts: pymoo's NonDominatedSorting; whole fronts survive before the cut front.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting
from pymoo.util.ref_dirs import get_reference_directions

from jaxmode import hypervolume
from jaxmode.moo._survival import (
    _SDE_ROWS,
    _niche_hv2,
    _niche_refdirs,
    _niche_sde,
    das_dennis,
    reference_directions,
    survive,
)


@pytest.mark.parametrize("m,h", [(2, 7), (3, 12), (5, 4)])
def test_das_dennis_matches_pymoo(m, h):
    mine = das_dennis(m, h)
    ref = get_reference_directions("das-dennis", m, n_partitions=h)
    assert mine.shape == ref.shape
    key = lambda a: np.lexsort(np.round(a, 12).T)  # noqa: E731
    np.testing.assert_allclose(mine[key(mine)], ref[key(ref)], atol=1e-12)
    assert reference_directions(3, 100).shape == (91, 3)
    assert reference_directions(5, 100).shape == (70, 5)


def test_hv2_niching_equals_greedy_moocore_removal():
    rng = np.random.default_rng(1)
    for trial in range(5):
        n = 30
        t = np.sort(rng.random(n))
        F = np.stack([t, (1.0 - t) ** (0.5 + trial * 0.4)], 1)
        last = rng.random(n) < 0.8
        need = int(last.sum()) // 2
        got = np.asarray(jax.jit(_niche_hv2)(jnp.asarray(F), jnp.asarray(last), need))
        alive = list(np.flatnonzero(last))
        ref = np.array([1e3, 1e3])
        while len(alive) > need:
            tot = hypervolume(F[alive], ref)
            c = [tot - hypervolume(F[[a for a in alive if a != i]], ref) for i in alive]
            alive.pop(int(np.argmin(c)))
        assert sorted(np.flatnonzero(got).tolist()) == sorted(alive)


def _normalized_loop(F, feas, rank, sel, last):
    """The kernels' normalization: translated by the pool's ideal point, scaled by the nadir
    of its first front (a degenerate span keeps scale 1)."""
    use = (sel | last) & feas
    ideal = F[use].min(0)
    first = use & (rank == rank[use].min())
    span = F[first].max(0) - ideal
    span = np.where(span > 1e-12, span, 1.0)
    return use, (F - ideal) / span


def _sde_loop(F, feas, rank, sel, last, need, k=1):
    """SPEA2+SDE truncation as a loop: every score recomputed from all living points after
    each removal (the kernel's normalization; the score is the sum of the ``k`` nearest
    shifted distances, +inf with fewer than ``k`` others; ties: the first index)."""
    use, Fn = _normalized_loop(F, feas, rank, sel, last)
    alive, keep = use.copy(), last & feas
    while keep.sum() > need:
        best, out = np.inf, None
        for p in np.flatnonzero(keep):
            others = [q for q in np.flatnonzero(alive) if q != p]
            shifted = sorted(np.linalg.norm(np.maximum(Fn[q] - Fn[p], 0.0)) for q in others)
            d = sum(shifted[:k]) if len(shifted) >= k else np.inf
            if d < best:
                best, out = d, p
        out = np.flatnonzero(keep)[0] if out is None else out
        alive[out] = keep[out] = False
    return keep


@pytest.mark.parametrize(
    "m,rows,k",
    [(3, _SDE_ROWS, 1), (5, _SDE_ROWS, 1), (3, 1, 1), (3, _SDE_ROWS, 2), (5, 1, 2), (3, 1, 3)],
)
def test_sde_truncation_equals_the_loop(m, rows, k, monkeypatch):
    """Random pools with infeasible points, a selected front and duplicates (ties). With one
    row per refresh pass, every removal that changes the nearest neighbours of two or more
    points takes several passes (the batching of the refresh is then exercised). With
    ``k = 2`` a removal must refresh every point it was the first OR the second nearest of: a
    kernel that refreshed only the first (the ``k = 1`` rule) keeps stale sums and fails."""
    from jaxmode.moo import _survival

    monkeypatch.setattr(_survival, "_SDE_ROWS", rows)
    rng = np.random.default_rng(4 + m + rows)
    # a jit of its own (a lambda), so no trace of another test's ``_SDE_ROWS`` is reused
    f = jax.jit(lambda *a: _niche_sde(*a[:5], a[5], k), static_argnums=(5,))
    for _ in range(4):
        n = 50
        # on the plane Σ f = 1, mutually non-dominated, as a cut front is; random points that
        # dominate each other have shifted distances of 0 and hide a stale nearest distance
        F = rng.random((n, m))
        F /= F.sum(axis=1, keepdims=True)
        F[3], F[9] = F[7], F[7]  # duplicates: equal nearest distances
        rank = rng.integers(0, 3, n)
        feas = rng.random(n) > 0.15
        sel, last = rank < 1, rank == 1
        need = int((last & feas).sum()) // 2
        args = [jnp.asarray(a) for a in (F, feas, rank, sel, last)]
        got = np.asarray(f(*args, need))
        want = _sde_loop(F, feas, rank, sel, last, need, k)
        np.testing.assert_array_equal(got, want)
        assert got.sum() == need


def _alg4_loop(F, feas, rank, sel, last, need, W):
    """NSGA-III niching as a loop (the kernel's normalization, Algorithm 4's order)."""
    use, Fn = _normalized_loop(F, feas, rank, sel, last)
    Wu = W / np.linalg.norm(W, axis=1, keepdims=True)
    proj = Fn @ Wu.T
    d = np.sqrt(np.maximum((Fn**2).sum(1)[:, None] - proj**2, 0))
    niche, dist = d.argmin(1), d.min(1)
    rho = np.bincount(niche[sel], minlength=len(W))
    free = last & feas
    U = Fn / np.maximum(np.linalg.norm(Fn, axis=1, keepdims=True), 1e-300)
    dmin = np.full(len(F), np.inf)
    for s_ in np.flatnonzero(sel):
        dmin = np.minimum(dmin, ((U - U[s_]) ** 2).sum(1))
    chosen = np.zeros(len(F), bool)
    left = need
    while left > 0 and free.any():
        # one crowding level: each niche at the lowest level takes one member, in index order
        has = np.zeros(len(W), bool)
        has[niche[free]] = True
        level = rho[has].min()
        picks = []
        for j in np.flatnonzero(has & (rho == level))[:left]:
            cand = np.flatnonzero(free & (niche == j))
            if rho[j] == 0:  # the nearest to the reference line
                picks.append(cand[np.argmin(dist[cand])])
            else:  # the farthest direction from every point selected before this level
                picks.append(cand[np.argmax(dmin[cand])])
            rho[j] += 1
        for i in picks:
            free[i], chosen[i] = False, True
            dmin = np.minimum(dmin, ((U - U[i]) ** 2).sum(1))
        left -= len(picks)
    return chosen


def test_refdir_niching_equals_the_loop_of_algorithm_4():
    rng = np.random.default_rng(2)
    W = das_dennis(3, 6)
    for _ in range(4):
        n = 60
        F = np.abs(rng.standard_normal((n, 3)))
        F /= np.linalg.norm(F, axis=1, keepdims=True) * (1.0 + 0.1 * rng.random((n, 1)))
        rank = rng.integers(0, 3, n)
        sel, last = rank < 1, rank == 1
        need = int(last.sum()) // 3
        feas = np.ones(n, bool)
        got = jax.jit(_niche_refdirs, static_argnums=())(
            jnp.asarray(F),
            jnp.asarray(feas),
            jnp.asarray(rank),
            jnp.asarray(sel),
            jnp.asarray(last),
            need,
            jnp.asarray(W),
        )
        want = _alg4_loop(F, feas, rank, sel, last, need, W)
        np.testing.assert_array_equal(np.asarray(got), want)


@pytest.mark.parametrize("m,niching", [(2, "sde"), (3, "sde"), (5, "sde"), (3, "refdirs")])
def test_survive_keeps_whole_fronts_and_feasible_first(m, niching):
    rng = np.random.default_rng(3)
    n, pop = 40, 20
    F = rng.random((n, m))
    v = np.where(rng.random(n) < 0.3, rng.random(n), 0.0)
    v[5] = np.inf  # a non-finite evaluation: last of all
    F[5] = np.inf
    W = reference_directions(m, pop) if niching == "refdirs" else None
    # survive is jitted through the engine; here eagerly (ref_dirs is a host array)
    idx = np.asarray(survive(jnp.asarray(F), jnp.asarray(v), pop, W, niching))
    assert len(set(idx.tolist())) == pop and 5 not in idx
    feas = np.flatnonzero(v == 0)
    fronts = NonDominatedSorting().do(F[feas])
    kept = set(idx.tolist())
    n_kept = 0
    for fr in fronts:
        members = set(feas[fr].tolist())
        if n_kept + len(members) <= pop:
            assert members <= kept  # a front that fits survives whole
            n_kept += len(members)
        else:
            assert len(members & kept) == pop - n_kept  # the cut front fills the rest
            break
