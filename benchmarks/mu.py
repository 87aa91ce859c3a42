"""Benchmark: batched mussv (JAX) against slycot's AB13MD on the UUV closed loop's M(jω),
and the full robstab of the paper's K2 loop.

    python -m benchmarks.mu [--quick] [--json OUT] [--png FIG]

AB13MD (the baseline) runs in the same process, one frequency at a time. Compile time of the
jitted kernel is reported apart from the steady-state time (minimum of repeats).
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np
import slycot

import jaxmode as jm
from jaxmode.plants import uuv
from jaxmode.robust import _robstab as R


def k2_loop():
    syn = jm.synthesize(jm.as_ss(uuv.nominal_plant()), jm.PaperWeights(), uuv.paper_candidates()[1])
    return uuv.uncertain_plant().feedback(syn.Ks.to_control(), sign=-1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", default=None)
    ap.add_argument("--png", default=None)
    args = ap.parse_args()
    n_w = 48 if args.quick else 192
    cl = k2_loop()
    A0, Bw, Cz, Dzw, blocks, _ = cl.stability_lft()
    L = tuple(jnp.asarray(x) for x in (A0, Bw, Cz, Dzw))
    omega = np.logspace(-3, 3, n_w)
    Ms = np.asarray(jax.vmap(lambda w: R._m_of_w(L, w))(jnp.asarray(omega)))
    blk = [[-1, 0]] * len(blocks)

    t = time.perf_counter()
    jax.block_until_ready(jm.mussv(Ms, blk))
    first = time.perf_counter() - t
    runs = []
    for _ in range(3):
        t = time.perf_counter()
        res = jax.block_until_ready(jm.mussv(Ms, blk))
        runs.append(time.perf_counter() - t)
    t_jax = min(runs)

    t = time.perf_counter()
    ref = np.array(
        [slycot.ab13md(M, np.ones(len(blk), int), np.ones(len(blk), int))[0] for M in Ms]
    )
    t_ref = time.perf_counter() - t
    rel = np.asarray(res.upper) / ref - 1

    t = time.perf_counter()
    rs = jm.robstab(cl, n_directions=64 if args.quick else 256)
    t_rs = time.perf_counter() - t
    out = {
        "device": str(jax.devices()[0]),
        "n_frequencies": n_w,
        "mussv_compile_s": first - t_jax,
        "mussv_s": t_jax,
        "ab13md_s": t_ref,
        "upper_vs_ab13md_rel_max": float(np.max(rel)),
        "upper_vs_ab13md_rel_min": float(np.min(rel)),
        "robstab_s_incl_compile": t_rs,
        "margin_lower": rs.lower,
        "margin_upper": rs.upper,
        "critical_frequency": rs.critical_frequency,
        "peak_frequency": rs.peak_frequency,
        "paper_table_v": {"lower": 49.754, "upper": 689.109, "critical_frequency": 2.29e-15},
    }
    print(json.dumps(out, indent=2))
    print(rs.report)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
    if args.png:
        jm.plot_mu(rs, title="UUV, paper K2: μ of the ±30 % parametric model").savefig(
            args.png, dpi=150
        )


if __name__ == "__main__":
    main()
