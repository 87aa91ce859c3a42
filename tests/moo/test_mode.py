"""The MODE engine on standard problems with known fronts, and its invariances.

Fronts and optima: ZDT1 (Zitzler, Deb & Thiele 2000) has HV 1.21 − 1/3 = 0.87667 at reference
(1.1, 1.1); DTLZ2 with 5 objectives (Deb et al. 2005) has its front on the unit sphere and HV
1.1^5 − π²/60 = 1.44602 at reference 1.1; BNH's reference front comes from pymoo.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from pymoo.problems import get_problem

from jaxmode import (
    PAPER_N_GEN,
    PAPER_N_REDUCED,
    MODEConfig,
    hypervolume,
    mode,
    mode_ask,
    mode_init,
    mode_run,
    mode_run_scan,
    mode_tell,
    reduce_front,
)
from jaxmode.moo import problems
from jaxmode.moo._mode import _draw_excluding


def _archived(state):
    v = np.asarray(state.archive.valid)
    return (
        np.asarray(state.archive.x)[v],
        np.asarray(state.archive.F)[v],
        np.asarray(state.archive.G)[v],
    )


# --------------------------------------------------------------------------- known fronts


def test_zdt1_reaches_hypervolume():
    p = problems.zdt1(30)
    cfg = MODEConfig(n_var=30, n_obj=2, pop_size=80, archive_size=100, alpha=100, hv_ref=(1.1,) * 2)
    state, metrics = mode_run_scan(jax.random.key(0), cfg, p.bounds, p.evaluate, 250)
    _, F, _ = _archived(state)
    hv = hypervolume(F, cfg.hv_ref)
    assert hv >= 0.86  # exact optimum 0.87667
    # the in-JAX Monte Carlo metric (4096 samples in the box [ideal, ref], area ≈ 1.21, of which
    # a fraction p ≈ 0.72 is dominated) agrees with moocore's exact value to 4 standard errors
    sigma = 1.21 * np.sqrt(0.72 * 0.28 / 4096)
    assert abs(float(metrics.hv[-1]) - hv) < 4 * sigma
    assert int(metrics.archive_size[-1]) == len(F) <= 100
    assert int(state.n_evals) == 80 * 251 and metrics.hv.shape == (251,)
    np.testing.assert_allclose(np.asarray(metrics.best[-1]), F.min(0), rtol=0, atol=0)
    assert np.all(np.asarray(metrics.feasible_frac) == 1.0)


def test_dtlz2_5obj_two_seeds_under_vmap():
    p = problems.dtlz2(5, 12)
    # CR 0.1: DTLZ2 is separable in its distance variables, where low crossover rates
    # converge fastest (Storn & Price 1997); the engine's default is the paper's 0.5
    cfg = MODEConfig(n_var=12, n_obj=5, pop_size=80, archive_size=200, alpha=50, CR=0.1)
    keys = jax.random.split(jax.random.key(0), 2)
    states, _ = jax.vmap(lambda k: mode_run_scan(k, cfg, p.bounds, p.evaluate, 200))(keys)
    for s in range(2):
        v = np.asarray(states.archive.valid[s])
        F = np.asarray(states.archive.F[s])[v]
        assert len(F) <= 200
        # exact optimum 1.44602; pymoo NSGA-II reaches about 0.45 at this budget
        assert hypervolume(F, 1.1) >= 1.0
        assert np.max(np.abs(np.linalg.norm(F, axis=1) - 1.0)) <= 0.05


def test_bnh_constrained_front():
    p = problems.bnh()
    cfg = MODEConfig(n_var=2, n_obj=2, n_con=2, pop_size=80, archive_size=100, alpha=100)
    state, metrics = mode_run_scan(jax.random.key(0), cfg, p.bounds, p.evaluate, 100)
    X, F, G = _archived(state)
    assert len(F) >= 90 and np.all(G <= 0.0)
    # recompute on the host: the archived points are feasible and their F is theirs
    F2, G2 = (np.asarray(t) for t in p.evaluate(jnp.asarray(X)))
    np.testing.assert_allclose(F2, F, rtol=1e-14)
    assert np.all(G2 <= 0.0)
    pf = get_problem("bnh").pareto_front()  # 100 points, f1 in [0, 136], f2 in [4, 50]
    igd = np.linalg.norm(pf[:, None] - F[None], axis=-1).min(1).mean()
    assert igd < 2.5  # measured 1.47; 2.5 is 1.8 % of the f1 range
    assert 0.0 < float(metrics.feasible_frac[0]) < 1.0  # random start: some infeasible


def test_gde3_selection_converges_on_zdt1():
    p = problems.zdt1(30)
    cfg = MODEConfig(
        n_var=30, n_obj=2, selection="gde3", archive_size=100, alpha=100, hv_ref=(1.1,) * 2
    )
    state, _ = mode_run_scan(jax.random.key(1), cfg, p.bounds, p.evaluate, 100)
    _, F, _ = _archived(state)
    assert hypervolume(F, cfg.hv_ref) >= 0.85  # measured 0.861
    # the GDE3 population is its own non-dominated-sorted survivor set: feasible, finite
    assert np.all(np.isfinite(np.asarray(state.F))) and state.x.shape == (80, 30)


def _constrained_dtlz2(x):
    f, _ = problems.dtlz2(5, 12).fn(x)
    return f, jnp.stack([f[0] - 0.8, x[11] - 0.9])


def test_paper_preset_runs_and_reduces_to_five():
    cfg = MODEConfig.paper()
    assert (cfg.pop_size, cfg.alpha, cfg.archive_size, cfg.CR, cfg.F) == (80, 50, 50, 0.5, 0.5)
    assert (PAPER_N_GEN, PAPER_N_REDUCED, cfg.n_var, cfg.n_obj) == (10, 5, 12, 5)
    state, metrics = mode.run_scan(
        jax.random.key(3),
        cfg,
        (np.zeros(12), np.ones(12)),
        jax.vmap(_constrained_dtlz2),
        PAPER_N_GEN,
    )
    assert metrics.n_evals.tolist() == [80 * (g + 1) for g in range(PAPER_N_GEN + 1)]
    X, F, G = _archived(state)
    assert 5 <= len(F) <= 50 and np.all(G <= 0)
    idx, ok = reduce_front(np.asarray(state.archive.F), PAPER_N_REDUCED, state.archive.valid)
    assert ok.all() and len(set(idx.tolist())) == 5
    assert np.all(np.asarray(state.archive.valid)[idx])


# --------------------------------------------------------------------------- invariances


def _holey_bnh(x):
    """BNH with holes: NaN objectives for x1 > 4.5, an infinite constraint for x2 > 2.7."""
    f, g = problems.bnh().fn(x)
    f = jnp.where(x[0] > 4.5, jnp.nan, f)
    g = g.at[0].set(jnp.where(x[1] > 2.7, jnp.inf, g[0]))
    return f, g


_HOLEY = jax.vmap(_holey_bnh)
_SMALL = MODEConfig(
    n_var=2, n_obj=2, n_con=2, pop_size=12, archive_size=10, alpha=10, hv_ref=(140.0, 60.0)
)
_BOUNDS = problems.bnh().bounds


def _assert_same(a, b):
    la, lb = jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)
    assert len(la) == len(lb)
    for x, y in zip(la, lb, strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_same_key_same_bits_and_scan_equals_host_loop():
    key = jax.random.key(7)
    seen = []
    r1 = mode_run(
        key, _SMALL, _BOUNDS, _HOLEY, 12, exact_hv=True, callback=lambda i: seen.append(i)
    )
    assert [i.generation for i in seen] == list(range(1, 14))
    assert [i.hv_exact for i in seen] == r1.hv_exact.tolist()
    r2 = mode_run(key, _SMALL, _BOUNDS, _HOLEY, 12, exact_hv=True)
    _assert_same(r1.state, r2.state)
    np.testing.assert_array_equal(r1.hv_exact, r2.hv_exact)
    state, metrics = mode_run_scan(key, _SMALL, _BOUNDS, _HOLEY, 12)
    _assert_same(state, r1.state)
    _assert_same(metrics, r1.metrics)
    other = mode_run_scan(jax.random.key(8), _SMALL, _BOUNDS, _HOLEY, 12)[0]
    assert not np.array_equal(np.asarray(other.x), np.asarray(state.x))
    # non-finite evaluations are infeasible: nothing non-finite in the archive or the state
    X, F, G = _archived(state)
    assert len(F) > 0 and np.all(np.isfinite(F)) and np.all(G <= 0)
    assert np.all(X[:, 0] <= 4.5) and np.all(X[:, 1] <= 2.7)
    assert not np.any(np.isnan(np.asarray(state.F))) and not np.any(np.isnan(state.G))
    assert np.all(np.isfinite(np.asarray(metrics.hv))) and np.all(np.asarray(metrics.hv) > 0)
    # the host callback's exact HV is moocore's on the archive after each generation
    assert r1.hv_exact[-1] == hypervolume(F, _SMALL.hv_ref)


@pytest.mark.parametrize("engine", ["spmode", "default"])
def test_init_state_has_the_types_tell_returns(engine):
    """The state of ``mode_init`` and the one ``mode_tell`` returns have the same leaves (shape,
    dtype, weak type), so a jitted ask/tell loop compiles each function once. A Python-scalar
    fill (``jnp.full(n, jnp.inf)``) is weakly typed; it made every design compile ask and tell
    twice (tell: 12 s and 11 s for the UUV, ``jax_log_compiles``)."""
    cfg = _SMALL if engine == "spmode" else MODEConfig.default(2, 2, 2, pop_size=12)
    traces = {"ask": 0, "tell": 0}

    def traced(name, f):  # the Python body runs once per trace (= once per compile)
        def g(*args):
            traces[name] += 1
            return f(*args)

        return jax.jit(g)

    ask, tell = traced("ask", mode_ask), traced("tell", mode_tell)
    state = mode_init(jax.random.key(0), cfg, _BOUNDS)
    types = [jax.typeof(x) for x in jax.tree_util.tree_leaves(state)]
    for g in range(3):
        x, state = ask(jax.random.key(g), state)
        F, G = _HOLEY(x)
        state = tell(x, F, G, state)
    assert [jax.typeof(x) for x in jax.tree_util.tree_leaves(state)] == types
    assert traces == {"ask": 1, "tell": 1}


def test_vmap_over_seeds_equals_loop_and_early_stop():
    keys = jax.random.split(jax.random.key(11), 3)
    batched = jax.vmap(lambda k: mode_run_scan(k, _SMALL, _BOUNDS, _HOLEY, 12))(keys)
    for i in range(3):
        single = mode_run_scan(keys[i], _SMALL, _BOUNDS, _HOLEY, 12)
        _assert_same(jax.tree_util.tree_map(lambda t, i=i: t[i], batched), single)
    res = mode_run(keys[0], _SMALL, _BOUNDS, _HOLEY, 12, callback=lambda i: i.generation == 3)
    assert res.metrics.generation.tolist() == [1, 2, 3] and res.hv_exact is None


def test_ask_by_hand_and_de_trials():
    lo, hi = _BOUNDS
    state = mode_init(jax.random.key(0), _SMALL, (lo, hi))
    x0, _ = mode_ask(jax.random.key(1), state)
    np.testing.assert_array_equal(np.asarray(x0), np.asarray(state.x))  # first: the population
    state = mode_run(jax.random.key(7), _SMALL, _BOUNDS, _HOLEY, 12).state  # compiled above
    for g in range(3):
        x, same = mode_ask(jax.random.key(2 + g), state)
        _assert_same(same, state)  # ask does not change the state
        x = np.asarray(x)
        assert np.all(x >= lo) and np.all(x <= hi)
        # binomial crossover with a forced gene: trials differ from their targets (except
        # where clipping puts the mutant gene back on a parent that sits on the bound)
        assert np.mean(np.any(x != np.asarray(state.x), axis=1)) >= 0.75
    # F and CR are traced params (no recompilation); CR = 0 leaves only the forced gene
    st0 = dataclasses.replace(state, params=state.params._replace(CR=jnp.array(0.0)))
    x, _ = mode_ask(jax.random.key(9), st0)
    n_diff = np.sum(np.asarray(x) != np.asarray(state.x), axis=1)
    assert n_diff.max() == 1 and n_diff.sum() >= 9


def test_draw_excluding_is_a_bijection():
    # DE needs r1, r2, r3 distinct and different from i: the map u -> index must hit every
    # allowed index exactly once for u in [0, n - k)
    n = 7
    f = jax.jit(jax.vmap(lambda u, e: _draw_excluding(u, [e[0], e[1], e[2]]), in_axes=(0, None)))
    for ex in ([0, 3, 6], [5, 1, 2], [6, 5, 4]):
        got = np.asarray(f(jnp.arange(n - 3), jnp.array(ex)))
        assert sorted(got.tolist()) == sorted(set(range(n)) - set(ex))


# --------------------------------------------------------------------------- validation


def test_input_validation():
    cfg = MODEConfig(n_var=2, n_obj=2, pop_size=8, archive_size=4)
    key = jax.random.key(0)
    with pytest.raises(ValueError, match="lower < upper"):
        mode_init(key, cfg, (np.array([0.0, 1.0]), np.array([1.0, 0.5])))
    with pytest.raises(ValueError, match="finite"):
        mode_init(key, cfg, (np.array([0.0, np.nan]), np.ones(2)))
    with pytest.raises(ValueError, match="shape"):
        mode_init(key, cfg, (np.zeros(3), np.ones(3)))
    with pytest.raises(ValueError, match="pair"):
        mode_init(key, cfg, np.zeros(2))
    with pytest.raises(TypeError, match="MODEConfig"):
        mode_init(key, {"n_var": 2}, (np.zeros(2), np.ones(2)))
    with pytest.raises(ValueError, match="pop_size"):
        MODEConfig(n_var=2, n_obj=2, pop_size=3)
    with pytest.raises(ValueError, match="selection"):
        MODEConfig(n_var=2, n_obj=2, selection="nsga2")
    with pytest.raises(ValueError, match="hv_ref"):
        MODEConfig(n_var=2, n_obj=2, hv_ref=(1.0,))
    with pytest.raises(ValueError, match="CR"):
        MODEConfig(n_var=2, n_obj=2, CR=1.5)
    state = mode_init(key, cfg, (np.zeros(2), np.ones(2)))
    with pytest.raises(ValueError, match="F must have shape"):
        mode_tell(state.x, jnp.zeros((8, 3)), jnp.zeros((8, 0)), state)
    ev = problems.zdt1(2).evaluate
    with pytest.raises(ValueError, match="exact_hv"):
        mode_run(key, cfg, (np.zeros(2), np.ones(2)), ev, 2, exact_hv=True)
    with pytest.raises(ValueError, match="n_gen"):
        mode_run_scan(key, cfg, (np.zeros(2), np.ones(2)), ev, -1)
    with pytest.raises(TypeError, match="evaluate"):
        mode_run(key, cfg, (np.zeros(2), np.ones(2)), "zdt1", 2)
