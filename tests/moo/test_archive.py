"""Archive kernels, hypervolume and test problems against independent references.

References: moocore (non-dominance), pymoo (non-dominated sorting, crowding distance, problem
definitions), plain-numpy re-implementations written from the definitions (spherical pruning,
greedy max-min, α-domination), and the inclusion–exclusion formula for the hypervolume.
"""

import itertools

import jax
import jax.numpy as jnp
import moocore
import numpy as np
import pytest
from pymoo.operators.survival.rank_and_crowding.metrics import calc_crowding_distance
from pymoo.problems import get_problem
from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

from jaxmode import hypervolume, reduce_front
from jaxmode.moo import problems
from jaxmode.moo._archive import (
    Archive,
    archive_empty,
    archive_update,
    constraint_dominates,
    crowding_distance,
    greedy_maxmin,
    nondominated_mask,
    nondominated_rank,
    normalize,
    pairwise_sum,
    spherical_prune,
    spherical_prune_capped,
    violation,
)
from jaxmode.moo._hypervolume import hypervolume_mc

# eager op-by-op dispatch compiles every primitive; jit each kernel once instead
constraint_dominates = jax.jit(constraint_dominates)
crowding_distance = jax.jit(crowding_distance)
greedy_maxmin = jax.jit(greedy_maxmin, static_argnums=(2, 3))
hypervolume_mc = jax.jit(hypervolume_mc)
nondominated_mask = jax.jit(nondominated_mask, static_argnames="tradeoff")
nondominated_rank = jax.jit(nondominated_rank)
normalize = jax.jit(normalize)
spherical_prune = jax.jit(spherical_prune, static_argnums=2)
spherical_prune_capped = jax.jit(spherical_prune_capped, static_argnums=(2, 3))
violation = jax.jit(violation)

# --------------------------------------------------------------------------- domination


def test_violation_matches_numpy_and_flags_nonfinite(rng):
    G = rng.normal(size=(20, 3))
    F = rng.normal(size=(20, 2))
    F[3, 1] = np.nan
    G[5, 0] = np.inf
    v = np.asarray(violation(jnp.asarray(F), jnp.asarray(G)))
    ref = np.maximum(G, 0).sum(1)
    ok = np.ones(20, bool)
    ok[[3, 5]] = False
    np.testing.assert_allclose(v[ok], ref[ok], rtol=0, atol=1e-15)
    assert np.all(np.isinf(v[~ok]))
    # no constraints: every finite point is feasible
    assert np.all(np.asarray(violation(jnp.ones((4, 2)), jnp.zeros((4, 0)))) == 0.0)


def test_constraint_domination_truth_table():
    f_good, f_bad = jnp.array([0.0, 0.0]), jnp.array([1.0, 1.0])
    cd = lambda fa, va, fb, vb: bool(constraint_dominates(fa, va, fb, vb))  # noqa: E731
    assert cd(f_bad, 0.0, f_good, 0.1)  # feasible beats infeasible whatever F
    assert not cd(f_good, 0.1, f_bad, 0.0)
    assert cd(f_bad, 0.1, f_good, 0.2)  # smaller violation wins
    assert not cd(f_good, 0.2, f_bad, 0.1)
    assert not cd(f_good, jnp.inf, f_bad, jnp.inf)  # two non-finite points: no winner
    assert cd(f_good, 0.0, f_bad, 0.0)  # both feasible: Pareto
    assert not cd(f_good, 0.0, f_good, 0.0)  # equal points do not dominate
    assert not cd(jnp.array([0.0, 2.0]), 0.0, jnp.array([1.0, 1.0]), 0.0)


def test_nondominated_mask_matches_moocore(rng):
    # integer objectives make ties and duplicates common; copies are all kept (weakly)
    F = rng.integers(0, 6, size=(60, 3)).astype(float)
    mask = rng.random(60) < 0.8
    got = np.asarray(nondominated_mask(jnp.asarray(F), jnp.asarray(mask)))
    ref = np.zeros(60, bool)
    ref[mask] = moocore.is_nondominated(F[mask], keep_weakly=True)
    np.testing.assert_array_equal(got, ref)


def test_alpha_domination_matches_definition(rng):
    F = rng.random((40, 4))
    mask = np.ones(40, bool)
    t = 0.1
    got = np.asarray(nondominated_mask(jnp.asarray(F), jnp.asarray(mask), tradeoff=t))
    Fn = (F - F.min(0)) / (F.max(0) - F.min(0))
    ref = np.ones(40, bool)
    for i, j in itertools.permutations(range(40), 2):
        d = Fn[j] - Fn[i]
        g = (1 - t) * d + t * d.sum()  # Ikeda et al. 2001, linear trade-off rates t
        if np.all(g <= 0) and np.any(g < 0):
            ref[i] = False
    np.testing.assert_array_equal(got, ref)
    # α-domination is stronger than Pareto dominance: its survivors are Pareto survivors
    pareto = np.asarray(nondominated_mask(jnp.asarray(F), jnp.asarray(mask)))
    assert np.all(pareto[got]) and got.sum() < pareto.sum()


def test_nondominated_rank_matches_pymoo(rng):
    F = rng.random((50, 3))
    v = np.where(rng.random(50) < 0.2, rng.random(50), 0.0)
    mask = np.ones(50, bool)
    mask[:3] = False
    rank = np.asarray(nondominated_rank(jnp.asarray(F), jnp.asarray(v), jnp.asarray(mask)))
    feas = mask & (v == 0)
    idx = np.flatnonzero(feas)
    ref = NonDominatedSorting().do(F[idx], return_rank=True)[1]
    np.testing.assert_array_equal(rank[idx], ref)
    n_fronts = ref.max() + 1
    inf_idx = np.flatnonzero(mask & (v > 0))
    # infeasible points come after all feasible fronts, one per front, by violation
    np.testing.assert_array_equal(np.sort(rank[inf_idx]), n_fronts + np.arange(inf_idx.size))
    np.testing.assert_array_equal(np.argsort(rank[inf_idx]), np.argsort(v[inf_idx]))
    assert np.all(rank[~mask] == 50)


def test_crowding_distance_matches_pymoo(rng):
    F = rng.random((30, 3))
    mask = np.ones(30, bool)
    rank = np.asarray(nondominated_rank(jnp.asarray(F), jnp.zeros(30), jnp.asarray(mask)))
    got = np.asarray(crowding_distance(jnp.asarray(F), jnp.asarray(rank), jnp.asarray(mask)))
    for r in np.unique(rank):
        idx = np.flatnonzero(rank == r)
        if idx.size < 3:
            assert np.all(np.isinf(got[idx]))
            continue
        # pymoo averages over objectives (divides by n_obj); the ordering is what matters
        ref = calc_crowding_distance(F[idx]) * F.shape[1]
        np.testing.assert_allclose(got[idx], ref, rtol=1e-12)


# --------------------------------------------------------------------------- pruning


def _angles_np(Fn):
    m = Fn.shape[1]
    return np.stack(
        [np.arctan2(np.linalg.norm(Fn[:, j + 1 :], axis=1), Fn[:, j]) for j in range(m - 1)], 1
    )


def _spherical_prune_np(F, mask, alpha):
    """Reference written from Reynoso-Meza et al. (2010), with loops and a dictionary."""
    idx = np.flatnonzero(mask)
    Fm = F[idx]
    lo, hi = Fm.min(0), Fm.max(0)
    Fn = (Fm - lo) / np.where(hi > lo, hi - lo, 1.0)
    phi = _angles_np(Fn)
    plo, phi_hi = phi.min(0), phi.max(0)
    width = (phi_hi - plo) / alpha
    best = {}
    r = np.linalg.norm(Fn, axis=1)
    for t, i in enumerate(idx):
        sec = tuple(
            int(min(max(np.floor((phi[t, j] - plo[j]) / width[j]), 0), alpha - 1))
            if width[j] > 0
            else 0
            for j in range(phi.shape[1])
        )
        if sec not in best or r[t] < best[sec][0]:
            best[sec] = (r[t], i)
    keep = np.zeros(F.shape[0], bool)
    keep[[i for _, i in best.values()]] = True
    # the extremes (augmented argmin per objective, ε = 1e-2) are always kept
    score = 0.99 * Fn + 0.01 * Fn.sum(1, keepdims=True)
    keep[idx[np.argmin(score, axis=0)]] = True
    return keep


@pytest.mark.parametrize("m, alpha", [(2, 7), (3, 5), (5, 3)])
def test_spherical_prune_matches_reference(rng, m, alpha):
    Z = np.abs(rng.normal(size=(80, m)))
    F = Z / np.linalg.norm(Z, axis=1, keepdims=True) * (1 + 0.3 * rng.random((80, 1)))
    mask = rng.random(80) < 0.9
    got = np.asarray(spherical_prune(jnp.asarray(F), jnp.asarray(mask), alpha))
    np.testing.assert_array_equal(got, _spherical_prune_np(F, mask, alpha))
    assert got.sum() <= alpha ** (m - 1) + m


def test_spherical_prune_capped_respects_capacity_and_prefers_converged(rng):
    # a converged front (radius 1) and a copy pushed out radially: coarse sectors hold both,
    # and the least-norm rule must keep the converged ones
    Z = np.abs(rng.normal(size=(150, 3)))
    U = Z / np.linalg.norm(Z, axis=1, keepdims=True)
    F = np.concatenate([U, 1.3 * U[:50]])
    mask = np.ones(len(F), bool)
    for cap in (40,):
        keep = np.asarray(spherical_prune_capped(jnp.asarray(F), jnp.asarray(mask), 50, cap))
        assert keep.sum() == cap
        assert not np.any(keep[150:])  # no pushed-out point survives
    # capacity larger than the occupied sectors: the plain α-grid pruning stands
    keep = np.asarray(spherical_prune_capped(jnp.asarray(F), jnp.asarray(mask), 4, 200))
    np.testing.assert_array_equal(keep, np.asarray(spherical_prune(jnp.asarray(F), mask, 4)))


def _greedy_np(Fn, mask, k, first):
    sel = [first]
    d = np.linalg.norm(Fn - Fn[first], axis=1)
    while len(sel) < min(k, mask.sum()):
        j = int(np.argmax(np.where(mask & ~np.isin(np.arange(len(Fn)), sel), d, -1)))
        sel.append(j)
        d = np.minimum(d, np.linalg.norm(Fn - Fn[j], axis=1))
    return np.sort(sel)


def test_greedy_maxmin_and_reduce_front_match_reference(rng):
    F = rng.random((50, 4))
    valid = rng.random(50) < 0.8
    Fn = np.asarray(normalize(jnp.asarray(F), jnp.asarray(valid)))
    first = int(np.flatnonzero(valid)[np.argmin(np.linalg.norm(Fn[valid], axis=1))])
    ref = _greedy_np(Fn, valid, 5, first)
    idx, ok = reduce_front(F, 5, valid)
    np.testing.assert_array_equal(idx, ref)
    assert ok.all()
    sel = np.asarray(greedy_maxmin(jnp.asarray(Fn), jnp.asarray(valid), 5, "compromise"))
    np.testing.assert_array_equal(np.flatnonzero(sel), ref)
    # deterministic, and padding when fewer valid rows than k
    np.testing.assert_array_equal(reduce_front(F, 5, valid)[0], idx)
    v3 = np.zeros(50, bool)
    v3[[4, 9, 30]] = True
    idx3, ok3 = reduce_front(F, 5, v3)
    assert ok3.tolist() == [True, True, True, False, False]
    assert idx3[:3].tolist() == [4, 9, 30]


def test_pairwise_sum_matches_the_broadcast_tensor(rng):
    # the [n, n, m] tensor reduced over m by numpy is the reference; the kernel sums one
    # objective at a time, so only the order of the additions differs
    F = rng.random((37, 5))
    sq = jax.jit(lambda F: pairwise_sum(F, lambda a, b: (a - b) ** 2))(jnp.asarray(F))
    ref = np.sum((F[:, None, :] - F[None, :, :]) ** 2, axis=-1)
    np.testing.assert_allclose(np.asarray(sq), ref, rtol=1e-14, atol=1e-15)
    # an asymmetric term: S[j, i] = Σ_k max(F[i, k] − F[j, k], 0)² (the SDE shift)
    sh = jax.jit(lambda F: pairwise_sum(F, lambda p, q: jnp.maximum(q - p, 0.0) ** 2))(F)
    ref = np.sum(np.maximum(F[None, :, :] - F[:, None, :], 0.0) ** 2, axis=-1)
    np.testing.assert_allclose(np.asarray(sh), ref, rtol=1e-14, atol=1e-15)
    assert not np.allclose(ref, ref.T)  # the orientation is checked, not only the values


def test_greedy_maxmin_preselected_matches_the_loop(rng):
    # the archive's capacity fill: a preselected base, then the farthest point from all kept
    Fn = rng.random((60, 4))
    mask = rng.random(60) < 0.85
    base = mask & (rng.random(60) < 0.3)
    sel = np.asarray(
        greedy_maxmin(jnp.asarray(Fn), jnp.asarray(mask), 25, None, preselected=jnp.asarray(base))
    )
    chosen = list(np.flatnonzero(base))
    d = np.min(np.linalg.norm(Fn[:, None, :] - Fn[None, chosen, :], axis=-1), axis=1)
    while len(chosen) < 25:
        j = int(np.argmax(np.where(mask & ~np.isin(np.arange(60), chosen), d, -1.0)))
        chosen.append(j)
        d = np.minimum(d, np.linalg.norm(Fn - Fn[j], axis=1))
    np.testing.assert_array_equal(np.flatnonzero(sel), np.sort(chosen))
    assert len(chosen) > base.sum() + 5  # the fill did pick points


def test_reduce_front_validates_input():
    with pytest.raises(ValueError, match="F must be"):
        reduce_front(np.ones(5), 2)
    with pytest.raises(ValueError, match="valid must"):
        reduce_front(np.ones((5, 2)), 2, valid=np.ones(4, bool))
    with pytest.raises(ValueError, match="k must"):
        reduce_front(np.ones((5, 2)), 0)


def test_archive_update_invariants(rng):
    n_var, m, cap = 3, 3, 12
    a = archive_empty(cap, n_var, m, 1)
    upd = jax.jit(lambda a, x, F, G: archive_update(a, x, F, G, alpha=4))
    for _ in range(6):
        x = rng.random((20, n_var))
        F = rng.random((20, m))
        G = rng.normal(size=(20, 1))
        F[0, 0], G[1, 0], x[2, 0] = np.nan, np.inf, np.nan
        a, accepted = upd(a, jnp.asarray(x), jnp.asarray(F), jnp.asarray(G))
        v = np.asarray(a.valid)
        assert isinstance(a, Archive) and v.sum() <= cap
        assert not np.any(np.asarray(accepted)[[0, 1, 2]])  # non-finite never enters
        AF, AG, AX = (np.asarray(t)[v] for t in (a.F, a.G, a.x))
        assert np.all(np.isfinite(AF)) and np.all(np.isfinite(AX)) and np.all(AG <= 0)
        assert moocore.is_nondominated(AF, keep_weakly=True).all()
        assert np.all(np.isinf(np.asarray(a.F)[~v]))  # empty slots hold +inf
        np.testing.assert_array_equal(v, np.sort(v)[::-1])  # packed first


# --------------------------------------------------------------------------- hypervolume


def _hv_inclusion_exclusion(F, ref):
    """Exact HV by inclusion–exclusion over subsets (Wu & Azarm 2001): small sets only."""
    tot = 0.0
    for k in range(1, len(F) + 1):
        for S in itertools.combinations(range(len(F)), k):
            tot += (-1) ** (k + 1) * np.prod(np.maximum(ref - F[list(S)].max(0), 0))
    return tot


@pytest.mark.parametrize("m", [2, 3, 5])
def test_hypervolume_exact_and_mc(rng, m):
    F = rng.random((8, m))
    ref = np.full(m, 1.1)
    exact = _hv_inclusion_exclusion(F, ref)
    assert hypervolume(F, ref) == pytest.approx(exact, rel=1e-12)
    valid = np.ones(8, bool)
    valid[2] = False
    assert hypervolume(F, ref, valid) == pytest.approx(
        _hv_inclusion_exclusion(F[valid], ref), rel=1e-12
    )
    u = jax.random.uniform(jax.random.key(1), (40000, m))
    est = float(hypervolume_mc(jnp.asarray(F), jnp.ones(8, bool), jnp.asarray(ref), u))
    box = np.prod(ref - F.min(0))
    p = exact / box
    assert abs(est - exact) < 4 * box * np.sqrt(p * (1 - p) / 40000)


def test_hypervolume_edge_cases():
    assert hypervolume(np.array([[2.0, 0.0]]), [1.0, 1.0]) == 0.0  # outside the box
    assert hypervolume(np.array([[np.nan, 0.0], [0.5, 0.5]]), 1.0) == pytest.approx(0.25)
    assert (
        float(hypervolume_mc(jnp.ones((3, 2)), jnp.zeros(3, bool), jnp.ones(2), jnp.ones((5, 2))))
        == 0
    )
    with pytest.raises(ValueError, match="ref must have shape"):
        hypervolume(np.ones((3, 2)), [1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="ref must be finite"):
        hypervolume(np.ones((3, 2)), [1.0, np.nan])


# --------------------------------------------------------------------------- problems


@pytest.mark.parametrize(
    "ours, name, kw, gscale",
    [
        (problems.zdt1(30), "zdt1", dict(n_var=30), None),
        (problems.dtlz2(5, 12), "dtlz2", dict(n_var=12, n_obj=5), None),
        (problems.bnh(), "bnh", {}, np.array([1 / 25, 1 / 7.7])),
        (problems.srn(), "srn", {}, np.array([1.0, 1.0])),
    ],
)
def test_problems_match_pymoo(rng, ours, name, kw, gscale):
    ref = get_problem(name, **kw)
    lo, hi = ours.bounds
    np.testing.assert_array_equal(lo, ref.xl)
    np.testing.assert_array_equal(hi, ref.xu)
    X = lo + rng.random((25, ours.n_var)) * (hi - lo)
    F, G = (np.asarray(t) for t in ours.evaluate(jnp.asarray(X)))
    out = ref.evaluate(X, return_values_of=["F", "G"])
    np.testing.assert_allclose(F, out[0], rtol=1e-12, atol=1e-12)
    if gscale is None:
        assert G.shape == (25, 0)
    else:
        # pymoo scales the constraints; the sign (feasibility) is what the problem defines
        np.testing.assert_allclose(G * gscale, out[1], rtol=1e-12, atol=1e-12)


def test_sector_count_equals_the_number_of_sector_winners():
    # spherical_prune_capped picks its sector count from _sector_count (one int64 sort) and
    # finds the winners only for the two counts it uses; the count must be exactly that of
    # _sector_winners, ties (rounded objectives, duplicates, a constant objective) included
    from jaxmode.moo._archive import _pnorm, _sector_count, _sector_winners, normalize

    rng = np.random.default_rng(11)
    f_count = jax.jit(_sector_count, static_argnums=4)
    f_win = jax.jit(_sector_winners, static_argnums=4)
    for m, alpha_max, n in ((2, 100, 60), (3, 20, 80), (5, 50, 120)):
        for t in range(12):
            F = rng.random((n, m))
            if t % 3 == 0:
                F = np.round(F, 1)
            if t % 4 == 0:
                F[:, 0] = 0.0
            mask = jnp.asarray(rng.random(n) < rng.uniform(0.1, 1.0))
            Fn = normalize(jnp.asarray(F), mask)
            r = _pnorm(Fn, 2.0)
            for alpha in (1, 2, 3, 7, alpha_max):
                want = int(np.sum(np.asarray(f_win(Fn, mask, r, alpha, alpha_max))))
                assert int(f_count(Fn, mask, r, alpha, alpha_max)) == want, (m, t, alpha)


def test_stable_partition_and_rank_equal_the_stable_argsort():
    # the engine's compaction and rank helpers replace XLA argsorts; numpy's stable argsort is
    # the reference, ties (every key equal, infinities, duplicates) included
    from jaxmode.moo._archive import stable_partition, stable_rank

    rng = np.random.default_rng(5)
    part = jax.jit(stable_partition, static_argnums=1)
    rank = jax.jit(stable_rank)
    assert part(jnp.zeros(0, bool), 0).shape == (0,)
    # two sizes (each shape compiles): all False, all True and mixed masks at each
    for n, p in ((7, 0.0), (7, 1.0), (7, 0.5), (280, 0.7), (280, 0.02)):
        for _ in range(3):
            keep = rng.random(n) < p
            for size in (1, n):
                want = np.argsort(~keep, kind="stable")[:size]
                np.testing.assert_array_equal(np.asarray(part(jnp.asarray(keep), size)), want)
            key = np.round(rng.random(n), 1)
            key[rng.random(n) < 0.3] = np.inf
            want = np.empty(n, int)
            want[np.argsort(key, kind="stable")] = np.arange(n)
            np.testing.assert_array_equal(np.asarray(rank(jnp.asarray(key))), want)


def test_dominance_matrix_equals_the_broadcast_rule(rng):
    from jaxmode.moo._archive import dominance_matrix, dominates

    for m in (2, 3, 5):
        F = np.round(rng.random((90, m)), 1)  # many ties and equal rows
        F[:5] = F[5]
        got = np.asarray(jax.jit(dominance_matrix)(jnp.asarray(F)))
        np.testing.assert_array_equal(got, np.asarray(dominates(F[:, None], F[None, :])))
        assert got.any() and not got.diagonal().any()


def test_sector_winners_by_key_equal_the_all_pairs_rule(monkeypatch):
    # _sector_winners numbers the sectors by one int64 key and takes segment minima; the
    # all-pairs branch (for keys that do not fit) compares every pair by the definition: least
    # r in the sector, ties to the lower index. Rounded objectives make ties in r and sectors
    from jaxmode.moo import _archive

    rng = np.random.default_rng(3)
    by_key = jax.jit(_archive._sector_winners, static_argnums=4)
    cases = []
    for m, alpha_max, n in ((3, 20, 90), (5, 50, 280)):
        for t in range(6):
            F = rng.random((n, m))
            if t % 2 == 0:
                F = np.round(F, 1)
            mask = jnp.asarray(rng.random(n) < 0.8)
            Fn = _archive.normalize(jnp.asarray(F), mask)
            r = _archive._pnorm(Fn, 2.0)
            for alpha in (1, 3, alpha_max):
                cases.append(
                    (
                        Fn,
                        mask,
                        r,
                        alpha,
                        alpha_max,
                        np.asarray(by_key(Fn, mask, r, alpha, alpha_max)),
                    )
                )
    monkeypatch.setattr(_archive, "_int_keys_fit", lambda alpha_max, m: False)
    # a new function object, so jit cannot reuse the int-key trace
    all_pairs = jax.jit(lambda *a: _archive._sector_winners(*a), static_argnums=4)
    ties = 0
    for Fn, mask, r, alpha, alpha_max, got in cases:
        np.testing.assert_array_equal(got, np.asarray(all_pairs(Fn, mask, r, alpha, alpha_max)))
        rr = np.asarray(r)[np.asarray(mask)]
        ties += len(rr) - len(np.unique(rr))
    assert ties > 0  # ties in r were exercised


def test_sector_winners_with_nan_norms_and_small_pools_equal_the_sort(monkeypatch):
    # a normalization that overflows (inf/inf) leaves NaN norms: as in the (key, r, index)
    # sort the winners replaced, NaN counts as largest, and a sector of NaNs alone keeps its
    # first member. Reference: the first member of each sector in lexsort order. The sector
    # count and the all-pairs branch follow the same order (before 2026-12-24 both let a NaN
    # go unbeaten: the all-pairs branch kept every NaN, the count an extreme of NaN norm)
    from jaxmode.moo import _archive

    def by_sort(Fn, mask, r, alpha, alpha_max):
        n = Fn.shape[0]
        key = _archive._sector_key(Fn, mask, alpha, alpha_max)
        order = jnp.lexsort((jnp.arange(n), r, key))
        win = jnp.zeros(n, bool).at[order].set(_archive._first_of_sector(key[order]))
        return (win & mask) | _archive._extremes(Fn, mask)

    got_fn = jax.jit(_archive._sector_winners, static_argnums=4)
    ref_fn = jax.jit(by_sort, static_argnums=4)
    count_fn = jax.jit(_archive._sector_count, static_argnums=4)
    pairs_jit = jax.jit(lambda *a: _archive._sector_winners(*a), static_argnums=4)

    def pairs_fn(*a):  # traced with the int64 keys switched off: the all-pairs branch
        with monkeypatch.context() as mp:
            mp.setattr(_archive, "_int_keys_fit", lambda alpha_max, m: False)
            return pairs_jit(*a)

    rng = np.random.default_rng(8)
    for n in (1, 2, 40):
        for t in range(8):
            F = np.round(rng.random((n, 3)), 1)
            mask = jnp.asarray(rng.random(n) < (0.0 if t == 0 else 0.8))
            Fn = _archive.normalize(jnp.asarray(F), mask)
            r = np.asarray(_archive._pnorm(Fn, 2.0)).copy()
            r[rng.random(n) < 0.15] = np.inf  # inf before NaN, as in the sort
            r[rng.random(n) < 0.3] = np.nan
            if t == 1:
                r[:] = np.nan
            r = jnp.asarray(r)
            for alpha in (1, 3, 20):
                want = np.asarray(ref_fn(Fn, mask, r, alpha, 20))
                np.testing.assert_array_equal(np.asarray(got_fn(Fn, mask, r, alpha, 20)), want)
                # the count that picks the capped prune's sector number agrees, NaNs included
                assert int(count_fn(Fn, mask, r, alpha, 20)) == int(want.sum()), (n, t, alpha)
                # and so does the all-pairs branch (sector counts beyond an int64 key)
                np.testing.assert_array_equal(np.asarray(pairs_fn(Fn, mask, r, alpha, 20)), want)
    # the overflowing front of the review: finite objectives whose normalization is NaN
    F = jnp.array([[-1e308, 1.0], [1e308, 0.0], [0.0, 0.5], [1.0, 0.4]])
    every = jnp.ones(4, bool)
    Fn = _archive.normalize(F, every)
    want = np.asarray(ref_fn(Fn, every, _archive._pnorm(Fn, 2.0), 2, 2))
    assert np.isnan(np.asarray(Fn)).any()  # the case is the one it is meant to be
    assert np.array_equal(np.asarray(spherical_prune(F, every, 2)), want)
