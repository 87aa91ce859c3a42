"""Benchmark: the MODE engines (default and spMODE) vs pymoo's NSGA-II and pymoode's GDE3 on
DTLZ2 (5 objectives).

DTLZ2 with 5 objectives and 12 variables (the UUV problem's size) at populations 80 and 1000.
For each optimizer: the time per generation (jaxmode: one ``lax.scan`` run, compile time
reported apart; evaluation of DTLZ2 is included for every optimizer and is negligible), and
the exact hypervolume (moocore, reference 1.1, optimum 1.44602) of what each returns after
the same number of evaluations: jaxmode's archive (the default engine's own, of one population
since 2026-12-24, and a capacity of 200 as before), pymoo's final non-dominated population.
The row ``jaxmode-default`` is the default engine with its own archive since 2026-12-24; before,
that name had an archive of 200, the row now called ``jaxmode-def-a200`` (compare old JSON
results with that one). All baselines run in the same process. GDE3 needs ``pip install pymoode``
(optional extra ``bench``); without it that row is skipped.

Usage::

    python -m benchmarks.engine [--quick] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import time
from functools import partial

import jax
import numpy as np

import jaxmode as jm

HV_REF = 1.1
HV_OPT = 1.1**5 - np.pi**2 / 60  # 1.44602


def _hv(F):
    F = np.asarray(F)
    if len(F) > 400:  # exact 5-D HV grows fast with the set size; thin large sets evenly
        F = F[np.linspace(0, len(F) - 1, 400).astype(int)]
    return jm.hypervolume(F, np.full(5, HV_REF))


def bench_jaxmode(pop, n_gen, selection="spmode", CR=0.1, archive=200):
    p = jm.problems.dtlz2(5, 12)
    if selection == "default" and archive is None:  # the default engine as it comes
        cfg = jm.MODEConfig.default(12, 5, 0, pop_size=pop)
    elif selection == "default":
        cfg = jm.MODEConfig.default(12, 5, 0, pop_size=pop, archive_size=archive, alpha=50)
    else:
        cfg = jm.MODEConfig(
            n_var=12, n_obj=5, pop_size=pop, archive_size=200, alpha=50, CR=CR, selection=selection
        )
    key = jax.random.key(0)
    t0 = time.perf_counter()
    jax.block_until_ready(jm.mode_run_scan(key, cfg, p.bounds, p.evaluate, n_gen))
    first = time.perf_counter() - t0
    times = []
    for r in range(3):
        t0 = time.perf_counter()
        state, _ = jm.mode_run_scan(jax.random.key(r), cfg, p.bounds, p.evaluate, n_gen)
        jax.block_until_ready(state)
        times.append(time.perf_counter() - t0)
    run = min(times)
    v = np.asarray(state.archive.valid)
    return dict(
        s_per_gen=run / (n_gen + 1),
        compile_s=first - run,
        hv=_hv(np.asarray(state.archive.F)[v]),
        n_front=int(v.sum()),
    )


def bench_pymoo(algo_name, pop, n_gen):
    from pymoo.optimize import minimize
    from pymoo.problems import get_problem

    if algo_name == "nsga2":
        from pymoo.algorithms.moo.nsga2 import NSGA2

        algo = NSGA2(pop_size=pop)
    else:
        try:
            from pymoode.algorithms import GDE3
        except ImportError:
            return None
        algo = GDE3(pop_size=pop, variant="DE/rand/1/bin", F=0.5, CR=0.2)
    prob = get_problem("dtlz2", n_var=12, n_obj=5)
    t0 = time.perf_counter()
    # pymoo counts the initial population as generation 1: n_gen + 1 = the same evaluations
    res = minimize(prob, algo, ("n_gen", n_gen + 1), seed=0, verbose=False)
    wall = time.perf_counter() - t0
    return dict(s_per_gen=wall / (n_gen + 1), compile_s=0.0, hv=_hv(res.F), n_front=len(res.F))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="small sizes (CI smoke run)")
    ap.add_argument("--json", default=None, help="write results to this JSON file")
    args = ap.parse_args(argv)
    cases = [(80, 20), (1000, 5)] if args.quick else [(80, 200), (1000, 50)]
    rows = []
    for pop, n_gen in cases:
        runs = {
            # the default engine as MODEConfig.default gives it (an archive of one population
            # since 2026-12-24), then with the archive of 200 the benchmark used before
            "jaxmode-default": (partial(bench_jaxmode, archive=None), (pop, n_gen, "default")),
            "jaxmode-def-a200": (bench_jaxmode, (pop, n_gen, "default")),
            "jaxmode-spmode": (bench_jaxmode, (pop, n_gen)),
            "jaxmode-gde3": (bench_jaxmode, (pop, n_gen, "gde3", 0.2)),
            "pymoo-nsga2": (bench_pymoo, ("nsga2", pop, n_gen)),
            "pymoode-gde3": (bench_pymoo, ("gde3", pop, n_gen)),
        }
        for name, (fn, fargs) in runs.items():
            r = fn(*fargs)
            if r is None:
                print(f"pop {pop:5d}  {name:15s}  skipped (pymoode not installed)")
                continue
            r.update(optimizer=name, pop=pop, n_gen=n_gen, evals=pop * (n_gen + 1))
            rows.append(r)
            print(
                f"pop {pop:5d} gens {n_gen:4d}  {name:15s}  {1e3 * r['s_per_gen']:9.2f} ms/gen"
                f"  compile {r['compile_s']:6.2f} s  HV {r['hv']:.4f} (opt {HV_OPT:.4f})"
                f"  front {r['n_front']}",
                flush=True,
            )
    for pop, _ in cases:
        t = {r["optimizer"]: r["s_per_gen"] for r in rows if r["pop"] == pop}
        if "pymoo-nsga2" in t:
            ratios = ", ".join(
                f"{k} {t['pymoo-nsga2'] / v:.2f}x" for k, v in t.items() if k.startswith("jaxmode")
            )
            print(f"pop {pop:5d}  faster than pymoo NSGA-II: {ratios}")
    out = dict(
        benchmark="engine",
        problem="dtlz2 5 obj 12 var",
        hv_ref=HV_REF,
        backend=jax.default_backend(),
        rows=rows,
    )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
    return out


if __name__ == "__main__":
    main()
