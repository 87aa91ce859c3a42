"""The surrogate Jacobian of ``jaxmode refine``: trace, compile and call, implicit vs traced CARE.

Run ``python -m benchmarks.refine [--traced] [--json OUT]``.

* ``jaxmode.pipeline._surrogates.make_value_and_jacobian`` of the UUV problem with 8 perturbed
  plants (the problem ``tests/pipeline/test_refine.py`` uses), on 8 candidates: the paper's K2
  and K4 and six scalings of K4 by 0.9 … 1.1. Trace and lowering (``lower``) and XLA's
  compile (``compile``) are timed apart, then the median of 5 calls after a warm-up
  (``benchmarks.median_time``).
* ``--traced``: the same with the Riccati tangent traced through the solver's iterations (the
  balancing, the Newton sign iteration, the Kleinman steps) instead of its implicit-function
  JVP (``jaxmode.lti._riccati._care_reduced_jvp``): the way it was before 2026-12-17. Run the
  two side by side (``taskset -c 0`` / ``-c 1``) with ``JAXMODE_NO_CACHE=1`` for cold compiles,
  and compare the Jacobians they write with ``--npy``.
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks import median_time
from jaxmode.pipeline._config import config_from_dict
from jaxmode.pipeline._problem import Problem
from jaxmode.pipeline._surrogates import make_value_and_jacobian
from jaxmode.pipeline._xlaflags import fast_compile_info
from jaxmode.plants import uuv


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--traced", action="store_true", help="trace the CARE tangent (old way)")
    ap.add_argument("--quick", action="store_true", help="accepted for run_all (already small)")
    ap.add_argument("--json", help="write the figures here")
    ap.add_argument("--npy", help="write the Jacobian (dS, dz) here, for comparisons")
    args = ap.parse_args(argv)
    if args.traced:
        from jaxmode.lti import _riccati

        _riccati._care_reduced = _riccati._care_reduced.fun  # the undecorated solver

    prob = Problem.from_config(config_from_dict({"uncertainty": {"n_plants": 8}}))
    K = uuv.paper_candidates()
    theta = jnp.asarray(np.stack([K[1], K[3], *(K[3] * np.linspace(0.9, 1.1, 6)[:, None])]))
    fn = make_value_and_jacobian(prob)
    t0 = time.perf_counter()
    lowered = fn.lower(theta, prob.data)
    t1 = time.perf_counter()
    compiled = lowered.compile()
    t2 = time.perf_counter()
    out = jax.block_until_ready(compiled(theta, prob.data))
    call_s = median_time(lambda: compiled(theta, prob.data), 5)
    res = {
        "care_tangent": "traced" if args.traced else "implicit",
        "trace_lower_s": t1 - t0,
        "compile_s": t2 - t1,
        "call_s": call_s,
        "ok": int(np.asarray(out.ok).sum()),
        "xla_fast_compile": fast_compile_info(),
    }
    print(
        f"surrogate Jacobian, 8 candidates × 12 parameters (CARE tangent {res['care_tangent']}): "
        f"trace+lower {res['trace_lower_s']:.1f} s, compile {res['compile_s']:.1f} s, "
        f"call {1e3 * res['call_s']:.0f} ms, {res['ok']}/8 ok"
    )
    if args.npy:
        np.save(args.npy, np.concatenate([np.asarray(out.dS).ravel(), np.asarray(out.dz).ravel()]))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
