"""Gradient refinement: surrogate gradients against central finite differences, the merge's
guarantees (HV never decreases; no infeasible, dominated or NaN point enters) and the CLI.

One small UUV problem (8 perturbed plants instead of 64: the same kernels, a quarter of the
work) serves every test, so the surrogate Jacobian compiles once.
"""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from jaxmode import RefineResult, refine
from jaxmode.cli import app
from jaxmode.pipeline._config import config_from_dict
from jaxmode.pipeline._design import hv_reference
from jaxmode.pipeline._problem import Problem
from jaxmode.pipeline._refine import feasible_mask
from jaxmode.pipeline._surrogates import chunked, make_value_and_jacobian
from jaxmode.plants import uuv

#: Feasible UUV candidates: paper K2 and K4 (Table III) and a point near K4 (two of its
#: parameters beyond the upper bound 500: evaluated with check_bounds=False).
K = uuv.paper_candidates()
CANDIDATES = np.stack([K[1], K[3], K[3] * np.linspace(0.9, 1.1, 12)])


@pytest.fixture(scope="module")
def prob():
    cfg = config_from_dict({"uncertainty": {"n_plants": 8}})
    return Problem.from_config(cfg)


@pytest.fixture(scope="module")
def jac(prob):
    return chunked(make_value_and_jacobian(prob), CANDIDATES, prob.data, 8)


def test_surrogates_track_the_true_objectives(prob, jac):
    ev = prob.evaluate(CANDIDATES, check_bounds=False)
    F = np.asarray(ev.F)
    assert jac.ok.all()
    # settling times within 0.3 s (the soft exit time is T* − 1/λ, λ = 10/s), e_ss exact up to
    # the smooth max over 8 plants (≤ 8^(1/128) − 1 = 1.6 %), overshoot within 1 % point
    np.testing.assert_allclose(jac.S[:, 0], F[:, 0], atol=0.3)
    np.testing.assert_allclose(jac.S[:, 2], F[:, 2], rtol=0.017)
    np.testing.assert_allclose(jac.S[:, 1], F[:, 1], atol=1.0)
    # thruster peak: a generalized mean, a lower bound within N^(-1/64) (~13 %)
    assert np.all(jac.S[:, 4] <= F[:, 4] * 1.001) and np.all(jac.S[:, 4] >= 0.8 * F[:, 4])
    # constraints: z1 = log(γmax/γmin) exactly, z2 > 0 ⇔ feasible (these are)
    np.testing.assert_allclose(jac.z[:, 0], np.log(3.0 / np.asarray(ev.gamma_min)), rtol=1e-12)
    assert np.all((jac.z[:, 1] > 0) == (np.asarray(ev.G)[:, 1] < 0))


def test_gradients_match_central_differences(prob, jac):
    """Forward-mode Jacobians (through Riccati, ZOH and simulation) vs central differences.

    The differences are taken of the Jacobian program's own values (its auxiliary output: the
    primal of the same forward pass, what refinement descends on): 6 calls of 0.3 s instead of
    compiling a values-only program (30 s on one core)."""
    for c, th in enumerate(CANDIDATES[:2]):
        # fourth-order central differences (f(-2h), f(-h), f(h), f(2h)): truncation error
        # O(h^4), so the reference itself is good to ~1e-8 at h = 1e-4 relative
        h = 1e-4 * np.maximum(np.abs(th), 1.0)
        E = np.diag(h)
        rows = np.concatenate([th + 2 * E, th + E, th - E, th - 2 * E])
        s = chunked(make_value_and_jacobian(prob), rows, prob.data, 8)
        v = np.concatenate([s.S, s.z], axis=1).reshape(4, 12, -1)
        fd = ((-v[0] + 8 * v[1] - 8 * v[2] + v[3]) / (12 * h[:, None])).T  # [7, 12]
        ad = np.concatenate([jac.dS[c], jac.dz[c]])
        # relative agreement of each output's gradient (θ-scaled: the parameters differ by
        # decades), and entrywise where the entries matter
        scale = np.abs(th)[None, :]
        rel = np.linalg.norm((ad - fd) * scale, axis=1) / np.linalg.norm(fd * scale, axis=1)
        assert np.all(rel <= 1e-4), (c, rel)


def test_refine_never_lowers_hv_nor_admits_bad_points(prob):
    res = refine(prob, CANDIDATES, n_starts=2, weightings=np.eye(5)[[0, 4]], steps=3)
    assert isinstance(res, RefineResult)
    assert res.hv_after >= res.hv_before > 0
    assert res.surrogate_evaluations == 4 * 4
    # every front point is feasible and finite; no refined point that is infeasible entered
    assert np.all(feasible_mask(res.front_F, res.front_G))
    assert not np.any(res.entered & ~res.candidates_feasible)
    assert np.all(np.isfinite(res.front_F)) and np.all(np.isfinite(res.front_x))
    # the merged front is mutually non-dominated
    F = res.front_F
    dom = np.all(F[:, None] <= F[None], -1) & np.any(F[:, None] < F[None], -1)
    assert not dom.any()
    # an original point dominated by an entered refined point has left the front
    gone = res.dominates[res.entered].any(axis=0)
    for x in res.original_x[gone]:
        assert not np.any(np.all(res.front_x == x, axis=1))


def test_refine_rejects_bad_input(prob):
    with pytest.raises(ValueError, match="theta0 must be"):
        refine(prob, np.zeros((3, 5)))
    with pytest.raises(ValueError, match="no point of theta0 is feasible"):
        # the front's own constraint values say infeasible (K1 breaks the ν-gap constraint
        # with 64 plants; with this module's 8 it may not, so G0 is given)
        refine(prob, K[:1], F0=np.ones((1, 5)), G0=np.array([[-0.5, 0.1]]))
    with pytest.raises(ValueError, match="scalarization"):
        refine(prob, CANDIDATES, scalarization="max")


def test_refine_toward_a_target(prob):
    """A target anchors the Chebyshev scalarization and picks the starts nearest to it."""
    F = np.asarray(prob.evaluate(CANDIDATES, check_bounds=False).F)
    w = np.full((1, 5), 0.2)
    # a target more than twice as bad as K4 in every objective (plus 5 % of the reference
    # point: K4's overshoot is 0): the scalarization starts below zero (every log ratio below
    # −log 2, plus the small barriers); half as good: above
    easy_target = 2.0 * F[1] + 0.05 * hv_reference(prob)
    easy = refine(prob, CANDIDATES, n_starts=1, weightings=w, steps=1, target=easy_target)
    hard = refine(prob, CANDIDATES, n_starts=1, weightings=w, steps=1, target=0.5 * F[1])
    assert easy.history[0, 0] < -0.5 and hard.history[0, 0] > 0.5
    # reached: feasible re-evaluated iterates at least as good as the target everywhere
    want = easy.candidates_feasible & np.all(easy.candidates_F <= easy_target, axis=1)
    np.testing.assert_array_equal(easy.reached_target, want)
    assert not hard.reached_target.any()  # one 5 % step cannot halve every objective
    # the starts are the members nearest to the target: K2 (row 0) or K4 (row 1)
    for row in (0, 1):
        near = refine(prob, CANDIDATES, n_starts=1, weightings=w, steps=1, target=F[row] * 1.001)
        np.testing.assert_array_equal(near.start_x[0], CANDIDATES[row])
    with pytest.raises(ValueError, match="target must be 5 finite"):
        refine(prob, CANDIDATES, target=[1.0, 2.0])
    with pytest.raises(ValueError, match="target must be 5 finite"):
        refine(prob, CANDIDATES, target=[1.0, np.nan, 1, 1, 1])
    with pytest.raises(ValueError, match="needs scalarization='chebyshev'"):
        refine(prob, CANDIDATES, target=F[1], scalarization="sum")


def test_search_toward_a_target(prob):
    """The derivative-free phase: true evaluations only, moves toward the target."""
    ev = prob.evaluate(CANDIDATES, check_bounds=False)
    F, G = np.asarray(ev.F), np.asarray(ev.G)
    ref = hv_reference(prob)
    delta = 1e-3 * ref

    def achievement(X):
        return np.max(np.log((X + delta) / (target + delta)), axis=-1)

    target = 0.9 * F[0]  # 10 % better than K2 everywhere: not reached by any start
    res = refine(
        prob,
        CANDIDATES,
        F0=F,
        G0=G,
        n_starts=2,
        steps=0,
        target=target,
        search_rounds=3,
        search_offspring=4,
    )
    assert res.surrogate_evaluations == 0 and res.history.shape == (0, 2 * 6)
    assert res.true_evaluations == 2 * 4 * 3 and len(res.candidates_x) == 24
    assert np.all(res.candidates_member == -1)
    assert res.hv_after >= res.hv_before and not np.any(res.entered & ~res.candidates_feasible)
    # the best offspring is nearer to the target than the nearest start
    a = np.where(res.candidates_feasible, achievement(res.candidates_F), np.inf)
    assert a.min() < achievement(F).min()
    assert (res.target_reached_round is None) == (not res.reached_target.any())
    # a target a start already beats is reached at round 0
    easy = refine(
        prob,
        CANDIDATES,
        F0=F,
        G0=G,
        n_starts=1,
        steps=0,
        target=2.0 * F[1] + 0.05 * ref,
        search_rounds=1,
        search_offspring=2,
    )
    assert easy.target_reached_round == 0 and easy.target_reached_seconds >= 0
    with pytest.raises(ValueError, match="needs a target"):
        refine(prob, CANDIDATES, search_rounds=2)
    with pytest.raises(ValueError, match="nothing to do"):
        refine(prob, CANDIDATES, steps=0, target=F[0])


def _results_json(tmp_path, prob_cfg_dict, theta):
    d = tmp_path / "design"
    d.mkdir()
    (d / "results.json").write_text(
        json.dumps({"settings": prob_cfg_dict, "front": {"theta": np.asarray(theta).tolist()}})
    )
    return d


def test_cli_refine(tmp_path, prob, monkeypatch):
    # a design of 1 × 8: the CLI then evaluates in chunks of 8, the size this module's problem
    # has compiled (a design's 6 × 80 would make it compile the chunk of 16 for the search)
    cfg = config_from_dict({"uncertainty": {"n_plants": 8}, "mode": {"runs": 1, "pop_size": 8}})
    # reuse the compiled problem of this module (the CLI would otherwise rebuild it)
    monkeypatch.setattr(Problem, "from_config", staticmethod(lambda c=None, omega=None: prob))
    # and the suite's cache as it is: the CLI would turn the stage store on, and this problem's
    # stages would be exported and compiled again from their serialized form (about 25 s);
    # the CLI's cache switch is test_cache.py's
    monkeypatch.setenv("JAXMODE_NO_CACHE", "1")
    # a design's front lies inside its bounds (the CLI refuses one that does not): the third
    # row's 1.1 × K4 reaches 524 in one weight, above the upper bound 500
    d = _results_json(tmp_path, cfg.to_dict(), np.minimum(CANDIDATES, 500.0))
    runner = CliRunner()
    out = runner.invoke(
        app,
        ["refine", str(d), "--starts", "1", "--steps", "2", "--quiet", "--weightings", "1,1,1,1,1"],
    )
    assert out.exit_code == 0, out.output
    assert "hypervolume" in out.output and "extra cost" in out.output
    for name in ("refine.json", "refine.md", "refine.png"):
        assert (d / name).is_file()
    data = json.loads((d / "refine.json").read_text())
    assert data["hv_after"] >= data["hv_before"]
    assert data["surrogate_evaluations"] == 3
    assert "target" not in data

    # aimed at a paper candidate: its objectives are the target, the report says the outcome
    out = runner.invoke(
        app,
        [
            "refine",
            str(d),
            "--starts",
            "1",
            "--steps",
            "0",
            "--search-rounds",
            "2",
            "--search-offspring",
            "8",  # a batch of 8: the size this module compiled (a new size would compile)
            "--quiet",
            "--target",
            "K4",
        ],
    )
    assert out.exit_code == 0, out.output
    assert "target K4" in out.output and "already met by a member of the front" in out.output
    data = json.loads((d / "refine.json").read_text())
    assert data["target_reached_round"] == 0  # K4 is in the front: a parent already meets it
    assert data["surrogate_evaluations"] == 0 and data["true_evaluations"] >= 16
    np.testing.assert_allclose(data["target"], np.asarray(prob.evaluate(K[3:4]).F)[0])
    assert "target" in (d / "refine.md").read_text()
    for bad, message in (("1,2,3", "expected 5 finite numbers"), ("K9", "expected 5")):
        out = runner.invoke(app, ["refine", str(d), "--target", bad])
        assert out.exit_code == 2 and message in out.output, out.output

    help_ = runner.invoke(app, ["refine", "--help"])
    assert help_.exit_code == 0 and "--starts" in help_.output


def test_cli_refine_bad_input(tmp_path):
    runner = CliRunner()
    out = runner.invoke(app, ["refine", str(tmp_path / "missing")])
    assert out.exit_code == 2 and "is not a folder" in out.output
    out = runner.invoke(app, ["refine", str(tmp_path)])
    assert out.exit_code == 2 and "results.json does not exist" in out.output
    (tmp_path / "results.json").write_text("{not json")
    out = runner.invoke(app, ["refine", str(tmp_path)])
    assert out.exit_code == 2 and "not valid JSON" in out.output
    (tmp_path / "results.json").write_text(json.dumps({"front": {}}))
    out = runner.invoke(app, ["refine", str(tmp_path)])
    assert out.exit_code == 2 and "lacks the design keys" in out.output
    cfg = config_from_dict({})
    (tmp_path / "results.json").write_text(
        json.dumps({"settings": cfg.to_dict(), "front": {"theta": [[1.0, 2.0]]}})
    )
    out = runner.invoke(app, ["refine", str(tmp_path)])
    assert out.exit_code == 2 and "front.theta must be" in out.output
    assert "Traceback" not in out.output
    # a review's bad inputs (2026-12-24): a traceback, or exit 0 on a bad value, before
    ok_theta = [[1.0] * 12, [2.0] * 12]
    for settings in ([], "x"):
        (tmp_path / "results.json").write_text(
            json.dumps({"settings": settings, "front": {"theta": ok_theta}})
        )
        out = runner.invoke(app, ["refine", str(tmp_path)])
        assert out.exit_code == 2 and "'settings' must be the design's settings" in out.output
    (tmp_path / "results.json").write_text(
        json.dumps({"settings": cfg.to_dict(), "front": {"theta": [[1e6] * 12, [2.0] * 12]}})
    )
    out = runner.invoke(app, ["refine", str(tmp_path)])
    assert out.exit_code == 2 and "front.theta row 0 lies outside" in out.output
    (tmp_path / "results.json").write_text(
        json.dumps({"settings": cfg.to_dict(), "front": {"theta": [[2.0] * 12, [None] * 12]}})
    )
    out = runner.invoke(app, ["refine", str(tmp_path)])
    assert out.exit_code == 2 and "front.theta row 1 holds non-finite values" in out.output
    for args, message in (
        (["--weightings", "nan,1,1,1,1"], "--weightings: every weight must be a finite"),
        (["--lr", "inf"], "--lr: the step size must be a finite number > 0"),
        (["--weightings", "0,0,0,0,0"], "--weightings: each row needs a positive sum"),
        (["--starts", "-1"], "--starts must be ≥ 0"),
    ):
        out = runner.invoke(app, ["refine", str(tmp_path), *args])
        assert out.exit_code == 2 and message in out.output, out.output
    (tmp_path / "refine.json").mkdir()
    out = runner.invoke(app, ["refine", str(tmp_path)])
    assert out.exit_code == 2 and "refine.json is a folder" in out.output


def test_nugap_surrogate_takes_the_limits_beyond_the_grid():
    """The refinement's ν-gap surrogate, like the stage, also takes κ at ω = 1e-9 and 1e12
    rad/s: on a slow plant (pole at 0.01 rad/s) over a grid from 0.1 rad/s its value is the
    stage's (the supremum at ω = 0: 0.287 where the grid alone reads 0.030), and its gradient
    there is that point's, checked against central differences."""
    import jax
    import jax.numpy as jnp

    from jaxmode.pipeline._problem import nugap_stage
    from jaxmode.pipeline._surrogates import _nugap_worst
    from tests.conftest import SLOW_THETA, slow_plant_problem

    prob = slow_plant_problem()
    th = jnp.asarray(SLOW_THETA)
    sur = jax.jit(jax.vmap(lambda t: _nugap_worst(t, prob, prob.data)))
    stage = jax.jit(jax.vmap(lambda t: nugap_stage(t, prob.data, prob.weights)[0]))
    np.testing.assert_allclose(np.asarray(sur(th)), np.asarray(stage(th)), rtol=1e-12)
    assert float(sur(th)[0]) > 0.28
    grad = np.asarray(jax.jit(jax.vmap(jax.grad(lambda t: _nugap_worst(t, prob, prob.data))))(th))
    h = 1e-6
    for k in (0, 1):  # the rows whose supremum is at ω = 0
        fd = [(sur(th.at[k, j].add(h)) - sur(th.at[k, j].add(-h)))[k] / (2 * h) for j in range(4)]
        np.testing.assert_allclose(grad[k], np.asarray(fd), rtol=1e-5, atol=1e-9)


def test_refine_report_with_a_zero_hv_and_a_plants_own_labels(tmp_path):
    # a configured [selection] hv_reference can put every front member beyond it: the HV before
    # is 0 and there is no gain ratio. That was a ZeroDivisionError after the evaluations, with
    # nothing written (2026-12-24). The figure takes the plant's own objective names.
    from jaxmode.pipeline._refine import gain_text, hv_gain_percent, write_refine_report

    rng = np.random.default_rng(0)
    F = rng.uniform(1.0, 2.0, (4, 5))
    x = rng.uniform(0.0, 1.0, (4, 4))
    G = -np.ones((4, 2))
    res = RefineResult(
        front_x=x, front_F=F, front_G=G, front_refined=np.zeros(4, bool),
        original_x=x, original_F=F, original_G=G,
        start_x=x[:1], start_index=np.zeros(1, int), weights=np.full((1, 5), 0.2),
        candidates_x=x[:1], candidates_F=F[:1] + 1, candidates_G=G[:1],
        candidates_member=np.zeros(1, int), candidates_feasible=np.ones(1, bool),
        entered=np.zeros(1, bool), dominates=np.zeros((1, 4), bool),
        hv_before=0.0, hv_after=0.0, hv_ref=np.full(5, 0.5), seconds=1.0, compile_seconds=0.0,
        surrogate_evaluations=0, true_evaluations=1, history=np.zeros((1, 1)),
    )  # fmt: skip
    assert hv_gain_percent(res) is None and "HV before is 0" in gain_text(res)
    labels = ("t_s(phi) [s]", "overshoot(phi) [%]", "|e_ss(phi)|", "max t_s(dphi) [s]", "max |u1|")
    out = write_refine_report(res, tmp_path, labels=labels)
    assert out["hv_gain_percent"] is None
    saved = json.loads((tmp_path / "refine.json").read_text())
    assert saved["hv_gain_percent"] is None
    assert "HV before is 0" in (tmp_path / "refine.md").read_text()
    assert (tmp_path / "refine.png").stat().st_size > 10_000
    # a front with a positive HV still reports its gain
    res = res._replace(hv_before=0.5, hv_after=0.51)
    assert hv_gain_percent(res) == pytest.approx(2.0) and gain_text(res) == "+2.000 %"
    # an entered refined point is listed under the plant's labels, a bare "|" escaped
    res = res._replace(entered=np.ones(1, bool))
    write_refine_report(res, tmp_path, labels=labels)
    md = (tmp_path / "refine.md").read_text()
    assert "| refined point | t_s(phi) [s] | overshoot(phi) [%] | \\|e_ss(phi)\\| |" in md
    assert "max \\|u1\\| | dominates originals | beyond the limits |" in md
    # the design's [selection] limits: an entered point beyond them is named as such
    settings = {"selection": {"limits": [["ts_theta", 1.5], ["overshoot", 30.0]]}}
    saved = write_refine_report(res, tmp_path, settings=settings, labels=labels)
    md = (tmp_path / "refine.md").read_text()
    assert res.candidates_F[0, 0] > 1.5 and res.candidates_F[0, 1] < 30.0
    assert saved["entered"][0]["beyond_limits"] == ["ts_theta"]
    assert "1 of them break the design's objective limits (ts_theta ≤ 1.5, overshoot ≤ 30)" in md
    assert md.rstrip().endswith("| ts_theta |")


def test_copies_of_one_point_enter_the_front_once():
    """Refined candidates with one objective vector count once, and not at all where a kept
    original point has it (a review: three copies counted as three that entered)."""
    from jaxmode.pipeline._refine import _design_limits, _first_of_each_point, _limits_broken

    cF = np.array([[1.0, 2.0], [1.0, 2.0], [0.5, 3.0], [1.0, 2.0], [2.0, 1.0], [0.5, 3.0]])
    entered = np.array([True, True, True, False, True, True])
    kept = np.array([[2.0, 1.0], [9.0, 9.0]])
    got = _first_of_each_point(entered, cF, kept)
    np.testing.assert_array_equal(got, [True, False, True, False, False, False])
    assert _limits_broken(cF[:2], _design_limits(None)) == [[], []]
