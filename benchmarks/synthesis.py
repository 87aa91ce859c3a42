"""Batched loop-shaping synthesis (γ_min, K∞, Ks, 2-DOF controller, margin) vs a scipy loop.

Run ``python -m benchmarks.synthesis [--quick] [--json OUT]``.

* jaxmode: ``jit(vmap(synthesize))`` over the UUV with the paper's weight structure (eq. 35),
  for 80, 1 000 and 10 000 candidates drawn uniformly from the default bounds [0, 500]^12
  (``--quick``: 80 only). Batches above 1 000 run as consecutive calls of the compiled
  1 000-candidate function (bounded memory: the margin's frequency grid is 181 points per
  candidate), each finished before the next starts. Compile time (``lower().compile()``) is
  reported apart; run times are the minimum of repeats after a warm-up, with
  ``block_until_ready``.
* Baseline, same process: per candidate, python-control builds Gs = W2·P·W1, scipy's
  ``solve_continuous_are`` solves both Riccati equations, numpy forms γ_min and the central
  controller (S&P eq. 9.80), python-control/slycot (``ab13dd``) computes the margin of the
  closed loop, its poles the stability. The loop is timed on a subset (20 candidates, 10 with
  ``--quick``) and scaled linearly to each batch size; the report says so.
* Agreement: on that subset, the largest differences in γ_min and margin between the two.
"""

from __future__ import annotations

import argparse
import json
import time

import control
import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg as sl

import jaxmode as jm
from jaxmode.plants import uuv
from jaxmode.robust._lsdp import synthesize

CHUNK = 1000


def _timeit(fn, repeats):
    jax.block_until_ready(fn())  # warm-up (already compiled)
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        best = min(best, time.perf_counter() - t0)
    return best


def _baseline_one(P: control.StateSpace, ws, theta, factor=1.1):
    """γ_min and b(Gs, K∞) of one candidate by scipy/python-control/slycot (None: infeasible)."""
    W1, W2 = (jm.SS(*(np.asarray(M) for M in W)).to_control() for W in ws(jnp.asarray(theta)))
    Gs = W2 * P * W1
    A, B, C = Gs.A, Gs.B, Gs.C
    try:
        X = sl.solve_continuous_are(A, B, C.T @ C, np.eye(B.shape[1]))
        Z = sl.solve_continuous_are(A.T, C.T, B @ B.T, np.eye(C.shape[0]))
    except (np.linalg.LinAlgError, ValueError):
        return None
    gmin = float(np.sqrt(1.0 + np.max(np.linalg.eigvals(X @ Z).real)))
    g2 = (factor * gmin) ** 2
    n = A.shape[0]
    Lt = (1.0 - g2) * np.eye(n) + Z @ X
    Ak = A - B @ B.T @ X + g2 * np.linalg.solve(Lt, Z @ C.T @ C)
    Bk = g2 * np.linalg.solve(Lt, Z @ C.T)
    K = control.ss(Ak, Bk, B.T @ X, np.zeros((B.shape[1], C.shape[0])))
    p, m = C.shape[0], B.shape[1]
    # [y; u] from [d1; d2] with y = Gs(u + d2) + d1, u = K y (positive feedback): lower LFT
    Paug = control.ss(
        A,
        np.hstack([np.zeros((n, p)), B, B]),
        np.vstack([C, np.zeros((m, n)), C]),
        np.block(
            [
                [np.eye(p), np.zeros((p, 2 * m))],
                [np.zeros((m, p + m)), np.eye(m)],
                [np.eye(p), np.zeros((p, 2 * m))],
            ]
        ),
    )
    cl = Paug.lft(K, nu=m, ny=p)
    if np.max(control.poles(cl).real) >= 0:
        return gmin, 0.0
    return gmin, 1.0 / control.norm(cl, "inf", tol=1e-8)


def run(quick: bool) -> dict:
    P = jm.as_ss(uuv.nominal_plant())
    Pc = uuv.nominal_plant()
    ws = jm.PaperWeights()
    lo, hi = uuv.BOUNDS
    rng = np.random.default_rng(0)
    sizes = [80] if quick else [80, 1000, 10000]
    thetas = {N: jnp.asarray(rng.uniform(lo, hi, size=(N, 12))) for N in sizes}
    fn = jax.jit(jax.vmap(synthesize, in_axes=(None, None, 0)), static_argnums=1)
    out: dict = {"device": str(jax.devices()[0]), "results": []}

    compiled = {}
    for b in sorted({min(N, CHUNK) for N in sizes}):
        t0 = time.perf_counter()
        compiled[b] = fn.lower(P, ws, thetas[sizes[0]][:1].repeat(b, axis=0)).compile()
        out[f"compile_s_batch_{b}"] = time.perf_counter() - t0
        print(f"compile (batch {b}): {out[f'compile_s_batch_{b}']:.2f} s")

    # baseline loop on a subset, scaled linearly
    n_base = 10 if quick else 20
    th_sub = np.asarray(thetas[sizes[0]][:n_base])
    t0 = time.perf_counter()
    base = [_baseline_one(Pc, ws, th) for th in th_sub]
    t_base_each = (time.perf_counter() - t0) / n_base
    sub = compiled[min(sizes[0], CHUNK)](P, thetas[sizes[0]])
    dg, db = 0.0, 0.0
    for k, r in enumerate(base):
        if r is not None and bool(sub.ok[k]):
            dg = max(dg, abs(r[0] - float(sub.gamma_min[k])) / r[0])
            db = max(db, abs(r[1] - float(sub.margin[k])))
    out["baseline_s_per_candidate"] = t_base_each
    out["baseline_subset"] = n_base
    out["agreement"] = {"max_rel_gamma_min": dg, "max_abs_margin": db}
    print(f"baseline (scipy CAREs + python-control/slycot margin), timed on {n_base} candidates:")
    print(f"  {1e3 * t_base_each:.1f} ms/candidate; agreement: rel γ_min {dg:.1e}, margin {db:.1e}")

    for N in sizes:
        th = thetas[N]
        b = min(N, CHUNK)
        f = compiled[b]
        chunks = [th[i : i + b] for i in range(0, N, b)]

        def call(f=f, chunks=chunks):
            # one chunk at a time: many in-flight CPU executions can stall XLA's thread pool
            return [jax.block_until_ready(f(P, c).gamma_min) for c in chunks]

        t = _timeit(call, repeats=3 if N <= 1000 else 1)
        res = f(P, chunks[0])
        feasible = float(np.mean(np.asarray(res.ok)))
        t_base = t_base_each * N
        row = {
            "n_candidates": N,
            "jaxmode_s": t,
            "jaxmode_us_per_candidate": 1e6 * t / N,
            "baseline_s_scaled": t_base,
            "speedup": t_base / t,
            "feasible_fraction_first_chunk": feasible,
        }
        out["results"].append(row)
        print(
            f"N={N:>6d}: jaxmode {t:8.3f} s ({1e6 * t / N:7.1f} µs/cand) | scipy loop "
            f"{t_base:8.2f} s (scaled from {n_base}) | speed-up {t_base / t:6.1f}x | "
            f"feasible {100 * feasible:.0f} %"
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="80 candidates only")
    ap.add_argument("--json", metavar="OUT", help="write the results as JSON")
    args = ap.parse_args()
    out = run(args.quick)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
