"""Shared fixtures. Importing jaxmode turns on float64 before any test builds an array.

Most of the suite's time is XLA compiling. Every test process — this one, pytest-xdist's
workers, and the subprocesses the tests start (the CLI, the notebooks' kernels, the two-device
run) — shares one persistent compilation cache, so a program compiled once is loaded wherever
the same program comes back: a new ``Problem`` of the same shapes, another worker, a notebook.
The folder is ``.jax_cache/tests`` in the checkout (``$JAXMODE_CACHE_DIR`` overrides it); a fresh
clone starts cold, and a rerun is served from disk. ``JAXMODE_NO_CACHE=1`` runs the suite
without it.
"""

import functools
import os
from pathlib import Path


def _pin_worker_to_one_cpu() -> None:
    """Under pytest-xdist, pin each worker (and the subprocesses it starts) to its own CPU.

    Each JAX process sizes its thread pools to the CPUs it may run on; two workers on two
    cores then run four or more busy threads, and the oversubscribed processes slow each other
    far more than a fair share: notebook 01 next to the refinement module took 235 s unpinned,
    111 s pinned (alone: 71 s), with the refinement module's time unchanged. Done here, before
    numpy and jax start their threads (threads inherit the affinity of their creator)."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")
    n_workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "0") or 0)
    if not (worker.startswith("gw") and hasattr(os, "sched_setaffinity")):
        return
    cpus = sorted(os.sched_getaffinity(0))
    if 1 < n_workers <= len(cpus):
        os.sched_setaffinity(0, {cpus[int(worker[2:]) % len(cpus)]})


_pin_worker_to_one_cpu()

import control  # noqa: E402  (after the CPU pinning above)
import jax  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

#: Size limit of the suite's cache folder (the same for this process and its subprocesses).
_MAX_BYTES = 4 * 1024**3
_CACHE = os.environ.setdefault(
    "JAXMODE_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".jax_cache" / "tests")
)
# (importing jaxmode's modules starts no JAX backend: the flags below still take effect)
from jaxmode.pipeline._cache import disabled_by_env, env_flag  # noqa: E402
from jaxmode.pipeline._xlaflags import ENV_OFF, _user_flags  # noqa: E402

if not disabled_by_env():  # JAXMODE_NO_CACHE, read as the library reads it
    # JAX reads these when a subprocess imports it; the values match jaxmode.enable_cache
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", _CACHE)
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")
    os.environ.setdefault("JAX_COMPILATION_CACHE_MAX_SIZE", str(_MAX_BYTES))

#: LLVM's optimization level for every program of the suite (XLA's default is 2). The suite is
#: mostly compiling, and level 1 compiles faster; the pipeline already compiles its synthesis,
#: margin, e_ss and the design's ask and tell at level 1 (jaxmode/pipeline/_xlaflags.py), and
#: the other programs differ from level 2 at rounding level only (the simulation runs 22 %
#: slower there, which the suite does not notice). Fresh clone, 2 workers, cold cache, one
#: run after the other (2026-12-24): 503 s (971 s of test time) at XLA's levels, 459 s (889 s)
#: with this; the engine, LTI and margin modules gain most (test_default_engine 73 → 55 s,
#: test_margin 37 → 24 s). Every bit-for-bit check of the suite compares programs compiled
#: alike, so it holds at either level; level 0 compiles faster still but breaks them (a scan
#: and its host loop then differ at 2e-16). Set in XLA_FLAGS before anything is computed, so
#: the subprocesses (CLI, notebooks) inherit it; ``JAXMODE_XLA_DEFAULTS=1`` (XLA's settings
#: throughout) or a level already in XLA_FLAGS leaves it out. With it, ``low_opt_options()``
#: yields to the flag and no program gets per-program options, so the two-device run of
#: tests/pipeline/test_sharding.py leaves it out of its XLA_FLAGS: there the stages compile
#: as the command line compiles them (synthesis, margin, e_ss, ask and tell at level 1, the
#: rest at XLA's), plain and inside shard_map's outer jit, and the test checks the options.
SUITE_OPT_LEVEL = "--xla_backend_optimization_level=1"
if not (env_flag(ENV_OFF) or _user_flags(SUITE_OPT_LEVEL.split("=")[0])):
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {SUITE_OPT_LEVEL}".strip()

import jaxmode  # noqa: E402  (enables jax_enable_x64)

# XLA's elemental IR emitters on the CPU, as the command line compiles (set in XLA_FLAGS
# before anything is computed, so the workers' subprocesses inherit it too): the same
# programs compile about a quarter faster and run as fast, results agree to rounding
# (jaxmode/pipeline/_xlaflags.py). The suite on two workers, cold cache, one run after the
# other on this machine: 765 s with XLA's defaults, 524 s with this. JAXMODE_XLA_DEFAULTS=1
# keeps the defaults.
jaxmode.enable_fast_compile()

if "JAX_COMPILATION_CACHE_DIR" in os.environ:
    jaxmode.enable_cache(os.environ["JAX_COMPILATION_CACHE_DIR"], max_bytes=_MAX_BYTES)


@pytest.fixture(autouse=True)
def _cache_settings_stay_per_test():
    """Undo what an in-process CLI call leaves switched on for the rest of the worker.

    ``jaxmode design`` / ``refine`` start with ``enable_cache(min_compile_seconds=0,
    store_stages=True)``; called through typer's ``CliRunner`` it would leave every later test
    of the worker exporting its population stages (a few seconds more at each first compile,
    :func:`jaxmode.enable_cache`) and writing every small program to disk. A test that changes
    the cache settings gets the suite's own back afterwards (folder, threshold, store off)."""

    def state():
        info = jaxmode.cache_info()
        return info.path, jax.config.jax_persistent_cache_min_compile_time_secs, info.store_stages

    before = state()
    yield
    if state() != before:
        folder, min_s, store = before
        if folder:
            jaxmode.enable_cache(
                folder, max_bytes=_MAX_BYTES, min_compile_seconds=min_s, store_stages=store
            )
        else:
            jaxmode.disable_cache()


def random_stable_ss(rng: np.random.Generator, n: int, m: int, p: int, strictly_proper=False):
    """A random stable continuous system (python-control's rss with a seeded generator)."""
    # rss draws from numpy's global RNG; seed it from our generator for reproducibility
    np.random.seed(int(rng.integers(0, 2**31 - 1)))  # noqa: NPY002
    sys = control.rss(n, p, m, strictly_proper=strictly_proper)
    return sys


@functools.cache
def uuv_problem():
    """The default UUV problem with 8 perturbed plants, one per test process.

    Its synthesis stage does not depend on the plant set, so ``uuv_problem().synthesize(θ)``
    runs the same compiled program as every default UUV problem at that chunk size (8 rows for
    up to 8 candidates): the modules that synthesize the paper's candidates share it, through
    the persistent cache, with each other and with test_ess and the quick generation benchmark
    (one compile of 15–25 s instead of one per module)."""
    from jaxmode.pipeline._config import config_from_dict
    from jaxmode.pipeline._problem import Problem

    return Problem.from_config(config_from_dict({"uncertainty": {"n_plants": 8}}))


#: Weights of :func:`slow_plant_problem` (θ = [k, z, p, g]: W1 = k (s + z)/(s + p), W2 = g);
#: the first two rows have their ν-gap supremum at ω = 0, below that problem's grid.
SLOW_THETA = np.array([[2.0, 0.5, 1.0, 1.0], [5.0, 0.05, 2.0, 0.5], [1.0, 1.0, 0.1, 2.0]])


@functools.cache
def slow_plant_problem():
    """A slow first-order plant (pole at 0.01 rad/s, 6 plants within ±30 %) on a caller's
    64-point grid from 0.1 rad/s: the ν-gap stage's dense path, where the limits beyond the
    grid (ω = 1e-9 and 1e12 rad/s) decide the value."""
    from jaxmode.pipeline._config import config_from_dict
    from jaxmode.pipeline._problem import Problem

    cfg = config_from_dict({
        "name": "slow",
        "plant": {"A": [[-0.01]], "B": [[0.01]], "C": [[1.0]]},
        "uncertainty": {"percent": 30.0, "n_plants": 6, "seed": 0},
        "weights": {"integrators": [False], "lower": [0.0] * 4, "upper": [20.0, 1.0, 10.0, 10.0]},
        "simulation": {"track": 0, "step": 1.0, "horizon": 20.0, "n_steps": 400},
    })  # fmt: skip
    return Problem.from_config(cfg, omega=np.logspace(-1.0, 2.0, 64))


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)


#: The slowest groups, slowest first, with their seconds in a fresh clone on 2 cores (pytest
#: --durations=0 summed per group, 2026-12-15: 1 159 s of work on two workers). Workers take
#: groups in collection order (``make test`` passes ``--no-loadscope-reorder``: xdist otherwise
#: sorts groups by test count), so starting the long ones first keeps one worker from finishing
#: minutes after the other (longest processing time first, Graham 1969); every other module
#: follows in collection order. Notebook 01 stands right after test_pipeline, whose group it
#: joins (:data:`_SAME_GROUP`): together they are the longest group.
SLOW_GROUPS = (
    ("tests/pipeline/test_pipeline.py", 107),
    ("tests/test_notebooks.py::test_notebook_executes[01_uuv_pareto.ipynb]", 50),
    ("tests/pipeline/test_refine.py", 96),
    ("tests/test_notebooks.py::test_notebook_executes[02_your_plant.ipynb]", 96),
    ("tests/pipeline/test_sharding.py", 83),
    ("tests/robust/test_lsdp.py", 67),
    ("tests/moo/test_default_engine.py", 66),
    ("tests/lti/test_lti.py", 64),
    ("tests/robust/test_margin.py", 48),
    ("tests/moo/test_mode.py", 47),
    ("tests/lti/test_hessfr.py", 43),
    ("tests/timedomain/test_simulate.py", 42),
    ("tests/test_verify.py", 41),
)

#: Notebook 01 runs a small UUV design of 2 runs × 8, the shapes of test_pipeline's tiny
#: designs: in test_pipeline's group it runs on the same worker after that module, and its
#: kernel loads those compiled stages from the persistent cache instead of compiling them a
#: second time beside it (its design cell alone on one core: 71 s cold, 37 s after
#: test_pipeline; in the suite the notebook took 81 s, and 50 s once its front of 69 reused
#: the compiled chunk of 16, since 2026-12-20 also the default chunk size CHUNK).
_SAME_GROUP = {
    "tests/test_notebooks.py::test_notebook_executes[01_uuv_pareto.ipynb]": (
        "tests.pipeline.test_pipeline"
    ),
}


def _group(item) -> str:
    if item.nodeid in _SAME_GROUP:
        return _SAME_GROUP[item.nodeid]
    return item.nodeid if "test_notebooks.py" in item.nodeid else item.module.__name__


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (``make test`` runs two workers, ``--dist loadgroup``) a module's
    tests stay on one worker, so its module-scoped fixtures (compiled problems) are built
    once; notebook 02 is a group of its own, and notebook 01 joins test_pipeline's group
    (:data:`_SAME_GROUP`). The slowest groups are collected first (:data:`SLOW_GROUPS`)."""
    rank = {prefix: i for i, (prefix, _) in enumerate(SLOW_GROUPS)}

    def order(item):
        for prefix, i in rank.items():
            if item.nodeid == prefix or item.nodeid.startswith(prefix + "::"):
                return i
        return len(rank)

    items.sort(key=order)  # stable: collection order within and after the slow groups
    for item in items:
        item.add_marker(pytest.mark.xdist_group(_group(item)))
