"""The ``jaxmode`` command line (typer): ``jaxmode design``, ``refine`` and ``info``."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import typer

app = typer.Typer(
    help="jaxmode: H∞ loop shaping tuned by multiobjective differential evolution.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@app.callback()
def _root() -> None:
    """jaxmode: H∞ loop shaping tuned by multiobjective differential evolution."""


def _fail(msg: str) -> None:
    typer.secho(f"error: {msg}", fg=typer.colors.RED, err=True)
    raise typer.Exit(2)


def _at_least(flag: str, value: int | None, lo: int, note: str = "") -> None:
    """``flag``'s value, if given, is ≥ ``lo`` (checked before anything runs; typer's own
    ``min=`` words its message by version and leaves the value out)."""
    if value is not None and value < lo:
        _fail(f"{flag} must be ≥ {lo}{note}, got {value}")


_CACHE_HELP = (
    "Keep compiled programs on disk (JAX's persistent compilation cache, in "
    "$JAXMODE_CACHE_DIR, else $XDG_CACHE_HOME/jaxmode, else ~/.cache/jaxmode), so that a "
    "second run does not compile again. $JAXMODE_NO_CACHE=1 turns it off too."
)


def _setup_cache(enabled: bool) -> None:
    """Turn the persistent compilation cache on unless --no-cache or $JAXMODE_NO_CACHE, and
    XLA's faster-compiling CPU emitters unless $JAXMODE_XLA_DEFAULTS (before anything is
    computed: jaxmode/pipeline/_xlaflags.py)."""
    from .pipeline._cache import disabled_by_env, enable_cache
    from .pipeline._xlaflags import enable_fast_compile

    enable_fast_compile()

    if not enabled or disabled_by_env():
        return
    try:
        # every program, however quick to compile: a second `jaxmode design --generations 1
        # --no-mu` then compiles nothing (at JAX's 0.5 s threshold it still compiled 77 small
        # programs, 2.3 s); the folder stays small (about 2.4 MB for the UUV design). The
        # population stages are stored as serialized programs too: a second run skips tracing
        # them (first generation 8.3 s -> 4.8 s median)
        enable_cache(min_compile_seconds=0.0, store_stages=True)
    except ValueError as exc:  # an unusable folder costs speed, not the run
        typer.secho(f"warning: compilation cache off: {exc}", fg=typer.colors.YELLOW, err=True)


@app.command()
def design(
    config: Path | None = typer.Option(
        None, "--config", "-c", help="TOML design file (default: the paper's UUV case)."
    ),
    # a str, not a Path: typer turns "" into Path("."), and `--out ""` (an unset shell
    # variable) then wrote the results into the current folder
    out: str | None = typer.Option(
        None, "--out", "-o", help="Results folder (default: results/<name>/)."
    ),
    engine: str | None = typer.Option(
        None,
        help="Search engine: 'default' (DE self-adapting F, CR and strategy; SPEA2+SDE survival) "
        "or 'spmode' (the paper's algorithm: rand/1/bin, CR 0.5, F 0.5, spherical pruning).",
    ),
    runs: int | None = typer.Option(
        None, help="Independent MODE runs (default engine: 1; spmode and the paper: 6)."
    ),
    generations: int | None = typer.Option(
        None, help="Generations per run (default engine: 65; spmode and the paper: 10)."
    ),
    pop_size: int | None = typer.Option(None, "--pop", help="Population size (paper: 80)."),
    seed: int | None = typer.Option(None, help="Random seed of the MODE runs."),
    rule: str | None = typer.Option(
        None, help="Selection rule for the final candidate: 'knee' or 'priorities'."
    ),
    priorities: str | None = typer.Option(
        None,
        help="Comma-separated weights of the 5 objectives (ts_theta, overshoot, ess, "
        "ts_offaxis, max_du) for --rule priorities, e.g. '1,1,0.5,0.5,2'.",
    ),
    resume: bool = typer.Option(
        False, help="Continue an interrupted run from the checkpoint in the results folder."
    ),
    no_mu: bool = typer.Option(False, "--no-mu", help="Skip the μ (robstab) validation."),
    quiet: bool = typer.Option(False, help="No progress bar."),
    devices: int | None = typer.Option(
        None,
        help="Split the population over this many devices (0: all, also across hosts "
        "under jax.distributed). Default: one device.",
    ),
    target: list[str] | None = typer.Option(
        None,
        "--target",
        help="A design to beat, searched inside the budget (repeatable): a paper candidate "
        "K1..K5 (UUV) or 5 comma-separated objective values. Each generation gives "
        "--target-trials of its trials to an evolution strategy; the targets not yet reached "
        "share them in turn.",
    ),
    target_trials: int | None = typer.Option(
        None,
        help="With --target: trials of each generation given to the targets, shared in turn "
        "(default 8).",
    ),
    cache: bool = typer.Option(True, "--cache/--no-cache", help=_CACHE_HELP),
) -> None:
    """Run the MODE-based H∞ loop-shaping design and write its report.

    With no options: the paper's UUV pitch-control case at the paper's budget of 5 280
    evaluations, one run of population 80 over 65 generations (with --engine spmode the
    paper's own 6 runs × 10 generations × 80, CR 0.5, α 50, 50 kept), 5 designs after the
    reduction. The results folder receives results.json, report.md, figures/*.png and
    checkpoint.npz (saved after every generation; --resume continues from it).
    """
    from .pipeline._config import (
        MODE_MINIMUMS,
        ConfigError,
        default_config,
        load_config,
        with_overrides,
    )

    # the flags' ranges, before anything is loaded or printed (the config's upper bounds
    # follow, through with_overrides)
    flags = {"--runs": ("runs", runs), "--generations": ("generations", generations),
             "--pop": ("pop_size", pop_size), "--seed": ("seed", seed),
             "--target-trials": ("target_trials", target_trials)}  # fmt: skip
    for flag, (key, value) in flags.items():
        _at_least(flag, value, MODE_MINIMUMS[key], f" (mode.{key})")
    _at_least("--devices", devices, 0, " (0: all devices)")
    _setup_cache(cache)
    try:
        cfg = load_config(config) if config is not None else default_config()
        mode_over = {
            k: v
            for k, v in {
                "engine": engine,
                "runs": runs,
                "generations": generations,
                "pop_size": pop_size,
                "seed": seed,
            }.items()
            if v is not None
        }
        sel_over: dict = {}
        if rule is not None:
            sel_over["rule"] = rule
        if priorities is not None:
            try:
                sel_over["priorities"] = [float(v) for v in priorities.split(",")]
            except ValueError:
                _fail(f"--priorities: expected comma-separated numbers, got {priorities!r}")
            if sel_over.get("rule", cfg.selection.rule) != "priorities":
                _fail("--priorities needs --rule priorities (the knee rule takes no weights)")
        if target:
            mode_over["targets"] = [_target_entry(t) for t in target]
        if target_trials is not None:
            if not (target or cfg.mode.targets):
                _fail("--target-trials needs --target (or [mode] targets in the config)")
            mode_over["target_trials"] = target_trials
        if mode_over or sel_over:
            cfg = with_overrides(cfg, mode=mode_over, selection=sel_over)
    except (ConfigError, FileNotFoundError) as exc:
        _fail(str(exc))

    if devices:
        import jax

        have = len(jax.devices())
        if devices > have:
            _fail(f"--devices must be ≤ {have} (the devices available), got {devices}")

    from .pipeline._design import design as run_design
    from .pipeline._report import validate_and_report

    if out is not None and not out.strip():
        _fail("--out is empty: pass a folder for the results (default: results/<name>/)")
    out_dir = Path(out) if out is not None else Path("results") / cfg.name
    if out_dir.exists() and not out_dir.is_dir():
        _fail(f"--out {out_dir} is a file, not a folder (pass a folder for the results)")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        _fail(f"--out {out_dir}: cannot create the results folder ({exc.strerror or exc})")
    if not os.access(out_dir, os.W_OK | os.X_OK):
        _fail(f"--out {out_dir}: the results folder is not writable")
    # what the run writes there, checked before it runs rather than after
    for name, want_dir in (("checkpoint.npz", False), ("results.json", False),
                           ("report.md", False), ("figures", True)):  # fmt: skip
        entry = out_dir / name
        if entry.exists() and entry.is_dir() != want_dir:
            kind, need = ("a folder", "a file") if entry.is_dir() else ("a file", "a folder")
            _fail(
                f"--out {out_dir}: {name} is {kind}, the results need {need} there (remove "
                "it or pass another --out)"
            )
    ckpt = out_dir / "checkpoint.npz"
    if ckpt.exists() and not resume:
        ckpt.unlink()
    elif resume and not ckpt.exists():
        typer.echo(f"--resume: no checkpoint in {out_dir}, starting afresh", err=True)
    typer.echo(
        f"jaxmode design '{cfg.name}': {cfg.mode.runs} run{'' if cfg.mode.runs == 1 else 's'}"
        f" × {cfg.mode.generations} generations × {cfg.mode.pop_size} → {out_dir}/"
    )
    bar = None
    if not quiet:
        from tqdm import tqdm

        bar = tqdm(total=cfg.mode.generations + 1, desc="generations", unit="gen", file=sys.stderr)

    def progress(info: dict) -> None:
        if bar is not None:
            g = info.get("generation")
            if g is not None and bar.n == 0 and g > 0:  # a resume: say so, start the bar there
                bar.write(f"resumed from the checkpoint: generations 0-{g - 1} done before")
            # generation g done (0: the initial population) of generations + 1
            bar.update(1 if g is None else g + 1 - bar.n)
            # the archive's HV (the front of every evaluated design, larger, is scored at
            # the end); the front's size shows how it grows
            post = {"archive_hv": f"{info['hv']:.4f}", "feasible": f"{info['feasible']:.0%}"}
            if info.get("front"):
                post["front"] = info["front"]
            else:
                post["archive"] = info["archive"]
            bar.set_postfix(post)

    try:
        result = run_design(cfg, checkpoint=ckpt, resume=resume, progress=progress, devices=devices)
        if bar is not None and bar.n == 0 and resume:  # the checkpoint held the finished run
            bar.write("resumed from the checkpoint: every generation was done before")
            bar.update(bar.total)
    except (ValueError, RuntimeError) as exc:
        _fail(str(exc))
    finally:
        if bar is not None:
            bar.close()
    what = "simulations, Monte Carlo" if no_mu else "simulations, Monte Carlo, μ"
    typer.echo(f"validating the selected design ({what}) ...")
    res = validate_and_report(result, out_dir, robust=not no_mu)
    sel = res["selected"]
    typer.echo(
        f"selected {sel['name']}: γ_min {sel['gamma_min']:.3f}, max ν-gap "
        f"{sel['nugap_max']:.3f} < margin {sel['margin']:.3f}"
    )
    if res.get("paper_candidates"):
        n = sum(c["weakly_dominated_by_front"] for c in res["paper_candidates"])
        typer.echo(f"the merged front weakly dominates {n} of the paper's 5 candidates")
    for t in res.get("targets") or []:
        if t["reached_generation"] is None:
            got = "not reached"
        else:
            when = f"generation {t['reached_generation']}, {t['reached_seconds']:.1f} s"
            got = (
                f"weakly dominated by the front (reached in {when})"
                if t["weakly_dominated_by_front"]
                else f"reached in {when}, but not kept in the front (spMODE's archive)"
            )
        typer.echo(f"target {t['target']}: {got}")
    typer.echo(f"report: {out_dir / 'report.md'}")


def _target_entry(text: str):
    """One ``design --target``: a candidate name as given, or a list of numbers."""
    text = text.strip()
    if "," not in text:
        return text
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        _fail(f"--target: expected K1..K5 or comma-separated numbers, got {text!r}")


def _parse_target(text: str, cfg, problem) -> tuple[np.ndarray, str]:
    """``--target``: objective values, or a paper candidate's objectives for the UUV."""
    from .plants import uuv

    name = text.strip()
    if name.upper() in uuv.CANDIDATE_NAMES:
        if cfg.name != "uuv":
            _fail(f"--target {name}: paper candidates are defined for the UUV design only")
        theta = uuv.paper_candidates()[uuv.CANDIDATE_NAMES.index(name.upper())]
        # the paper's design, wherever this design's [weights] bounds put its box
        F = np.asarray(problem.evaluate(theta[None], check_bounds=False).F)[0]
        if not np.all(np.isfinite(F)):
            _fail(f"--target {name}: its objectives are not finite for this design's settings")
        return F, f"{name.upper()} {np.array2string(F, precision=4)}"
    try:
        F = np.array([float(v) for v in name.split(",")])
    except ValueError:
        _fail(f"--target: expected {problem.n_obj} comma-separated numbers or K1..K5, got {text!r}")
    if F.shape != (problem.n_obj,) or not np.all(np.isfinite(F)):
        _fail(f"--target: expected {problem.n_obj} finite numbers, got {text!r}")
    return F, np.array2string(F, precision=4)


@app.command()
def refine(
    # a str, not a Path: typer turns "" (an unset shell variable) into Path("."), the
    # current folder, which then read or wrote another design's files
    results_dir: str = typer.Argument(
        ..., help="A design's results folder (it must hold the results.json of `jaxmode design`)."
    ),
    starts: int = typer.Option(
        8, help="Front members to start from, picked spread out over the front (0: all)."
    ),
    steps: int = typer.Option(12, help="Adam steps per trajectory (0: none, with --target)."),
    lr: float = typer.Option(0.05, "--lr", help="Adam step size in log θ (0.05 ≈ 5 % a step)."),
    scalarization: str = typer.Option(
        "chebyshev",
        help="'chebyshev' (smoothed Tchebycheff anchored at the start: tends to dominate it) "
        "or 'sum' (weighted sum of log objectives).",
    ),
    weightings: str | None = typer.Option(
        None,
        help="Scalarization weights, ';'-separated rows of 5 comma-separated numbers, e.g. "
        "'1,1,1,1,1;3,1,1,1,1'. Default: equal weights and each objective emphasized (6 rows). "
        "Every start runs with every row.",
    ),
    target: str | None = typer.Option(
        None,
        help="Aim at an aspiration point instead of polishing the spread-out front: 5 "
        "comma-separated objective values (the tracked output's t_s, overshoot %, e_ss, the "
        "other states' max t_s, the input peak; the UUV's θ and |δT|), or, "
        "for the UUV, a paper candidate K1..K5. The starts are then the front members nearest "
        "to it, the Chebyshev scalarization is anchored at it, and the output says whether "
        "an iterate weakly dominates it.",
    ),
    search_rounds: int | None = typer.Option(
        None,
        help="With --target: rounds of a derivative-free search on the true objectives after "
        "the gradient steps (--starts × --search-offspring evaluations a round; default 60). "
        "--steps 0 skips the gradient steps.",
    ),
    search_offspring: int = typer.Option(
        10, help="With --target: offspring of each start per search round (λ)."
    ),
    best_only: bool = typer.Option(
        False,
        "--best-only",
        help="Re-evaluate only each trajectory's best iterate (by the surrogate) instead of "
        "every iterate: fewer true evaluations, fewer candidates for the front.",
    ),
    quiet: bool = typer.Option(False, help="No progress output."),
    cache: bool = typer.Option(True, "--cache/--no-cache", help=_CACHE_HELP),
) -> None:
    """Polish a design's Pareto front by gradient descent (optax Adam) on smooth surrogates.

    Reads RESULTS_DIR/results.json (front θ and the design settings), starts trajectories from
    --starts front members × the weightings, differentiates smooth surrogates of the five
    objectives and two constraints in forward mode through the synthesis and the simulation,
    re-evaluates the TRUE objectives of the iterates and merges the feasible, non-dominated
    ones into the front. Writes refine.json, refine.md and refine.png (front before/after)
    into RESULTS_DIR and prints the hypervolume before/after and the extra cost.
    """
    import json

    from .pipeline._config import ConfigError, config_from_dict

    if not results_dir.strip():
        _fail("RESULTS_DIR is empty: pass a design's results folder (e.g. results/uuv)")
    # the flags, before anything is read or printed (refine's own checks name its Python
    # parameters, and ran after the header)
    _at_least("--starts", starts, 0, " (0 starts from every front member)")
    _at_least("--steps", steps, 0, " (0: none, with --target)")
    _at_least("--search-rounds", search_rounds, 0)
    _at_least("--search-offspring", search_offspring, 1)
    if not (np.isfinite(lr) and lr > 0):
        _fail(f"--lr: the step size must be a finite number > 0, got {lr}")
    if scalarization not in ("chebyshev", "sum"):
        _fail(f"--scalarization must be 'chebyshev' or 'sum', got {scalarization!r}")
    if target is not None and scalarization != "chebyshev":
        _fail("--target needs --scalarization chebyshev")
    if search_rounds is None:
        search_rounds = 60 if target is not None else 0
    elif search_rounds > 0 and target is None:
        _fail("--search-rounds needs --target (the search approaches it)")
    if steps == 0 and search_rounds == 0:
        _fail(
            "--steps 0 leaves nothing to do: give --steps ≥ 1, or --target (whose search "
            "rounds then run alone)"
        )
    results_dir = Path(results_dir)
    _setup_cache(cache)
    path = results_dir / "results.json"
    if not results_dir.is_dir():
        _fail(f"{results_dir} is not a folder (pass a design's results folder)")
    if not path.is_file():
        _fail(f"{path} does not exist (run `jaxmode design --out {results_dir}` first)")
    for name in ("refine.json", "refine.md", "refine.png"):  # written at the end
        if (results_dir / name).is_dir():
            _fail(f"{results_dir / name} is a folder, refine writes a file there (remove it)")
    try:
        raw = json.loads(path.read_text())
        if isinstance(raw, dict) and not isinstance(raw.get("settings", {}), dict):
            _fail(f"{path}: 'settings' must be the design's settings table")
        cfg = config_from_dict(raw["settings"])
        theta = np.asarray(raw["front"]["theta"], dtype=float)
    except json.JSONDecodeError as exc:
        _fail(f"{path} is not valid JSON ({exc.msg}, line {exc.lineno})")
    except (ConfigError, ValueError) as exc:
        _fail(f"{path}: {exc}")
    except (KeyError, TypeError, AttributeError) as exc:
        _fail(f"{path} lacks the design keys settings / front.theta ({exc})")
    W = None
    if weightings is not None:
        try:
            W = np.array([[float(v) for v in row.split(",")] for row in weightings.split(";")])
        except ValueError:
            _fail(f"--weightings: expected rows of comma-separated numbers, got {weightings!r}")
        if not np.all(np.isfinite(W)):
            _fail(f"--weightings: every weight must be a finite number, got {weightings!r}")
        if W.ndim == 2 and np.any(W.sum(axis=1) <= 0):
            _fail(f"--weightings: each row needs a positive sum, got {weightings!r}")

    from .pipeline._problem import Problem
    from .pipeline._refine import gain_text, write_refine_report
    from .pipeline._refine import refine as run_refine
    from .pipeline._report import objective_labels

    problem = Problem.from_config(cfg)
    if theta.ndim != 2 or theta.shape[1] != problem.n_params or len(theta) == 0:
        _fail(f"{path}: front.theta must be [n >= 1, {problem.n_params}], got shape {theta.shape}")
    bad = np.flatnonzero(~np.all(np.isfinite(theta), axis=1))
    if bad.size:
        _fail(f"{path}: front.theta row {bad[0]} holds non-finite values (null, NaN or inf)")
    lo, hi = (np.asarray(b, float) for b in problem.bounds)
    # a log search's θ = exp(z) − s can sit a rounding step beyond its bound
    tol = 1e-9 * (hi - lo)
    outside = np.flatnonzero(np.any((theta < lo - tol) | (theta > hi + tol), axis=1))
    if outside.size:
        _fail(
            f"{path}: front.theta row {outside[0]} lies outside the design's weights.lower / "
            f"upper ({outside.size} of {len(theta)} rows)"
        )
    # the design's evaluation program (in the compilation cache) serves every evaluation here
    problem.reuse_chunk_of(cfg.mode.runs * cfg.mode.pop_size)
    target_F, target_name = None, None
    if target is not None:
        target_F, target_name = _parse_target(target, cfg, problem)

    def progress(info: dict) -> None:
        if quiet:
            return
        if info.get("phase") == "search":
            typer.echo(
                f"  search round {info['step']:3d}/{info['steps']}  best achievement value "
                f"{info['best']:+.5f} ("
                + ("target reached" if info["best"] <= 0 else "not reached: it must be ≤ 0")
                + f")  ({info['seconds']:.1f} s)",
                err=True,
            )
        else:
            typer.echo(
                f"  step {info['step']:3d}/{info['steps']}  mean best scalarization "
                f"{info['best']:+.4f}  ({info['seconds']:.1f} s)",
                err=True,
            )

    typer.echo(
        f"jaxmode refine {results_dir}: {len(theta)} front points, "
        f"{len(theta) if starts == 0 else min(starts, len(theta))} starts, {steps} steps"
    )
    try:
        res = run_refine(
            problem,
            theta,
            n_starts=None if starts == 0 else starts,
            weightings=W,
            steps=steps,
            learning_rate=lr,
            scalarization=scalarization,
            target=target_F,
            search_rounds=search_rounds,
            search_offspring=search_offspring,
            keep_path=not best_only,
            progress=progress,
        )
    except ValueError as exc:
        _fail(str(exc))
    write_refine_report(
        res, results_dir, settings=raw["settings"], labels=objective_labels(cfg, problem)
    )
    typer.echo(
        f"hypervolume {res.hv_before:.6f} -> {res.hv_after:.6f} "
        f"({gain_text(res)}), reference "
        f"{[float(v) for v in res.hv_ref]}"
    )
    typer.echo(
        f"extra cost {res.seconds:.1f} s"
        + (
            f" ({res.compile_seconds:.1f} s of it the first surrogate-Jacobian call, compile "
            "included), "
            if res.surrogate_evaluations
            else ", "
        )
        + f"{res.surrogate_evaluations} surrogate value+Jacobian and {res.true_evaluations} true "
        "evaluations"
    )
    typer.echo(
        f"{res.n_entered} refined points entered the front ({len(res.front_x)} points), "
        f"dominating {res.n_dominated_originals} of the {len(res.original_x)} original points"
    )
    if target_F is not None:
        from .pipeline._refine import target_outcome

        typer.echo(f"target {target_name}: {target_outcome(res)}")
    typer.echo(f"report: {results_dir / 'refine.md'}")


@app.command()
def info(
    cache: bool = typer.Option(True, "--cache/--no-cache", help=_CACHE_HELP),
) -> None:
    """Print the embedded UUV model and the γ_min of the paper's five candidates."""
    # the synthesis of the five candidates compiles for tens of seconds: a second call loads
    # it from the cache (a review: 76 s, then 44 s, without one)
    _setup_cache(cache)
    import jax

    import jaxmode as jm
    from jaxmode.plants import uuv

    P = uuv.nominal_plant()
    np.set_printoptions(precision=6, suppress=False, linewidth=110)
    typer.echo(f"UUV pitch model at {uuv.OPERATING_POINT}")
    typer.echo(f"states {uuv.STATE_NAMES}, inputs {uuv.INPUT_NAMES}, outputs {uuv.OUTPUT_NAMES}")
    typer.echo(f"A =\n{P.A}\nB =\n{P.B}\nC =\n{P.C}")
    typer.echo(f"open-loop poles: {np.linalg.eigvals(P.A)}")
    G = jm.as_ss(P)
    out = jax.vmap(jm.synthesize, in_axes=(None, None, 0))(
        G, jm.PaperWeights(), uuv.paper_candidates()
    )
    typer.echo("\nγ_min of the shaped plant W2·P·W1, paper Table IV RRNC beside it:")
    for k, name in enumerate(uuv.CANDIDATE_NAMES):
        typer.echo(
            f"  {name}: γ_min = {float(out.gamma_min[k]):.4f}   (paper "
            f"{uuv.TABLE_IV[name]['RRNC']:.4f})   margin b(Ps, K∞) = {float(out.margin[k]):.4f}"
        )


def main() -> None:  # pragma: no cover - console entry point
    app()
