"""Benchmarks in quick mode: they run and their JSON has the expected keys (no timings checked).

The three scripts share one process and one small problem (``benchmarks.generation.problem_for``
is cached), so the pipeline compiles once for the whole module.
"""

import json
import math

import pytest

from benchmarks import generation, roofline, run_all, scaling


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("bench")
    res = {}
    for name, mod, extra in (
        ("generation", generation, []),
        ("scaling", scaling, ["--png", str(d / "scaling.png")]),
        ("roofline", roofline, []),
    ):
        path = d / f"{name}.json"
        mod.main(["--quick", "--json", str(path), *extra])
        res[name] = json.loads(path.read_text())
    res["_dir"] = d
    return res


def _positive(x):
    return isinstance(x, int | float) and math.isfinite(x) and x > 0


def test_generation_quick(outputs):
    r = outputs["generation"]
    for k in (
        "jaxmode_ms_per_generation",
        "jaxmode_compile_s",
        "reference_ms_per_candidate",
        "reference_ms_per_generation_scaled",
        "speedup",
        "reference_first_pass_ms_per_candidate",
        "speedup_first_pass_timed",
    ):
        assert _positive(r[k]), k
    s = r["settings"]
    assert s["pop"] == 8 and s["n_perturbed_plants"] == 4 and s["n_frequencies"] == 256
    assert s["n_time_steps"] == 2181 and s["settings_ratio_reference_over_jaxmode"] == 1.0
    assert r["reference_subset"] == 1 and r["quick"] is True
    assert {"device", "jax", "date_utc"} <= set(r["machine"])
    # the reference computes the same γ_min (scipy CAREs vs the matrix-sign solver) and the
    # same margin (slycot AB13DD vs jaxmode's grid + golden-section peak)
    a = r["agreement_on_subset"]
    assert a["max_rel_gamma_min"] <= 1e-6
    assert a["max_abs_margin"] <= 1e-4
    # ν-gap: the reference is the plain grid max, jaxmode refines the peak (≥ grid, close)
    assert a["max_abs_nugap"] <= 5e-2


def test_reference_candidate_matches_paper_gamma():
    # K2 of Table III: γ_min = 2.8948 (Table IV RRNC, DESIGN.md) from the scipy CAREs
    prob = generation.problem_for(*(generation.QUICK[k] for k in ("n_plants", "n_omega")))
    from jaxmode.plants import uuv

    r = generation.reference_candidate(prob, uuv.paper_candidates()[1])
    assert r["ok"] and abs(r["gamma_min"] - 2.8948) < 5e-4
    assert 0 < r["margin"] < 1 and 0 <= r["nugap"] <= 1 and len(r["F"]) == 5


def test_scaling_quick(outputs):
    r = outputs["scaling"]
    assert [row["pop"] for row in r["population"]] == [8, 16]
    assert [row["n_plants"] for row in r["plants"]] == [4, 8]
    assert all(_positive(row["seconds"]) for row in r["population"] + r["plants"])
    assert math.isfinite(r["population_growth_exponent"])
    assert math.isfinite(r["plants_growth_exponent"])
    png = outputs["_dir"] / "scaling.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_scaling_growth_exponent_fit():
    # exact power laws recover their exponents
    assert abs(scaling.growth_exponent([1, 10, 100], [2.0, 20.0, 200.0]) - 1.0) < 1e-12
    assert abs(scaling.growth_exponent([1, 2, 4], [1.0, 4.0, 16.0]) - 2.0) < 1e-12


def test_roofline_quick(outputs):
    r = outputs["roofline"]
    per = r["flops_per_candidate_by_stage"]
    assert set(per) == {"synthesis", "nugap", "simulation", "robust_ess", "mode"}
    assert math.isclose(sum(per.values()), r["flops_per_candidate"], rel_tol=1e-12)
    assert math.isclose(r["flops_per_generation"], 8 * r["flops_per_candidate"], rel_tol=1e-12)
    assert _positive(r["peak_flops_matmul"]) and _positive(r["achieved_flops"])
    assert 0 < r["achieved_fraction"]
    # ν-gap count by construction, on the zoom grid: 4 plants × 65 coarse points, 8 peaks
    # refined on 17 + 17 points, 8 phase windows of 9 points at a quarter of a point each; a
    # point of the UUV's 3 × 2 kept columns (thrusters 2 and 3 share one) costs 0.505 of a
    # 3 × 3 one
    point = roofline.nugap_point_flops(3, 2)
    assert point == pytest.approx(0.505 * roofline.NUGAP_POINT, rel=1e-3)
    assert per["nugap"] == pytest.approx((4 * 65 + 8 * 34 + 8 * 9 / 4) * point, rel=1e-12)
    assert r["sizes"]["nc"] == 4 + r["sizes"]["nK"]


def test_run_all_table(outputs):
    res = {k: {**v, "_wall_s": 1.0} for k, v in outputs.items() if not k.startswith("_")}
    res["mu"] = {"_status": "failed (1)", "_wall_s": 0.5}
    tab = run_all.table(res)
    lines = tab.splitlines()
    assert lines[0].startswith("| benchmark |") and len(lines) == 2 + 4
    assert "speedup" in lines[2] and "failed (1)" in lines[-1]
    hl = run_all.headline({"a": {"speedup": 3.0}, "rows": [{"x_s_per_y": 1}, {"x_s_per_y": 2}]})
    assert hl == {"a.speedup": 3.0, "rows.1.x_s_per_y": 2}
