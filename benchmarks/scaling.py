"""How the cost of one generation's evaluation grows with the population and the plant set.

Run ``python -m benchmarks.scaling [--quick] [--json OUT] [--png PLOT]``.

* Population: 80, 320, 1 280, 5 120 and 10 000 candidates (``--quick``: 8, 16) of the default
  UUV problem (64 perturbed plants, 256 frequencies, graded 2 181-sample step grid), evaluated
  by the jitted stages of :meth:`jaxmode.Problem.evaluate_traced`, run as it runs them (a
  chunk's independent stages side by side, the chunks in one thread per usable CPU).
  Every population is cut into chunks of the one compiled 16-candidate program
  (``Problem``'s own chunk size; 10 000 = 625 chunks).
* Perturbed-plant set: 16, 32, 64, 128, 256 plants at population 80 (``--quick``: 4, 8 at
  population 8). The synthesis and simulation stages do not depend on the set and keep their
  compiled programs; only the ν-gap and e_ss stages see the new data.
* Times: median of repeats after a warm-up (``block_until_ready``); compile times apart.
  Growth: least-squares slope of log(time) against log(work), work = candidates for the first
  sweep and candidate·plant pairs for the second; the plot shows both, log-log.
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks import median_time
from benchmarks.generation import machine, problem_for
from jaxmode.pipeline._problem import CHUNK

FULL = {"pops": (80, 320, 1280, 5120, 10000), "plants": (16, 32, 64, 128, 256), "pop_p": 80}
# quick: chunks of 8, so population 16 reuses the compiled 8-candidate program (and the
# problem is benchmarks.generation's quick one: one process running both compiles once)
QUICK = {"pops": (8, 16), "plants": (4, 8), "pop_p": 8, "n_omega": 256, "repeats": 2, "chunk": 8}


def growth_exponent(work, seconds) -> float:
    """Slope of the least-squares line through (log work, log seconds)."""
    return float(np.polyfit(np.log(np.asarray(work, float)), np.log(seconds), 1)[0])


def run(quick: bool, png: str | None) -> dict:
    s = QUICK if quick else {**FULL, "n_omega": 256, "repeats": 3, "chunk": CHUNK}
    prob = problem_for(s["plants"][0] if quick else 64, s["n_omega"])
    lo, hi = prob.bounds
    rng = np.random.default_rng(0)
    out: dict = {"benchmark": "scaling", "quick": quick, "machine": machine(), "chunk": s["chunk"]}

    rows = []
    for pop in s["pops"]:
        b = min(pop, s["chunk"])
        n_chunks = -(-pop // b)
        chunks = [jnp.asarray(rng.uniform(lo, hi, size=(b, len(lo)))) for _ in range(n_chunks)]
        t0 = time.perf_counter()
        jax.block_until_ready(prob._evaluate_chunks(chunks[:1])[0].F)
        first = time.perf_counter() - t0

        def call(chunks=chunks):
            return [e.F for e in prob._evaluate_chunks(chunks)]  # as evaluate_traced runs them

        # a median of repeats up to the populations of a few hundred; one timing above
        t = median_time(call, s["repeats"] if pop <= 400 else 1)
        rows.append(
            {
                "pop": pop,
                "evaluated": b * n_chunks,
                "seconds": t,
                "ms_per_candidate": 1e3 * t / pop,
                "first_call_s": first,
            }
        )
        print(
            f"pop {pop:6d} ({n_chunks} × {b}): {t:8.3f} s per generation, "
            f"{1e3 * t / pop:.3f} ms/candidate (first call {first:.1f} s)"
        )
    out["population"] = rows
    out["population_growth_exponent"] = growth_exponent(
        [r["evaluated"] for r in rows], [r["seconds"] for r in rows]
    )

    prow = []
    pop = s["pop_p"]
    b = min(pop, s["chunk"])
    chunks = [jnp.asarray(rng.uniform(lo, hi, size=(b, len(lo)))) for _ in range(-(-pop // b))]
    for n in s["plants"]:
        data = problem_for(n, s["n_omega"]).data

        def call(data=data):
            return [e.F for e in prob._evaluate_chunks(chunks, data)]

        t = median_time(call, s["repeats"])
        prow.append({"n_plants": n, "pop": pop, "seconds": t, "pairs": n * pop})
        print(f"{n:4d} perturbed plants, pop {pop}: {t:8.4f} s per generation")
    out["plants"] = prow
    out["plants_growth_exponent"] = growth_exponent(
        [r["pairs"] for r in prow], [r["seconds"] for r in prow]
    )
    print(
        f"fitted growth: time ∝ pop^{out['population_growth_exponent']:.2f}, "
        f"∝ (pop·plants)^{out['plants_growth_exponent']:.2f} at fixed pop"
    )
    if png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
        ax[0].loglog([r["evaluated"] for r in rows], [r["seconds"] for r in rows], "o-")
        ax[0].set_xlabel("candidates evaluated")
        ax[0].set_ylabel("seconds per generation")
        ax[0].set_title(f"population (slope {out['population_growth_exponent']:.2f})")
        ax[1].loglog([r["pairs"] for r in prow], [r["seconds"] for r in prow], "s-")
        ax[1].set_xlabel(f"candidate·plant pairs (pop {pop})")
        ax[1].set_title(f"perturbed plants (slope {out['plants_growth_exponent']:.2f})")
        for a in ax:
            a.grid(True, which="both", alpha=0.3)
        fig.tight_layout()
        fig.savefig(png, dpi=110)
        plt.close(fig)
        out["png"] = png
        print(f"plot: {png}")
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny sizes (CI smoke run)")
    ap.add_argument("--json", metavar="OUT", help="write the results as JSON")
    ap.add_argument("--png", metavar="PLOT", default=None, help="plot (default: OUT with .png)")
    args = ap.parse_args(argv)
    png = args.png or (args.json.rsplit(".", 1)[0] + ".png" if args.json else "scaling.png")
    out = run(args.quick, png)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
    return out


if __name__ == "__main__":
    main()
