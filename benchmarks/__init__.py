"""Benchmarks: scripts run as ``python -m benchmarks.<name>`` (see ``run_all``).

Importing the package turns on JAX's persistent compilation cache (as the command line does),
so a rerun does not pay for compiling again; ``JAXMODE_NO_CACHE=1`` turns it off, which is how
the cold compile times are measured. Each benchmark's compile figure is therefore a cold
compile only when the cache was off or empty: ``run_all`` prints which.

It also selects XLA's faster-compiling CPU emitters, as the command line does
(:func:`jaxmode.enable_fast_compile`; ``JAXMODE_XLA_DEFAULTS=1`` measures with XLA's defaults).
"""

import time

import jax
import numpy as np

from jaxmode.pipeline._cache import disabled_by_env, enable_cache
from jaxmode.pipeline._xlaflags import enable_fast_compile

enable_fast_compile()
if not disabled_by_env():
    enable_cache()


def median_time(fn, repeats: int) -> float:
    """Median wall time [s] of ``repeats`` calls of a compiled ``fn`` after one warm-up call,
    each awaited with ``block_until_ready``."""
    jax.block_until_ready(fn())  # warm-up
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))
