"""The targets' searches inside a design's budget (jaxmode/pipeline/_targets.py), host numpy:
the achievement value against Pareto dominance, which rows the ES takes, and the champions'
update. The design loop's side is in test_pipeline.py."""

import numpy as np
import pytest

import jaxmode as jm
from jaxmode.pipeline import _targets as T


def test_achievement_is_nonpositive_exactly_where_the_row_weakly_dominates():
    rng = np.random.default_rng(0)
    targets = rng.uniform(0.5, 2.0, (3, 5))
    delta = np.full(5, 1e-3)
    # rows around the targets, some equal in one or all objectives
    F = targets[rng.integers(0, 3, 2000)] * rng.choice([0.9, 1.0, 1.1], (2000, 5))
    A = T.achievement(F, targets, delta)
    assert A.shape == (2000, 3)
    dominates = np.all(F[:, None, :] <= targets[None], axis=-1)
    np.testing.assert_array_equal(A <= 0, dominates)
    assert dominates.any() and not dominates.all()
    # equal rows: exactly 0
    np.testing.assert_array_equal(T.achievement(targets, targets, delta).diagonal(), 0.0)


def _search(a, z=None, sigma=0.2, runs=1, n=3, reached=None):
    a = np.asarray(a, float).reshape(runs, -1)
    n_t = a.shape[1]
    ts = T.init_search(runs, np.zeros((n_t, 2)), n, sigma)
    z = np.zeros((runs, n_t, n)) if z is None else np.asarray(z, float)
    if reached is not None:
        ts = ts._replace(reached=np.asarray(reached, np.int64).reshape(runs, -1))
    return ts._replace(a=a, z=z)


def test_propose_takes_the_last_rows_for_the_active_targets_in_turn():
    lo, hi = np.full(3, -10.0), np.full(3, 10.0)
    trials = np.arange(8 * 3, dtype=float).reshape(1, 8, 3) / 100
    # target 0 active, target 1 reached, target 2 without a champion, target 3 active
    z = np.zeros((1, 4, 3))
    z[0, 0], z[0, 3] = -5.0, 5.0
    ts = _search([0.3, -0.1, np.inf, 0.2], z=z, reached=[-1, 2, -1, -1])
    out, owner = T.propose(ts, trials, lo, hi, 5, seed=1, generation=4)
    assert owner[0, :3].tolist() == [-1, -1, -1]
    # rows 7, 6, 5, 4, 3 go to the active targets 0 and 3 in turn (generation 4: from 0)
    assert owner[0, 3:].tolist() == [0, 3, 0, 3, 0]
    np.testing.assert_array_equal(out[0, :3], trials[0, :3])  # the engine's rows stay
    assert np.all(out >= lo) and np.all(out <= hi)
    # each draw lies around its own target's champion (σ 0.2; champions 10 apart)
    for t in (0, 3):
        assert np.all(np.abs(out[0, owner[0] == t] - z[0, t]) < 5 * 0.2)
    assert not np.shares_memory(out, trials)
    # mirrored pairs: each target's second draw is its first reflected through the champion
    np.testing.assert_allclose(out[0, 5] - z[0, 0], -(out[0, 7] - z[0, 0]), rtol=0, atol=1e-15)
    np.testing.assert_allclose(out[0, 4] - z[0, 3], -(out[0, 6] - z[0, 3]), rtol=0, atol=1e-15)
    assert not np.allclose(out[0, 3] - z[0, 0], out[0, 7] - z[0, 0])  # a fresh third draw
    # the same seed and generation draw the same; another generation draws others
    again, _ = T.propose(ts, trials, lo, hi, 5, seed=1, generation=4)
    np.testing.assert_array_equal(again, out)
    other, _ = T.propose(ts, trials, lo, hi, 5, seed=1, generation=5)
    assert not np.array_equal(other[0, 3:], out[0, 3:])


def test_more_targets_than_rows_each_get_rows():
    ts = _search([0.3, 0.2, 0.1])
    got = set()
    for g in range(3):
        _, owner = T.propose(ts, np.zeros((1, 6, 3)), np.zeros(3), np.ones(3), 2, 0, g)
        got |= set(owner[owner >= 0].tolist())
    assert got == {0, 1, 2}


def test_propose_leaves_the_trials_alone_without_an_active_target():
    trials = np.ones((2, 6, 3))
    # no champion yet; every target reached
    for a, reached in (([np.inf, np.inf], None), ([-0.5, 0.0], [3, 0])):
        ts = _search(np.tile(a, 2), runs=2, reached=None if reached is None else reached * 2)
        out, owner = T.propose(ts, trials, np.zeros(3), np.full(3, 2.0), 4, seed=0, generation=1)
        np.testing.assert_array_equal(out, trials)
        assert np.all(owner == -1)


def test_update_keeps_the_best_feasible_row_and_adapts_the_step():
    targets = np.array([[1.0, 1.0]])
    delta = np.full(2, 1e-3)
    ts = _search([0.5], z=np.zeros((1, 1, 3)), sigma=0.1)
    trials = np.arange(4 * 3, dtype=float).reshape(1, 4, 3)
    F = np.array([[[0.9, 0.9], [1.2, 1.1], [2.0, 2.0], [np.nan, 0.1]]])
    G = np.array([[[1.0], [0.0], [-1.0], [0.0]]])  # row 0 the best, but infeasible
    owner = np.array([[-1, 0, 0, -1]])
    new = T.update(ts, trials, owner, F, G, targets, delta, sigma0=0.1, generation=3)
    a1 = T.achievement(F[0, 1:2], targets, delta)[0, 0]
    assert new.a[0, 0] == a1 < 0.5  # row 1: feasible, finite, the least achievement
    np.testing.assert_array_equal(new.z[0, 0], trials[0, 1])
    assert new.sigma[0, 0] == pytest.approx(0.1 * T.SIGMA_GROW)  # its own draw improved
    assert new.reached[0, 0] == -1 and new.spent[0, 0] == 2
    assert ts.a[0, 0] == 0.5 and ts.spent[0, 0] == 0  # the input is not modified

    # an engine row reaches the target: the ES's draws did not improve, so σ shrinks
    F2 = np.array([[[0.95, 1.0], [3.0, 3.0], [3.0, 3.0], [3.0, 3.0]]])
    G2 = np.zeros((1, 4, 1))
    new2 = T.update(new, trials, owner, F2, G2, targets, delta, sigma0=0.1, generation=4)
    assert new2.a[0, 0] <= 0 and new2.reached[0, 0] == 4
    np.testing.assert_array_equal(new2.z[0, 0], trials[0, 0])
    assert new2.sigma[0, 0] == pytest.approx(new.sigma[0, 0] * T.SIGMA_SHRINK)
    assert new2.spent[0, 0] == 4
    # an ES draw better than the champion, an engine row better still: no success
    F3 = np.array([[[0.5, 0.5], [0.9, 0.9], [3.0, 3.0], [3.0, 3.0]]])
    new2b = T.update(new, trials, owner, F3, G2, targets, delta, sigma0=0.1, generation=4)
    assert T.achievement(F3[0, 1:2], targets, delta)[0, 0] < new.a[0, 0]
    np.testing.assert_array_equal(new2b.z[0, 0], trials[0, 0])
    assert new2b.sigma[0, 0] == pytest.approx(new.sigma[0, 0] * T.SIGMA_SHRINK)
    # once reached, the generation is kept
    new3 = T.update(new2, trials, owner, F2 * 0.5, G2, targets, delta, sigma0=0.1, generation=9)
    assert new3.reached[0, 0] == 4


def test_a_nan_achievement_never_wins():
    # an objective below -δ makes the log NaN (not for the built-in objectives, ≥ 0)
    targets = np.array([[1.0, 1.0]])
    ts = _search([0.5])
    F = np.array([[[-1.0, 0.5], [0.9, 1.2]]])
    new = T.update(
        ts, np.arange(6.0).reshape(1, 2, 3), np.array([[-1, -1]]), F, np.zeros((1, 2, 1)),
        targets, np.full(2, 1e-3), sigma0=0.2, generation=1,
    )  # fmt: skip
    assert np.isfinite(new.a[0, 0]) and new.a[0, 0] < 0.5
    np.testing.assert_array_equal(new.z[0, 0], [3.0, 4.0, 5.0])


def test_a_stalled_step_starts_again():
    targets = np.array([[1.0, 1.0]])
    ts = _search([0.5], sigma=T.SIGMA_MIN * 1.01)
    F = np.full((1, 2, 2), 5.0)  # no improvement
    new = T.update(
        ts, np.zeros((1, 2, 3)), np.array([[0, 0]]), F, np.zeros((1, 2, 1)), targets,
        np.full(2, 1e-3), sigma0=0.3, generation=1,
    )  # fmt: skip
    assert new.sigma[0, 0] == 0.3


def test_a_paper_target_outside_the_configured_box_is_still_evaluated():
    """``targets = ["K2"]`` on a UUV design whose ``[weights]`` box excludes K2 (its second
    parameter is 448.6, the box here ends at 400): ``Problem.evaluate`` refuses such a θ by
    default, and the target's evaluation asks for it explicitly. The problem stands in for
    the UUV's with the real bounds check and objectives read off θ (no compile)."""
    from types import SimpleNamespace

    from jaxmode.pipeline._config import config_from_dict
    from jaxmode.pipeline._problem import Problem

    class Boxed:
        n_obj, hv_ref = 5, None
        bounds = (np.zeros(12), np.full(12, 400.0))
        sim = SimpleNamespace(horizon=20.0, r_amplitude=0.2)

        def evaluate(self, theta, *, check_bounds=True):
            if check_bounds:
                Problem._check_bounds(self, theta)
            return SimpleNamespace(F=np.asarray(theta)[:, :5] / 100.0)

    K2 = np.asarray(jm.uuv.paper_candidates())[1:2]
    with pytest.raises(ValueError, match=r"outside parameter 1's bounds \[0, 400\]"):
        Boxed().evaluate(K2)
    cfg = config_from_dict({"mode": {"targets": ["K2"]}})
    values, labels = T.resolve_targets(cfg, Boxed())
    assert labels == ("K2",)
    np.testing.assert_array_equal(values[0], K2[0, :5] / 100.0)
