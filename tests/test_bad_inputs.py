"""The bad-input table of README.md ("Reliability"): one test per row, asserting the message.

Every public entry point, tried with wrong shapes, NaN/inf, empty systems, wrong types and
impossible settings, raises an error that names the argument — no traceback from inside JAX,
no silent wrong number. Keep this table and the README's in step.
"""

import functools

import control
import jax.numpy as jnp
import numpy as np
import pytest
from typer.testing import CliRunner

import jaxmode as jm
from jaxmode.cli import app

G = control.tf([1.0], [1.0, 1.0])
GS = jm.as_ss(G)
K2 = jm.static_gain(jnp.array([[-2.0, 2.0]]))


def _ucl():
    return jm.uss([[jm.ureal("a", -1.0, percent=50)]], [[1.0]], [[1.0]])


@functools.cache
def _tiny_problem():
    """A first-order plant, 2 perturbed plants, 8 frequencies: built in about a second."""
    cfg = jm.config_from_dict(
        {"name": "tiny", "plant": {"A": [[-1.0]], "B": [[1.0]], "C": [[1.0]]},
         "uncertainty": {"n_plants": 2}}
    )  # fmt: skip
    return jm.Problem.from_config(cfg, omega=np.logspace(-1.0, 1.0, 8))


# (entry point, what is wrong, call, exception, message regex)
ROWS = [
    ("ncfsyn", "shape", lambda: jm.ncfsyn(G, np.eye(2)), ValueError, "W1 must have 1 outputs"),
    ("ncfsyn", "NaN", lambda: jm.ncfsyn(control.ss([[np.nan]], [[1.0]], [[1.0]], [[0.0]])),
     ValueError, "G: A contains non-finite"),
    ("ncfsyn", "empty", lambda: jm.ncfsyn(np.zeros((0, 0))), ValueError,
     "G must have at least one input and output"),
    ("ncfsyn", "type", lambda: jm.ncfsyn("G"), TypeError, "G: cannot interpret str"),
    ("ncfsyn", "setting", lambda: jm.ncfsyn(G, factor=0.5), ValueError,
     "factor must be a finite number >= 1"),
    ("ncfsyn", "string factor", lambda: jm.ncfsyn(G, factor="2"), TypeError,
     "factor must be a number >= 1, got '2'"),
    ("ncfsyn", "NaN in omega", lambda: jm.ncfsyn(G, omega=[0.1, np.nan, 10.0]), ValueError,
     "omega must be a 1-D increasing grid of >= 3 finite non-negative values"),
    ("ncfsyn", "a user's SS of bad shapes", lambda: jm.ncfsyn(
        jm.SS(np.ones((2, 2)), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1)))), ValueError,
     "G: B must have 2 rows"),
    ("nugap", "complex", lambda: jm.nugap(np.array([[1j]]), np.array([[0.0]])), TypeError,
     "G1: a static gain is complex; only real systems are supported"),
    ("nugap", "a user's SS with NaN", lambda: jm.nugap(
        jm.SS(np.array([[np.nan]]), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1))), G),
     ValueError, "G1: A contains non-finite entries"),
    ("ss", "complex A", lambda: jm.ss([[-1.0 + 2.0j]], [[1.0]], [[1.0]]), TypeError,
     "A is complex; only real systems are supported"),
    ("nugap", "shape", lambda: jm.nugap(G, np.eye(2)), ValueError,
     "G1 and G2 must have the same I/O sizes"),
    ("nugap", "NaN", lambda: jm.nugap(G, np.array([[np.nan]])), ValueError,
     "G2: D contains non-finite"),
    ("nugap", "empty", lambda: jm.nugap(np.zeros((0, 0)), np.zeros((0, 0))), ValueError,
     "G1 must have at least one input and output"),
    ("nugap", "type", lambda: jm.nugap(G, "x"), TypeError, "G2: cannot interpret str"),
    ("nugap", "setting", lambda: jm.nugap(G, G, omega=[-1.0, 2.0]), ValueError,
     "omega must be a 1-D grid of at least 3 points"),
    ("ncfmargin", "shape", lambda: jm.ncfmargin(G, np.ones((2, 1))), ValueError,
     "K must map the plant's 1 outputs to its 1 inputs"),
    ("ncfmargin", "NaN", lambda: jm.ncfmargin(G, np.nan), ValueError,
     "K: D contains non-finite"),
    ("ncfmargin", "empty", lambda: jm.ncfmargin(np.zeros((0, 0)), np.zeros((0, 0))), ValueError,
     "P must have at least one input and output"),
    ("ncfmargin", "type", lambda: jm.ncfmargin(G, "K"), TypeError, "K: cannot interpret str"),
    ("ncfmargin", "setting", lambda: jm.ncfmargin(G, 1.0, sign=0), ValueError,
     "sign must be -1"),
    ("mussv", "shape", lambda: jm.mussv(np.eye(3), [[1, 0], [1, 0]]), ValueError,
     r"M must have trailing shape \(2, 2\)"),
    ("mussv", "NaN", lambda: jm.mussv(np.full((2, 2), np.nan), [[2, 2]]), ValueError,
     "M contains 4 non-finite entries"),
    ("mussv", "empty", lambda: jm.mussv(np.zeros((0, 2, 2)), [[2, 2]]), ValueError, "M is empty"),
    ("mussv", "type", lambda: jm.mussv("M", [[1, 1]]), TypeError, "M must be a numeric array"),
    ("mussv", "setting", lambda: jm.mussv(np.eye(1), [[0, 0]]), ValueError,
     "blk: a block size of 0"),
    ("robstab", "type", lambda: jm.robstab(G), TypeError, "sys must be an uncertain"),
    ("robstab", "NaN", lambda: jm.robstab(_ucl(), omega=[1.0, np.nan, 2.0]), ValueError,
     "omega must hold at least 3 finite positive"),
    ("robstab", "setting", lambda: jm.robstab(_ucl(), complexify=2.0), ValueError,
     r"complexify must be in \[0, 1\)"),
    ("robstab", "n_iter 0", lambda: jm.robstab(_ucl(), n_iter=0), ValueError,
     "n_iter must be a positive int, got 0"),
    ("robstab", "seed 1.5", lambda: jm.robstab(_ucl(), seed=1.5), ValueError,
     "seed must be a non-negative int, got 1.5"),
    ("ureal", "setting", lambda: jm.ureal("k", 1.0, percent=-5), ValueError,
     "ureal 'k': percent must be positive"),
    ("ureal", "NaN", lambda: jm.ureal("k", np.nan, percent=5), ValueError,
     "ureal 'k': nominal and range must be finite"),
    ("ureal", "type", lambda: jm.ureal(3, 1.0, percent=5), TypeError,
     "name must be a non-empty string"),
    ("ureal", "empty range", lambda: jm.ureal("k", 1.0, range=(2.0, 3.0)), ValueError,
     "need lo < nominal < hi"),
    ("uss", "shape", lambda: jm.uss([[1.0, 2.0]], [[1.0]], [[1.0]]), ValueError,
     "A must be square"),
    ("uss", "NaN", lambda: jm.uss([[np.nan]], [[1.0]], [[1.0]]), ValueError,
     "A contains non-finite"),
    ("uss", "empty", lambda: jm.uss(np.zeros((1, 1)), np.zeros((1, 0)), np.zeros((0, 1))),
     ValueError, "uss needs at least one input and output"),
    ("uss", "type", lambda: jm.uss([["x"]], [[1.0]], [[1.0]]), TypeError,
     "A has entries that are neither numbers nor ureal"),
    ("feedback", "shape", lambda: jm.feedback(G, np.ones((2, 2))), ValueError,
     "feedback: sys2 must map the 1 outputs of sys1"),
    ("feedback", "NaN", lambda: jm.feedback(G, np.nan), ValueError,
     "feedback: sys2: D contains non-finite"),
    ("feedback", "type", lambda: jm.feedback(G, "K"), TypeError,
     "feedback: sys2: cannot interpret str"),
    ("feedback", "setting", lambda: jm.feedback(G, 1, sign=2), ValueError,
     "feedback: sign must be -1"),
    ("feedback", "USS shape", lambda: jm.feedback(_ucl(), np.ones((2, 2))), ValueError,
     "feedback: K must map 1 outputs to 1 inputs"),
    ("simulate", "shape", lambda: jm.simulate(GS, K2, jnp.ones((10, 2)), None, 0.01),
     ValueError, "r must have 1 columns"),
    ("simulate", "NaN", lambda: jm.simulate(GS, K2, jnp.full((10, 1), jnp.nan), None, 0.01),
     ValueError, "r contains non-finite values"),
    ("simulate", "type", lambda: jm.simulate(G, K2, jnp.ones((10, 1)), None, 0.01), TypeError,
     "plant must be a jaxmode.SS"),
    ("simulate", "setting", lambda: jm.simulate(GS, K2, jnp.ones((10, 1)), None, -0.01),
     ValueError, "dt must be a positive step"),
    ("design", "type", lambda: jm.design("cfg"), TypeError, "design: cfg must be a DesignConfig"),
    ("design", "setting", lambda: jm.with_overrides(jm.default_config(), mode={"pop_size": 2}),
     jm.ConfigError, "mode.pop_size: must be ≥ 4"),
    ("load_config", "hv_reference", lambda: jm.with_overrides(
        jm.default_config(), selection={"hv_reference": [20.0, 100.0, 0.2, 20.0, 0.0]}),
     jm.ConfigError, r"selection.hv_reference: every entry must be > 0 \(objective units\)"),
    ("load_config", "hv_reference subnormal", lambda: jm.with_overrides(
        jm.default_config(), selection={"hv_reference": [20.0, 100.0, 0.2, 20.0, 1e-310]}),
     jm.ConfigError, r"selection.hv_reference: every entry must be ≥ 2.23e-308 \(a subnormal"),
    ("load_config", "horizon 1e300", lambda: jm.config_from_dict(
        {"simulation": {"horizon": 1e300}}), jm.ConfigError,
     r"simulation.horizon: 1e\+300 s is too long for this plant: .* slowest time constant "
     r"\(3.32 s.* the horizon must be ≤ 4.7e\+08 s"),
    ("load_config", "horizon of an integrator", lambda: jm.config_from_dict(
        {"name": "integ", "plant": {"A": [[0.0]], "B": [[1.0]], "C": [[1.0]]},
         "simulation": {"horizon": 1e13}}), jm.ConfigError,
     r"simulation.horizon: 1e\+13 s is too long for 2000 steps: .* stability test"),
    ("load_config", "n_plants 1e8", lambda: jm.config_from_dict(
        {"uncertainty": {"n_plants": 1e8}}), jm.ConfigError,
     r"uncertainty.n_plants: must be ≤ 10000 \(each perturbed plant"),
    ("load_config", "n_steps 1e6", lambda: jm.config_from_dict(
        {"simulation": {"n_steps": 10**6}}), jm.ConfigError,
     "simulation.n_steps: must be ≤ 100000"),
    ("design", "population 30 000", lambda: jm.with_overrides(
        jm.default_config(), mode={"pop_size": 30000}), jm.ConfigError,
     r"mode.pop_size / archive_size / runs: .* 26.9 GiB, above the 8 GiB allowed; .* "
     "mode.pop_size must be ≤ 16344"),
    ("load_config", "tracked output of two states", lambda: jm.config_from_dict(
        {"name": "two", "plant": {"A": [[-1.0, 0.0], [0.0, -2.0]], "B": [[1.0], [1.0]],
                                  "C": [[1.0, 1.0]]}}), jm.ConfigError,
     r"simulation.track: output 0 must be one plant state times a nonzero gain \(y = c·x_i\), "
     r"but row 0 of C, \[1.0, 1.0\], has 2 nonzero entries"),
    ("Problem.evaluate", "theta outside the bounds", lambda: _tiny_problem().evaluate(
        np.array([[1.0, 1.0, 1.0, 1.0], [1.0, 600.0, 1.0, 1.0]])), ValueError,
     r"theta\[1, 1\] = 600 lies outside parameter 1's bounds \[0, 500\]"),
    ("load_config", "missing", lambda: jm.load_config("/nonexistent.toml"), FileNotFoundError,
     "config file not found"),
    ("load_config", "type", lambda: jm.load_config(3), TypeError,
     "load_config: path must be a str or Path"),
]  # fmt: skip


@pytest.mark.parametrize("entry, what, call, exc, msg", ROWS, ids=[f"{r[0]}-{r[1]}" for r in ROWS])
def test_bad_input_row(entry, what, call, exc, msg):
    with pytest.raises(exc, match=msg):
        call()


def test_load_config_bad_toml(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[weights]\nlower = [1.0]\n")
    with pytest.raises(jm.ConfigError, match="weights.lower: expected 12 entries"):
        jm.load_config(bad)


# the command line: exit code 2 and a one-line message, never a traceback
CLI_ROWS = [
    ("--out is a file", ["design", "--out", "{file}"], "is a file, not a folder"),
    ("--out cannot be created", ["design", "--out", "{file}/sub"], "cannot create the results"),
    ("bad --priorities", ["design", "--priorities", "1,x"], "--priorities: expected comma"),
    ("bad --rule", ["design", "--rule", "best"], "selection.rule"),
    ("missing --config", ["design", "--config", "{dir}/none.toml"], "config file not found"),
    ("refine of a non-folder", ["refine", "{file}"], "is not a folder"),
    ("--devices -1", ["design", "--devices", "-1"],
     "--devices must be ≥ 0 (0: all devices), got -1"),
    ("--devices 1000000", ["design", "--devices", "1000000"], "--devices must be ≤ "),
    ("--pop 2", ["design", "--pop", "2"], "--pop must be ≥ 4 (mode.pop_size), got 2"),
    ("refine --steps -3", ["refine", "{dir}", "--steps", "-3"],
     "--steps must be ≥ 0 (0: none, with --target), got -3"),
    ("refine --steps 0 alone", ["refine", "{dir}", "--steps", "0"],
     "--steps 0 leaves nothing to do"),
    ("integrators on proportional inputs", ["design", "--config", "{dir}/four.toml",
     "--out", "{dir}/out"], "weights.integrators: inputs [0, 2] have proportional columns"),
]  # fmt: skip

# a 2 × 4 plant whose inputs 3 and 4 are 2 × input 1 and −1.5 × input 2 (its perturbation
# groups keep the pairs), with integrators on inputs 1 and 3: the plant sees one combination of
# the two, and every synthesis failed (2026-12-24)
FOUR_TOML = """name = "four"
[plant]
A = [[-0.5, 1.0, 0.0, 0.0], [-1.0, -0.6, 0.3, 0.0], [0.0, 0.0, -2.0, 1.0], [0.2, 0.0, -4.0, -1.5]]
B = [[0.0, 0.0, 0.0, 0.0], [1.0, 0.2, 2.0, -0.3], [0.0, 0.0, 0.0, 0.0], [0.3, 1.0, 0.6, -1.5]]
C = [[1.0, 0, 0, 0], [0, 0, 1.0, 0]]
[uncertainty]
percent = 20.0
B_column_groups = [[0, 2], [1, 3]]
[weights]
integrators = [true, true, true, false]
[simulation]
track = 0
"""


@pytest.mark.parametrize("what, args, msg", CLI_ROWS, ids=[r[0] for r in CLI_ROWS])
def test_cli_bad_input_row(tmp_path, what, args, msg):
    f = tmp_path / "a_file"
    f.write_text("x")
    (tmp_path / "four.toml").write_text(FOUR_TOML)
    args = [a.format(file=f, dir=tmp_path) for a in args]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 2, r.output
    assert msg in r.output and "Traceback" not in r.output
