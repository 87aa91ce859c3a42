"""TOML design configuration: defaults, round trip and every kind of bad input named clearly."""

import json
from dataclasses import replace

import numpy as np
import pytest

from jaxmode.pipeline._checkpoint import (
    load_checkpoint,
    read_arrays,
    read_meta,
    save_checkpoint,
    settings_diff,
)
from jaxmode.pipeline._config import (
    ConfigError,
    config_from_dict,
    default_config,
    load_config,
    with_overrides,
)
from jaxmode.plants import uuv
from jaxmode.robust._perturb import ParametricSet

# Skogestad's distillation column G0 / (75 s + 1), realized with the outputs as states (the
# tracked output must be one state: C = G0 and B = I / 75 is refused since 2026-12-24)
DISTILLATION = """
name = "column"
[plant]
A = [[-0.0133, 0.0], [0.0, -0.0133]]
B = [[0.0116774, -0.0114912], [0.0143906, -0.0145768]]
C = [[1.0, 0.0], [0.0, 1.0]]
[weights]
integrators = [true, true]
"""


def test_default_is_the_paper():
    cfg = default_config()
    np.testing.assert_array_equal(cfg.plant.A, uuv.A_PAPER)
    # the paper's budget, 6 runs × (10 + 1) generations × 80 = 5 280 evaluations, spent by the
    # default engine as one run of 80 × (65 + 1)
    assert cfg.mode.runs == 1 and cfg.mode.generations == 65 and cfg.mode.pop_size == 80
    m = cfg.mode
    assert m.runs * (m.generations + 1) * m.pop_size == 6 * (10 + 1) * 80
    # the default engine's elite archive holds one population; spMODE's the paper's 50
    assert cfg.mode.CR == 0.5 and cfg.mode.alpha == 50 and cfg.mode.archive_size == 80
    assert cfg.mode.reduce_to == 5 and cfg.synthesis.gamma_max == 3.0
    assert config_from_dict({}).to_dict() == cfg.to_dict()


def test_toml_file(tmp_path):
    f = tmp_path / "column.toml"
    f.write_text(DISTILLATION)
    cfg = load_config(f)
    assert cfg.name == "column"
    assert cfg.weights.integrators == (True, True)
    assert len(cfg.weights.lower) == 3 * 2 + 2
    assert cfg.uncertainty.B_column_groups == ((0,), (1,))
    assert cfg.simulation.track == 1


@pytest.mark.parametrize(
    "raw, message",
    [
        ({"plant": {"A": [[1.0]]}}, r"plant: missing key\(s\) \['B', 'C'\]"),
        ({"bogus": {}}, "unknown table or key 'bogus'"),
        ({"mode": {"popsize": 10}}, "unknown key mode.'popsize'"),
        ({"mode": {"CR": 1.5}}, r"mode.CR: must lie in \[0, 1\]"),
        ({"mode": {"pop_size": 2.5}}, "mode.pop_size: expected an integer"),
        ({"synthesis": {"factor": float("nan")}}, "synthesis.factor: must be finite"),
        ({"weights": {"lower": [0.0] * 11}}, "weights.lower: expected 12 entries"),
        ({"weights": {"lower": [10.0] * 12, "upper": [5.0] * 12}}, "upside down"),
        ({"selection": {"rule": "best"}}, "selection.rule: expected one of"),
        (
            {"plant": {"A": [[1.0, 0.0], [0.0, -1.0]], "B": [[0.0], [1.0]], "C": [[1.0, 1.0]]}},
            "not stabilizable",
        ),
        (
            {"plant": {"A": [[1.0, 0.0], [0.0, -1.0]], "B": [[1.0], [1.0]], "C": [[0.0, 1.0]]}},
            "not detectable",
        ),
        ({"plant": {"A": [[1.0, 2.0]], "B": [[1.0]], "C": [[1.0]]}}, "plant.A: must be square"),
        ({"plant": {"A": [[-1.0]], "B": [[float("inf")]], "C": [[1.0]]}}, "plant.B: contains non"),
        ({"simulation": {"track": 3}}, "simulation.track: output index 3"),
        ({"uncertainty": {"percent": 120}}, "uncertainty.percent: must be below 100"),
        ({"mode": {"targets": ["K7"]}}, r"mode.targets\[0\]: unknown name 'K7'"),
        ({"mode": {"targets": [[1.0, 2.0]]}}, r"mode.targets\[0\]: expected 5 entries"),
        ({"mode": {"targets": ["K2", [1, 2, 3, 4, float("nan")]]}}, r"targets\[1\]: contains non"),
        ({"mode": {"targets": {"K2": 1}}}, "mode.targets: expected a list of names"),
        ({"mode": {"targets": ["K2"], "target_trials": 80}}, r"target_trials \(80\) must be"),
        ({"mode": {"target_sigma": 0.0}}, r"mode.target_sigma: must lie in \[0.01, 10\]"),
        ({"mode": {"targets": [1, 2, 3, 4, 5]}}, r"one target: wrap it, targets = \[\[1, 2"),
        ({"mode": {"targets": [[1, 2, 3, 4, -5]]}}, r"targets\[0\]: objective values must be ≥ 0"),
        (
            {
                "plant": {"A": [[-1.0]], "B": [[1.0]], "C": [[1.0]]},
                "mode": {"targets": ["K2"]},
            },
            "K2 is a paper candidate of the UUV design only",
        ),
        # a review's bad inputs (2026-12-24): tracebacks, silent coercions and designs of the
        # wrong plant before
        ({"uncertainty": {"exact_A": 5}}, "uncertainty.exact_A: expected a list of .* got 5"),
        ({"uncertainty": {"B_column_groups": 3}}, "B_column_groups: expected a list of lists"),
        ({"uncertainty": {"exact_A": [[True, False]]}}, "exact_A: expected a list of"),
        ({"uncertainty": {"percent": 0.0}}, r"uncertainty.percent: must be > 0"),
        ({"weights": {"lower": ["a"] + [0.0] * 11}}, "weights.lower: .* found 'a'"),
        ({"weights": {"lower": ["0"] * 12}}, "weights.lower: .* found '0'"),
        ({"weights": {"lower": [[0.0], [1.0, 2.0]]}}, "weights.lower: expected a list of 12"),
        ({"mode": {"targets": [["a", 1, 2, 3, 4]]}}, r"targets\[0\]: .* found 'a'"),
        ({"selection": {"priorities": [True, 1, 1, 1, 1]}}, "priorities: .* found True"),
        ({"plant": {"A": [["-1"]], "B": [[1.0]], "C": [[1.0]]}}, "plant.A: .* found '-1'"),
        ({"plant": {"A": [[-1.0]], "B": [[True]], "C": [[1.0]]}}, "plant.B: .* found True"),
        ({"plant": {}}, r"plant: missing key\(s\) \['A', 'B', 'C'\]"),
        (
            {"name": "uuv", "plant": {"A": [[-1.0]], "B": [[1.0]], "C": [[1.0]]}},
            'name: "uuv" is the embedded UUV case',
        ),
        ({"simulation": {"n_steps": 10}}, "simulation.n_steps: must be ≥ 20"),
        (
            {"plant": {"A": [[-1.0]], "B": [[0.0]], "C": [[1.0]]}},
            r"plant: no input reaches output 0 \(simulation.track\)",
        ),
        (
            {
                "plant": {
                    "A": [[-1.0, 0.0], [0.0, -2.0]],
                    "B": [[1.0], [0.0]],
                    "C": [[1.0, 0.0], [0.0, 1.0]],
                },
                "simulation": {"track": 1},
            },
            "plant: no input reaches output 1",
        ),  # fmt: skip
        ({"mode": {"archive_size": 1, "reduce_to": 1}}, "mode.archive_size: must be ≥ 5"),
        ({"mode": {"archive_size": 10**12}}, "mode.archive_size: must be ≤ 2147483647"),
        ({"mode": {"seed": 2**64}}, "mode.seed: must be ≤ 9223372036854775807"),
        ({"uncertainty": {"seed": 2**64}}, "uncertainty.seed: must be ≤ 9223372036854775807"),
        ({"selection": {"hv_reference": [1.0] * 4}}, "selection.hv_reference: expected 5"),
        (
            {"selection": {"hv_reference": [20.0, 100.0, 0.0, 20.0, 10.0]}},
            r"selection.hv_reference: every entry must be > 0",
        ),
        ({"selection": {"hv_reference": [1.0] * 4 + [float("inf")]}}, "non-finite"),
        ({"selection": {"hv_reference": [1.0] * 4 + [1e-310]}}, "subnormal"),
        # a review's sizes and horizons (2026-12-24): hangs, memory blow-ups and a design
        # ending "no feasible candidate" before
        ({"mode": {"runs": 5000}}, r"mode.runs: must be ≤ 1000 \(every run"),
        ({"mode": {"generations": 10**6}}, "mode.generations: must be ≤ 100000"),
        ({"mode": {"runs": 6, "pop_size": 10000}}, "18 GiB, .* mode.pop_size must be ≤ 6648"),
        ({"mode": {"archive_size": 50000}}, "mode.archive_size must be ≤ 32608"),
        ({"simulation": {"horizon": 1e9}}, r"finest step, horizon × 5e-06 = 5e\+03 s"),
        (
            {"plant": {"A": [[-1.0]], "B": [[1.0]], "C": [[1.0]], "D": [[0.5]]}},
            r"simulation.track: output 0 has a feedthrough \(row 0 of D, \[0.5\]",
        ),
    ],
)
def test_bad_config_names_the_key(raw, message):
    with pytest.raises(ConfigError, match=message):
        config_from_dict(raw)


def test_missing_and_malformed_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="config file not found"):
        load_config(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[plant\nA = 1")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ConfigError, match="cannot read the config file \\(not UTF-8 text\\)"):
        load_config(binary)
    with pytest.raises(ConfigError, match="is a folder, not a config file"):
        load_config(tmp_path)


def test_the_embedded_uuv_keeps_its_name_through_a_round_trip():
    # results.json's settings hold the UUV's matrices under the name "uuv": refine reads them
    cfg = config_from_dict(json.loads(json.dumps(default_config().to_dict())))
    assert cfg.name == "uuv" and np.array_equal(cfg.plant.A, default_config().plant.A)


def test_library_entry_points_name_a_wrong_argument_type():
    from jaxmode.pipeline._config import with_overrides
    from jaxmode.pipeline._problem import Problem

    with pytest.raises(TypeError, match="expected a dict of tables, got list"):
        config_from_dict([])
    with pytest.raises(TypeError, match="cfg must be a DesignConfig, got str"):
        with_overrides("cfg")
    with pytest.raises(TypeError, match="mode must be a dict, got int"):
        with_overrides(default_config(), mode=5)
    with pytest.raises(TypeError, match="expected a DesignConfig, got str .*load_config"):
        Problem.from_config("x.toml")


def test_checkpoint_roundtrip_and_mismatch(tmp_path):
    import jax.numpy as jnp

    state = {"x": jnp.arange(6.0).reshape(2, 3), "g": jnp.asarray(3), "m": jnp.array([True])}
    save_checkpoint(tmp_path / "ck.npz", state, {"generation": 3})
    back, meta = load_checkpoint(tmp_path / "ck.npz", state)
    assert meta == {"generation": 3}
    np.testing.assert_array_equal(np.asarray(back["x"]), np.asarray(state["x"]))
    assert not list(tmp_path.glob("*.tmp"))
    with pytest.raises(ValueError, match="expected"):
        load_checkpoint(tmp_path / "ck.npz", {**state, "x": jnp.zeros((3, 3))})
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "none.npz", state)
    # a state with more leaves (an engine of a later version, e.g. the strategy per member)
    with pytest.raises(ValueError, match="holds 3 arrays.*need 4.*another jaxmode version"):
        load_checkpoint(tmp_path / "ck.npz", {**state, "s": jnp.zeros(2, bool)})
    # named arrays of any shape beside the state: read back by prefix, ignored by the loader
    extra = {"seen_x": np.arange(10.0).reshape(5, 2), "seen_ok": np.array([True, False])}
    save_checkpoint(tmp_path / "ck.npz", state, {"generation": 4}, extra)
    back, meta = load_checkpoint(tmp_path / "ck.npz", state)
    assert meta == {"generation": 4}
    got = read_arrays(tmp_path / "ck.npz", "seen_")
    assert sorted(got) == ["ok", "x"]
    np.testing.assert_array_equal(got["x"], extra["seen_x"])
    assert read_arrays(tmp_path / "ck.npz", "other_") == {}
    with pytest.raises(ValueError, match="reserved"):
        save_checkpoint(tmp_path / "ck.npz", state, {}, {"leaf_0000": np.zeros(1)})


@pytest.mark.parametrize(
    "content",
    [b"", b"not a zip file at all", b"PK\x03\x04 torn zip", "npz-without-meta"],
)
def test_damaged_checkpoint_is_named(tmp_path, content):
    # issue 17: a damaged file said "This file contains pickled (object) data..."
    import jax.numpy as jnp

    path = tmp_path / "ck.npz"
    if content == "npz-without-meta":
        np.savez(path, leaf_0000=np.zeros(2))
    else:
        path.write_bytes(content)
    with pytest.raises(ValueError, match="ck.npz is damaged or not a jaxmode checkpoint"):
        read_meta(path)
    with pytest.raises(ValueError, match="damaged or not a jaxmode checkpoint"):
        load_checkpoint(path, {"x": jnp.zeros(2)})


def test_settings_diff_names_dotted_keys():
    a = default_config().to_dict()
    b = with_overrides(default_config(), mode={"seed": 3, "pop_size": 40}).to_dict()
    assert settings_diff(a, b) == ["mode.pop_size", "mode.seed"]
    assert settings_diff(a, a) == []
    assert settings_diff({"x": {"y": 1}}, {"x": {}}) == ["x.y"]


def test_parametric_set_uuv():
    ps = ParametricSet.from_exact(uuv.A_PAPER, uuv.B_PAPER, 30.0, ((3, 2),), ((0,), (1, 2)))
    assert len(ps.a_entries) == 10 and len(ps.b_groups) == 2  # ten hydrodynamic entries
    A, B = ps.sample(64, seed=1)
    assert A.shape == (64, 4, 4) and B.shape == (64, 4, 3)
    ratio = A / np.where(uuv.A_PAPER == 0, 1, uuv.A_PAPER)
    assert np.all(A[:, 3, 2] == 1.0) and np.all(A[:, uuv.A_PAPER == 0] == 0)
    assert np.all(ratio[:, uuv.A_PAPER != 0] >= 0.7 - 1e-12)
    assert np.all(ratio[:, uuv.A_PAPER != 0] <= 1.3 + 1e-12)
    assert np.all(np.linalg.matrix_rank(B) == 2)  # thrusters 2 and 3 keep sharing geometry
    np.testing.assert_array_equal(ps.sample(64, seed=1)[0], A)  # seeded
    corners = np.abs(ratio[:32][:, uuv.A_PAPER != 0] - 1.0)
    np.testing.assert_allclose(corners[:, :9], 0.3, atol=1e-12)


def test_cli_overrides_keep_the_rest_and_are_validated():
    """``--generations`` etc. (``with_overrides``): the defaults' tuples survive the round
    trip through to_dict (a regression: priorities came back as a tuple and were rejected)."""
    from jaxmode.pipeline._config import with_overrides

    base = default_config()
    cfg = with_overrides(base, mode={"generations": 30})
    assert cfg.mode.generations == 30 and cfg.mode.runs == base.mode.runs
    assert cfg.selection == base.selection and cfg.plant is base.plant
    cfg = with_overrides(base, selection={"rule": "priorities", "priorities": [1, 0, 0, 0, 2]})
    assert cfg.selection.priorities == (1.0, 0.0, 0.0, 0.0, 2.0)
    with pytest.raises(ConfigError, match="mode.generations"):
        with_overrides(base, mode={"generations": 0})
    with pytest.raises(ConfigError, match="selection.priorities"):
        with_overrides(base, selection={"priorities": [1, 2]})
    # targets: names and vectors, through to_dict and back (what a checkpoint compares)
    cfg = with_overrides(base, mode={"targets": ["k2", [2.5, 0, 3e-4, 10.3, 3460]]})
    assert cfg.mode.targets == ("K2", (2.5, 0.0, 3e-4, 10.3, 3460.0))
    assert with_overrides(cfg, mode={}).mode == cfg.mode
    arr = with_overrides(base, mode={"targets": [np.array([2.5, 0, 3e-4, 10.3, 3460])]})
    assert arr.mode.targets == ((2.5, 0.0, 3e-4, 10.3, 3460.0),)
    json.dumps(replace(base, mode=replace(base.mode, targets=(np.ones(5),))).to_dict())
    # the paper's candidates are targets of the UUV design only, also through the overrides
    plant = {"A": [[-1.0]], "B": [[1.0]], "C": [[1.0]]}
    custom = config_from_dict({"name": "mine", "plant": plant})
    with pytest.raises(ConfigError, match="K2 is a paper candidate of the UUV design only"):
        with_overrides(custom, mode={"targets": ["K2"]})
    # a name set in code need not be an identifier
    assert with_overrides(replace(base, name="uuv-2"), mode={"seed": 1}).name == "uuv-2"


def test_public_api_names_resolve():
    """Every name in ``jaxmode.__all__`` exists, and the pipeline is public (no private
    imports needed to run a design from Python, as the notebooks and README do)."""
    import jaxmode as jm

    assert [n for n in jm.__all__ if not hasattr(jm, n)] == []
    assert len(set(jm.__all__)) == len(jm.__all__)
    pipeline = {"Problem", "design", "select", "validate_and_report", "load_config"}
    assert pipeline <= set(jm.__all__)


def test_a_small_but_real_path_to_the_tracked_output_is_accepted():
    # a review (2026-12-24): the first version of the check scaled A^k B by max|A|^k, so a
    # force on the first of three masses (springs 1e5 N/m) reaching the third faded below its
    # threshold and a stable plant (DC gain 1e-5) was refused. A realization whose transfer
    # function cancels exactly (two modes, equal and opposite residues) is still refused
    k, c = 1e5, 10.0
    Km = k * np.array([[2, -1, 0], [-1, 2, -1], [0, -1, 1.0]])
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-Km, -Km * (c / k)]])
    B = np.zeros((6, 1))
    B[3, 0] = 1.0
    C = np.zeros((1, 6))
    C[0, 2] = 1.0
    plant = {"A": A.tolist(), "B": B.tolist(), "C": C.tolist()}
    assert config_from_dict({"name": "masses", "plant": plant}).name == "masses"
    T = np.linalg.qr(np.random.default_rng(0).standard_normal((2, 2)))[0]  # a rotated basis
    zero = {"A": (T @ np.diag([-1.0, -1.0]) @ T.T).tolist(), "B": (T @ [[1.0], [1.0]]).tolist(),
            "C": ([[1.0, -1.0]] @ T.T).tolist()}  # fmt: skip
    with pytest.raises(ConfigError, match="no input reaches output 0"):
        config_from_dict({"name": "cancel", "plant": zero})


def test_hv_reference_is_the_configured_one_and_resumes_old_checkpoints():
    # [selection] hv_reference replaces the default reference point of the reported HV (whose
    # actuator peak, 1e5, is the UUV's newtons); left out, the default, and a checkpoint's
    # settings then do not carry the key (checkpoints written before it existed resume)
    from jaxmode.pipeline._design import _fingerprinted, hv_reference
    from jaxmode.pipeline._problem import Problem

    raw = {
        "name": "pendulum",
        "plant": {"A": [[0.0, 1.0], [4.0, -0.5]], "B": [[0.0], [1.0]], "C": [[1.0, 0.0]]},
        "uncertainty": {"n_plants": 4},
        "weights": {"integrators": [True]},
        "simulation": {"track": 0, "horizon": 10.0},
    }
    base = config_from_dict(raw)
    sim = Problem.from_config(base).sim  # the horizon as the time grid ends, the reference step
    default = [sim.horizon, 100.0, abs(sim.r_amplitude), sim.horizon, 1e5]
    np.testing.assert_array_equal(hv_reference(Problem.from_config(base)), default)
    ref = [10.0, 100.0, 1.0, 10.0, 50.0]
    cfg = config_from_dict({**raw, "selection": {"hv_reference": ref}})
    assert cfg.selection.hv_reference == tuple(ref)
    np.testing.assert_array_equal(hv_reference(Problem.from_config(cfg)), ref)
    # through results.json's settings and back
    again = config_from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert again.selection.hv_reference == tuple(ref)
    assert config_from_dict(json.loads(json.dumps(base.to_dict()))).selection.hv_reference is None
    assert "hv_reference" not in _fingerprinted(base.to_dict())["selection"]
    assert list(_fingerprinted(cfg.to_dict())["selection"]["hv_reference"]) == ref
    # the default written out is the default: the same fingerprint as leaving it out
    spelled = config_from_dict({**raw, "selection": {"hv_reference": default}})
    assert _fingerprinted(spelled.to_dict(), np.array(default)) == _fingerprinted(base.to_dict())
    assert "hv_reference" in _fingerprinted(cfg.to_dict(), np.array(default))["selection"]


def test_sizes_and_horizons_real_use_needs_are_accepted():
    """The bounds of 2026-12-24 leave room: 10 000 plants or candidates (benchmarks/scaling.py
    evaluates 10 000), 100 000 steps, a horizon of days for the UUV, a scaled tracked output."""
    assert config_from_dict({"uncertainty": {"n_plants": 10_000}}).uncertainty.n_plants == 10_000
    assert config_from_dict({"mode": {"pop_size": 10_000}}).mode.pop_size == 10_000
    assert config_from_dict({"simulation": {"n_steps": 100_000}}).simulation.n_steps == 100_000
    assert config_from_dict({"simulation": {"horizon": 1e6}}).simulation.horizon == 1e6
    plant = {"A": [[-1.0]], "B": [[1.0]], "C": [[57.3]]}
    assert config_from_dict({"name": "deg", "plant": plant}).plant.C[0, 0] == 57.3


def test_the_readme_example_config_loads(tmp_path):
    """README's "Another plant" TOML loads as written (a review found it out of step: a 20 s
    horizon for a 75 s plant and an actuator reference point below every design's peak)."""
    from pathlib import Path

    from jaxmode.pipeline._config import load_config

    text = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
    section = text[text.index("## Another plant") :]
    start = section.index("```toml\n") + len("```toml\n")
    body = section[start : section.index("\n```", start)]
    path = tmp_path / "column.toml"
    path.write_text(body, encoding="utf-8")
    cfg = load_config(path)
    assert cfg.name == "column" and cfg.simulation.horizon == 80.0
    assert len(cfg.mode.targets) == 1
    assert cfg.selection.hv_reference == (80.0, 10.0, 1.0, 80.0, 20.0)
    # the target's settling times lie inside the horizon, where they can bind
    assert max(cfg.mode.targets[0][0], cfg.mode.targets[0][3]) < cfg.simulation.horizon
