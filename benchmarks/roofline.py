"""FLOPs of one generation, counted from the kernels' construction, against the machine's peak.

Run ``python -m benchmarks.roofline [--quick] [--json OUT]``.

The count is a model of the arithmetic each stage performs for ONE candidate (real float64
operations; a complex multiply-add counts 8), from the sizes of the UUV problem: plant order
n = 4, m = p = 3, shaped-plant order ns (plant + W1 states), controller order nK, closed-loop
order nc = n + nK, N_pert perturbed plants, N_ω frequencies, N_t time samples.

* synthesis: two CAREs by the matrix-sign Newton iteration on the 2ns×2ns Hamiltonian,
  ``K_SIGN`` iterations of one inverse each (2 N³) and ``K_REFINE`` Newton refinements of a
  Lyapunov sign iteration (``K_SIGN`` × 2 ns³·3); γ_min by a symmetric eigensolver (≈ 9 ns³);
  controller assembly (≈ 6 ns³); margin b(Ps, K∞): two Householder Hessenberg reductions of
  order ns ((10/3) ns³ each), then on ``N_MARGIN`` frequencies two shifted Hessenberg solves
  (elimination 8 ns (ns + m), back substitution 4 ns² m, C X 8 p ns m: complex, 8 flops a
  multiply-add) and the 3×3 four-block algebra (pair solve, graph factor, λmax: ≈ 1 000).
* ν-gap: per (plant, frequency) the elementwise shaping of two 3×3 responses (2·9·4), two
  Gram products 3×3 complex (2·27·8), the closed-form chordal distance (≈ 3 more 3×3 complex
  products and a 3×3 Hermitian eigenvalue, ≈ 800) and det(I + Pi*·Ps) for the winding
  (≈ 27·8 + 14·8): ``NUGAP_POINT`` = 1 700 flops. Where inputs have proportional columns
  (the UUV's thrusters 2 and 3: ``robust._nugapzoom.input_columns``) the zoom grid keeps r < m
  of them and a point costs :func:`nugap_point_flops` (p, r) (about 0.51 of it for 3 × 2: the
  λmax of a 2 × 2 Hermitian in closed form, no cubic). The default problem evaluates them on the
  zoom grid (``jaxmode/robust/_nugapzoom.py``): every plant on the coarse grid (65 points
  for the UUV), then ``n_peaks`` peaks on two zoom levels (17 + 17 points, each a full point:
  the nominal's graph factor is not shared there) and ``n_phase`` phase windows (9 points,
  the shaping and the determinant, counted ``NUGAP_POINT / 4``); :func:`nugap_points` counts them.
* simulation: per time segment (3) one expm of order nc + 1 (Padé 13: 6 products and a solve,
  plus ``n_squarings`` squarings, each 2 (nc+1)³), then N_t steps of z ← Ad z + Bd w
  (2 nc (nc + 1)) and the objectives' reductions (≈ 10 N_t).
* robust e_ss: per perturbed plant one LU solve of order nc ((2/3) nc³ + 2 nc²) and the loop
  assembly (≈ 2 nc²·m).
* MODE ask/tell: O(pop · n_var) plus the archive sort: negligible (< 0.1 %), counted as 0.

Peak: the best of repeats of a float64 matmul of order ``N_PEAK`` (2 N³ flops) on the same
device, with ``block_until_ready``. Achieved fraction = model flops of a generation / the
jaxmode median time of that generation (``benchmarks.generation``) / peak. As a cross-check the
XLA HLO cost analysis of each stage is printed (it counts a while-loop body once, so it is a
lower bound for the iterative stages).
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks.generation import FULL, QUICK, machine, problem_for, time_jaxmode
from jaxmode.plants import uuv

K_SIGN = 12  # matrix-sign iterations (DESIGN.md: about 10 on the UUV), per CARE
K_REFINE = 2  # Newton refinements per CARE
N_MARGIN = 91 + 3 * 16 + 2  # margin grid, 3 zoom rounds of 16 and the parabola's 2 points
NUGAP_POINT = 1700
N_PEAK = {"quick": 512, "full": 2048}


def nugap_point_flops(p: int, r: int) -> float:
    """Model flops of one (plant, frequency) point for a p × r shaped plant, scaled so that
    p = r = 3 gives ``NUGAP_POINT``: shaping 2·p·r·4, the Gram product I + G2 G2* p(p+1)/2·r·8,
    its Cholesky factor ≈ 4 p³, D = G2 − G1 2 p r, the two triangular solves (p²/2·r +
    r²/2·p)·8, W W* r(r+1)/2·p·8, λmax (150 for r = 3, the cubic; 20 for r ≤ 2), and
    det(I + G2* G1): r²·p·8 for the product and 14·8 (r = 3) or 3·8 (r = 2) for the
    determinant."""

    def f(p, r):
        lam = 150.0 if r >= 3 else 20.0
        det = 14 * 8 if r >= 3 else 3 * 8
        return (2 * p * r * 4 + p * (p + 1) / 2 * r * 8 + 4 * p**3 + 2 * p * r
                + (p * p / 2 * r + r * r / 2 * p) * 8 + r * (r + 1) / 2 * p * 8 + lam
                + r * r * p * 8 + det)  # fmt: skip

    return NUGAP_POINT * f(p, r) / f(3, 3)


def nugap_points(data) -> float:
    """(plant, frequency) points of the ν-gap stage for one candidate, in ``NUGAP_POINT`` units."""
    n_pert = int(data.Pi_jw.shape[0])
    if data.zoom is None:
        return float(n_pert * data.omega.shape[0])
    from jaxmode.robust._nugapzoom import ZOOM_SUB

    # shaped_nugap_max_zoom's defaults; two zoom levels of 2·ZOOM_SUB + 1 points a peak
    n_peaks, n_phase = min(16, 2 * n_pert), min(32, 2 * n_pert)
    level_pts = 2 * (2 * ZOOM_SUB + 1)
    return float(
        n_pert * data.zoom.omega_c.shape[0] + n_peaks * level_pts + n_phase * (ZOOM_SUB + 1) / 4
    )


def stage_flops(
    ns: int, nk: int, n: int, n_pert: int, n_w: float, segments, n_sq: int,
    point: float = NUGAP_POINT,
) -> dict:  # fmt: skip
    """Model flops of each stage for one candidate (see the module docstring); ``n_w`` is the
    ν-gap's points per perturbed plant (:func:`nugap_points` / ``n_pert``), ``point`` the
    flops of one (:func:`nugap_point_flops`)."""
    N = 2 * ns
    care = K_SIGN * 2 * N**3 + K_REFINE * K_SIGN * 6 * ns**3
    m = p = 3
    hess_solve = 8 * ns * (ns + m) + 4 * ns**2 * m + 8 * p * ns * m
    margin = 2 * (10 / 3) * ns**3 + N_MARGIN * (2 * hess_solve + 1000)
    synthesis = 2 * care + 9 * ns**3 + 6 * ns**3 + margin
    nugap = n_pert * n_w * point
    nc = n + nk
    n_t = 1 + sum(k for _, k in segments)
    expm = (6 * 2 + n_sq * 2) * (nc + 1) ** 3 + (2 / 3) * (nc + 1) ** 3
    simulation = len(segments) * expm + n_t * (2 * nc * (nc + 1) + 10)
    ess = n_pert * ((2 / 3) * nc**3 + 2 * nc**2 + 2 * nc**2 * 3)
    return {
        "synthesis": float(synthesis),
        "nugap": float(nugap),
        "simulation": float(simulation),
        "robust_ess": float(ess),
        "mode": 0.0,
    }


def matmul_peak(n: int, repeats: int = 5) -> float:
    """Best float64 matmul rate (flop/s) at order n."""
    a = jax.random.normal(jax.random.PRNGKey(0), (n, n), jnp.float64)
    b = jax.random.normal(jax.random.PRNGKey(1), (n, n), jnp.float64)
    mm = jax.jit(jnp.matmul)
    jax.block_until_ready(mm(a, b))
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(mm(a, b))
        best = min(best, time.perf_counter() - t0)
    return 2.0 * n**3 / best


def xla_cost(prob, theta) -> dict:
    """HLO cost analysis (flops) of each stage for ``theta`` (while bodies counted once)."""
    syn, mar, nug, obj, ess, _ = prob._stages
    out = {}
    s = syn(theta, prob.data.plant)
    for name, f, args in (
        ("synthesis", syn, (theta, prob.data.plant)),
        ("margin", mar, (s.Gs, s.Kinf)),
        ("nugap", nug, (theta, prob.data)),
        ("simulation", obj, (s.K2dof, prob.data.plant)),
        ("robust_ess", ess, (s.K2dof, prob.data)),
    ):
        try:
            ca = f.lower(*args).cost_analysis()
            ca = ca[0] if isinstance(ca, list | tuple) else ca
            out[name] = float(ca.get("flops", float("nan"))) / theta.shape[0]
        except Exception as exc:  # noqa: BLE001  (cost analysis is optional per backend)
            out[name] = f"unavailable: {type(exc).__name__}"
    return out


def run(quick: bool) -> dict:
    s = QUICK if quick else FULL
    prob = problem_for(s["n_plants"], s["n_omega"])
    # the paper's K2 repeated: a feasible candidate, so every stage does its full work
    theta = jnp.asarray(np.asarray(uuv.paper_candidates())[1:2]).repeat(s["pop"], axis=0)
    syn = prob._stages[0](theta, prob.data.plant)
    W1, _ = prob.weights(theta[0])
    n = prob.data.plant.A.shape[0]
    ns = n + W1.A.shape[0]
    nk = syn.K2dof.A.shape[-1]
    z = prob.data.zoom
    p_out, m_in = (int(k) for k in prob.data.P_jw.shape[-2:])
    per = stage_flops(
        ns,
        nk,
        n,
        int(prob.data.Pi_jw.shape[0]),
        nugap_points(prob.data) / int(prob.data.Pi_jw.shape[0]),
        prob.sim.segments,
        prob.sim.n_squarings,
        nugap_point_flops(p_out, m_in if z is None or z.T is None else int(z.T.shape[0])),
    )
    per_cand = sum(per.values())
    gen_flops = per_cand * s["pop"]
    jx = time_jaxmode(prob, s["pop"], s["repeats"])
    peak = matmul_peak(N_PEAK["quick" if quick else "full"])
    achieved = gen_flops / jx["steady_s"]
    out = {
        "benchmark": "roofline",
        "quick": quick,
        "machine": machine(),
        "sizes": {"ns": ns, "nK": nk, "nc": n + nk, "pop": s["pop"]},
        "flops_per_candidate_by_stage": per,
        "flops_per_candidate": per_cand,
        "flops_per_generation": gen_flops,
        "generation_s": jx["steady_s"],
        "achieved_flops": achieved,
        "peak_flops_matmul": peak,
        "peak_matmul_order": N_PEAK["quick" if quick else "full"],
        "achieved_fraction": achieved / peak,
        "xla_cost_flops_per_candidate": xla_cost(prob, theta),
    }
    print(f"sizes: {out['sizes']}")
    for k, v in per.items():
        print(f"  {k:11s} {v / 1e6:10.3f} MFLOP/candidate ({100 * v / per_cand:5.1f} %)")
    print(
        f"generation of {s['pop']}: {gen_flops / 1e9:.3f} GFLOP in {1e3 * jx['steady_s']:.1f} ms"
        f" = {achieved / 1e9:.2f} GFLOP/s; float64 matmul peak {peak / 1e9:.1f} GFLOP/s "
        f"-> {100 * out['achieved_fraction']:.2f} % of peak"
    )
    print(f"XLA HLO cost (flops/candidate, loops once): {out['xla_cost_flops_per_candidate']}")
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny sizes (CI smoke run)")
    ap.add_argument("--json", metavar="OUT", help="write the results as JSON")
    args = ap.parse_args(argv)
    out = run(args.quick)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
    return out


if __name__ == "__main__":
    main()
