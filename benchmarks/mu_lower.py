"""Check: the μ lower bound of the report's μ figure on the UUV loop (paper K2 controller).

    python -m benchmarks.mu_lower [--cache DIR]

Computes the figure's curves the way :func:`jaxmode.robstab` does with the report's settings
(default grid, complexification ε = 0.01, 80 D,G iterations polished by SLICOT's AB13MD where
it is tighter) and prints at how many of the
frequencies with μ̄ > 0.05 a lower bound exists and is at least 0.8 μ̄ (issue 17 asks for every
one and 90 %). ``--cache`` keeps the upper curve (minutes on 2 cores) for reruns.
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", default=None)
    args = ap.parse_args()
    syn = jm.synthesize(jm.as_ss(uuv.nominal_plant()), jm.PaperWeights(), uuv.paper_candidates()[1])
    cl = uuv.uncertain_plant().feedback(syn.Ks.to_control(), sign=-1)
    A0, Bw, Cz, Dzw, blocks, _ = cl.stability_lft()
    reps = tuple(r for _, r in blocks)
    K = len(reps)
    L = tuple(jnp.asarray(x) for x in (A0, Bw, Cz, Dzw))
    grid = R._default_grid(A0)
    st = _Struct((_REAL,) * K + (_CREP,) * K, reps * 2, reps * 2)
    st_real = _Struct((_REAL,) * K, reps, reps)
    cache = Path(args.cache) / "mu_upper.npy" if args.cache else None
    t = time.perf_counter()
    if cache is not None and cache.exists():
        up = np.load(cache)
    else:
        up = R._chunked(R._polished_upper(L, st, 0.01, 80), grid)
        if cache is not None:
            cache.parent.mkdir(parents=True, exist_ok=True)
            np.save(cache, up)
    t_up = time.perf_counter() - t
    t = time.perf_counter()
    lo = R._chunked(lambda w: R._mu_lower_chunk(L, w, st_real, 0.01), grid)
    t_lo = time.perf_counter() - t
    old = R._chunked(lambda w: R._mu_lower_chunk(L, w, st_real, 0.0), grid)
    m = up > 0.05
    r = lo[m] / up[m]
    print(f"grid {grid.size} frequencies, {m.sum()} with upper > 0.05 (upper {t_up:.0f} s)")
    print(
        f"lower bound found: {(lo[m] > 0).sum()} of {m.sum()} (real-μ iteration: "
        f"{(old[m] > 0).sum()}); lower >= 0.8 upper: {(r >= 0.8).sum()} of {m.sum()} "
        f"({100 * np.mean(r >= 0.8):.0f} %); lower/upper median {np.median(r):.3f}, "
        f"min {r.min():.3f} ({t_lo:.0f} s)"
    )
    assert np.all(lo <= up * (1 + 1e-9)), "a lower bound above the upper bound"


if __name__ == "__main__":
    main()
