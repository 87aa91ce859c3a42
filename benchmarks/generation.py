"""One full generation of the UUV design: jaxmode against a python-control/scipy loop.

Run ``python -m benchmarks.generation [--quick] [--json OUT]``.

* jaxmode: the design loop's own generation step (``jaxmode.pipeline._design._step_fn``: MODE ask,
  :meth:`Problem.evaluate_traced` of the whole population — synthesis, ν-gap against the
  perturbed plant set, step simulation and objectives, robust e_ss — and MODE tell), population
  80 (``--quick``: 8), the default UUV settings. Compile time is the first call minus a steady
  call; steady state is the median of repeats after a warm-up, with ``block_until_ready``.
* Reference, same process, same math written the way a user would without jaxmode, one
  candidate at a time: python-control builds W1, W2 and Ps = W2·P·W1; scipy's
  ``solve_continuous_are`` gives X and Z; numpy γ_min = sqrt(1 + λmax(XZ)) and the central
  controller at 1.1·γ_min (S&P eq. 9.80); the margin b(Ps, K∞) by ``control.norm`` (slycot
  AB13DD) of the four-block closed loop; the closed loop with K = W1·K∞·W2 and a static
  reference scaling for zero nominal θ error; its step response on the SAME graded time grid
  by scipy ``expm`` ZOH per segment and a recursion; the five eq. 34 objectives from it (e_ss
  from the closed-loop DC gains of the same perturbed plants); the ν-gap against the SAME
  perturbed plants with numpy on the 256-point grid (batched eigh for the inverse square
  roots, SVD for σ_max, winding from the phase of det). jaxmode's ν-gap is on its 4 097-point
  zoom grid since 2026-12-20 (every 64th point for all plants since 2026-12-22, windows around
  the peaks and the fast phase steps), 16 × finer than the reference's for less work. The MODE
  step is jaxmode's in both (the MODE engine alone is ``benchmarks.engine``). The reference is
  timed on a subset of candidates and scaled linearly to the population; the output says so.
"""

from __future__ import annotations

import argparse
import functools
import json
import platform
import time
from dataclasses import replace

import control
import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg as sl

import jaxmode as jm
from jaxmode.moo._mode import init as mode_init
from jaxmode.pipeline._config import default_config
from jaxmode.pipeline._design import _keys, _step_fn, mode_config
from jaxmode.pipeline._problem import DEFAULT_NUGAP_OMEGA, Problem
from jaxmode.pipeline._xlaflags import fast_compile_info
from jaxmode.plants import uuv

FULL = {"pop": 80, "n_plants": 64, "n_omega": 256, "n_ref": 4, "repeats": 7}
# quick keeps the 256-point ν-gap grid: its cost is small, and jaxmode's winding test on a
# much coarser grid (32 points) reports δν = 1 for the UUV (the grid misses the phase)
QUICK = {"pop": 8, "n_plants": 4, "n_omega": 256, "n_ref": 1, "repeats": 2}


@functools.lru_cache(maxsize=8)
def problem_for(n_plants: int = 64, n_omega: int = 256) -> Problem:
    """The UUV problem with ``n_plants`` perturbed plants and ``n_omega`` ν-gap frequencies
    (cached: benchmarks run in one process share its compiled stages).

    ``n_omega = 256`` is the default problem, as ``jaxmode design`` builds it: its ν-gap on the
    4 097-point zoom grid (``jaxmode/robust/_nugapzoom.py``), ``data.omega`` the 256-point grid
    that the reference loop evaluates densely. Other sizes give a dense grid of that many points.
    """
    base = default_config()
    cfg = replace(base, uncertainty=replace(base.uncertainty, n_plants=n_plants))
    if n_omega == len(DEFAULT_NUGAP_OMEGA):
        return Problem.from_config(cfg)
    return Problem.from_config(cfg, omega=np.logspace(-3.0, 4.0, n_omega))


def machine() -> dict:
    """Where and with what the numbers were taken."""
    return {
        "device": str(jax.devices()[0]),
        "n_devices": len(jax.devices()),
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "control": control.__version__,
        # XLA's CPU emitters in this process (jaxmode.enable_fast_compile)
        "xla_fast_compile": fast_compile_info(),
        "date_utc": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }


def generation_step(prob: Problem, pop: int, seed: int = 0):
    """A jaxmode generation (ask, evaluate, tell) at ``pop`` and its initial MODE state."""
    cfg = default_config()
    cfg = replace(cfg, mode=replace(cfg.mode, runs=1, pop_size=pop, seed=seed))
    mcfg = mode_config(cfg, prob)
    k_init, k_loop = _keys(seed, 1)
    bounds = tuple(jnp.asarray(b) for b in prob.bounds)
    state = jax.jit(jax.vmap(lambda k: mode_init(k, mcfg, bounds)))(k_init)
    return _step_fn(prob, 1, pop), state, k_loop


def time_jaxmode(prob: Problem, pop: int, repeats: int) -> dict:
    """Compile time (first call − steady call) and median steady time of one generation."""
    step, state, k_loop = generation_step(prob, pop)
    t0 = time.perf_counter()
    st, _, _ = step(state, k_loop, 1)
    jax.block_until_ready(st)
    first = time.perf_counter() - t0
    jax.block_until_ready(step(st, k_loop, 2)[0])  # warm-up
    times = []
    for g in range(repeats):
        t0 = time.perf_counter()
        st2, ev, _ = step(st, k_loop, 3 + g)
        jax.block_until_ready(st2)
        times.append(time.perf_counter() - t0)
    med = float(np.median(times))
    return {
        "steady_s": med,
        "steady_min_s": float(np.min(times)),
        "compile_s": max(first - med, 0.0),
        "feasible_fraction": float(np.mean(np.asarray(ev.ok))),
    }


# ---------------------------------------------------------------- reference implementation


def _four_block(A, B, C, K: control.StateSpace) -> control.StateSpace:
    """[y; u] from [d1; d2] with y = Ps(u + d2) + d1, u = K y (positive feedback): lower LFT."""
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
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
    return Paug.lft(K, nu=m, ny=p)


def _nugap_numpy(Ps_jw, Psi_jw):
    """max over plants of the grid chordal distance, and the largest |phase change| of
    det(I + Psi*·Ps) along the grid (the winding test's work; its verdict needs the contour
    indented at the integrator and the pole counts, which the reference does not redo: the
    value is compared with jaxmode only where jaxmode finds the winding condition met)."""
    eye = np.eye(Ps_jw.shape[-1])

    def isqrt(R):
        lam, V = np.linalg.eigh(R)
        return (V / np.sqrt(lam)[..., None, :]) @ np.conj(np.swapaxes(V, -1, -2))

    g1 = Ps_jw
    g1h = np.conj(np.swapaxes(g1, -1, -2))
    R1 = isqrt(eye + g1h @ g1)
    best, phase = 0.0, 0.0
    for g2 in Psi_jw:
        g2h = np.conj(np.swapaxes(g2, -1, -2))
        M = isqrt(eye + g2 @ g2h) @ (g2 - g1) @ R1
        best = max(best, np.linalg.svd(M, compute_uv=False)[:, 0].max())
        det = np.linalg.det(eye + g2h @ g1)
        phase = max(phase, abs(np.sum(np.angle(det[1:] / det[:-1]))))
    return best, phase


def _settling(t, err, band):
    out = np.flatnonzero(np.abs(err) > band)
    return 0.0 if out.size == 0 else t[min(out[-1] + 1, len(t) - 1)]


def reference_candidate(prob: Problem, theta: np.ndarray) -> dict:
    """Objectives and constraints of one candidate by python-control, slycot, scipy, numpy."""
    d, sim = prob.data, prob.sim
    P = control.ss(*(np.asarray(M) for M in d.plant))
    W1, W2 = (jm.SS(*(np.asarray(M) for M in W)).to_control() for W in prob.weights(theta))
    Ps = W2 * P * W1
    A, B, C = Ps.A, Ps.B, Ps.C
    m, p = B.shape[1], C.shape[0]
    try:
        X = sl.solve_continuous_are(A, B, C.T @ C, np.eye(m))
        Z = sl.solve_continuous_are(A.T, C.T, B @ B.T, np.eye(p))
    except (np.linalg.LinAlgError, ValueError):
        return {"ok": False}
    gmin = float(np.sqrt(1.0 + np.max(np.linalg.eigvals(X @ Z).real)))
    g2 = (prob.factor * gmin) ** 2
    Lt = (1.0 - g2) * np.eye(A.shape[0]) + Z @ X
    Ak = A - B @ B.T @ X + g2 * np.linalg.solve(Lt, Z @ C.T @ C)
    Bk = g2 * np.linalg.solve(Lt, Z @ C.T)
    Kinf = control.ss(Ak, Bk, B.T @ X, np.zeros((m, p)))
    cl4 = _four_block(A, B, C, Kinf)
    margin = 0.0 if np.max(control.poles(cl4).real) >= 0 else 1.0 / control.norm(cl4, "inf")

    # ν-gap against the same perturbed plants on the same grid (closed-form diagonal weights)
    w1, w2 = (np.asarray(w) for w in prob.weights.freqresp_diag(jnp.asarray(theta), d.omega))
    Ps_jw = w2[None, :, None] * np.asarray(d.P_jw) * w1[:, None, :]
    Psi_jw = w2[None, None, :, None] * np.asarray(d.Pi_jw) * w1[None, :, None, :]
    nug, _ = _nugap_numpy(Ps_jw, Psi_jw)

    # closed loop u = K (y − e_track r s), K = W1 K∞ W2 (positive feedback, S&P 9.4.2); the
    # static scaling s makes the nominal DC gain r → tracked state exactly 1
    K = W1 * Kinf * W2
    track = prob.track[0]
    ref_in = np.zeros((p, 1))
    ref_in[track, 0] = -1.0

    def loop(Ap, Bp):
        n, nk = Ap.shape[0], K.nstates
        Cp = np.asarray(d.plant.C)
        Acl = np.block([[Ap + Bp @ K.D @ Cp, Bp @ K.C], [K.B @ Cp, K.A]])
        Bcl = np.vstack([Bp @ K.D @ ref_in, K.B @ ref_in])
        return Acl, Bcl, n, nk

    Acl, Bcl, n, _ = loop(np.asarray(d.plant.A), np.asarray(d.plant.B))
    if np.max(np.linalg.eigvals(Acl).real) >= 0:
        return {"ok": False, "gamma_min": gmin}
    x_dc = -np.linalg.solve(Acl, Bcl)[sim.tracked_state, 0]
    r = sim.r_amplitude / x_dc

    # step response on the same graded grid: exact ZOH per segment (expm), then a recursion
    nz = Acl.shape[0]
    z = np.zeros(nz)
    ts, xs, us = [0.0], [z[:n]], [np.zeros(B.shape[1])]
    t = 0.0
    Kc = np.hstack([K.D @ np.asarray(d.plant.C), K.C])
    for dt, steps in sim.segments:
        Mz = sl.expm(np.block([[Acl, Bcl], [np.zeros((1, nz + 1))]]) * dt)
        Ad, Bd = Mz[:nz, :nz], Mz[:nz, nz:]
        for _ in range(steps):
            z = Ad @ z + Bd[:, 0] * r
            t += dt
            ts.append(t)
            xs.append(z[:n])
            us.append(Kc @ z + (K.D @ ref_in)[:, 0] * r)
    ts, xs, us = np.asarray(ts), np.asarray(xs), np.asarray(us)
    y = xs[:, sim.tracked_state]
    err = y - sim.r_amplitude
    ts_theta = _settling(ts, err, sim.settle_frac * abs(sim.r_amplitude))
    overshoot = 100.0 * max(np.max(y) / sim.r_amplitude - 1.0, 0.0)
    ts_off = max(_settling(ts, xs[:, j], sim.offaxis_atol) for j in sim.offaxis_states)
    du = np.max(np.abs(us))
    ess = 0.0
    for Ai, Bi in zip(np.asarray(d.pert_A), np.asarray(d.pert_B), strict=True):
        Ac, Bc, _, _ = loop(Ai, Bi)
        xi = -np.linalg.solve(Ac, Bc * r)[sim.tracked_state, 0]
        ess = max(ess, abs(sim.r_amplitude - xi))
    return {
        "ok": True,
        "gamma_min": gmin,
        "margin": margin,
        "nugap": nug,
        "F": [ts_theta, overshoot, ess, ts_off, du],
    }


def time_reference(prob: Problem, thetas: np.ndarray) -> tuple[float, list[dict], float]:
    """Seconds a candidate of the reference loop, warm; its results; and seconds a candidate of
    the first pass over ``thetas``, which is not counted.

    The first pass is untimed for the speed-up: the reference evaluates the weights with
    jaxmode's own (eager) functions, whose first call in a process compiles their small
    programs, and timed, that made the reference depend on XLA's compile speed (0.62 s a
    candidate with XLA's default CPU emitters, 0.50 s with the faster-compiling ones,
    2026-12-17), not only on the loop. Until 2026-12-17 the benchmark timed it: issue 18's
    "63 ×", from which its ≥ 200× check was set, was measured so. Its time is reported beside
    the speed-up, so the two protocols can be compared (README, "Where issue 18's checks
    stand").
    """
    t0 = time.perf_counter()
    for th in thetas:
        reference_candidate(prob, th)
    first = (time.perf_counter() - t0) / len(thetas)
    t0 = time.perf_counter()
    res = [reference_candidate(prob, th) for th in thetas]
    return (time.perf_counter() - t0) / len(thetas), res, first


def run(quick: bool) -> dict:
    s = QUICK if quick else FULL
    prob = problem_for(s["n_plants"], s["n_omega"])
    jx = time_jaxmode(prob, s["pop"], s["repeats"])
    # the reference subset: the paper's Table III candidates (feasible, representative work)
    th_ref = np.asarray(uuv.paper_candidates())[: s["n_ref"]]
    t_ref, ref, t_first = time_reference(prob, np.asarray(th_ref))
    ev = prob.evaluate(th_ref)
    agree = {"max_rel_gamma_min": 0.0, "max_abs_nugap": 0.0, "max_abs_margin": 0.0}
    for k, r in enumerate(ref):
        if r.get("ok") and bool(ev.ok[k]):
            agree["max_rel_gamma_min"] = max(
                agree["max_rel_gamma_min"], abs(r["gamma_min"] / float(ev.gamma_min[k]) - 1)
            )
            if float(ev.nugap[k]) < 1.0:  # winding condition met (see _nugap_numpy)
                d_nu = abs(r["nugap"] - float(ev.nugap[k]))
                agree["max_abs_nugap"] = max(agree["max_abs_nugap"], d_nu)
            agree["max_abs_margin"] = max(agree["max_abs_margin"], abs(r["margin"] - ev.margin[k]))
    ref_gen = t_ref * s["pop"]
    out = {
        "benchmark": "generation",
        "quick": quick,
        "machine": machine(),
        "settings": {
            "pop": s["pop"],
            "n_perturbed_plants": int(prob.data.Pi_jw.shape[0]),
            "n_frequencies": int(prob.data.omega.shape[0]),  # the reference's ν-gap grid
            "jaxmode_nugap_grid": (
                f"zoom: {prob.data.zoom.omega_f.shape[0]} points, one in "
                f"{prob.data.zoom.stride} for all plants"
                if prob.data.zoom is not None
                else f"dense: {prob.data.omega.shape[0]} points"
            ),
            "n_time_steps": int(prob.sim.n_samples),
            "same_settings_in_reference": True,
            "settings_ratio_reference_over_jaxmode": 1.0,
        },
        "jaxmode_ms_per_generation": 1e3 * jx["steady_s"],
        "jaxmode_min_ms_per_generation": 1e3 * jx["steady_min_s"],
        "jaxmode_compile_s": jx["compile_s"],
        "jaxmode_feasible_fraction": jx["feasible_fraction"],
        "reference_ms_per_candidate": 1e3 * t_ref,
        "reference_subset": len(th_ref),
        "reference_ms_per_generation_scaled": 1e3 * ref_gen,
        "speedup": ref_gen / jx["steady_s"],
        # the reference's first pass, which compiles jaxmode's eager weight functions: the
        # protocol before 2026-12-17 timed it (issue 18's 63 ×); not the speed-up
        "reference_first_pass_ms_per_candidate": 1e3 * t_first,
        "speedup_first_pass_timed": t_first * s["pop"] / jx["steady_s"],
        "agreement_on_subset": {k: float(v) for k, v in agree.items()},
    }
    st = out["settings"]
    print(
        f"generation of {st['pop']} (UUV, {st['n_perturbed_plants']} perturbed plants, "
        f"{st['n_frequencies']} frequencies, {st['n_time_steps']} time samples, same in both):"
    )
    print(
        f"  jaxmode   {out['jaxmode_ms_per_generation']:9.1f} ms/generation (median of "
        f"{s['repeats']}), compile {jx['compile_s']:.1f} s"
    )
    print(
        f"  reference {out['reference_ms_per_generation_scaled']:9.1f} ms/generation "
        f"(python-control/slycot/scipy loop timed on {len(th_ref)} candidates, scaled to "
        f"{st['pop']}) -> speed-up {out['speedup']:.0f}x"
    )
    print(
        f"  (its first pass, which compiles jaxmode's eager weight functions and is not counted: "
        f"{out['reference_first_pass_ms_per_candidate']:.0f} ms a candidate, "
        f"{out['speedup_first_pass_timed']:.0f}x; timed so before 2026-12-17)"
    )
    print(f"  agreement on the subset: {out['agreement_on_subset']}")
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
