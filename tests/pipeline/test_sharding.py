"""Population sharding (jaxmode.pipeline._sharding): sharded evaluation and design equal unsharded.

The two-device runs happen in a SUBPROCESS with
``XLA_FLAGS=--xla_force_host_platform_device_count=2``: the flag is read when jax initializes
its CPU backend, and this test process already has one device.
"""

import json
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmode.pipeline._sharding import padded_size, population_mesh, shard_population
from tests.conftest import SUITE_OPT_LEVEL

SCRIPT = textwrap.dedent(
    """
    import json, sys
    import jax, numpy as np
    import jaxmode  # noqa: F401  (float64)
    from jaxmode.pipeline._config import config_from_dict
    from jaxmode.pipeline._design import design
    from jaxmode.pipeline._problem import Problem
    from jaxmode.pipeline._sharding import evaluate_sharded, population_mesh, shard_population

    out = {"n_devices": len(jax.devices())}
    # padding to a multiple of the device count and the placement of the rows
    xs, n = shard_population(jax.numpy.arange(10.0).reshape(5, 2), population_mesh(2))
    out["pad_shape"] = list(xs.shape)
    out["pad_n"] = n
    out["pad_devices"] = len(xs.sharding.device_set)
    out["pad_rows"] = np.asarray(xs).tolist()

    # a first-order SISO plant: the sharding is plant-agnostic, and its stages compile in
    # about 60 % of the UUV's time (this process shares no compiled program with the suite:
    # two devices change every cache key); every row of the uniform box is feasible here
    cfg = config_from_dict({
        "name": "siso",
        "plant": {"A": [[-1.0]], "B": [[1.0]], "C": [[1.0]]},
        "uncertainty": {"percent": 20.0, "n_plants": 8, "seed": 0},
        "weights": {"integrators": [True], "lower": [0.0] * 4, "upper": [20.0, 1.0, 10.0, 10.0]},
        "simulation": {"track": 0, "step": 1.0, "horizon": 20.0, "n_steps": 400},
        "mode": {"runs": 1, "generations": 2, "pop_size": 8, "archive_size": 8, "alpha": 8,
                 "reduce_to": 3},
    })
    prob = Problem.from_config(cfg)
    rng = np.random.default_rng(3)
    lo, hi = prob.bounds
    th = rng.uniform(lo, hi, size=(7, len(lo)))
    th[0] = 0.0  # a degenerate row (every weight 0: not stabilizable) next to feasible ones
    ev1 = jax.tree_util.tree_map(np.asarray, prob.evaluate(th))
    ev2 = evaluate_sharded(prob, th, devices=2)
    out["eval_devices"] = len(ev2.F.sharding.device_set)
    ev2 = jax.tree_util.tree_map(np.asarray, ev2)
    out["eval_max_abs"] = max(
        float(np.max(np.abs(np.where(np.isfinite(a), a, 0) - np.where(np.isfinite(b), b, 0))))
        for a, b in ((ev1.F, ev2.F), (ev1.G, ev2.G), (ev1.gamma_min, ev2.gamma_min),
                     (ev1.margin, ev2.margin), (ev1.nugap, ev2.nugap))
    )
    out["eval_same_pattern"] = bool(
        np.array_equal(np.isfinite(ev1.F), np.isfinite(ev2.F))
        and np.array_equal(ev1.reason, ev2.reason) and np.array_equal(ev1.ok, ev2.ok)
        and np.array_equal(ev1.nugap_index, ev2.nugap_index)
    )
    out["n_ok"] = int(ev1.ok.sum())
    # this process compiles with the command line's per-program options (the suite's own
    # LLVM level is left out of its XLA_FLAGS, see two_device_run): the stages and the
    # shard_map's outer jit below carry them
    from jaxmode.pipeline import _xlaflags
    out["low_opt"] = _xlaflags.low_opt_options()
    out["stage_options"] = {s.name: s.compiler_options for s in prob._stored_stages}
    # a one-device mesh takes the shard_map path (the GPU/TPU one), whose outer jit carries
    # the ν-gap stage's compiler options (jax.jit refuses them on an inner jit)
    ev3 = jax.tree_util.tree_map(np.asarray, evaluate_sharded(prob, th, devices=1))
    out["mesh1_max_abs"] = max(
        float(np.max(np.abs(np.where(np.isfinite(a), a, 0) - np.where(np.isfinite(b), b, 0))))
        for a, b in ((ev1.F, ev3.F), (ev1.G, ev3.G), (ev1.nugap, ev3.nugap))
    )
    out["mesh1_same_pattern"] = bool(
        np.array_equal(np.isfinite(ev1.F), np.isfinite(ev3.F)) and np.array_equal(ev1.ok, ev3.ok)
    )

    # count the traces of the MODE tell (the design's jitted ask and tell are shared by the
    # designs of a process, _design._batched_ask_tell)
    from jaxmode.moo import _mode
    tell, traces = _mode.tell, []
    _mode.tell = lambda *a: (traces.append(1), tell(*a))[1]
    r1 = design(cfg, problem=prob)
    r2 = design(cfg, problem=prob, devices=2)
    _mode.tell = tell
    out["tell_traces"] = len(traces)
    a1, a2 = r1.state.mode.archive, r2.state.mode.archive
    out["archive_valid"] = int(np.asarray(a1.valid).sum())
    out["archive_same_valid"] = bool(np.array_equal(np.asarray(a1.valid), np.asarray(a2.valid)))
    out["archive_x_max_abs"] = float(np.max(np.abs(np.asarray(a1.x) - np.asarray(a2.x))))
    f1, f2 = np.asarray(a1.F), np.asarray(a2.F)
    out["archive_F_max_abs"] = float(np.max(np.abs(np.where(np.isfinite(f1), f1 - f2, 0))))
    out["archive_F_inf_same"] = bool(np.array_equal(np.isfinite(f1), np.isfinite(f2)))
    out["front_equal"] = bool(np.array_equal(r1.front_x, r2.front_x))
    out["selected_equal"] = r1.selected == r2.selected
    # targets (the ES's rows are drawn on the host, before the mesh's evaluation): the same
    # draws, front and champions on two devices as on one; a target out of reach draws in
    # every generation
    from dataclasses import replace
    far = tuple(float(v) for v in 0.01 * np.min(r1.front.F, axis=0))
    aimed = replace(cfg, mode=replace(cfg.mode, targets=(far,), target_trials=2))
    t1, t2 = design(aimed, problem=prob), design(aimed, problem=prob, devices=2)
    keys = ("reached_generation", "trials", "achievement")
    out["targets_one"] = [[t[k] for k in keys] for t in t1.targets]
    out["targets_two"] = [[t[k] for k in keys] for t in t2.targets]
    out["targets_front_equal"] = bool(np.array_equal(t1.front_x, t2.front_x))
    out["targets_moved_front"] = not np.array_equal(t1.front_x, r1.front_x)
    # a design under another default device does not take the tell compiled for the first
    # (kept by argument signature, placements included): its state stays on that device
    with jax.default_device(jax.devices()[1]):
        r3 = design(cfg, problem=prob)
    out["other_device"] = sorted(str(d) for d in r3.state.mode.archive.F.devices())
    out["second_device"] = str(jax.devices()[1])
    out["other_device_same_front"] = bool(np.array_equal(r1.front_x, r3.front_x))
    print("RESULT" + json.dumps(out))
    """
)


@pytest.fixture(scope="module")
def two_device_run():
    env = dict(os.environ)
    # without the suite's LLVM level (conftest.SUITE_OPT_LEVEL): the suite's one run of the
    # per-program compiler options the command line compiles with (synthesis, margin, e_ss,
    # ask and tell at level 1, the rest at XLA's), plain and inside shard_map's outer jit
    flags = [f for f in env.get("XLA_FLAGS", "").split() if f != SUITE_OPT_LEVEL]
    env["XLA_FLAGS"] = " ".join([*flags, "--xla_force_host_platform_device_count=2"])
    env["JAX_PLATFORMS"] = "cpu"
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT")][-1]
    return json.loads(line[len("RESULT") :])


# two full pipeline compiles in a fresh process (unsharded 8 rows, per-device 4 rows)
@pytest.mark.slow
def test_two_devices_visible_and_padding(two_device_run):
    r = two_device_run
    assert r["n_devices"] == 2
    # 5 rows on 2 devices: padded to 6 with a copy of the first row, 5 kept
    assert r["pad_shape"] == [6, 2] and r["pad_n"] == 5 and r["pad_devices"] == 2
    assert r["pad_rows"] == [[0, 1], [2, 3], [4, 5], [6, 7], [8, 9], [0, 1]]


# two full pipeline compiles in a fresh process (unsharded 8 rows, per-device 4 rows)
@pytest.mark.slow
def test_sharded_evaluation_equals_unsharded(two_device_run):
    r = two_device_run
    assert r["eval_devices"] == 1  # gathered back to the default device
    assert r["n_ok"] >= 5  # most rows evaluate: the comparison is not vacuous
    assert r["eval_same_pattern"]
    # same kernels on the same rows; SPMD partitioning may only reorder nothing per row, so
    # agreement is to rounding (absolute, objectives are O(1e-3..1e4))
    assert r["eval_max_abs"] <= 1e-9
    # at the command line's settings: LLVM level 1 for the synthesis, margin and e_ss only
    low = {"xla_backend_optimization_level": 1}
    assert r["low_opt"] == low
    assert r["stage_options"] == {
        "synthesis": low, "margin": low, "nugap": None, "simulation": None, "ess": low,
        "merge": None,
    }  # fmt: skip
    assert r["mesh1_same_pattern"] and r["mesh1_max_abs"] <= 1e-9


# two full pipeline compiles in a fresh process (unsharded 8 rows, per-device 4 rows)
@pytest.mark.slow
def test_sharded_design_same_archive(two_device_run):
    r = two_device_run
    assert r["archive_valid"] >= 1
    assert r["archive_same_valid"] and r["archive_F_inf_same"]
    assert r["archive_x_max_abs"] == 0.0
    assert r["archive_F_max_abs"] <= 1e-9
    assert r["front_equal"] and r["selected_equal"]
    # ask and tell see the same placements in every generation, sharded or not: the sharded
    # design reuses the tell the first design traced and compiled (before 2026-12-24 each
    # design traced its own, and the sharded one's first generation once more than that)
    assert r["tell_traces"] == 1
    assert r["other_device"] == [r["second_device"]] and r["other_device_same_front"]
    # [mode] targets under devices=: the ES's trials (2 of 8 rows in each of the 2
    # generations) and its champion are the same sharded or not, and they change the design
    assert r["targets_one"] == r["targets_two"]
    ((reached, trials, achievement),) = r["targets_one"]
    assert reached is None and trials == 2 * 2 and achievement > 0
    assert r["targets_front_equal"] and r["targets_moved_front"]


def test_mesh_arguments_validated():
    assert population_mesh().devices.size == len(jax.devices())
    assert population_mesh(0).devices.size == len(jax.devices())
    assert population_mesh(jax.devices()[:1]).devices.size == 1
    with pytest.raises(ValueError, match="devices"):
        population_mesh(len(jax.devices()) + 1)
    with pytest.raises(ValueError, match="devices"):
        population_mesh(-1)
    with pytest.raises(TypeError, match="devices"):
        population_mesh("2")
    with pytest.raises(TypeError, match="devices"):
        population_mesh(True)


def test_padded_size_and_single_device_shard():
    assert [padded_size(p, 4) for p in (1, 4, 5, 8, 9)] == [4, 4, 8, 8, 12]
    x = jnp.arange(6.0).reshape(3, 2)
    xs, n = shard_population(x, population_mesh(1))
    assert n == 3 and np.array_equal(np.asarray(xs), np.asarray(x))
