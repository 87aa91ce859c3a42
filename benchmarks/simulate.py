"""Closed-loop simulation and objective evaluation: throughput, and K1-K5 beside Table IV.

Run ``python -m benchmarks.simulate [--quick] [--json OUT]``.

* Paper check: the five Table III candidates, synthesized by ``_lsdp.synthesize``
  (γ = 1.1 γ_min, Hyde 2-DOF form), evaluated by :func:`jaxmode.evaluate_objectives` with the
  default settings, printed beside the paper's Table IV.
* Throughput: ``simulate`` (square pitch command + eq. 37 wave current, 2000 steps of 10 ms)
  for 80 and 10 000 controllers (vmapped, in host-looped chunks of 500 to bound
  memory), ``lax.scan`` and ``lax.associative_scan``; the full objective kernel (2181-sample
  graded grid) for the same counts. Compile time is measured apart (``lower().compile()``;
  for ``evaluate_objectives``, which jits inside, the first call minus a warm one);
  run times are the minimum of repeats after a warm-up, with ``block_until_ready``.
* Baseline, in the same process: python-control ``forced_response`` of the same closed loop
  (python-control's ZOH discretization, then its discrete-time simulation), per controller.
"""

from __future__ import annotations

import argparse
import json
import time

import control
import jax
import jax.numpy as jnp
import numpy as np

import jaxmode as jm
from jaxmode.plants import uuv
from jaxmode.robust._lsdp import synthesize

DT, N_STEPS, CHUNK = 0.01, 2000, 500


def _timeit(fn, repeats):
    fn()  # warm-up (already compiled)
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        best = min(best, time.perf_counter() - t0)
    return best


def _compile(jitted, *args):
    t0 = time.perf_counter()
    compiled = jitted.lower(*args).compile()
    return compiled, time.perf_counter() - t0


def paper_candidates():
    P, ws = jm.as_ss(uuv.nominal_plant()), jm.PaperWeights()
    syn = jax.jit(jax.vmap(synthesize, in_axes=(None, None, 0)), static_argnums=1)(
        P, ws, jnp.asarray(uuv.paper_candidates())
    )
    return P, syn


def table(P, syn):
    obj = jm.evaluate_objectives(P, syn.K2dof)
    F = np.asarray(obj.F)
    cols = [("ts_theta", "ts_theta"), ("os_theta", "os_theta"), ("ess_theta", "col3"),
            ("ts_offaxis", "col4"), ("max_du", "max_delta")]  # fmt: skip
    print("\nK1-K5 (Table III), default SimSettings (0.2 rad step, 20 s): ours | Table IV")
    head = "      " + "".join(f"{a:>22s}" for a, _ in cols) + "   settled  max Re(pole)"
    print(head)
    rows = {}
    for k, name in enumerate(uuv.CANDIDATE_NAMES):
        tab = uuv.TABLE_IV[name]
        cells = "".join(f"{F[k, j]:>11.4g} |{tab[c]:>9.4g}" for j, (_, c) in enumerate(cols))
        st = "".join("y" if s else "n" for s in np.asarray(obj.settled[k]))
        print(f"  {name}{cells}     {st:>5s}  {float(obj.abscissa[k]):>10.4f}")
        rows[name] = {
            "ours": dict(zip(jm.OBJECTIVE_NAMES, F[k].tolist(), strict=True)),
            "table_iv": {c: tab[c] for _, c in cols},
            "settled": np.asarray(obj.settled[k]).tolist(),
            "abscissa": float(obj.abscissa[k]),
            "gamma_min": float(syn.gamma_min[k]),
        }
    print(
        "  Notes: Table IV's headers are garbled (col3 read as e_ss, col4 as off-axis ts). Its\n"
        "  ts(θ) of 0.65 s (K4) and 0.60 s (K5) is out of reach of these loops: the slowest\n"
        "  closed-loop pole (last column) sits at -0.43 and -0.46 1/s, and θ's own response\n"
        "  still carries slow modes after 0.6 s (DESIGN.md). K2 (ours about 2.5 s, paper 2.63 s)\n"
        "  agrees. OS, e_ss and max|δT| depend on how the reference is injected (eq. 33 is\n"
        "  garbled; ours is the Hyde 2-DOF form with a DC-scaled reference, e_ss = 0 nominally),\n"
        "  so they are not expected to match. Definitions were not tuned to the table."
    )
    return rows


def _sim_fn(P, Bd):
    def one(K, r, d):
        res = jm.simulate(P, K, r, d, DT, Bd=Bd)
        return res.x, res.u, res.status

    return jax.vmap(one, in_axes=(0, None, None))


def _chunks(fn, K, *args):
    """Host loop over chunks of CHUNK controllers (same shape, one compilation)."""
    n = K.A.shape[0]
    if n <= CHUNK:
        return fn(K, *args)
    outs = [fn(jax.tree.map(lambda a, i=i: a[i : i + CHUNK], K), *args) for i in range(0, n, CHUNK)]
    return jax.tree.map(lambda *a: jnp.concatenate(a), *outs)


def _sim_fn_assoc(P, Bd):
    def one(K, r, d):
        res = jm.simulate(P, K, r, d, DT, Bd=Bd, method="associative")
        return res.x, res.u, res.status

    return jax.vmap(one, in_axes=(0, None, None))


def throughput(P, syn, counts, repeats, baseline_count, big_objectives=False):
    Pc = uuv.nominal_plant()
    Bd = jm.current_input_matrix(P.A)
    t = jm.time_grid(DT, N_STEPS)
    r = jm.square_pitch(t)
    d = jm.wave_disturbance(jax.random.key(0), t)
    out = {}
    for n in counts:
        K = jax.tree.map(
            lambda a, n=n: jnp.tile(a, (-(-n // 5),) + (1,) * (a.ndim - 1))[:n], syn.K2dof
        )
        m = min(n, CHUNK)
        K0 = jax.tree.map(lambda a, m=m: a[:m], K)
        sim, c_sim = _compile(jax.jit(_sim_fn(P, Bd)), K0, r, d)
        t_sim = _timeit(lambda sim=sim, K=K: _chunks(sim, K, r, d), repeats)
        # evaluate_objectives chunks by itself (batch_size=500) and jits inside: its compile
        # time is the first call minus a warm call
        if n > CHUNK and not big_objectives:
            print(f"  {n:>6d} controllers x {N_STEPS} steps: simulate (scan) {t_sim * 1e3:9.1f} ms "
                  f"(compile {c_sim:5.1f} s) | objectives skipped (--big-objectives)")  # fmt: skip
            out[str(n)] = {"simulate_scan_s": t_sim, "simulate_scan_compile_s": c_sim}
            continue
        t0 = time.perf_counter()
        jax.block_until_ready(jm.evaluate_objectives(P, K).F)
        first = time.perf_counter() - t0
        t_obj = _timeit(lambda K=K: jm.evaluate_objectives(P, K).F, repeats)
        c_obj = max(first - t_obj, 0.0)
        row = {
            "simulate_scan_s": t_sim, "simulate_scan_compile_s": c_sim,
            "objectives_s": t_obj, "objectives_compile_s": c_obj,
            "objective_samples": jm.SimSettings().n_samples,
        }  # fmt: skip
        msg = (
            f"  {n:>6d} controllers x {N_STEPS} steps: simulate (scan) {t_sim * 1e3:9.1f} ms "
            f"(compile {c_sim:5.1f} s) | objectives {t_obj * 1e3:9.1f} ms (compile {c_obj:5.1f} s)"
        )
        if n <= CHUNK:
            sa, c_sa = _compile(jax.jit(_sim_fn_assoc(P, Bd)), K, r, d)
            t_sa = _timeit(lambda sa=sa, K=K: sa(K, r, d), repeats)
            row.update(simulate_associative_s=t_sa, simulate_associative_compile_s=c_sa)
            msg += f" | simulate (associative) {t_sa * 1e3:9.1f} ms (compile {c_sa:5.1f} s)"
        print(msg)
        out[str(n)] = row
    # baseline: python-control, same closed loop, per controller
    ru = np.hstack([np.asarray(r), np.asarray(d)]).T
    tt = np.asarray(t)
    tb = []
    for k in range(baseline_count):
        K = syn.K2dof[k % 5].to_control()
        t0 = time.perf_counter()
        cl = _control_loop(Pc, K, np.asarray(Bd))
        control.forced_response(control.c2d(cl, DT, "zoh"), tt, ru)
        tb.append(time.perf_counter() - t0)
    per = float(np.median(tb))
    print(
        f"  baseline python-control forced_response: {per * 1e3:.1f} ms per controller "
        f"(median of {baseline_count}); x80 = {80 * per:.2f} s, x10000 = {1e4 * per:.0f} s"
    )
    out["baseline_python_control_s_per_controller"] = per
    for n in counts:
        out[str(n)]["speedup_vs_python_control"] = n * per / out[str(n)]["simulate_scan_s"]
    return out


def _control_loop(P, K, Bd):
    """python-control's closed loop [r; d] -> [x; y; u] (append + feedback)."""
    n, m, p = P.nstates, P.ninputs, P.noutputs
    n_r = K.ninputs - p
    Pd = control.ss(P.A, np.hstack([P.B, Bd]), np.vstack([P.C, np.eye(n)]), 0)
    sys = control.append(Pd, K)
    F = np.zeros((m + 1 + p + n_r, p + n + m))
    F[:m, p + n :] = np.eye(m)
    F[m + 1 : m + 1 + p, :p] = np.eye(p)
    cl = control.feedback(sys, F, sign=+1)
    ins = list(range(m + 1 + p, m + 1 + p + n_r)) + [m]
    return control.ss(cl.A, cl.B[:, ins], cl.C, cl.D[:, ins])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="80 controllers only, fewer repeats")
    ap.add_argument("--json", metavar="OUT", help="write the results as JSON")
    ap.add_argument(
        "--big-objectives",
        action="store_true",
        help="also time the objective kernel on 10 000 controllers (hung on XLA CPU here)",
    )
    args = ap.parse_args(argv)
    print(f"jax {jax.__version__} on {jax.devices()[0].device_kind}, x64={jax.config.x64_enabled}")
    P, syn = paper_candidates()
    results = {"paper": table(P, syn)}
    counts = (80,) if args.quick else (80, 10_000)
    print("\nThroughput (square pitch + wave current, dt = 10 ms):")
    results["throughput"] = throughput(
        P,
        syn,
        counts,
        repeats=1 if args.quick else 3,
        baseline_count=3 if args.quick else 10,
        big_objectives=args.big_objectives,
    )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)
        print(f"\nwrote {args.json}")


if __name__ == "__main__":
    main()
