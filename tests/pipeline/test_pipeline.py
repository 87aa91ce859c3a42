"""The design pipeline: the problem's batched evaluation, a tiny end-to-end design with its
results schema, kill-and-resume, and the CLI's handling of bad input."""

import json
import re
import threading
from dataclasses import replace

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from typer.testing import CliRunner

import jaxmode as jm
from jaxmode.cli import app
from jaxmode.pipeline._config import config_from_dict, default_config
from jaxmode.pipeline._design import design
from jaxmode.pipeline._problem import Problem
from jaxmode.pipeline._report import validate_and_report, weakly_dominated
from jaxmode.plants import uuv


@pytest.fixture(scope="module")
def problem():
    return Problem.from_config()


#: Rows of one evaluation in this module: the tiny designs' 2 runs × 8. Evaluating the paper's
#: five candidates padded to it compiles the stages once for every test here (a population
#: that fits a compiled chunk size reuses it).
ROWS = 16


@pytest.fixture(scope="module")
def paper_eval(problem):
    K = uuv.paper_candidates()
    ev = problem.evaluate(np.resize(K, (ROWS, K.shape[1])))
    return jax.tree_util.tree_map(lambda a: np.asarray(a)[: len(K)], ev)


def test_paper_candidates_through_the_evaluator(problem, paper_eval):
    ev = paper_eval
    # Table IV's RRNC column (γ_min) and the margins of ../shared/DESIGN.md at 1.1 γ_min
    np.testing.assert_allclose(ev.gamma_min, [2.2674, 2.8948, 2.3021, 1.9136, 2.3915], atol=5e-4)
    np.testing.assert_allclose(ev.margin, [0.403, 0.316, 0.398, 0.477, 0.382], atol=1e-3)
    # the constraints are exactly the documented formulas
    np.testing.assert_allclose(ev.G[:, 0], ev.gamma_min - 3.0)
    np.testing.assert_allclose(ev.G[:, 1], ev.nugap - ev.margin)
    assert np.all(ev.ok) and np.all(ev.reason == 0)
    # ν-gap constraint: K2, K4, K5 robust (DESIGN.md: 0.18, 0.33, 0.28 < b), K1, K3 not
    assert list(ev.G[:, 1] < 0) == [False, True, False, True, True]


def test_evaluation_parts_match_the_kernels(problem, paper_eval):
    th = uuv.paper_candidates()[1]

    # eager calls run the kernels' jitted copies (jaxmode/lti/_eager.py); the single-θ
    # synthesis with the default factor 1.1 and track (2,) is the program test_lsdp runs too,
    # loaded from the persistent cache by whichever module comes second
    assert problem.factor == 1.1 and problem.track == (2,)
    syn = jm.synthesize(problem.data.plant, problem.weights, jnp.asarray(th))
    obj = jm.step_objectives(problem.data.plant, syn.K2dof, problem.sim)
    F = np.asarray(paper_eval.F[1])
    # batched and single evaluation differ by rounding only (a 9e-5 % overshoot to 2e-11)
    np.testing.assert_allclose(
        F[[0, 1, 3, 4]], np.asarray(obj.F)[[0, 1, 3, 4]], rtol=1e-9, atol=1e-9
    )
    # e_ss is the worst steady-state error over the perturbed set, recomputed here in numpy
    Ak, Bk, Ck, Dk = (np.asarray(M) for M in syn.K2dof)
    Bky, Bkr, Dky, Dkr = Bk[:, :3], Bk[:, 3:], Dk[:, :3], Dk[:, 3:]
    C = np.asarray(problem.data.plant.C)
    worst = 0.0
    for A, B in zip(np.asarray(problem.data.pert_A), np.asarray(problem.data.pert_B), strict=True):
        # u = Ck xk + Dky C x + Dkr r (the plant has D = 0)
        Acl = np.block([[A + B @ Dky @ C, B @ Ck], [Bky @ C, Ak]])
        Bcl = np.vstack([B @ Dkr, Bkr])
        z = -np.linalg.solve(Acl, Bcl[:, 0] * 0.2)
        worst = max(worst, abs(0.2 - z[3]))
    assert worst > 1e-6  # off-nominal plants really track with an offset
    np.testing.assert_allclose(F[2], worst, rtol=1e-7)


def _lapack_calls(problem) -> set[str]:
    syn, mar, nug, obj, ess, _ = problem._stages
    lo, hi = problem.bounds
    th = jnp.asarray(np.stack([lo + 0.3 * (hi - lo), lo + 0.6 * (hi - lo)]))
    s = jax.eval_shape(syn, th, problem.data.plant)  # shapes only: nothing is compiled
    found: set[str] = set()
    for f, args in (
        (syn, (th, problem.data.plant)),
        (mar, (s.Gs, s.Kinf)),
        (nug, (th, problem.data)),
        (obj, (s.K2dof, problem.data.plant)),
        (ess, (s.K2dof, problem.data)),
    ):
        txt = f.lower(*args).as_text()
        calls = set(re.findall(r"custom_call @(\w+)", txt))
        calls |= set(re.findall(r'custom_call_target\s*=\s*"([^"]+)"', txt))
        found |= {c for c in calls if "lapack" in c or "blas" in c}
    return found


def test_stages_contain_no_lapack_custom_calls(problem):
    """cc check: batched LAPACK custom calls deadlock XLA's 2-core CPU thread pool (jaxlib
    0.10.2, see jaxmode/lti/_smallla.py); the population stages must be plain arithmetic."""
    assert _lapack_calls(problem) == set()


def test_stages_of_a_four_channel_plant_contain_no_lapack_calls():
    """Plants with more than 3 inputs/outputs take the sizes without closed forms (σ̄, λmax
    by normalized squarings; det by elimination): still no LAPACK custom call."""
    rng = np.random.default_rng(0)
    A = -np.eye(4) + 0.3 * rng.standard_normal((4, 4))
    raw = {"plant": {"A": A.tolist(), "B": np.eye(4).tolist(), "C": np.eye(4).tolist()}}
    cfg = config_from_dict({**raw, "uncertainty": {"n_plants": 4}})
    prob = Problem.from_config(cfg)
    assert _lapack_calls(prob) == set()
    # so its stages may run concurrently; a user's weight function might call LAPACK, so a
    # problem with CustomWeights awaits each stage (concurrent LAPACK calls deadlocked XLA)
    assert prob._stages_may_overlap
    custom = jm.CustomWeights(lambda th: prob.weights(th), prob.n_params, 4, 4)
    assert not replace(prob, weights=custom)._stages_may_overlap


def test_batched_equals_single_and_failures_are_data(problem):
    rng = np.random.default_rng(3)
    th = rng.uniform(1.0, 500.0, (6, 12))
    th[1, 9] = 0.0  # a zero output weight: the shaped plant loses an output
    th[2, 0] = np.nan  # a NaN candidate
    th[3] = 0.0  # every weight zero
    ev = jax.tree_util.tree_map(np.asarray, problem.evaluate(th))
    for k in (0, 4, 5):
        single = jax.tree_util.tree_map(np.asarray, problem.evaluate(th[k : k + 1]))
        np.testing.assert_allclose(single.F[0], ev.F[k], rtol=1e-9)
        np.testing.assert_allclose(single.G[0], ev.G[k], rtol=1e-9)
    for leaf in (ev.F, ev.G, ev.gamma_min, ev.margin, ev.nugap):
        assert not np.any(np.isnan(leaf))
    for k in (2, 3):
        assert not ev.ok[k] and ev.reason[k] != 0
        assert np.all(np.isinf(ev.F[k])) and np.all(np.isinf(ev.G[k]))
    with pytest.raises(ValueError, match=r"theta must be \[pop, 12\]"):
        problem.evaluate(np.zeros((3, 11)))


def _tiny(seed=0, generations=2):
    cfg = default_config()
    return replace(
        cfg, mode=replace(cfg.mode, runs=2, generations=generations, pop_size=8, seed=seed)
    )


def test_design_end_to_end_and_schema(problem, tmp_path):
    cfg = _tiny()
    # a paper candidate and a target no design can reach (1 % of K5 in every objective):
    # the report and results.json say how each went
    unreachable = tuple(0.01 * np.asarray(problem.evaluate(uuv.paper_candidates()[4:5]).F[0]))
    cfg = replace(cfg, mode=replace(cfg.mode, targets=("K4", unreachable), target_trials=2))
    res = design(cfg, checkpoint=tmp_path / "ck.npz", problem=problem)
    assert res.front_x.shape[1] == 12 and len(res.reduced_index) <= 5
    assert np.all(res.front.G <= 0) and np.all(np.isfinite(res.front.F))
    # the merged front is non-dominated
    F = res.front.F
    for i in range(len(F)):
        others = np.delete(F, i, axis=0)
        assert not np.any(np.all(others <= F[i], axis=1) & np.any(others < F[i], axis=1))
    # a μ figure from an earlier run in this folder: this --no-mu report removes it
    (tmp_path / "out" / "figures").mkdir(parents=True)
    (tmp_path / "out" / "figures" / "fig10_mu.png").write_bytes(b"stale")
    out = validate_and_report(res, tmp_path / "out", robust=False)
    assert not (tmp_path / "out" / "figures" / "fig10_mu.png").exists()
    saved = json.loads((tmp_path / "out" / "results.json").read_text())
    for key in (
        "settings",
        "versions",
        "seeds",
        "timings",
        "runs",
        "front",
        "reduced",
        "selected",
        "paper_candidates",
        "validation",
        "figures",
        "compilation_cache",
        "xla_fast_compile",
        "nugap_grid",
        "targets",
    ):
        assert key in saved
    t4, tu = saved["targets"]
    k4 = saved["paper_candidates"][3]["objectives"]
    assert t4["target"] == "K4"
    np.testing.assert_allclose(t4["values"], [k4[n] for n in saved["objective_names"]], rtol=1e-9)
    assert tu["reached_generation"] is None and tu["achievement"] > 0
    assert not tu["weakly_dominated_by_front"] and tu["trials"] > 0
    for t in (t4, tu):
        assert (t["reached_generation"] is not None) == t["weakly_dominated_by_front"]
    g = saved["nugap_grid"]  # the default problem's ν-gap is on the zoom grid
    assert (g["kind"], g["points"], g["coarse_points"], g["stride"]) == ("zoom", 4097, 65, 64)
    # this suite compiles with the elemental emitters (conftest), and the report says so
    assert saved["xla_fast_compile"]["on"] == jm.fast_compile_reason()[0]
    assert len(saved["runs"]) == 2 and len(saved["paper_candidates"]) == 5
    keys = {"weakly_dominated_by_front", "constraint_dominated_by_front", "paper_table_iv"}
    assert keys <= set(saved["paper_candidates"][0])
    sel = saved["selected"]
    assert sel["nugap_max"] < sel["margin"] and sel["gamma_min"] <= 3.0
    for f in saved["figures"].values():
        assert (tmp_path / "out" / f).stat().st_size > 10_000  # a real PNG, not a stub
    report = (tmp_path / "out" / "report.md").read_text()
    assert "## Verdict" in report and "K5" in report
    assert "Compilation cache:" in report and "XLA CPU emitters:" in report
    assert "ν-gap: 64 perturbed plants on 4097 frequencies" in report
    assert "Target K4 (searched inside the budget with" in report
    # feasible paper candidates the front misses are named with the flag that aims at them,
    # the ones already aimed at (K4 here) left out
    missed = [
        c["name"]
        for c in saved["paper_candidates"]
        if c["feasible"] and not c["weakly_dominated_by_front"] and c["name"] != "K4"
    ]
    assert missed, "a 2-generation design dominates every feasible paper candidate?"
    flags = " ".join(f"--target {n}" for n in missed)
    assert f"Not weakly dominated although feasible: {', '.join(missed)}. " in report
    assert f"`jaxmode design {flags}` gives part of the same budget" in report
    assert re.search(r"Target \(0\.0\d+, .*: not reached; .* the front does not\.", report)
    assert out["validation"]["monte_carlo"]["stable"] == 64
    # the verdict proved with no grid (robust._nugapproof): the brackets hold the stages' values
    pr = saved["validation"]["proof"]
    assert pr["n_plants"] == 64 and pr["nugap_proven"] and pr["robust_proven"]
    assert pr["nugap_attained"] <= pr["nugap_bound"] <= pr["nugap_attained"] * (1 + 3e-6)
    assert abs(pr["nugap_attained"] - sel["nugap_max"]) < 1e-6
    assert pr["margin_lower"] <= sel["margin"] + 1e-9 <= pr["margin_attained"] + 2e-9
    assert "robust stability is proven for each of the 64 sampled plants" in report
    assert "robustly stable for each of the 64 sampled perturbed plants by the ν-gap" in report
    # robust=False: the report says why there is no μ analysis, and nothing claims one
    assert saved["mu_skipped"] == "--no-mu" and saved["robstab"] is None
    assert "μ analysis: not run (--no-mu)." in report and "robstab):" not in report
    # the time given is the search's, named as such
    assert "The search took " in report and "Total time" not in report


def test_resume_gives_the_same_archive(problem, tmp_path):
    ck = tmp_path / "ck.npz"
    sizes = []
    full = design(
        _tiny(seed=5, generations=3), problem=problem, progress=lambda i: sizes.append(i["front"])
    )
    # the progress reports the size of the front so far; the last one is the result's
    assert len(sizes) == 4 and min(sizes) >= 1 and sizes[-1] == len(full.front_x)

    calls = []

    def kill_after_two(info):
        calls.append(info["generation"])
        if info["generation"] == 1:
            raise KeyboardInterrupt  # the run is killed after generation 1 was checkpointed

    with pytest.raises(KeyboardInterrupt):
        design(
            _tiny(seed=5, generations=3), checkpoint=ck, progress=kill_after_two, problem=problem
        )
    assert ck.exists()
    resumed = design(_tiny(seed=5, generations=3), checkpoint=ck, resume=True, problem=problem)
    a, b = full.state.mode.archive, resumed.state.mode.archive
    np.testing.assert_array_equal(np.asarray(a.valid), np.asarray(b.valid))
    np.testing.assert_array_equal(np.asarray(a.x), np.asarray(b.x))
    np.testing.assert_array_equal(np.asarray(a.F), np.asarray(b.F))
    # the front (every non-dominated feasible design evaluated) is carried by the checkpoint
    np.testing.assert_array_equal(full.front_x, resumed.front_x)
    np.testing.assert_array_equal(full.front.F, resumed.front.F)
    # issue 17: the keys that differ are named (it used to report an array shape)
    with pytest.raises(ValueError, match=r"other settings: mode.seed \(checkpoint 5, now 6\)"):
        design(_tiny(seed=6, generations=3), checkpoint=ck, resume=True, problem=problem)
    msg = r"mode.generations \(checkpoint 3, now 4\); mode.pop_size \(checkpoint 8, now 6\)"
    cfg = _tiny(seed=5, generations=4)
    cfg = replace(cfg, mode=replace(cfg.mode, pop_size=6))
    with pytest.raises(ValueError, match=msg):
        design(cfg, checkpoint=ck, resume=True)
    # a key the checkpoint does not record (a default) is named so, not as "<missing>"
    cfg = _tiny(seed=5, generations=3)
    cfg = replace(cfg, selection=replace(cfg.selection, hv_reference=(9.0, 90.0, 0.1, 9.0, 1e4)))
    msg = r"selection.hv_reference \(checkpoint not set: the default, now \[9.0, 90.0, 0.1"
    with pytest.raises(ValueError, match=msg):
        design(cfg, checkpoint=ck, resume=True, problem=problem)


def _record_evaluations(monkeypatch):
    """Record every ``Problem.evaluate_traced`` call's (θ, evaluation) as host arrays; returns
    the list and the real method (to put back)."""
    seen = []
    real = Problem.evaluate_traced

    def record(self, theta):
        ev = real(self, theta)
        seen.append((np.asarray(theta), jax.tree.map(np.asarray, ev)))
        return ev

    monkeypatch.setattr(Problem, "evaluate_traced", record)
    return seen, real


def test_targets_take_rows_of_the_budget_and_resume(problem, tmp_path, monkeypatch):
    """[mode] targets (pipeline/_targets.py): from generation 1 the last target_trials rows
    of each run are the ES's draws around its champion, the best feasible design so far; the
    other rows are the engine's own. A target reached by the initial population takes no row
    (the design is then the one without it), and a resumed design draws what an
    uninterrupted one draws."""
    from jaxmode.pipeline import _design, _targets

    seen, real = _record_evaluations(monkeypatch)
    base = design(_tiny(seed=4, generations=2), problem=problem)
    plain = seen[:3]
    seen.clear()
    F0 = plain[0][1].F[np.all(plain[0][1].G <= 0, axis=1)]
    far = tuple(0.01 * F0.min(axis=0))  # 1 % of the best of every objective: out of reach

    def with_targets(targets, target_trials=3):
        cfg = _tiny(seed=4, generations=2)
        return replace(cfg, mode=replace(cfg.mode, targets=targets, target_trials=target_trials))

    res = design(with_targets((far,)), problem=problem)
    aimed = seen[:3]
    seen.clear()
    np.testing.assert_array_equal(aimed[0][0], plain[0][0])  # the initial populations
    x1, x1_plain = aimed[1][0].reshape(2, 8, -1), plain[1][0].reshape(2, 8, -1)
    np.testing.assert_array_equal(x1[:, :5], x1_plain[:, :5])  # the engine's rows
    assert not np.any(np.all(x1[:, 5:] == x1_plain[:, 5:], axis=-1))  # the ES's rows
    # drawn around each run's champion of generation 0, in log θ (σ = target_sigma = 0.2)
    space = _design.search_space(_tiny(), problem)
    lo, hi = space.bounds()
    ev0 = aimed[0][1]
    feas = (np.all(ev0.G <= 0, axis=1) & np.all(np.isfinite(ev0.F), axis=1)).reshape(2, 8)
    delta = _targets.target_delta(problem)
    A = _targets.achievement(ev0.F, np.asarray([far]), delta)[:, 0].reshape(2, 8)
    champ = np.argmin(np.where(feas, A, np.inf), axis=1)
    for r in range(2):
        zc = np.log(aimed[0][0].reshape(2, 8, -1)[r, champ[r]] + space.shift)
        z1 = np.log(x1[r, 5:] + space.shift)
        inside = (z1 > lo + 1e-9) & (z1 < hi - 1e-9)  # the clipped components aside
        assert np.all((np.abs(z1 - zc) < 6 * 0.2)[inside])
    (t,) = res.targets
    assert t["reached_generation"] is None and t["trials"] == 3 * 2 * 2  # generations 1, 2
    told = np.concatenate([e.F[np.all(e.G <= 0, axis=1)] for _, e in aimed])
    best = np.min(_targets.achievement(told, np.asarray([far]), delta))
    assert t["achievement"] == pytest.approx(best, rel=1e-12)

    # reached by the initial population (the worst feasible point of every objective): no row
    easy = tuple(F0.max(axis=0))
    met = design(with_targets((easy,)), problem=problem)
    seen.clear()
    assert met.targets[0]["reached_generation"] == 0 and met.targets[0]["trials"] == 0
    np.testing.assert_array_equal(met.front_x, base.front_x)

    # kill after generation 1 and resume: the same draws, front and champions, and the
    # wall time of a target reached before the kill is the one the checkpoint saved
    from jaxmode.pipeline._checkpoint import read_arrays

    both = (far, easy)
    full = design(with_targets(both), checkpoint=tmp_path / "full.npz", problem=problem)
    ck = tmp_path / "ck.npz"

    def kill(info):
        if info["generation"] == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        design(with_targets(both), checkpoint=ck, progress=kill, problem=problem)
    saved_s = float(read_arrays(ck, "targets_")["seconds"][0, 1])
    # a checkpoint without the elapsed time (this feature's first version) resumes too
    old = tmp_path / "old.npz"
    with np.load(ck) as data:
        np.savez(old, **{k: data[k] for k in data.files if k != "targets_elapsed"})
    first = design(with_targets(both), checkpoint=old, resume=True, problem=problem)
    np.testing.assert_array_equal(first.front_x, full.front_x)
    again = design(with_targets(both), checkpoint=ck, resume=True, problem=problem)
    np.testing.assert_array_equal(again.front_x, full.front_x)
    a_full, a_again = read_arrays(tmp_path / "full.npz", "targets_"), read_arrays(ck, "targets_")
    for f in _targets.TargetSearch._fields:
        np.testing.assert_array_equal(a_again[f], a_full[f])
    assert [{**t, "reached_seconds": None} for t in again.targets] == [
        {**t, "reached_seconds": None} for t in full.targets
    ]
    assert again.targets[0]["reached_seconds"] is None  # far: never reached
    assert again.targets[1]["reached_generation"] == 0
    assert again.targets[1]["reached_seconds"] == saved_s > 0
    # other target settings are other settings, named
    with pytest.raises(ValueError, match=r"mode.target_trials \(checkpoint 3, now 4\)"):
        design(with_targets(both, target_trials=4), checkpoint=ck, resume=True, problem=problem)


def test_the_front_is_every_non_dominated_feasible_design_evaluated(problem, tmp_path, monkeypatch):
    """The default engine's front is the non-dominated set of every feasible trial the design
    evaluated (not only what the archives and final populations kept), with the values of
    those evaluations; a checkpoint written before the front was stored resumes from the
    archives and populations instead."""
    from jaxmode.moo._archive import nondominated_mask
    from jaxmode.pipeline import _checkpoint, _design

    seen, real = _record_evaluations(monkeypatch)
    res = design(_tiny(seed=3, generations=3), checkpoint=tmp_path / "ck.npz", problem=problem)
    monkeypatch.setattr(Problem, "evaluate_traced", real)
    X = np.concatenate([x for x, _ in seen[:4]])  # the 4 generations' trials (then the front)
    F = np.concatenate([e.F for _, e in seen[:4]])
    G = np.concatenate([e.G for _, e in seen[:4]])
    feas = np.all(G <= 0, axis=1) & np.all(np.isfinite(F), axis=1)
    nd = np.asarray(nondominated_mask(jnp.asarray(F[feas]), jnp.ones(int(feas.sum()), bool)))
    want = {tuple(r) for r in X[feas][nd]}
    assert {tuple(r) for r in res.front_x} == want
    assert len(res.front_x) > 0 and np.asarray(res.state.mode.archive.valid).sum() > 0
    # its values are the evaluations' own: the same as evaluating the front again
    np.testing.assert_array_equal(problem.evaluate(res.front_x).F, res.front.F)
    # numpy's tiled dominance test (the merge) agrees with the jitted one, ties included
    rng = np.random.default_rng(0)
    P = rng.integers(0, 4, (60, 3)).astype(float)
    jit_nd = np.asarray(nondominated_mask(jnp.asarray(P), jnp.ones(60, bool)))
    np.testing.assert_array_equal(~_design._dominated_by(P, P, tile=7), jit_nd)
    # an older checkpoint (no front inside) of the finished run: the front is then that of
    # its archives and final populations, as before the front was stored
    ck = tmp_path / "ck.npz"
    state, meta = _checkpoint.load_checkpoint(ck, res.state)
    _checkpoint.save_checkpoint(ck, state, meta)
    old = design(_tiny(seed=3, generations=3), checkpoint=ck, resume=True, problem=problem)
    space = _design.search_space(_tiny(), problem)
    Xa, _ = _design._archived_rows(state, space, problem, populations=True)
    Fa = np.asarray(problem.evaluate(Xa).F)
    nd_a = np.asarray(nondominated_mask(jnp.asarray(Fa), jnp.ones(len(Fa), bool)))
    assert {tuple(r) for r in old.front_x} == {tuple(r) for r in Xa[nd_a]}
    assert len(want) > len(old.front_x)  # what the archives and populations had dropped


def test_no_feasible_design_is_a_clear_error(problem, tmp_path, monkeypatch):
    """A design that finds nothing feasible says so (both engines), also when it resumes from
    a checkpoint without a stored front (it crashed inside JAX in the first version)."""
    from jaxmode.pipeline import _checkpoint

    real = Problem.evaluate_traced

    def infeasible(self, theta):
        ev = real(self, theta)
        return ev._replace(G=ev.G + 1e9)

    monkeypatch.setattr(Problem, "evaluate_traced", infeasible)
    msg = "no feasible candidate was found"
    for engine in ("default", "spmode"):
        cfg = _tiny(seed=1, generations=1)
        cfg = replace(cfg, mode=replace(cfg.mode, engine=engine))
        ck = tmp_path / f"{engine}.npz"
        with pytest.raises(RuntimeError, match=msg):
            design(cfg, checkpoint=ck, problem=problem)
        stored = _checkpoint.read_arrays(ck, "seen_")
        assert all(len(a) == 0 for a in stored.values())  # an empty front (spMODE: none)
        assert bool(stored) == (engine == "default")
        with pytest.raises(RuntimeError, match=msg):
            design(cfg, checkpoint=ck, resume=True, problem=problem)
        # a checkpoint without a stored front (an earlier version's) falls back to the
        # archives and populations: none feasible either
        with np.load(ck) as data:
            kept = {k: data[k] for k in data.files if not k.startswith("seen_")}
        np.savez(ck, **kept)
        assert _checkpoint.read_arrays(ck, "seen_") == {}
        with pytest.raises(RuntimeError, match=msg):
            design(cfg, checkpoint=ck, resume=True, problem=problem)


def test_weak_domination():
    front = np.array([[1.0, 2.0], [2.0, 1.0]])
    assert weakly_dominated(front, np.array([1.0, 2.0]))
    assert weakly_dominated(front, np.array([3.0, 3.0]))
    assert not weakly_dominated(front, np.array([0.5, 3.0]))


def test_cli_out_that_is_a_file_or_cannot_be_created(tmp_path):
    # issue 17: both ended in a Python traceback
    runner = CliRunner()
    f = tmp_path / "a_file"
    f.write_text("x")
    r = runner.invoke(app, ["design", "--out", str(f), "--generations", "1"])
    assert r.exit_code == 2 and "is a file, not a folder" in r.output
    assert "Traceback" not in r.output
    r = runner.invoke(app, ["design", "--out", str(f / "sub"), "--generations", "1"])
    assert r.exit_code == 2 and "cannot create the results folder" in r.output
    # an empty --out (an unset shell variable) wrote the results into the current folder
    r = runner.invoke(app, ["design", "--out", "", "--generations", "1"])
    assert r.exit_code == 2 and "--out is empty" in r.output and "Traceback" not in r.output
    # the same for refine's folder (typer read "" as the current folder)
    r = runner.invoke(app, ["refine", ""])
    assert r.exit_code == 2 and "RESULTS_DIR is empty" in r.output and "Traceback" not in r.output


def test_cli_resume_from_a_damaged_checkpoint(tmp_path):
    runner = CliRunner()
    (tmp_path / "checkpoint.npz").write_bytes(b"\x93NUMPY torn")
    args = ["design", "--out", str(tmp_path), "--resume", "--runs", "1", "--pop", "8"]
    r = runner.invoke(app, args + ["--generations", "1", "--quiet", "--no-mu"])
    assert r.exit_code == 2, r.output
    assert "checkpoint.npz is damaged or not a jaxmode checkpoint" in r.output
    assert "pickled" not in r.output


def test_cli_help_and_bad_config(tmp_path):
    runner = CliRunner()
    r = runner.invoke(app, ["design", "--help"])
    assert r.exit_code == 0 and "--config" in r.output and "--resume" in r.output
    bad = tmp_path / "bad.toml"
    bad.write_text("[weights]\nlower = [1.0]\n")
    r = runner.invoke(app, ["design", "--config", str(bad)])
    assert r.exit_code == 2 and "weights.lower: expected 12 entries" in r.output
    r = runner.invoke(app, ["design", "--config", str(tmp_path / "none.toml")])
    assert r.exit_code == 2 and "config file not found" in r.output
    r = runner.invoke(app, ["design", "--rule", "best"])
    assert r.exit_code == 2 and "selection.rule" in r.output
    assert "--target" in runner.invoke(app, ["design", "--help"]).output
    r = runner.invoke(app, ["design", "--target", "K9"])
    assert r.exit_code == 2 and "mode.targets[0]: unknown name 'K9'" in r.output
    r = runner.invoke(app, ["design", "--target", "1,2,x"])
    assert r.exit_code == 2 and "--target: expected K1..K5 or comma-separated numbers" in r.output
    r = runner.invoke(app, ["design", "--target", "1,2,3", "--target", "K2"])
    assert r.exit_code == 2 and "mode.targets[0]: expected 5 entries" in r.output
    r = runner.invoke(app, ["design", "--target", "K2", "--target-trials", "0"])
    assert r.exit_code == 2 and "mode.target_trials" in r.output
    # options that would be ignored, and results-folder entries of the wrong kind, stop the
    # command before the run (a review, 2026-12-24: exit 0, or a traceback after the design)
    r = runner.invoke(app, ["design", "--target-trials", "4"])
    assert r.exit_code == 2 and "--target-trials needs --target" in r.output
    r = runner.invoke(app, ["design", "--priorities", "0,0,0,0,1"])
    assert r.exit_code == 2 and "--priorities needs --rule priorities" in r.output
    r = runner.invoke(app, ["design", "--seed", str(2**64)])
    assert r.exit_code == 2 and "mode.seed: must be ≤" in r.output
    for name, folder in (("checkpoint.npz", True), ("results.json", True), ("figures", False)):
        out = tmp_path / f"out_{name}"
        out.mkdir()
        (out / name).mkdir() if folder else (out / name).write_text("x")
        r = runner.invoke(app, ["design", "--out", str(out), "--generations", "1"])
        kind = "a folder" if folder else "a file"
        assert r.exit_code == 2 and f"{name} is {kind}" in r.output, r.output
    r = runner.invoke(app, ["design", "--config", str(tmp_path)])
    assert r.exit_code == 2 and "is a folder, not a config file" in r.output


def test_chunk_sizes_reuse_compiled_shapes(problem):
    """Host-side chunking only (nothing is compiled): a population reuses a compiled chunk
    size that fits it, or the largest one when at most REUSE_CHUNKS chunks or REUSE_ROWS rows
    of it cover it."""
    from jaxmode.pipeline._problem import CHUNK, REUSE_CHUNKS, REUSE_ROWS

    def fresh():
        prob = Problem(
            weights=problem.weights, bounds=problem.bounds, data=problem.data, sim=problem.sim
        )
        return lambda pop: [c.shape[0] for c in prob._chunks(jnp.zeros((pop, 12)))[0]]

    sizes = fresh()
    assert sizes(16) == [16]
    assert sizes(5) == [16]  # fits the compiled 16: padded, not compiled anew
    assert sizes(41) == [16, 16, 16]  # three chunks of the compiled 16
    assert sizes(69) == [16] * 5  # notebook 01's front
    assert REUSE_ROWS < 17 * 16 and REUSE_CHUNKS < 17
    assert sizes(REUSE_ROWS + 1) == [CHUNK] * 17  # the compiled 16 is also the default
    sizes = fresh()  # the REUSE_ROWS limit, with a compiled size below the default
    assert sizes(5) == [8] and sizes(REUSE_ROWS) == [8] * (REUSE_ROWS // 8)
    assert sizes(REUSE_ROWS + 1) == [16] * 17
    sizes = fresh()
    assert sizes(5) == [8] and sizes(24) == [8, 8, 8]  # 3 chunks of the compiled 8, not 2 of 16
    sizes = fresh()
    assert sizes(480) == [CHUNK] * 30 and max(sizes(2 * CHUNK + 1)) <= CHUNK
    assert fresh()(80) == [16] * 5


def test_chunks_side_by_side_equal_one_after_the_other(problem, paper_eval, monkeypatch):
    """With two CPUs (make test pins each worker to one, so this is forced) the chunks of an
    evaluation run in two threads: the same bits as in turn, in order; the caller's JAX
    settings reach the workers; an error in a chunk reaches the caller."""
    from jaxmode.pipeline import _problem

    rng = np.random.default_rng(4)
    lo, hi = problem.bounds
    chunks = [jnp.asarray(rng.uniform(lo, hi, size=(ROWS, len(lo)))) for _ in range(3)]
    monkeypatch.setattr(_problem, "_usable_cpus", lambda: 1)
    serial = problem._evaluate_chunks(chunks)
    monkeypatch.setattr(_problem, "_usable_cpus", lambda: 2)
    threaded = problem._evaluate_chunks(chunks)
    for a, b in zip(serial, threaded, strict=True):
        same = jax.tree.map(lambda x, y: bool(jnp.array_equal(x, y, equal_nan=True)), a, b)
        assert jax.tree_util.tree_all(same)

    # the workers run under the caller's thread-local settings. Seen by a chunk function that
    # computes nothing: the stages under another matmul precision are other programs (the
    # UUV's, traced and compiled again, took 40 s of this module's time)
    seen = []

    def spy(stages, data, theta, overlap):
        cfg = jax.config
        seen.append((
            threading.current_thread() is not threading.main_thread(),  # in a worker
            cfg.jax_default_device, cfg.jax_default_matmul_precision, cfg.jax_numpy_dtype_promotion,
        ))  # fmt: skip
        return int(theta.shape[0])

    monkeypatch.setattr(_problem, "evaluate_chunk", spy)
    dev = jax.devices()[-1]
    with (
        jax.default_device(dev),
        jax.default_matmul_precision("highest"),
        jax.numpy_dtype_promotion("strict"),
    ):
        assert problem._evaluate_chunks(chunks) == [ROWS] * 3
    assert seen == [(True, dev, "highest", "strict")] * 3

    def fail(stages, data, theta, overlap):
        if float(theta[0, 0]) == float(chunks[2][0, 0]):
            raise RuntimeError("chunk 2 failed")
        return int(theta.shape[0])

    monkeypatch.setattr(_problem, "evaluate_chunk", fail)
    with pytest.raises(RuntimeError, match="chunk 2 failed"):
        problem._evaluate_chunks(chunks)


def test_a_new_problem_loads_the_stored_stages(problem, paper_eval, tmp_path):
    """With the store on, the UUV's e_ss and merge stages are exported by one Problem and
    loaded by a second one of the same settings (no tracing), with the plain jitted stages'
    bits. (Synthesis, ν-gap and simulation are stored the same way; they would cost a minute
    of compiling here, and the CLI's run measures them: README, compilation cache.)"""
    from jaxmode.pipeline import _exported

    size = min(problem._compiled_sizes)  # a chunk size the module has compiled
    th = jnp.asarray(np.resize(uuv.paper_candidates(), (size, problem.n_params)))
    syn, mar, nug, obj, ess, merge = problem._stages
    sy = syn(th, problem.data.plant)
    ma, nu, ob = mar(sy.Gs, sy.Kinf), nug(th, problem.data), obj(sy.K2dof, problem.data.plant)
    e_plain = ess(sy.K2dof, problem.data)
    plain = merge(sy, ma, nu, ob, e_plain)
    before = jax.config.jax_compilation_cache_dir
    try:
        jm.enable_cache(tmp_path / "c", store_stages=True)
        counts, outs = [_exported.stored_counts()], []
        for p in (problem, Problem.from_config()):
            _exported._LOADED.clear()  # a new process, as far as the store can tell
            e = p._stored_stages[4](sy.K2dof, p.data)
            outs.append((e, p._stored_stages[5](sy, ma, nu, ob, e)))
            counts.append(_exported.stored_counts())
    finally:
        jm.enable_cache(before) if before else jm.disable_cache()
    (c0, c1, c2) = counts
    assert (c1["written"] - c0["written"], c1["loaded"] - c0["loaded"]) == (2, 0)
    assert (c2["written"] - c1["written"], c2["loaded"] - c1["loaded"]) == (0, 2)
    for e, ev in outs:
        assert bool(jnp.array_equal(e, e_plain, equal_nan=True))
        same = jax.tree.map(lambda a, b: bool(jnp.array_equal(a, b, equal_nan=True)), ev, plain)
        assert jax.tree_util.tree_all(same)
    assert bool(jnp.any(plain.ok))  # real designs among them, not only failure codes


def test_a_custom_plants_report_names_its_own_states_and_inputs():
    # a pendulum's report must not speak of pitch, u/w/q and thrusters: its tables and figures
    # take the labels from its own state names (the UUV keeps the paper's Table IV columns)
    from jaxmode.pipeline._plots import OBJECTIVE_LABELS
    from jaxmode.pipeline._report import _table_header, objective_labels

    cfg = config_from_dict(
        {
            "name": "pendulum",
            "plant": {
                "A": [[0.0, 1.0], [4.0, -0.5]],
                "B": [[0.0], [1.0]],
                "C": [[1.0, 0.0]],
                "state_names": ["phi", "dphi"],
                "input_names": ["torque"],
            },
            "uncertainty": {"percent": 10.0, "n_plants": 4},
            "weights": {"integrators": [True]},
            "simulation": {"track": 0},
        }
    )
    labels = objective_labels(cfg, Problem.from_config(cfg))
    assert labels == (
        "t_s(phi) [s]",
        "overshoot(phi) [%]",
        "|e_ss(phi)|",
        "max t_s(dphi) [s]",
        "max |torque|",
    )
    head = _table_header(cfg.name, labels)
    # the bars inside a label are escaped, so the header has exactly its 10 columns
    assert len(re.findall(r"(?<!\\)\|", head)) == 11 and "\\|e_ss(phi)\\|" in head
    assert "θ" not in head and "δT" not in head
    # a line break inside a name would end the table's row
    assert "\n" not in _table_header(cfg.name, ("t_s(a\nb) [s]", *labels[1:]))
    assert objective_labels(default_config(), None) == OBJECTIVE_LABELS
    uuv_head = _table_header("uuv", OBJECTIVE_LABELS)
    assert "max t_s(u,w,q) [s]" in uuv_head and "e_ss(θ) [rad]" in uuv_head


def test_report_says_where_the_selection_is_worse_than_every_feasible_paper_design():
    """A review: the default design's knee pick needs 6.1e4 N of thrust where the paper's
    feasible designs need at most 3 982 N, and the report said nothing; nor what "knee" is."""
    from jaxmode.pipeline._report import _beyond_paper, _rule_text

    names = ["ts_theta", "overshoot", "ess", "ts_offaxis", "max_du"]
    labels = ["t_s(θ) [s]", "overshoot(θ) [%]", "|e_ss(θ)|", "max t_s(u,w,q) [s]", "max |δT| [N]"]

    def cand(name, feasible, *F):
        return {"name": name, "feasible": feasible, "objectives": dict(zip(names, F, strict=True))}

    res = {
        "objective_names": names,
        "objective_labels": labels,
        "paper_candidates": [
            cand("K1", False, 11.2, 5.6, 0.14, 13.0, 9e5),  # infeasible: not a yardstick
            cand("K2", True, 2.5, 1e-4, 3e-4, 10.3, 3460.0),
            cand("K5", True, 3.0, 1.2, 0.04, 11.1, 3982.0),
        ],
        "selected": {"objectives": dict(zip(names, (0.35, 0.0, 3e-4, 7.6, 61146.6), strict=True))},
    }
    line = _beyond_paper(res)
    assert line.startswith("It is worse than every feasible paper candidate in: max |δT| [N] ")
    assert "6.115e+04 against at most 3982 (K5)" in line and "`[selection] limits`" in line
    res["selected"]["objectives"]["max_du"] = 3000.0
    assert _beyond_paper(res) == ""
    res["paper_candidates"] = []  # another plant: no paper to compare with
    res["selected"]["objectives"]["max_du"] = 1e9
    assert _beyond_paper(res) == ""
    assert _rule_text({"rule": "knee"}).startswith("knee: the reduced candidate nearest")
    assert _rule_text({"rule": "priorities", "priorities": [1, 0.5]}).startswith(
        "priorities (1, 0.5)"
    )


def test_report_counts_the_members_each_objective_limit_removed_with_their_range():
    """A review: the limits paragraph listed raw front rows ("row 2 (overshoot 38.29), row 5
    …, and 1488 more"), which say nothing to a reader. It now counts by limit, with the range
    of the values that broke it; results.json keeps the rows."""
    from jaxmode.pipeline._report import _limits_text

    names = ["ts_theta", "overshoot", "ess", "ts_offaxis", "max_du"]

    def rm(row, limit, ts, os_):
        return {"row": row, "limit": limit, "objectives": [ts, os_, 0.0, 5.0, 100.0]}

    lim = {
        "limits": {"ts_theta": 10.0, "overshoot": 30.0},
        "removed": [
            rm(2, "overshoot", 3.0, 38.29),
            rm(4, "ts_theta", 12.27, 5.0),
            rm(5, "overshoot", 4.0, 117.6),
            rm(9, "overshoot", 20.0, 31.0),  # breaks both: counted under the one recorded
        ],
    }
    line = _limits_text(lim, names, 20)[0]
    assert line.startswith("Objective limits (ts_theta ≤ 10, overshoot ≤ 30) removed 4 of 20 ")
    assert "1 by ts_theta (12.27), 3 by overshoot (31 to 117.6);" in line
    assert "row" not in line.split(";")[0]
    assert _limits_text({"limits": {"overshoot": 30.0}, "removed": []}, names, 5)[0].endswith(
        "removed no front member."
    )
    assert "ignored" in _limits_text({**lim, "all_removed": True}, names, 4)[0]
    assert _limits_text({}, names, 5) == []
