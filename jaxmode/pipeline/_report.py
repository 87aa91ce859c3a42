"""Validation of the selected design and the results folder: ``results.json``, ``report.md``
and the figures of the paper's Section V (Figures 4, 6-11) for our design.

The keys of ``results.json`` are documented in the README ("Results folder").
"""

from __future__ import annotations

import json
import platform
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..lti._ss import SS, series
from ..plants import uuv
from ..robust._lsdp import Reason
from ..robust._nugapproof import ncfmargin_certify, nugap_certify
from ..timedomain._signals import current_input_matrix, square_pitch, wave_disturbance
from ..timedomain._simulate import simulate
from . import _plots
from ._cache import cache_info
from ._config import OBJECTIVE_NAMES, tracked_state
from ._design import DesignResult, normalized_hv
from ._exported import stored_counts
from ._problem import EvalReason, Problem
from ._xlaflags import fast_compile_info

#: Validation grid: 10 ms steps (exact ZOH, so only the plots' resolution depends on it).
VALIDATION_DT = 0.01
#: ... or at most this many steps over a longer horizon (beyond 200 s): the Monte Carlo keeps
#: 64 plants × samples × (plant and controller states, outputs, inputs: about 26 floats for
#: the UUV) × 8 bytes, 0.27 GB at the bound (a horizon of 1e6 s asked for 1e8 samples of
#: 10 ms before, 2026-12-24).
VALIDATION_STEPS = 20_000


def validation_dt(horizon: float) -> float:
    """The step of the step-response and Monte Carlo validations over ``horizon``."""
    return max(VALIDATION_DT, float(horizon) / VALIDATION_STEPS)


def _versions() -> dict[str, str]:
    import control
    import scipy
    import slycot

    from .._version import __version__

    return {
        "jaxmode": __version__,
        "jax": jax.__version__,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "control": control.__version__,
        "slycot": getattr(slycot, "__version__", "?"),
        "python": platform.python_version(),
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
        "backend": jax.default_backend(),
    }


def _reason_name(code: int) -> str:
    for enum in (EvalReason, Reason):
        try:
            return enum(code).name
        except ValueError:
            continue
    return str(code)


def _constraint_reason(ev, i: int) -> str:
    """Why a candidate is infeasible: a failure code, or the violated constraint."""
    if int(ev.reason[i]) != 0:
        return _reason_name(int(ev.reason[i]))
    G = np.asarray(ev.G[i])
    if G[0] > 0:
        return "GAMMA_MIN_ABOVE_MAX"
    if G[1] > 0:
        return "NUGAP_ABOVE_MARGIN"
    return "OK"


def _candidate(ev, i: int, theta: np.ndarray, name: str | None = None) -> dict[str, Any]:
    d = {
        "theta": [float(v) for v in theta],
        "objectives": {k: float(ev.F[i, j]) for j, k in enumerate(OBJECTIVE_NAMES)},
        "gamma_min": float(ev.gamma_min[i]),
        "margin": float(ev.margin[i]),
        "nugap_max": float(ev.nugap[i]),
        "constraints": [float(g) for g in ev.G[i]],
        "feasible": bool(np.all(np.asarray(ev.G[i]) <= 0)),
        "reason": _constraint_reason(ev, i),
    }
    if name:
        d["name"] = name
    return d


def weakly_dominated(front_F: np.ndarray, f: np.ndarray) -> bool:
    """True if some row of ``front_F`` is ≤ ``f`` in every objective."""
    if not np.all(np.isfinite(f)):
        return True
    return bool(np.any(np.all(front_F <= f[None, :], axis=1)))


def constraint_dominated(front_F: np.ndarray, f: np.ndarray, feasible: bool) -> bool:
    """Deb's constraint domination (the rule the MODE archive uses) of a candidate by a front
    of feasible designs: a feasible front member beats any infeasible candidate, whatever its
    objectives, and a feasible candidate it weakly dominates."""
    return bool(len(front_F) > 0 and (not feasible or weakly_dominated(front_F, f)))


def _sim_batch(problem, K2, r, d=None, Bd=None, plants=None, dt=VALIDATION_DT):
    """Simulate controllers ``K2`` (batched) on the nominal plant or on ``plants`` (batched)."""
    P = problem.data.plant

    def one(K, plant):
        return simulate(plant, K, r, d, dt, Bd=Bd)

    if plants is None:
        return jax.jit(jax.vmap(lambda K: one(K, P)))(K2)
    return jax.jit(jax.vmap(lambda pl: one(K2, pl)))(plants)


def validate_and_report(result: DesignResult, out_dir: str | Path, robust: bool = True) -> dict:
    """Run the Section V validation of ``result`` and write ``results.json``, ``report.md``
    and the figures into ``out_dir``. Returns the results dictionary."""
    out = Path(out_dir)
    fig = out / "figures"
    fig.mkdir(parents=True, exist_ok=True)
    problem, cfg = result.problem, result.config
    front = result.front
    red = result.reduced_index
    names = [f"C{i + 1}" for i in range(len(red))]
    sel_name = names[int(np.flatnonzero(red == result.selected)[0])]
    is_uuv = cfg.name == "uuv"

    # ---- the paper's candidates through the same evaluator --------------------------------
    paper = None
    if is_uuv:
        Kp = uuv.paper_candidates()
        # the paper's designs, wherever this design's [weights] bounds put its box
        evp = jax.tree_util.tree_map(np.asarray, problem.evaluate(Kp, check_bounds=False))
        paper = [
            {
                **_candidate(evp, i, Kp[i], n),
                "weakly_dominated_by_front": weakly_dominated(front.F, evp.F[i]),
                "constraint_dominated_by_front": constraint_dominated(
                    front.F, evp.F[i], bool(np.all(evp.G[i] <= 0) and evp.ok[i])
                ),
                "paper_table_iv": uuv.TABLE_IV[n],
            }
            for i, n in enumerate(uuv.CANDIDATE_NAMES)
        ]

    # ---- simulations ------------------------------------------------------------------------
    thetas = result.front_x[red]
    syn = problem.synthesize(thetas)
    r_amp = problem.sim.r_amplitude
    dt_step = validation_dt(problem.sim.horizon)
    t_step = np.arange(0, problem.sim.horizon + dt_step / 2, dt_step)
    r_step = jnp.full((len(t_step), 1), r_amp, jnp.float64)
    step = _sim_batch(problem, syn.K2dof, r_step, dt=dt_step)
    state_labels = list(cfg.plant.state_names)
    panels = [(problem.sim.tracked_state, tracked_label(cfg))] + [
        (i, state_labels[i]) for i in problem.sim.offaxis_states
    ]
    if is_uuv:
        panels = [(3, "θ [rad]"), (0, "u [m/s]"), (2, "q [rad/s]"), (1, "w [m/s]")]
    figs: dict[str, str] = {}
    figs["step_responses"] = _plots.plot_time_series(
        t_step,
        {n: np.asarray(step.x[i]) for i, n in enumerate(names)},
        fig / "fig4_step_responses.png",
        panels,
        f"Responses of the {len(names)} reduced candidates to a {r_amp:g}"
        + (" rad reference step (cf. paper Figure 4)" if is_uuv else " reference step"),
        reference=np.full(len(t_step), r_amp),
    ).name

    ks = int(np.flatnonzero(red == result.selected)[0])
    K_sel = jax.tree_util.tree_map(lambda a: a[ks], syn.K2dof)
    validation: dict[str, Any] = {
        "proof": _proof(
            problem,
            result.selected_x,
            jax.tree_util.tree_map(lambda a: np.asarray(a[ks]), syn.Gs),
            jax.tree_util.tree_map(lambda a: np.asarray(a[ks]), syn.Kinf),
        )
    }
    if is_uuv:
        # square pitch command 10°, 0.05 Hz (Figures 6-7)
        t_sq = np.arange(0, 60.0 + VALIDATION_DT / 2, VALIDATION_DT)
        r_sq = square_pitch(jnp.asarray(t_sq), amplitude_deg=10.0, frequency_hz=0.05)
        sq = jax.tree_util.tree_map(
            np.asarray, _sim_batch(problem, jax.tree_util.tree_map(lambda a: a[None], K_sel), r_sq)
        )
        figs["square_tracking"] = _plots.plot_time_series(
            t_sq,
            {sel_name: sq.x[0]},
            fig / "fig6_square_tracking.png",
            panels,
            f"{sel_name}: 10°, 0.05 Hz square pitch command, nominal plant (cf. Figure 6)",
            reference=np.asarray(r_sq[:, 0]),
        ).name
        figs["thrusters"] = _plots.plot_time_series(
            t_sq,
            {sel_name: sq.u[0]},
            fig / "fig7_thrusters.png",
            [(0, "δT1 [N]"), (1, "δT2 [N]"), (2, "δT3 [N]")],
            f"{sel_name}: thruster commands for the square command (cf. Figure 7)",
        ).name
        # wave disturbance of eq. 37 (Figures 8-9)
        vw = wave_disturbance(jax.random.PRNGKey(cfg.mode.seed), jnp.asarray(t_sq))
        Bd = current_input_matrix(problem.data.plant.A)
        dist = jax.tree_util.tree_map(
            np.asarray,
            _sim_batch(
                problem, jax.tree_util.tree_map(lambda a: a[None], K_sel), r_sq, d=vw, Bd=Bd
            ),
        )
        figs["wave"] = _plots.plot_signal(
            t_sq,
            np.asarray(vw[:, 0]),
            fig / "fig8_wave_disturbance.png",
            "V_w [m/s]",
            "Wave disturbance of eq. 37 (white noise σ² = 0.7 (ft/s)² + 3.3 ft/s at 0.628 rad/s)",
        ).name
        figs["disturbed"] = _plots.plot_time_series(
            t_sq,
            {"without disturbance": sq.x[0], "with wave disturbance": dist.x[0]},
            fig / "fig9_disturbance_response.png",
            panels,
            f"{sel_name}: square command with and without the wave disturbance (cf. Figure 9)",
            reference=np.asarray(r_sq[:, 0]),
        ).name
        mse = float(np.mean((dist.x[0][:, 3] - sq.x[0][:, 3]) ** 2))
        validation["pitch_mse_disturbance"] = mse
        validation["pitch_mse_tracking"] = float(
            np.mean((sq.x[0][:, 3] - np.asarray(r_sq[:, 0])) ** 2)
        )

    # Monte Carlo over the ±percent parametric set (Figure 11)
    if problem.parametric is not None:
        Ai, Bi = problem.parametric.sample(64, seed=cfg.uncertainty.seed + 1)
        P = problem.data.plant
        plants = SS(
            jnp.asarray(Ai),
            jnp.asarray(Bi),
            jnp.broadcast_to(P.C, (64, *P.C.shape)),
            jnp.broadcast_to(P.D, (64, *P.D.shape)),
        )
        mc = jax.tree_util.tree_map(
            np.asarray, _sim_batch(problem, K_sel, r_step, plants=plants, dt=dt_step)
        )
        curves = {f"_{k}": mc.x[k] for k in range(64)}
        curves[f"{sel_name} nominal"] = np.asarray(step.x[ks])
        figs["monte_carlo"] = _plots.plot_time_series(
            t_step,
            curves,
            fig / "fig11_monte_carlo.png",
            panels,
            f"{sel_name}: step responses of 64 plants with ±{cfg.uncertainty.percent:g} % "
            "parametric variation (cf. Figure 11)",
            reference=np.full(len(t_step), r_amp),
        ).name
        stable = mc.status == 0
        validation["monte_carlo"] = {
            "n": 64,
            "stable": int(stable.sum()),
            "theta_final_min": float(mc.x[:, -1, problem.sim.tracked_state].min()),
            "theta_final_max": float(mc.x[:, -1, problem.sim.tracked_state].max()),
        }

    # μ analysis of the selected design (Figure 10, Table V)
    robust_res, mu_skipped = None, None  # mu_skipped: why there is none (the report says it)
    if not robust:
        mu_skipped = "--no-mu"
    elif not is_uuv:
        mu_skipped = "μ analysis runs on the UUV design's parametric model only"
    elif problem.parametric is None:
        mu_skipped = "no parametric uncertainty"
    else:
        robust_res = _robust_stability(problem, result.selected_x, fig, sel_name)
        figs["mu"] = robust_res.pop("figure")

    # HV history (per run) and the front
    front_hv = normalized_hv(front.F, result.hv_ref)
    figs["hv"] = _plots.plot_hv_history(
        np.asarray(result.state.hv), fig / "hv_history.png", front_hv=front_hv
    ).name
    marks = (
        {
            n: paper[i] and np.array([paper[i]["objectives"][k] for k in OBJECTIVE_NAMES])
            for i, n in enumerate(uuv.CANDIDATE_NAMES)
        }
        if paper
        else None
    )
    highlight = {n: front.F[i] for n, i in zip(names, red, strict=True)}
    labels = objective_labels(cfg, problem)
    figs["front"] = _plots.plot_front(
        front.F, fig / "pareto_front.png", marks, highlight, labels=labels
    ).name
    figs["parallel"] = _plots.plot_parallel(
        front.F, fig / "pareto_parallel.png", highlight, labels=labels
    ).name

    A = result.state.mode.archive
    runs = []
    for r in range(cfg.mode.runs):
        v = np.asarray(A.valid[r])
        runs.append(
            {
                "seed_key": [cfg.mode.seed, r],
                "archive_x": np.asarray(A.x[r])[v].tolist(),
                "archive_F": np.asarray(A.F[r])[v].tolist(),
                "archive_G": np.asarray(A.G[r])[v].tolist(),
                "hv_history": np.asarray(result.state.hv[r]).tolist(),
                "feasible_history": np.asarray(result.state.feasible[r]).tolist(),
            }
        )
    # a figure an earlier run wrote into this folder and this one did not (fig10_mu.png after
    # a --no-mu rerun: a review found it beside the new results) goes
    for old in fig.glob("*.png"):
        if old.name not in figs.values():
            old.unlink()
    results = {
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "settings": cfg.to_dict(),
        "versions": _versions(),
        "seeds": {"mode": cfg.mode.seed, "uncertainty": cfg.uncertainty.seed},
        "timings": result.timings,
        "compilation_cache": {**cache_info().to_dict(), "stored_stages": stored_counts()},
        "xla_fast_compile": fast_compile_info(),
        "nugap_grid": _nugap_grid(problem),
        "objective_names": list(OBJECTIVE_NAMES),
        "objective_labels": list(labels),
        "hv_reference": result.hv_ref.tolist(),
        "runs": runs,
        "front": {
            "theta": result.front_x.tolist(),
            "F": front.F.tolist(),
            "gamma_min": front.gamma_min.tolist(),
            "nugap_max": front.nugap.tolist(),
            "margin": front.margin.tolist(),
            "hv": front_hv,
        },
        # [selection] limits: the front rows removed before the reduction, and why
        "limits": {
            "limits": dict(cfg.selection.limits),
            "removed": [
                {"row": int(i), "limit": name, "objectives": front.F[i].tolist()}
                for i, name in result.limited
            ],
            "all_removed": len(result.limited) == len(front.F) and len(front.F) > 0,
        },
        # [mode] targets: searched inside the budget (pipeline/_targets.py); whether the front
        # weakly dominates each is judged on the front itself
        "targets": [
            {**t, "weakly_dominated_by_front": weakly_dominated(front.F, np.asarray(t["values"]))}
            for t in result.targets
        ],
        "reduced": [
            _candidate(front, int(i), result.front_x[i], n) for n, i in zip(names, red, strict=True)
        ],
        "selected": {
            "name": sel_name,
            "rule": cfg.selection.rule,
            "priorities": list(cfg.selection.priorities),
            **_candidate(front, result.selected, result.selected_x),
        },
        "paper_candidates": paper,
        "validation": validation,
        "robstab": robust_res,
        "mu_skipped": mu_skipped,
        "figures": {k: f"figures/{v}" for k, v in figs.items()},
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(results, indent=1, default=float))
    (out / "report.md").write_text(_markdown(results, cfg.name))
    return results


def shaped_plants(problem: Problem, theta) -> tuple[SS, list[SS]]:
    """Host: ``W2 P W1`` and ``W2 P_i W1`` for the problem's nominal and perturbed plants
    (numpy state space; the systems of the ν-gap stage)."""
    W1, W2 = (jax.tree_util.tree_map(np.asarray, W) for W in problem.weights(jnp.asarray(theta)))
    P = jax.tree_util.tree_map(np.asarray, problem.data.plant)

    def shaped(A, B) -> SS:
        return jax.tree_util.tree_map(np.asarray, series(series(W1, SS(A, B, P.C, P.D)), W2))

    pert = zip(np.asarray(problem.data.pert_A), np.asarray(problem.data.pert_B), strict=True)
    return shaped(P.A, P.B), [shaped(a, b) for a, b in pert]


def _proof(problem: Problem, theta, Gs: SS, Kinf: SS) -> dict[str, Any]:
    """The selected design's ν-gap verdict proved with no frequency grid (robust._nugapproof):
    ``max_i δν(Ps, W2 P_i W1)`` bracketed for the problem's perturbed plants and ``b(Ps, K∞)``
    bounded below (positive feedback, as the synthesis), each over ``0 ≤ ω ≤ ∞``."""
    nominal, plants = shaped_plants(problem, theta)
    if not plants:
        return {}
    try:
        nug = nugap_certify(nominal, plants)
        mar = ncfmargin_certify(Gs, Kinf, sign=+1)
    except (ValueError, np.linalg.LinAlgError) as err:  # e.g. a Riccati equation with no
        # stabilizing solution: the report says the proof was not made, and why
        return {"error": f"{type(err).__name__}: {err}"}
    return {
        "method": "Hamiltonian level sets, 0 <= w <= inf, no grid (robust/_nugapproof.py)",
        "n_plants": len(plants),
        "nugap_attained": nug.value,
        "nugap_bound": nug.bound,
        "nugap_proven": bool(nug.proven),
        "nugap_plant": nug.plant,
        "nugap_omega": nug.omega,
        "winding_failures": int(np.sum(~nug.winding_ok)),
        "margin_lower": mar.lower,
        "margin_attained": mar.upper,
        "margin_omega": mar.omega,
        "robust_proven": bool(nug.proven and mar.proven and nug.bound < mar.lower),
    }


def _proof_line(pr: dict | None, sel: dict) -> str:
    """The report's sentence on :func:`_proof` (results written before 2026-12-23 have none)."""
    if not pr:
        return ""
    if "error" in pr:
        return f"Proof without a frequency grid: not made ({pr['error']})."
    head = (
        f"Proof without a frequency grid (Hamiltonian level sets over 0 ≤ ω ≤ ∞, "
        f"jaxmode/robust/_nugapproof.py): max δν ≤ {pr['nugap_bound']:.6f} over the "
        f"{pr['n_plants']} plants (attained {pr['nugap_attained']:.6f}"
        + (
            f" at ω = {pr['nugap_omega']:.4g} rad/s, plant {pr['nugap_plant']}"
            if np.isfinite(pr["nugap_omega"])
            else ""
        )
        + f"; the ν-gap stage's grid gave {sel['nugap_max']:.6f}) and b(Ps, K∞) ≥ "
        f"{pr['margin_lower']:.6f} (attained {pr['margin_attained']:.6f}; the margin stage gave "
        f"{sel['margin']:.6f})"
    )
    if pr["robust_proven"]:
        return (
            head + f": robust stability is proven for each of the {pr['n_plants']} sampled plants "
            "(whether the whole uncertainty box between them is stable is μ analysis's question)."
        )
    why = (
        "a bracket did not close"
        if not (pr["nugap_proven"] and pr["margin_lower"] > 0)
        else "max δν is not below b"
    )
    return head + f": robust stability is NOT proven ({why})."


def _robust_stability(problem: Problem, theta, fig_dir: Path, name: str) -> dict:
    """robstab of the uncertain closed loop (the problem's own parametric set, as a USS) with
    the design's final controller."""
    import matplotlib.pyplot as plt

    from ..robust._robstab import plot_mu, robstab

    syn = problem.synthesize(np.asarray(theta)[None])
    Ks = jax.tree_util.tree_map(lambda a: np.asarray(a[0]), syn.Ks).to_control()
    P = problem.data.plant
    unc = problem.parametric.uncertain(np.asarray(P.C), np.asarray(P.D))
    cl = unc.feedback(Ks)
    # quick settings: 64 box directions, 80 D,G iterations (the defaults take minutes on 2 cores)
    res = robstab(cl, n_directions=64, n_iter=80, polish_iter=1000)
    fig, ax = plt.subplots(figsize=(7, 4))
    plot_mu(res, ax=ax, title=f"{name}: μ bounds of robust stability (cf. Figure 10)")
    path = fig_dir / "fig10_mu.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    d = {
        "lower": float(res.lower),
        "upper": float(res.upper),
        "critical_frequency": float(res.critical_frequency),
        "peak_frequency": float(res.peak_frequency),
        "destabilizing": {k: float(v) for k, v in res.destabilizing.items()},
        "destabilizing_normalized": {k: float(v) for k, v in res.destabilizing_normalized.items()},
        "nominally_stable": bool(res.nominally_stable),
        "report": res.report,
        "paper_table_v": {"lower": 49.754, "upper": 689.109},
    }
    d["figure"] = path.name
    return d


def _nugap_grid(problem) -> dict:
    """The ν-gap stage's frequency grid, as the report states it."""
    d = problem.data
    n_pert = int(d.Pi_jw.shape[0])
    if d.zoom is None:
        return {"kind": "dense", "points": int(d.omega.shape[0]), "n_plants": n_pert}
    w = np.asarray(d.zoom.omega_f)
    return {
        "kind": "zoom",
        "points": int(w.size),
        "coarse_points": int(d.zoom.omega_c.shape[0]),
        "stride": d.zoom.stride,
        "range_rad_s": [float(w[0]), float(w[-1])],
        "n_plants": n_pert,
    }


def _nugap_line(g: dict | None) -> str:
    """One sentence on the ν-gap grid (results written before 2026-12-20 have none)."""
    if not g:
        return "ν-gap grid: not recorded (a results file of an earlier version)."
    if g["kind"] == "dense":
        return (
            f"ν-gap: {g['n_plants']} perturbed plants on a grid of {g['points']} frequencies, "
            "every point evaluated, and at 1e-9 and 1e12 rad/s (the limits at 0 and ∞)."
        )
    lo, hi = g["range_rad_s"]
    return (
        f"ν-gap: {g['n_plants']} perturbed plants on {g['points']} frequencies ({lo:g} to "
        f"{hi:g} rad/s): one in {g['stride']} for all plants, every one around the peaks and "
        "in the fastest phase steps (jaxmode/robust/_nugapzoom.py): equal to the dense grid "
        "to 6.4e-15 on 2 000 UUV candidates tested (2.0e-11 on another 2 000), measured on the "
        "UUV, not proven (the grid-free proof under the verdict checks the selected design). "
        "Until 2026-12-20 the "
        "grid had 256 points, up to 2.2e-4 below this one where δν < 0.5 "
        "(`python -m benchmarks.nugap_zoom`)."
    )


def _cache_line(c: dict | None) -> str:
    """One sentence on the persistent compilation cache of this run."""
    if not c or not c["enabled"]:
        why = c["reason"] if c else "not enabled"
        return f"Compilation cache: off ({why}); every program was compiled in this run."
    st = c.get("stored_stages") or {}
    stages = (
        f"population stages {st.get('loaded', 0)} loaded without tracing, "
        f"{st.get('written', 0)} traced and stored"
        if c.get("store_stages")
        else "population stages not stored"
    )
    return (
        f"Compilation cache: on (`{c['path']}`): {c['hits']} compiled programs loaded from "
        f"disk, {c['misses']} compiled in this run and stored; {stages}."
    )


def _xla_line(x: dict | None) -> str:
    """One sentence on XLA's CPU emitters in this run (jaxmode/pipeline/_xlaflags.py)."""
    if not x:
        return "XLA CPU emitters: not recorded."
    which = "the elemental IR emitters, faster to compile" if x["on"] else "XLA's defaults"
    return f"XLA CPU emitters: {which} ({x['reason']})."


def _fmt(v: float, nd: int = 4) -> str:
    if v is None or not np.isfinite(v):
        return "∞" if v is not None and v > 0 else "–"
    if abs(v) >= 1e4 or (abs(v) < 1e-3 and v != 0):
        return f"{v:.3e}"
    return f"{v:.{nd}f}"


def tracked_label(cfg) -> str:
    """The tracked variable's name: its state's, or the output's where the output is the
    state times a gain other than 1 (the problem measures the state in the output's units,
    :meth:`Problem.from_config`)."""
    track = cfg.simulation.track
    i, c = tracked_state(cfg.plant, track)
    return cfg.plant.state_names[i] if c == 1.0 else cfg.plant.output_names[track]


def objective_labels(cfg, problem) -> tuple[str, ...]:
    """Names of the five objectives (eq. 34) for tables and figures: the paper's for the UUV,
    and for any other plant the ones its own state and input names give (a pendulum's report
    should not speak of pitch and thrusters): the tracked state's settling time, overshoot
    and steady-state error, the other states' settling time, and the peak of its inputs
    (``max |u1|``; ``max |u|`` for more than three inputs).

    Examples
    --------
    >>> from jaxmode.pipeline._config import default_config
    >>> cfg = default_config()
    >>> objective_labels(cfg, None)[4]
    'max |δT| [N]'
    """
    if cfg.name == "uuv":
        return _plots.OBJECTIVE_LABELS
    names = list(cfg.plant.state_names)
    y = tracked_label(cfg)
    others = ",".join(names[i] for i in problem.sim.offaxis_states) or "–"
    inputs = cfg.plant.input_names
    u = ",".join(inputs) if len(inputs) <= 3 else "u"
    return (
        f"t_s({y}) [s]",
        f"overshoot({y}) [%]",
        f"|e_ss({y})|",
        f"max t_s({others}) [s]",
        f"max |{u}|",
    )


def md_cell(text: str) -> str:
    """``text`` as one markdown table cell: a bare ``|`` would end the cell and a line break
    the table."""
    return " ".join(text.replace("|", "\\|").split())


def _table_header(name: str, labels) -> str:
    """The objectives-and-robustness table's header: the paper's Table IV columns for the UUV,
    ``labels`` (:func:`objective_labels`) for any other plant."""
    if name == "uuv":
        labels = ["t_s(θ) [s]", "OS(θ) [%]", "e_ss(θ) [rad]", "max t_s(u,w,q) [s]", "max δT [N]"]
    else:
        labels = [md_cell(lab) for lab in labels]
    return "| | " + " | ".join(labels) + " | γ_min | max δν | b(Ps,K∞) | feasible |"


def _theta_text(res: dict, name: str, n_par: int) -> str:
    """What θ1…θn are (a review: never said): the paper's eq. 35 for the UUV (``name``), the
    lead/lag structure of ``[weights]`` for a plant of a configuration file."""
    if name == "uuv" and n_par == 12:
        return (
            "θ are the weights of eq. 35: W1 = diag[θ1 (s+θ2)/(s+θ3), θ4 (s+θ5)/(s+θ6), "
            "θ7 (s+θ8)/(s (s+θ9))], W2 = diag[θ10, θ11, θ12]."
        )
    plant = res.get("settings", {}).get("plant", {})
    m, p = np.shape(plant.get("B", [[]]))[1], np.shape(plant.get("C", [[]]))[0]
    if n_par == 3 * m + p:
        return (
            f"θ holds W1's diagonal, three parameters k (s+z)/(s+p) per input ({m}; s (s+p) in "
            f"the denominator where `weights.integrators` is true), then W2's {p} diagonal gains."
        )
    return ""


def _rule_text(sel: dict) -> str:
    """The selection rule in words (jaxmode/moo/_select.py)."""
    if sel["rule"] == "knee":
        return (
            "knee: the reduced candidate nearest the ideal point, each objective scaled to "
            "[0, 1] over the reduced candidates"
        )
    w = ", ".join(f"{v:g}" for v in sel.get("priorities", ()))
    return f"priorities ({w}): the least priority-weighted sum of the scaled objectives"


def _beyond_paper(res: dict) -> str:
    """For the UUV: the objectives in which the selected design is worse than every feasible
    paper candidate (a review: the knee pick needed 6.1e4 N of thrust where the paper's
    feasible designs need at most 3 982 N, and the report said nothing). Empty otherwise."""
    paper = [c for c in res.get("paper_candidates") or [] if c and c.get("feasible")]
    if not paper:
        return ""
    sel, labels = res["selected"]["objectives"], res["objective_labels"]
    parts, keys = [], []
    for key, lab in zip(res["objective_names"], labels, strict=True):
        worst = max(paper, key=lambda c: c["objectives"][key])
        if sel[key] > worst["objectives"][key]:
            keys.append(key)
            parts.append(
                f"{lab} {sel[key]:.4g} against at most {worst['objectives'][key]:.4g} "
                f"({worst['name']})"
            )
    if not parts:
        return ""
    hint = (
        " `[selection] limits` (for example `max_du`) removes such designs before the "
        "selection; the paper states no thruster limit."
        if "max_du" in keys
        else ""
    )
    return f"It is worse than every feasible paper candidate in: {'; '.join(parts)}.{hint}"


def limits_spec(limits: dict[str, float]) -> str:
    """``[selection] limits`` as the reports write them: ``ts_theta ≤ 10, overshoot ≤ 30``."""
    return ", ".join(f"{k} ≤ {v:g}" for k, v in limits.items())


def _limits_text(lim: dict, obj, n_front: int) -> list[str]:
    """report.md's paragraph on the ``[selection] limits``: how many front members each limit
    removed and the range of the values that broke it (a front of every evaluated design may
    lose hundreds; ``results.json["limits"]`` lists each with its row of the front).

    Examples
    --------
    >>> lim = {"limits": {"overshoot": 30.0}, "removed": [
    ...     {"row": 2, "limit": "overshoot", "objectives": [1.0, 38.3, 0.0, 2.0, 9.0]},
    ...     {"row": 5, "limit": "overshoot", "objectives": [1.0, 52.7, 0.0, 2.0, 9.0]}]}
    >>> line = _limits_text(lim, ["ts_theta", "overshoot", "ess", "ts_offaxis", "max_du"], 9)[0]
    >>> line.split(": ")[1]
    '2 by overshoot (38.3 to 52.7); results.json (limits) lists each with its row of the front.'
    """
    if not lim.get("limits"):
        return []
    spec = limits_spec(lim["limits"])
    rm = lim["removed"]
    if lim.get("all_removed"):
        return [f"Objective limits ({spec}) remove every front member: they were ignored.", ""]
    if not rm:
        return [f"Objective limits ({spec}) removed no front member.", ""]
    parts = []
    for k in lim["limits"]:
        vals = [r["objectives"][obj.index(k)] for r in rm if r["limit"] == k]
        if vals:
            lo, hi = min(vals), max(vals)
            span = f"{lo:.4g}" if lo == hi else f"{lo:.4g} to {hi:.4g}"
            parts.append(f"{len(vals)} by {k} ({span})")
    return [
        f"Objective limits ({spec}) removed {len(rm)} of {n_front} front members before the "
        f"reduction: {', '.join(parts)}; results.json (limits) lists each with its row of the "
        "front.",
        "",
    ]


def _markdown(res: dict, name: str) -> str:
    obj = res["objective_names"]
    head = _table_header(name, res["objective_labels"])
    sep = "|---" * 10 + "|"

    def row(c):
        o = c["objectives"]
        return (
            f"| {c.get('name', '')} | "
            + " | ".join(_fmt(o[k]) for k in obj)
            + f" | {_fmt(c['gamma_min'])} | {_fmt(c['nugap_max'])} | {_fmt(c['margin'])} | "
            + ("yes" if c["feasible"] else f"no ({c['reason']})")
            + " |"
        )

    L = [f"# jaxmode design report — {name}", ""]
    s = res["settings"]["mode"]
    L += [
        f"Created {res['created']} with jaxmode {res['versions']['jaxmode']} "
        f"(jax {res['versions']['jax']}, {res['versions']['backend']}).",
        "",
        f"MODE ({s.get('engine', 'spmode')} engine): {s['runs']} run"
        f"{'' if s['runs'] == 1 else 's'} × {s['generations']} generations × population "
        f"{s['pop_size']} ({s['runs'] * (s['generations'] + 1) * s['pop_size']} evaluations, "
        "the initial population included), "
        + (f"CR {s['CR']}, F {s['F']}, " if s.get("engine", "spmode") == "spmode" else "")
        + f"α {s['alpha']}, archive {s['archive_size']}, "
        f"reduced to {s['reduce_to']}; seed {s['seed']}. The search took "
        f"{res['timings']['total_s']:.1f} s, setup included (the validation and this report "
        "after it are not counted; first generation incl. compile "
        f"{res['timings']['first_generation_s']:.1f} s).",
        "",
        _cache_line(res.get("compilation_cache")),
        _xla_line(res.get("xla_fast_compile")),
        "",
        _nugap_line(res.get("nugap_grid")),
        "",
        f"Merged front: {len(res['front']['F'])} non-dominated feasible designs, normalized "
        f"hypervolume {res['front']['hv']:.4f} (reference point {res['hv_reference']}).",
        "",
    ]
    F = np.asarray(res["front"]["F"], float).reshape(-1, len(res["hv_reference"]))
    beyond = int(np.sum(np.any(F >= np.asarray(res["hv_reference"]), axis=1)))
    if beyond:  # they add nothing to the HV: a reference point set too tight shows here
        L += [
            f"{beyond} of them {'lies' if beyond == 1 else 'lie'} beyond the reference point "
            f"in some objective and {'adds' if beyond == 1 else 'add'} nothing to the "
            "hypervolume (`[selection] hv_reference` sets the point).",
            "",
        ]
    for t in res.get("targets") or []:
        when = (
            f"first reached in generation {t['reached_generation']}, "
            f"{t['reached_seconds']:.1f} s after the design started"
            if t["reached_generation"] is not None
            else "not reached"
        )
        L += [
            f"Target {t['target']} (searched inside the budget with {t['trials']} of its "
            f"trials): {when}; best achievement value {t['achievement']:+.4f} (a value ≤ 0 is at "
            "least as good in every objective); the front "
            + ("weakly dominates it." if t["weakly_dominated_by_front"] else "does not."),
            "",
        ]
    L += _limits_text(res.get("limits") or {}, obj, len(res["front"]["F"]))
    sel = res["selected"]
    n_pl = (res.get("nugap_grid") or {}).get("n_plants")
    sampled = f"each of the {n_pl} sampled perturbed plants" if n_pl else "every sampled plant"
    verdict = (
        f"robustly stable for {sampled} by the ν-gap test: max δν "
        f"{sel['nugap_max']:.3f} < b(Ps, K∞) {sel['margin']:.3f}"
        if sel["nugap_max"] < sel["margin"]
        else "NOT guaranteed robust by the ν-gap test "
        f"(max δν {sel['nugap_max']:.3f} ≥ b {sel['margin']:.3f})"
    )
    L += [
        "## Verdict",
        "",
        f"Selected design **{sel['name']}** (rule: {_rule_text(sel)}). It is {verdict}.",
    ]
    beyond = _beyond_paper(res)
    if beyond:
        L += ["", beyond]
    proof = _proof_line(res["validation"].get("proof"), sel)
    if proof:
        L += ["", proof]
    rs = res.get("robstab")
    if rs:
        L += ["", f"μ analysis (robstab): {rs.get('report', '')}"]
        tv = rs.get("paper_table_v")
        if tv:
            L += [
                "",
                f"The paper's Table V, for its own selected design and uncertainty model: "
                f"stability margin between {tv['lower']:g} and {tv['upper']:g} (it tolerates "
                f"{100 * tv['lower']:.1f} % of its modeled uncertainty); here, for "
                f"{sel['name']} and the ±{res['settings']['uncertainty']['percent']:g} % set "
                f"above: between {rs['lower']:.4g} and {rs['upper']:.4g}.",
            ]
    elif res.get("mu_skipped"):
        L += ["", f"μ analysis: not run ({res['mu_skipped']})."]
    mc = res["validation"].get("monte_carlo")
    if mc:
        L += [
            "",
            f"Monte Carlo: {mc['stable']} of {mc['n']} sampled ±"
            f"{res['settings']['uncertainty']['percent']:g} % plants give a stable loop.",
        ]
    if "pitch_mse_disturbance" in res["validation"]:
        v = res["validation"]
        mse = v["pitch_mse_disturbance"]
        L += [
            "",
            f"Pitch mean-square deviation caused by the wave disturbance: {mse:.3e} rad² (RMS "
            f"{np.degrees(np.sqrt(mse)):.3g}°; the square command's own tracking error has a "
            f"mean square of {v.get('pitch_mse_tracking', float('nan')):.3e} rad²). The paper "
            "reports 0.280 with no unit, a size neither figure has in rad² or deg², and puts "
            'V_w "in forward velocity" without its matrix in the model. Here it is a current '
            "on u (the hydrodynamic terms see u − V_w), so θ sees only what the loop leaves of "
            "a disturbance in the u channel.",
        ]
    n_par = len(sel["theta"])
    form = "Table III form: " if name == "uuv" else ""
    L += ["", f"## Reduced candidates ({form}decision parameters θ1…θ{n_par})", ""]
    theta_text = _theta_text(res, name, n_par)
    L += [theta_text, ""] if theta_text else []
    L += ["| | " + " | ".join(f"θ{i + 1}" for i in range(n_par)) + " |", "|---" * (n_par + 1) + "|"]
    for c in res["reduced"]:
        L += [f"| {c['name']} | " + " | ".join(f"{v:.2f}" for v in c["theta"]) + " |"]
    L += ["", "## Objectives and robustness (Table IV form)", "", head, sep]
    L += [row(c) for c in res["reduced"]]
    if res.get("paper_candidates"):
        L += ["", "### The paper's candidates K1–K5 through the same evaluator", "", head, sep]
        L += [row(c) for c in res["paper_candidates"]]
        L += [
            "",
            "Weakly dominated by our front: "
            + ", ".join(
                f"{c['name']} {'yes' if c['weakly_dominated_by_front'] else 'no'}"
                for c in res["paper_candidates"]
            )
            + f" ({sum(c['weakly_dominated_by_front'] for c in res['paper_candidates'])} of 5,"
            " objective by objective).",
            "",
            "Constraint-dominated (Deb's rule, used by the MODE archive: a feasible design beats "
            "an infeasible one): "
            + ", ".join(
                f"{c['name']} {'yes' if c['constraint_dominated_by_front'] else 'no'}"
                for c in res["paper_candidates"]
            )
            + f" ({sum(c['constraint_dominated_by_front'] for c in res['paper_candidates'])}"
            " of 5). A paper candidate that violates max ν-gap < b(Ps, K∞) under our plant set "
            "is counted here.",
        ]
        aimed = {t["target"] for t in res.get("targets") or []}
        missed = [
            c["name"]
            for c in res["paper_candidates"]
            if c["feasible"] and not c["weakly_dominated_by_front"] and c["name"] not in aimed
        ]
        if missed:
            # the hypervolume hardly sees the corner such a design sits in (K2: overshoot
            # 8.7e-5 %, e_ss 2.9e-4), so a search for HV alone does not go there; a target
            # spends part of the same budget on it (README "Beating K2 inside the budget")
            flags = " ".join(f"--target {n}" for n in missed)
            L += [
                "",
                f"Not weakly dominated although feasible: {', '.join(missed)}. "
                f"`jaxmode design {flags}` gives part of the same budget to a search toward "
                f"{'it' if len(missed) == 1 else 'them'} (`[mode] targets`).",
            ]
        L += [
            "",
            "### The paper's own Table IV (as printed; headers garbled)",
            "",
            "| | t_s(θ) | OS(θ) | col 3 | col 4 | max δ | RRNC (= γ_min) | RRVG |",
            "|---" * 8 + "|",
        ]
        for c in res["paper_candidates"]:
            t = c["paper_table_iv"]
            L += [
                f"| {c['name']} | {t['ts_theta']} | {t['os_theta']} | {t['col3']} | "
                f"{t['col4']} | {t['max_delta']} | {t['RRNC']} | {t['RRVG']} |"
            ]
        L += [
            "",
            "RRNC is reproduced exactly by γ_min. The time-domain columns are not "
            "reproducible from the paper's data, and RRVG matches the ν-gap of the UNshaped "
            'plants, not the shaped-plant constraint used here (README, "Definitions and '
            'modelling choices").',
        ]
    L += ["", "## Figures", ""]
    for k, v in res["figures"].items():
        L += [f"### {k.replace('_', ' ')}", "", f"![{k}]({v})", ""]
    return "\n".join(L) + "\n"
