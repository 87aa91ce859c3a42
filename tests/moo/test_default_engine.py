"""The default engine (``MODEConfig.default``) on several problem classes, and its invariances.

Thresholds are set below what two seeds measured (comment on each line) and well above what
a broken engine gives: for instance spMODE's settings reach 0.79 on ZDT1 (pop 80, 100
generations) and collapse to 0.13 on ZDT4; pymoo's NSGA-II reaches 0.866 on ZDT4 and 0.136
on DTLZ1 at these budgets (``benchmarks/suite.py``). Optima: ZDT1/ZDT4 0.87667 at (1.1, 1.1);
DTLZ1 (3 obj) 0.55³ − 1/48 = 0.14554 at 0.55; DTLZ2 (5 obj) 1.44602 at 1.1.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmode import MODEConfig, hypervolume, mode_ask, mode_init, mode_run, mode_run_scan
from jaxmode.moo import problems
from tests.moo.test_mode import _BOUNDS, _HOLEY


def _pop_hv(state, ref):
    F, v = np.asarray(state.F), np.asarray(state.v)
    assert np.all(np.isfinite(F[v == 0]))
    return hypervolume(F[v == 0], ref)


_CASES = [
    # problem, reference, pop, generations, threshold (measured, seeds 0 and 1, 2026-12-23)
    (problems.zdt1(30), (1.1, 1.1), 80, 100, 0.85),  # 0.865, 0.865 (0.843 with 'pbest1')
    (problems.zdt(4), (1.1, 1.1), 100, 200, 0.80),  # 0.871, 0.827 (multimodal)
    (problems.dtlz(1, 3), (0.55,) * 3, 92, 300, 0.135),  # 0.1386, 0.1371 (multimodal)
    (problems.dtlz2(5), (1.1,) * 5, 80, 200, 1.20),  # 1.231, 1.231 (5 objectives)
    (problems.c_dtlz("c2dtlz2", 3), (1.1,) * 3, 92, 150, 0.64),  # 0.660, 0.674 (constrained)
]


@pytest.mark.parametrize("p,ref,pop,n_gen,thr", _CASES, ids=[c[0].name for c in _CASES])
def test_default_engine_reaches_hypervolume(p, ref, pop, n_gen, thr):
    cfg = MODEConfig.default(p.n_var, p.n_obj, p.n_con, pop_size=pop, archive_size=pop)
    # the two seeds one after the other through ONE compiled run: a vmap over the keys gives
    # the same bits (test_mode.py::test_vmap_over_seeds_equals_loop_and_early_stop) but
    # compiles batched loops, 14.1 instead of 9.1 s for ZDT4 on one core
    for key in jax.random.split(jax.random.key(0), 2):
        state, _ = mode_run_scan(key, cfg, p.bounds, p.evaluate, n_gen)
        assert _pop_hv(state, ref) >= thr
        # the archive beside the population holds feasible, finite points only
        a = state.archive
        assert np.all(np.isfinite(np.asarray(a.F)[np.asarray(a.valid)]))


# BNH with holes (NaN objectives, an infinite constraint), as in the spMODE tests
_CFG = MODEConfig.default(2, 2, 2, pop_size=12, archive_size=10, alpha=10)


def _same(a, b):
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_same_seed_same_bits_scan_host_loop_and_vmap():
    key = jax.random.key(5)
    r1 = mode_run(key, _CFG, _BOUNDS, _HOLEY, 12)
    r2 = mode_run(key, _CFG, _BOUNDS, _HOLEY, 12)
    _same(r1.state, r2.state)
    state, metrics = mode_run_scan(key, _CFG, _BOUNDS, _HOLEY, 12)
    _same(state, r1.state)
    keys = jnp.stack([key, jax.random.key(6)])
    batched = jax.vmap(lambda k: mode_run_scan(k, _CFG, _BOUNDS, _HOLEY, 12)[0])(keys)
    _same(jax.tree_util.tree_map(lambda t: t[0], batched), state)
    # NaN objectives and infinite constraints are data: infeasible, never NaN in the state
    assert not np.any(np.isnan(np.asarray(state.F))) and not np.any(np.isnan(state.G))
    assert np.all(np.asarray(state.v)[np.any(~np.isfinite(np.asarray(state.F)), 1)] == np.inf)
    # jDE: every member's F in [0.1, 1] and CR in [0, 1]
    assert np.all((state.Fi >= 0.1) & (state.Fi <= 1.0))
    assert np.all((state.CRi >= 0.0) & (state.CRi <= 1.0))


def test_ask_carries_trial_parameters_and_stays_in_bounds():
    state = mode_run(jax.random.key(1), _CFG, _BOUNDS, _HOLEY, 5).state
    x, st = mode_ask(jax.random.key(9), state)
    lo, hi = _BOUNDS
    assert np.all(np.asarray(x) >= lo) and np.all(np.asarray(x) <= hi)
    # about τ = 10 % of the trials draw a new F (and CR); the others keep their parent's
    same = np.asarray(st.tFi) == np.asarray(state.Fi)
    assert 0 < same.sum() <= 12
    first = mode_init(jax.random.key(0), _CFG, _BOUNDS)
    x0, _ = mode_ask(jax.random.key(1), first)
    np.testing.assert_array_equal(np.asarray(x0), np.asarray(first.x))


def test_presets():
    d = MODEConfig.engine("default", 12, 5, 2)
    assert (d.selection, d.adapt, d.variation, d.pm_eta) == ("survival", "jde", "mix", 20.0)
    assert d.p_archive == 0.5
    assert (d.niching, d.sde_k) == ("sde", 3)
    # the archive holds one population unless given (the suite's setting)
    assert d.archive_size == d.pop_size == 80
    assert MODEConfig.default(12, 5, pop_size=40).archive_size == 40
    assert MODEConfig.default(12, 5, pop_size=40, archive_size=200).archive_size == 200
    sp = MODEConfig.engine("spmode", 12, 5, 2)
    assert sp == MODEConfig.paper()
    with pytest.raises(ValueError, match="engine"):
        MODEConfig.engine("nsga2", 2, 2)
    with pytest.raises(ValueError, match="variation"):
        MODEConfig(n_var=2, n_obj=2, variation="best2")
    with pytest.raises(ValueError, match="adapt"):
        MODEConfig(n_var=2, n_obj=2, adapt="shade")
    with pytest.raises(ValueError, match="sde_k"):
        MODEConfig(n_var=2, n_obj=2, pop_size=8, sde_k=9)
    with pytest.raises(ValueError, match="sde_k"):
        MODEConfig(n_var=2, n_obj=2, sde_k=0)


def test_mix_trial_is_the_pbest1_or_rand1_trial_of_its_strategy():
    """Under ``variation='mix'`` each trial is, bit for bit, the trial the pure strategy it
    carries would make from the same draws; the strategy is inherited or redrawn (τ = 0.1).
    That it survives with its member is the next test's."""
    import dataclasses

    state = mode_run(jax.random.key(2), _CFG, _BOUNDS, _HOLEY, 6).state
    assert state.config.variation == "mix"
    from jaxmode.moo import _mode

    key = jax.random.key(11)
    x, st = mode_ask(key, state)
    s = np.asarray(st.tSi)
    assert 0 < s.sum() < s.size  # both strategies present
    # one set of draws through the trial kernel of each configuration
    n, nv = _CFG.pop_size, _CFG.n_var
    u = np.asarray(jax.random.uniform(jax.random.key(4), (n, 6 + nv + 2)))
    to_int = lambda c, m: np.minimum(np.floor(u[:, c] * m), m - 1).astype(np.int32)  # noqa: E731
    d = _mode._DEDraws(
        *(to_int(0, n - 1), to_int(1, n - 2), to_int(2, n - 3), u[:, 3], u[:, 4]),
        *(to_int(5, nv), u[:, 6 : 6 + nv], 0.2 + 0.7 * u[:, -2], u[:, -1]),
        pbest=st.tSi,
    )

    def trials(name):
        cfg_state = dataclasses.replace(st, config=dataclasses.replace(_CFG, variation=name))
        return np.asarray(jax.vmap(_mode._de_trial, (0, 0, None))(jnp.arange(n), d, cfg_state))

    t_mix = trials("mix")
    np.testing.assert_array_equal(t_mix[s], trials("pbest1")[s])
    np.testing.assert_array_equal(t_mix[~s], trials("rand1")[~s])
    assert not np.array_equal(trials("pbest1")[~s], t_mix[~s])  # the strategies differ
    # and ask wires it so: its trials are the kernel's from ask's own draws (one uniform
    # matrix: the DE draws, jDE's four columns, polynomial mutation's 2 n_var, then the
    # strategy's two), with each trial's strategy redrawn where its column is below τ
    w = 6 + nv + 4 + 2 * nv + 2
    u = jax.random.uniform(key, (n, w))
    d_ask = d._replace(
        u1=jnp.minimum(jnp.floor(u[:, 0] * (n - 1)), n - 2).astype(jnp.int32),
        u2=jnp.minimum(jnp.floor(u[:, 1] * (n - 2)), n - 3).astype(jnp.int32),
        u3=jnp.minimum(jnp.floor(u[:, 2] * (n - 3)), n - 4).astype(jnp.int32),
        slot_u=u[:, 3],
        arch_u=u[:, 4],
        j_rand=jnp.minimum(jnp.floor(u[:, 5] * nv), nv - 1).astype(jnp.int32),
        cross_u=u[:, 6 : 6 + nv],
        F=st.tFi,
        CR=st.tCRi,
        pbest=st.tSi,
    )
    t = jax.vmap(_mode._de_trial, (0, 0, None))(jnp.arange(n), d_ask, st)
    c = 10 + nv
    lo, hi = st.lower, st.upper
    t = _mode._polynomial_mutation(t, u[:, c : c + nv], u[:, c + nv : c + 2 * nv], lo, hi, 20.0)
    # (to rounding: ask is one fused program, this is op by op)
    np.testing.assert_allclose(np.asarray(x), np.asarray(t), rtol=1e-14, atol=0)
    redrawn = np.where(np.asarray(u[:, -2]) < 0.1, np.asarray(u[:, -1]) < 0.5, state.Si)
    np.testing.assert_array_equal(s, redrawn)
    # a trial keeps its parent's strategy unless it redrew it (then it may still match)
    kept = s == np.asarray(state.Si)
    assert kept.sum() >= 6
    # over many asks about τ = 10 % redraw, so about 5 % change strategy
    keys = jax.random.split(jax.random.key(3), 200)
    changed = np.mean([np.mean(np.asarray(mode_ask(k, state)[1].tSi) != state.Si) for k in keys])
    assert 0.02 < changed < 0.09, changed
    # that survivors carry their own strategy: the test below


@pytest.mark.parametrize("selection", ["survival", "spmode", "gde3"])
def test_every_selection_gives_survivors_their_own_parameters(selection):
    """F, CR and the strategy travel with their member under the default's survival,
    spMODE's one-to-one replacement and GDE3's pool cut: a trial that enters the population
    brings its own."""
    import dataclasses

    from jaxmode import mode_tell

    cfg = dataclasses.replace(_CFG, selection=selection)
    state = mode_run(jax.random.key(4), cfg, _BOUNDS, _HOLEY, 5).state
    x, st = mode_ask(jax.random.key(12), state)
    n = cfg.pop_size
    # recognizable values: parents' F in [0.1, 1], the trials' 10 + k
    st = dataclasses.replace(st, tFi=10.0 + jnp.arange(n), tSi=~state.Si)
    new = mode_tell(x, *_HOLEY(x), st)
    pool_x = np.concatenate([np.asarray(state.x), np.asarray(x)])
    pool_F = np.concatenate([np.asarray(state.Fi), 10.0 + np.arange(n)])
    pool_S = np.concatenate([np.asarray(state.Si), ~np.asarray(state.Si)])
    n_trials = 0
    for xi, fi, si in zip(np.asarray(new.x), np.asarray(new.Fi), np.asarray(new.Si), strict=True):
        rows = np.flatnonzero(np.all(pool_x == xi, axis=1))
        assert rows.size == 1 and pool_F[rows[0]] == fi and pool_S[rows[0]] == si
        n_trials += rows[0] >= n
    assert 0 < n_trials < n
