"""Check: the μ lower bound of the report's μ figure on the UUV loop (paper K2 controller).

    python -m benchmarks.mu_lower [--ab13md] [--cache DIR]

Runs :func:`jaxmode.robstab` with the report's settings (default grid, complexification
ε = 0.01, 80 D,G iterations and the longer polish pass where the lower bound is loose) and
prints at how many of the frequencies with μ̄ > 0.05 a lower bound exists and is at least
0.8 μ̄ (issue 17 asks for every one and 90 %), and the same for the first pass alone.
``--ab13md`` also compares with SLICOT's AB13MD upper bound on the same grid (about 3 s per
frequency on 2 cores; ``--cache`` keeps that curve for reruns).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import jax.numpy as jnp
import numpy as np

import jaxmode as jm
from jaxmode.plants import uuv
from jaxmode.robust import _robstab as R
from jaxmode.robust._mu import _CREP, _REAL, _Struct


def _line(label: str, up: np.ndarray, lo: np.ndarray) -> str:
    m = up > 0.05
    r = lo[m] / up[m]
    return (
        f"{label}: {m.sum()} frequencies with μ̄ > 0.05; a lower bound at {(lo[m] > 0).sum()}; "
        f"≥ 0.8 μ̄ at {(r >= 0.8).sum()} ({100 * np.mean(r >= 0.8):.0f} %); lower/upper median "
        f"{np.median(r):.3f}, min {r.min():.3f}"
    )


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ab13md", action="store_true")
    ap.add_argument("--cache", default=None)
    args = ap.parse_args(argv)
    syn = jm.synthesize(jm.as_ss(uuv.nominal_plant()), jm.PaperWeights(), uuv.paper_candidates()[1])
    cl = uuv.uncertain_plant().feedback(syn.Ks.to_control(), sign=-1)
    t = time.perf_counter()
    # the report's call (pipeline/_report.py)
    r = jm.robstab(cl, n_directions=64, n_iter=80, polish_iter=1000)
    t_rep = time.perf_counter() - t
    A0, Bw, Cz, Dzw, blocks, _ = cl.stability_lft()
    reps = tuple(n for _, n in blocks)
    K = len(reps)
    L = tuple(jnp.asarray(x) for x in (A0, Bw, Cz, Dzw))
    st = _Struct((_REAL,) * K + (_CREP,) * K, reps * 2, reps * 2)
    first = R._chunked(lambda w: R._mu_upper_chunk(L, w, st, 0.01, 80), r.omega)
    print(
        f"robstab with the report's settings: {t_rep:.0f} s, margin in [{r.lower:.4f}, "
        f"{r.upper:.4f}], {r.omega.size} frequencies"
    )
    print(_line("report (80 D,G steps + polish)", r.mu_upper, r.mu_lower))
    print(_line("80 D,G steps alone", first, r.mu_lower))
    if args.ab13md:
        cache = Path(args.cache) / "mu_upper_ab13md.npy" if args.cache else None
        if cache is not None and cache.exists():
            ab = np.load(cache)
        else:
            t = time.perf_counter()
            ab = R._chunked(R._polished_upper(L, st, 0.01, 80, use_slicot=True), r.omega)
            print(f"AB13MD curve: {time.perf_counter() - t:.0f} s")
            if cache is not None:
                cache.parent.mkdir(parents=True, exist_ok=True)
                np.save(cache, ab)
        print(_line("min(report, AB13MD)", np.minimum(ab, r.mu_upper), r.mu_lower))
        print(f"report μ̄ / AB13MD: max {np.max(r.mu_upper / ab):.3f}")
    assert np.all(r.mu_lower <= r.mu_upper * (1 + 1e-9)), "a lower bound above the upper bound"


if __name__ == "__main__":
    main()
