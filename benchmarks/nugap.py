"""Benchmark: the batched ν-gap kernel on the UUV vs a loop over a reference implementation.

Population of θ (PaperWeights) × 64 perturbed UUV plants (±30 % corners, ../shared/DESIGN.md)
× 256 frequencies. The baseline, run in the same process, is a per-candidate, per-plant NumPy
loop that shapes the responses and takes ``σ_max`` by SVD at every grid point (the textbook
principal-angle form of the chordal distance) plus the same phase-based winding test.
Compile time is reported apart. Accuracy of the kernel's parabolic peak is measured against
the exact :func:`jaxmode.nugap` on a few candidates.

Usage::

    python -m benchmarks.nugap [--quick] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxmode as jm
from jaxmode.robust._nugap import PoleCounts, chordal_distance, nugap, nugap_population, pole_counts


def uuv_corners(rng, n):
    A0, B0 = jm.uuv.A_PAPER, jm.uuv.B_PAPER
    hydro = (A0 != 0) & (np.arange(4)[:, None] < 3)
    out = []
    for _ in range(n):
        A = np.where(hydro, A0 * rng.choice([0.7, 1.3], size=A0.shape), A0)
        f1, f23 = rng.choice([0.7, 1.3], size=2)
        out.append(jm.ss(A, B0 * np.array([f1, f23, f23]), jm.uuv.C_PAPER, np.zeros((3, 3))))
    return out


def plant_frd(S, omega):
    """``S(jω)`` by NumPy (host, once): a vmapped jnp.linalg.solve can deadlock XLA's CPU
    thread pool on small machines (see jaxmode.robust._nugap.SchurSS)."""
    A, B, C, D = (np.asarray(M) for M in S)
    w = np.asarray(omega)
    X = np.linalg.solve(
        1j * w[:, None, None] * np.eye(A.shape[0]) - A, np.broadcast_to(B, (w.size, *B.shape))
    )
    return jnp.asarray(C @ X + D)


def reference_loop(thetas, P_jw, Pi_jw, omega, weights, n_rhp):
    """NumPy loop: κ by QR + SVD per point (grid maximum, no refinement), winding from the
    unwrapped phase of det; ``n_rhp [n_pert]`` counts each perturbed plant's unstable poles
    (some ±30 % corners are unstable; the nominal plant is stable)."""
    out = np.zeros(len(thetas))
    for a, th in enumerate(thetas):
        w1, w2 = (np.asarray(x) for x in weights.freqresp_diag(jnp.asarray(th), omega))
        Ps = w2[:, None] * P_jw * w1[:, None, :]
        best = 0.0
        for Pi, eta in zip(Pi_jw, n_rhp, strict=True):
            Psi = w2[:, None] * Pi * w1[:, None, :]
            kap = np.empty(len(omega))
            det = np.empty(len(omega), complex)
            for k in range(len(omega)):
                g1, g2 = Ps[k], Psi[k]
                # sine of the largest principal angle between the graphs [I; G] (orthonormal
                # bases by Householder QR; the Gram-matrix square roots lose the identity
                # to rounding where the integrator makes |G| large)
                Q1 = np.linalg.qr(np.vstack([np.eye(3), g1]))[0]
                Q2 = np.linalg.qr(np.vstack([np.eye(3), g2]))[0]
                E = Q1 - Q2 @ (Q2.conj().T @ Q1)
                kap[k] = np.linalg.svd(E, compute_uv=False)[0]
                det[k] = np.linalg.det(np.eye(3) + g2.conj().T @ g1)
            # winding test as in jaxmode.robust._nugap (W1's integrator is shared: k0 = 2)
            phi_lo, phi_hi = np.angle(det[0]), np.angle(det[-1])
            e_lo = phi_lo + np.pi
            dphi = np.sum(np.angle(det[1:] / det[:-1]))
            dphi += np.pi * np.round(phi_hi / np.pi) - phi_hi
            dphi += e_lo - np.pi * np.round(e_lo / np.pi)
            best = max(best, kap.max() if abs(-dphi / np.pi - eta) < 0.5 else 1.0)
        out[a] = best
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="small sizes (CI smoke run)")
    ap.add_argument("--json", default=None, help="write results to this JSON file")
    args = ap.parse_args(argv)

    rng = np.random.default_rng(0)
    n_pert, n_w = (16, 128) if args.quick else (64, 256)
    pops = (8, 80) if args.quick else (80, 10_000)
    n_ref = 2 if args.quick else 4
    omega = jnp.logspace(-4, 4, n_w)
    P = jm.as_ss(jm.uuv.nominal_plant())
    Pi = uuv_corners(rng, n_pert)
    Pi_ss = jm.SS(*(jnp.stack([getattr(g, f) for g in Pi]) for f in "ABCD"))
    P_jw = plant_frd(P, omega)
    Pi_jw = jnp.stack([plant_frd(g, omega) for g in Pi])
    c0, ci = pole_counts(P), pole_counts(Pi_ss)
    weights = jm.PaperWeights()
    lo, hi = jm.uuv.BOUNDS
    fn = jax.jit(lambda th: nugap_population(weights, th, P_jw, Pi_jw, omega, c0, ci, 16))

    results = {"device": str(jax.devices()[0]), "n_pert": n_pert, "n_omega": n_w, "runs": []}
    for pop in pops:
        thetas = jnp.asarray(rng.uniform(lo + 1.0, hi, size=(pop, 12)))
        t0 = time.perf_counter()
        compiled = fn.lower(thetas).compile()
        t_compile = time.perf_counter() - t0
        jax.block_until_ready(compiled(thetas))  # warm-up
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            jax.block_until_ready(compiled(thetas))
            times.append(time.perf_counter() - t0)
        run = {"pop": pop, "compile_s": t_compile, "kernel_s": min(times)}
        run["us_per_pair_point"] = 1e6 * run["kernel_s"] / (pop * n_pert * n_w)
        results["runs"].append(run)
        print(
            f"pop {pop:6d}: kernel {run['kernel_s']:.4f} s (min of 3), compile "
            f"{t_compile:.2f} s, {run['us_per_pair_point']:.4f} µs per (θ, plant, ω)"
        )

    # baseline (same process): NumPy loop on a few candidates, scaled per candidate
    th_ref = np.asarray(rng.uniform(lo + 1.0, hi, size=(n_ref, 12)))
    t0 = time.perf_counter()
    ref_vals = reference_loop(
        th_ref, np.asarray(P_jw), np.asarray(Pi_jw), omega, weights, np.asarray(ci.n_rhp)
    )
    t_ref = (time.perf_counter() - t0) / n_ref
    ker_vals = np.asarray(fn(jnp.asarray(th_ref))[0])
    kernel_per_cand = results["runs"][-1]["kernel_s"] / pops[-1]
    results["baseline_s_per_candidate"] = t_ref
    results["speedup_per_candidate"] = t_ref / kernel_per_cand
    results["kernel_vs_grid_reference_max_abs"] = float(np.max(np.abs(ker_vals - ref_vals)))
    results["n_unstable_perturbed"] = int(np.sum(np.asarray(ci.n_rhp) > 0))
    print(
        f"NumPy loop: {t_ref:.3f} s per candidate -> kernel speedup {t_ref / kernel_per_cand:.0f}x;"
        f" |kernel − grid reference| ≤ {results['kernel_vs_grid_reference_max_abs']:.2e}"
    )

    # per-point σ_max: closed-form Hermitian eigenvalue vs SVD, on the same batch of 3x3 pairs
    G1 = jnp.asarray(np.asarray(Pi_jw[0]) * 100.0)
    G2 = jnp.asarray(np.asarray(Pi_jw[1]) * 100.0)
    G1 = jnp.tile(G1, (200, 1, 1))
    G2 = jnp.tile(G2, (200, 1, 1))

    def kappa_svd(a, b):
        def isqrt(R):
            lam, V = jnp.linalg.eigh(R)
            return (V / jnp.sqrt(lam)[..., None, :]) @ jnp.conj(jnp.swapaxes(V, -1, -2))

        eye = jnp.eye(3)
        R1 = eye + jnp.conj(jnp.swapaxes(a, -1, -2)) @ a
        R2 = eye + b @ jnp.conj(jnp.swapaxes(b, -1, -2))
        return jnp.linalg.svd(isqrt(R2) @ (b - a) @ isqrt(R1), compute_uv=False)[..., 0]

    for name, f in (("closed form", chordal_distance), ("eigh + SVD", kappa_svd)):
        jf = jax.jit(f)
        jax.block_until_ready(jf(G1, G2))
        ts = []
        for _ in range(5):
            t0 = time.perf_counter()
            jax.block_until_ready(jf(G1, G2))
            ts.append(time.perf_counter() - t0)
        results[f"kappa_{name.replace(' ', '_')}_ns_per_point"] = 1e9 * min(ts) / G1.shape[0]
        print(f"κ {name:12s}: {1e9 * min(ts) / G1.shape[0]:.1f} ns per 3x3 point")
    diff = float(jnp.max(jnp.abs(jax.jit(chordal_distance)(G1, G2) - jax.jit(kappa_svd)(G1, G2))))
    results["kappa_closed_form_vs_svd_max_abs"] = diff
    print(f"κ closed form vs SVD: max |Δ| = {diff:.1e}")

    # accuracy of the parabolic peak against the exact nugap (golden section, dense grid)
    errs = []
    ci8 = PoleCounts(ci.n_rhp[:8], ci.n_axis[:8])
    for th in th_ref[:2]:
        W1, W2 = weights(jnp.asarray(th))
        Ps = jm.series(jm.series(W1, P), W2)
        exact = max(nugap(Ps, jm.series(jm.series(W1, g), W2))[0] for g in Pi[:8])
        sub = nugap_population(weights, jnp.asarray(th)[None], P_jw, Pi_jw[:8], omega, c0, ci8)
        errs.append(abs(float(sub[0][0]) - exact) / exact)
    results["parabolic_peak_rel_error_max"] = max(errs)
    print(f"kernel ({n_w} ω) vs exact nugap: max relative error {max(errs):.1e}")

    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)


if __name__ == "__main__":
    main()
