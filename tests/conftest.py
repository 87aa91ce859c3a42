"""Shared fixtures. Importing jaxmode turns on float64 before any test builds an array.

Most of the suite's time is XLA compiling. Every test process — this one, pytest-xdist's
workers, and the subprocesses the tests start (the CLI, the notebooks' kernels, the two-device
run) — shares one persistent compilation cache, so a program compiled once is loaded wherever
the same program comes back: a new ``Problem`` of the same shapes, another worker, a notebook.
The folder is ``.jax_cache/tests`` in the checkout (``$JAXMODE_CACHE_DIR`` overrides it); a fresh
clone starts cold, and a rerun is served from disk. ``JAXMODE_NO_CACHE=1`` runs the suite
without it.
"""

import os
from pathlib import Path

import control
import numpy as np
import pytest

_CACHE = os.environ.setdefault(
    "JAXMODE_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".jax_cache" / "tests")
)
if os.environ.get("JAXMODE_NO_CACHE", "").strip().lower() not in {"1", "true", "yes", "on"}:
    # JAX reads these when a subprocess imports it; the values match jaxmode.enable_cache
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", _CACHE)
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")
    os.environ.setdefault("JAX_COMPILATION_CACHE_MAX_SIZE", str(4 * 1024**3))

import jaxmode  # noqa: E402  (enables jax_enable_x64)

if "JAX_COMPILATION_CACHE_DIR" in os.environ:
    jaxmode.enable_cache(os.environ["JAX_COMPILATION_CACHE_DIR"], max_bytes=4 * 1024**3)


def random_stable_ss(rng: np.random.Generator, n: int, m: int, p: int, strictly_proper=False):
    """A random stable continuous system (python-control's rss with a seeded generator)."""
    # rss draws from numpy's global RNG; seed it from our generator for reproducibility
    np.random.seed(int(rng.integers(0, 2**31 - 1)))  # noqa: NPY002
    sys = control.rss(n, p, m, strictly_proper=strictly_proper)
    return sys


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)


#: The slowest groups, slowest first, with their seconds in a fresh clone on 2 cores (pytest
#: --durations, summed per group). Workers take groups in collection order (``make test``
#: passes ``--no-loadscope-reorder``: xdist otherwise sorts groups by test count), so starting the
#: long ones first keeps one worker from finishing minutes after the other (longest
#: processing time first, Graham 1969); every other module follows in collection order.
SLOW_GROUPS = (
    ("tests/pipeline/test_refine.py", 180),
    ("tests/pipeline/test_pipeline.py", 130),
    ("tests/test_notebooks.py::test_notebook_executes[01_uuv_pareto.ipynb]", 110),
    ("tests/test_notebooks.py::test_notebook_executes[02_your_plant.ipynb]", 85),
    ("tests/pipeline/test_sharding.py", 70),
    ("tests/test_verify.py", 50),
    ("tests/test_benchmarks.py", 50),
    ("tests/robust/test_lsdp.py", 45),
    ("tests/robust/test_robstab.py", 40),
    ("tests/lti/test_lti.py", 40),
    ("tests/robust/test_nugap.py", 35),
)


def _group(item) -> str:
    return item.nodeid if "test_notebooks.py" in item.nodeid else item.module.__name__


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (``make test`` runs two workers, ``--dist loadgroup``) a module's
    tests stay on one worker, so its module-scoped fixtures (compiled problems) are built
    once; the notebooks, which share nothing, may run on both workers. The slowest groups
    are collected first (:data:`SLOW_GROUPS`)."""
    rank = {prefix: i for i, (prefix, _) in enumerate(SLOW_GROUPS)}

    def order(item):
        for prefix, i in rank.items():
            if item.nodeid == prefix or item.nodeid.startswith(prefix + "::"):
                return i
        return len(rank)

    items.sort(key=order)  # stable: collection order within and after the slow groups
    for item in items:
        item.add_marker(pytest.mark.xdist_group(_group(item)))
