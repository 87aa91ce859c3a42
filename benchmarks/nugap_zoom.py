"""Benchmark: the pipeline's zoomed ν-gap against the dense kernel on the same fine grid.

Run ``python -m benchmarks.nugap_zoom [--quick] [--json OUT]``.

The ν-gap stage of the default problem (``jaxmode/robust/_nugapzoom.py``: a 4 097-point grid
evaluated on its every 64th point for all 64 perturbed plants, refined around the highest
coarse peaks and in the fastest phase steps) is compared, in one process, with

* the dense kernel (``shaped_nugap_max_planar``) at every point of the same 4 097-point grid
  and at the two limits beyond it (``ZOOM_ENDS``, as the zoom): the zoom's reference, the same
  arithmetic at every point;
* the dense stage on the 256-point grid (the ν-gap stage until 2026-12-20) and on an
  independent 4 096-point grid, each with the two ends since the night of 2026-12-23;

and, for the first ``--proof`` candidates (200), with the supremum over the whole axis
(``0 ≤ ω ≤ ∞``, no grid) bracketed by ``jaxmode/robust/_nugapproof.py`` to 2e-6 relative;

on ``n`` UUV candidates, half uniform in Table III's box and half log-uniform (corner
frequencies down to 0.005 rad/s, as the log search reaches), the paper's five among them. It
reports the largest differences (over all candidates and over those with ν-gap < 0.5, the
region of the robustness constraint), how many candidates differ by more than 1e-6, whether
the maximizing plant and the winding verdict are the same, and the time of each kernel for one
chunk of 16 candidates (median of repeats, compile apart; run it on one core with
``taskset -c 0`` for per-core figures).
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks.generation import machine
from jaxmode.pipeline._config import config_from_dict
from jaxmode.pipeline._problem import STAGES, Problem, nugap_stage
from jaxmode.pipeline._report import shaped_plants
from jaxmode.pipeline._xlaflags import fusion_emitter_options
from jaxmode.plants import uuv
from jaxmode.robust._nugapproof import nugap_certify

CHUNK = 16


def candidates(n: int, seed: int = 0) -> np.ndarray:
    """``n`` UUV weight vectors: the paper's five, then half uniform, half log-uniform."""
    rng = np.random.default_rng(seed)
    lo, hi = (np.asarray(b, float) for b in uuv.BOUNDS)
    th = lo + (hi - lo) * rng.random((n, lo.size))
    s = 0.005
    log = np.exp(np.log(lo + s) + np.log((hi + s) / (lo + s)) * rng.random((n - n // 2, lo.size)))
    th[n // 2 :] = log - s
    th[:5] = np.asarray(uuv.paper_candidates())
    return th


def _dense_fine(prob: Problem):
    """The dense kernel at every point of the zoom's fine grid and at its two ends beyond it
    (the same points as the zoom's; the dense stage's path, jitted, vmapped)."""
    z, d, w = prob.data.zoom, prob.data, prob.weights
    dense = d._replace(zoom=None, omega=z.omega_f, P_pl=z.P_f, Pi_pl=z.Pi_f)
    return jax.jit(
        jax.vmap(lambda th: nugap_stage(th, dense, w)), compiler_options=fusion_emitter_options()
    )


def _stage(prob: Problem):
    """The problem's ν-gap stage, compiled with the options the pipeline gives it."""
    return jax.jit(
        jax.vmap(lambda t: nugap_stage(t, prob.data, prob.weights)),
        compiler_options=prob._stage_functions[1][STAGES.index("nugap")],
    )


def _run(fn, th: np.ndarray, repeats: int) -> dict:
    t0 = time.perf_counter()
    first = jax.block_until_ready(fn(jnp.asarray(th[:CHUNK])))
    t_first = time.perf_counter() - t0
    vals, idx = [], []
    for c in range(0, len(th), CHUNK):
        v, i = fn(jnp.asarray(th[c : c + CHUNK]))
        vals.append(np.asarray(v))
        idx.append(np.asarray(i))
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(jnp.asarray(th[:CHUNK])))
        ts.append(time.perf_counter() - t0)
    med = float(np.median(ts))
    del first
    return {
        "values": np.concatenate(vals),
        "index": np.concatenate(idx),
        "ms_per_chunk": 1e3 * med,
        "compile_s": max(t_first - med, 0.0),
    }


def _compare(a: dict, ref: dict) -> dict:
    va, vr = a["values"], ref["values"]
    d = np.abs(va - vr)
    low = vr < 0.5
    both = (va < 1.0) & (vr < 1.0)
    return {
        "max_abs": float(d.max()),
        "max_abs_below_0_5": float(d[low].max()) if low.any() else 0.0,
        "n_above_1e-6": int(np.sum(d > 1e-6)),
        "n_below_0_5": int(low.sum()),
        "winding_verdicts_differ": int(np.sum((va >= 1.0) != (vr >= 1.0))),
        "max_plant_differs": int(np.sum(a["index"][both] != ref["index"][both])),
        "values_above_one": int(np.sum(va > 1.0)),
    }


def _against_proof(prob: Problem, th: np.ndarray, zoom: dict) -> dict:
    """The zoom's values against the grid-free brackets of ``robust._nugapproof`` (the
    supremum over the whole axis, 0 ≤ ω ≤ ∞, proven to 2e-6 relative) for the rows ``th``."""
    att, bnd, oks, closed = [], [], [], []
    t0 = time.perf_counter()
    for t in th:
        c = nugap_certify(*shaped_plants(prob, t))
        att.append(c.value)
        bnd.append(c.bound)
        oks.append(bool(c.winding_ok.all()))
        closed.append(c.proven)
    sec = (time.perf_counter() - t0) / len(th)
    att, bnd, z = np.asarray(att), np.asarray(bnd), zoom["values"][: len(th)]
    fin = (z < 1.0) & (att < 1.0)
    return {
        "candidates": len(th),
        "all_brackets_closed": int(np.sum(closed)),
        "zoom_below_attained_max": float(np.max(att - z, initial=0.0)),
        "zoom_above_bound_max": float(np.max(z - bnd, initial=0.0)),
        "n_zoom_off_by_1e-6": int(np.sum(np.abs(att - z)[fin] > 1e-6)),
        "n_zoom_off_by_1e-6_below_0_5": int(np.sum((np.abs(att - z) > 1e-6) & fin & (att < 0.5))),
        "winding_verdicts_differ": int(np.sum((z >= 1.0) != ~np.asarray(oks))),
        "seconds_per_candidate": sec,
    }


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="32 candidates, 8 plants")
    ap.add_argument("--n", type=int, default=2000, help="candidates (default 2000)")
    ap.add_argument("--seed", type=int, default=0, help="candidate set (default 0)")
    ap.add_argument(
        "--proof", type=int, default=200, help="candidates also bracketed with no grid (200)"
    )
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    n, n_plants, repeats = (32, 8, 3) if args.quick else (args.n, 64, 9)
    cfg = config_from_dict({"uncertainty": {"n_plants": n_plants}})
    zoom = Problem.from_config(cfg)
    dense256 = Problem.from_config(cfg, omega=np.logspace(-3.0, 4.0, 256))
    dense4096 = Problem.from_config(cfg, omega=np.logspace(-3.0, 4.0, 4096))
    th = candidates(n, args.seed)
    runs = {
        "zoom (default stage)": _run(_stage(zoom), th, repeats),
        "dense, same 4 097 points": _run(_dense_fine(zoom), th, repeats),
        "dense, 256 points and the ends (the grid before 2026-12-20)": _run(
            _stage(dense256), th, repeats
        ),
        "dense, 4 096 points": _run(_stage(dense4096), th, repeats),
    }
    ref = runs["dense, same 4 097 points"]
    out = {
        "benchmark": "nugap_zoom",
        "quick": args.quick,
        "machine": machine(),
        "candidates": n,
        "seed": args.seed,
        "n_plants": n_plants,
        "zoom": {
            "fine_points": int(zoom.data.zoom.omega_f.shape[0]),
            "stride": zoom.data.zoom.stride,
        },
        "kernels": {},
    }
    for name, r in runs.items():
        row = {"ms_per_chunk_of_16": r["ms_per_chunk"], "compile_s": r["compile_s"]}
        row["vs_dense_same_fine_grid"] = _compare(r, ref)
        row["vs_dense_4096"] = _compare(r, runs["dense, 4 096 points"])
        out["kernels"][name] = row
        c, c4 = row["vs_dense_same_fine_grid"], row["vs_dense_4096"]
        print(
            f"{name:40s} {r['ms_per_chunk']:8.2f} ms / {CHUNK} (compile {r['compile_s']:5.1f} s)"
            f" | vs dense 4097: max {c['max_abs']:.1e} (<0.5: {c['max_abs_below_0_5']:.1e}),"
            f" >1e-6: {c['n_above_1e-6']}, winding differs {c['winding_verdicts_differ']},"
            f" plant differs {c['max_plant_differs']}"
            f" | vs dense 4096: max {c4['max_abs']:.1e} (<0.5: {c4['max_abs_below_0_5']:.1e}),"
            f" >1e-6: {c4['n_above_1e-6']} | > 1: {c['values_above_one']}"
        )
    n_proof = min(8 if args.quick else args.proof, n)
    if n_proof:
        pr = _against_proof(zoom, th[:n_proof], runs["zoom (default stage)"])
        out["zoom_vs_grid_free_proof"] = pr
        print(
            f"zoom vs the grid-free bracket (0 <= w <= inf), {pr['candidates']} candidates, "
            f"{pr['all_brackets_closed']} proven: zoom below the attained supremum by at most "
            f"{pr['zoom_below_attained_max']:.1e}, above the proven bound by at most "
            f"{pr['zoom_above_bound_max']:.1e}; off by > 1e-6: {pr['n_zoom_off_by_1e-6']} "
            f"({pr['n_zoom_off_by_1e-6_below_0_5']} below 0.5); winding differs "
            f"{pr['winding_verdicts_differ']}; {pr['seconds_per_candidate']:.2f} s a candidate"
        )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
    return out


if __name__ == "__main__":
    main()
