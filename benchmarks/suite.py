"""Benchmark suite: jaxmode's default engine vs pymoo's and pymoode's optimizers at equal
evaluations, on pymoo's own problem implementations.

Every optimizer evaluates the same pymoo problem object (``problem.evaluate`` on numpy
arrays; jaxmode drives it through its ask/tell interface, so the evaluator is identical for
all). Each run gets ``pop · (n_gen + 1)`` evaluations: jaxmode's first tell evaluates the
initial population, pymoo's runs stop at the same ``n_eval``. The hypervolume (exact, moocore)
is that of the feasible non-dominated points of the final population (pymoo's ``res.F``;
jaxmode's ``state.F`` where ``state.v == 0``), at the reference point ``1.1 × nadir`` of the
problem's true front (table ``NADIR`` below). Points beyond the reference count 0.

Wall clock: jaxmode's compile time is measured by a warm-up run (two generations) and
reported apart; the timed runs then reuse the compiled ask/tell.

Peers (pymoo 0.6.1 defaults unless stated): NSGA-II, NSGA-III (Das–Dennis directions, the
finest lattice with at most ``pop`` directions), MOEA/D (same directions, population = their
count; unconstrained problems only, as pymoo's MOEA/D refuses constraints), SMS-EMOA (only
for <= 3 objectives: its exact hypervolume contributions are exponential in the objectives),
GDE3 (pymoode, DE/rand/1/bin, its defaults).

Usage::

    python -m benchmarks.suite [--problems zdt1,dtlz2_3,...] [--seeds 5] [--algos ...]
                               [--pop 100] [--gens N] [--json OUT]

``--list`` prints the problem names. Checks (issue 16): the default engine's median HV is
>= the best peer's median on >= 80 % of the problems and >= 0.95 x on every problem; no
seed below 0.5 x the best peer's median.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import jax
import numpy as np

import jaxmode as jm
from jaxmode.moo._mode import MODEConfig
from jaxmode.moo._survival import reference_directions

# problem name -> (pymoo name, kwargs, nadir of the true front, generations)
_PROBLEMS: dict[str, tuple[str, dict, object, int]] = {}


def _add(name, pname, kw, nadir, gens):
    _PROBLEMS[name] = (pname, kw, nadir, gens)


for _z in ("zdt1", "zdt2", "zdt3", "zdt4", "zdt6"):
    # ZDT3's front reaches f2 = -0.7733; its nadir is (0.852, 1); the reference then is 1.1
    _add(_z, _z, {}, (1.0, 1.0), 200)
for _m in (3, 5):
    for _k in range(1, 8):
        nad = {1: 0.5, 7: None}.get(_k, 1.0)
        if _k == 7:  # DTLZ7: f_i in [0, 0.8594] for i < m, f_m up to 2m (h = m at f_i = 0)
            nad = (0.8594,) * (_m - 1) + (2.0 * _m,)
        gens = 400 if _k in (1, 3) else 200
        _add(f"dtlz{_k}_{_m}", f"dtlz{_k}", {"n_obj": _m}, nad, gens)
for _k in range(1, 10):
    # WFG with M = 3, k = 4 position and l = 20 distance parameters; front scaled by 2i
    _add(f"wfg{_k}_3", f"wfg{_k}", {"n_var": 24, "n_obj": 3}, (2.0, 4.0, 6.0), 250)
_add("c1dtlz1_3", "c1dtlz1", {"n_obj": 3, "n_var": 7}, 0.5, 400)
_add("c2dtlz2_3", "c2dtlz2", {"n_obj": 3, "n_var": 12}, 1.0, 200)
_add("c3dtlz4_3", "c3dtlz4", {"n_obj": 3, "n_var": 12}, 2.0, 200)

ALGOS = ("jaxmode", "nsga2", "nsga3", "moead", "smsemoa", "gde3")


def make_problem(name):
    from pymoo.problems import get_problem

    pname, kw, nadir, gens = _PROBLEMS[name]
    prob = get_problem(pname, **kw)
    nad = np.broadcast_to(np.asarray(nadir, float), (prob.n_obj,))
    return prob, 1.1 * nad, gens


def _front_hv(F, ref, feasible=None):
    F = np.asarray(F, float)
    ok = np.all(np.isfinite(F), axis=1)
    if feasible is not None:
        ok &= feasible
    F = F[ok]
    if len(F) == 0:
        return 0.0
    return float(jm.hypervolume(F, ref))


def _np_eval(prob):
    """The pymoo problem as ``X -> (F, G)`` on numpy (G with shape [n, 0] if none)."""

    def ev(X):
        out = prob.evaluate(np.asarray(X), return_values_of=["F", "G"])
        F, G = out
        F = np.asarray(F, float)
        G = np.zeros((len(F), 0)) if G is None or np.size(G) == 0 else np.asarray(G, float)
        return F, G.reshape(len(F), -1)

    return ev


def run_jaxmode(prob, pop, n_gen, seed, cfg=None):
    """jaxmode's default engine through ask/tell on the pymoo evaluator."""
    ev = _np_eval(prob)
    n_con = ev(np.full((1, prob.n_var), 0.5) * (prob.xl + prob.xu))[1].shape[1]
    if cfg is None:
        cfg = MODEConfig.default(prob.n_var, prob.n_obj, n_con, pop_size=pop, archive_size=pop)
    bounds = (np.asarray(prob.xl, float), np.asarray(prob.xu, float))
    key = jax.random.key(seed)
    k_init, k_loop = jax.random.split(key)
    state = jm.mode_init(k_init, cfg, bounds)
    for g in range(n_gen + 1):
        x, state = jm.mode_ask(jax.random.fold_in(k_loop, g), state)
        F, G = ev(np.asarray(x))
        state = jm.mode_tell(x, F, G, state)
    jax.block_until_ready(state)
    return np.asarray(state.F), np.asarray(state.v) == 0.0


def run_pymoo(algo, prob, pop, n_gen, seed):
    from pymoo.optimize import minimize

    n_eval = pop * (n_gen + 1)
    m = prob.n_obj
    dirs = reference_directions(m, pop)
    if algo == "nsga2":
        from pymoo.algorithms.moo.nsga2 import NSGA2

        a = NSGA2(pop_size=pop)
    elif algo == "nsga3":
        from pymoo.algorithms.moo.nsga3 import NSGA3

        a = NSGA3(ref_dirs=dirs, pop_size=pop)
    elif algo == "moead":
        from pymoo.algorithms.moo.moead import MOEAD

        a = MOEAD(ref_dirs=dirs if m > 2 else reference_directions(2, pop))
    elif algo == "smsemoa":
        from pymoo.algorithms.moo.sms import SMSEMOA

        a = SMSEMOA(pop_size=pop)
    elif algo == "gde3":
        from pymoode.algorithms import GDE3

        a = GDE3(pop_size=pop)
    else:
        raise ValueError(f"unknown algorithm {algo!r}")
    res = minimize(prob, a, ("n_eval", n_eval), seed=seed, verbose=False)
    if res.F is None:  # nothing feasible
        return np.zeros((0, m)), np.zeros(0, bool)
    F = np.atleast_2d(res.F)
    cv = res.CV if res.CV is not None else np.zeros(len(F))
    return F, np.asarray(cv).reshape(-1) <= 0.0


def bench_problem(name, algos, seeds, pop, gens=None, log=print, sms_max_obj=3):
    prob, ref, g_default = make_problem(name)
    n_gen = gens or g_default
    row = dict(problem=name, n_var=prob.n_var, n_obj=prob.n_obj, pop=pop, n_gen=n_gen)
    row.update(evals=pop * (n_gen + 1), ref=ref.tolist(), algos={})
    for algo in algos:
        if algo == "smsemoa" and prob.n_obj > sms_max_obj:
            continue
        if algo == "moead" and prob.has_constraints():
            continue  # pymoo's MOEA/D does not support constraints (it asserts so)
        hvs, walls, compile_s = [], [], 0.0
        if algo == "jaxmode":
            t0 = time.perf_counter()
            run_jaxmode(prob, pop, 1, 0)
            t_warm = time.perf_counter() - t0
        for s in seeds:
            t0 = time.perf_counter()
            if algo == "jaxmode":
                F, feas = run_jaxmode(prob, pop, n_gen, s)
            else:
                F, feas = run_pymoo(algo, prob, pop, n_gen, s)
            walls.append(time.perf_counter() - t0)
            hvs.append(_front_hv(F, ref, feas))
        if algo == "jaxmode":
            # the warm-up = compile + 2 generations; a generation costs wall/(n_gen + 1)
            compile_s = max(t_warm - 2 * np.median(walls) / (n_gen + 1), 0.0)
        row["algos"][algo] = _algo_entry(name, algo, hvs, walls, compile_s, log)
    return row


# --- the UUV at the paper's budget ------------------------------------------------------------

#: Optimizers of the UUV row: jaxmode's default ``jaxmode design``, the paper's spMODE
#: (``--engine spmode``), and pymoo's / pymoode's on a numpy wrapper of the same evaluator.
#: MOEA/D is left out (pymoo's refuses constraints), SMS-EMOA too (exact 5-objective
#: contributions: minutes a generation).
UUV_ALGOS = ("jaxmode", "spmode", "nsga2", "nsga3", "gde3")
UUV_POP = 80
#: The paper's budget: 6 runs × (10 + 1) generations × 80 (the initial populations count).
UUV_EVALS = 6 * 11 * UUV_POP
#: Finite stand-in for a failed candidate's +inf objectives and constraints (pymoo's sorts
#: need finite numbers; such a candidate is infeasible anyway).
_BIG = 1e30


def _uuv_setup():
    from jaxmode.pipeline._design import hv_reference, search_space

    cfg = jm.default_config()
    problem = jm.Problem.from_config(cfg)
    # every batch in the design's chunks of 16 (pymoo's batches after duplicate elimination
    # can be any size; padded, they reuse the compiled program)
    problem.reuse_chunk_of(UUV_POP)
    return cfg, problem, search_space(cfg, problem), hv_reference(problem)


def _nondominated(F):
    from jaxmode.pipeline._design import _dominated_by

    return F[~_dominated_by(F, F)] if len(F) else F


def _dominance(front, K_F, K_feasible):
    """Names of the paper's candidates the front weakly dominates, and those it
    constraint-dominates: the report's rules (``paper_candidates`` of results.json)."""
    from jaxmode.pipeline._report import constraint_dominated, weakly_dominated

    names = jm.uuv.CANDIDATE_NAMES
    weak = [n for n, f in zip(names, K_F, strict=True) if weakly_dominated(front, f)]
    cons = [
        n
        for n, f, ok in zip(names, K_F, K_feasible, strict=True)
        if constraint_dominated(front, f, bool(ok))
    ]
    return weak, cons


def _algo_entry(name, algo, hvs, walls, compile_s, log, tail="", **extra):
    """One optimizer's cells of a row (median and worst HV, median wall, compile) and its
    log line."""
    log(
        f"{name:10s} {algo:8s} median HV {np.median(hvs):.5f} worst {np.min(hvs):.5f} "
        f"wall {np.median(walls):7.2f} s"
        + (f" (+compile {compile_s:.1f} s)" if compile_s else "")
        + tail
    )
    return dict(
        hv=hvs,
        median=float(np.median(hvs)),
        worst=float(np.min(hvs)),
        wall_s=float(np.median(walls)),
        compile_s=compile_s,
        **extra,
    )


def _uuv_pymoo(algo, problem, space, seed):
    """A pymoo optimizer on the UUV in the engine's coordinates (the same box and the same
    initial distribution, uniform in the user's box, as ``jaxmode design``); returns the
    feasible objective rows of the first :data:`UUV_EVALS` evaluations."""
    from pymoo.core.problem import Problem as PymooProblem
    from pymoo.optimize import minimize

    zl, zh = (np.asarray(b, float) for b in space.bounds())
    told = []

    class UUV(PymooProblem):
        def __init__(self):
            super().__init__(
                n_var=len(zl), n_obj=problem.n_obj, n_ieq_constr=problem.n_con, xl=zl, xu=zh
            )

        def _evaluate(self, X, out, *args, **kwargs):
            ev = problem.evaluate(np.asarray(space.to_user(np.asarray(X, float))))
            F, G = np.asarray(ev.F, float), np.asarray(ev.G, float)
            ok = np.all(G <= 0.0, axis=1) & np.all(np.isfinite(F), axis=1)
            told.append((F, ok))
            out["F"] = np.where(np.isfinite(F), F, _BIG)
            out["G"] = np.where(np.isfinite(G), G, _BIG)

    rng = np.random.default_rng(seed)
    X0 = np.asarray(space.initial(zl + rng.random((UUV_POP, len(zl))) * (zh - zl)))
    if algo == "nsga2":
        from pymoo.algorithms.moo.nsga2 import NSGA2

        a = NSGA2(pop_size=UUV_POP, sampling=X0)
    elif algo == "nsga3":
        from pymoo.algorithms.moo.nsga3 import NSGA3

        a = NSGA3(
            ref_dirs=reference_directions(problem.n_obj, UUV_POP), pop_size=UUV_POP, sampling=X0
        )
    elif algo == "gde3":
        from pymoode.algorithms import GDE3

        a = GDE3(pop_size=UUV_POP, sampling=X0)
    else:
        raise ValueError(f"unknown UUV algorithm {algo!r}")
    minimize(UUV(), a, ("n_eval", UUV_EVALS), seed=seed, verbose=False)
    F = np.concatenate([f for f, _ in told])[:UUV_EVALS]
    ok = np.concatenate([k for _, k in told])[:UUV_EVALS]
    return F[ok], len(ok)


def bench_uuv(algos, seeds, log=print):
    """The UUV row: normalized HV (``jaxmode design``'s measure, reference point
    :func:`~jaxmode.pipeline._design.hv_reference`) of the non-dominated set of every
    feasible design each optimizer evaluated within the paper's budget; spMODE's is its
    merged final archives, the front ``--engine spmode`` reports (the paper's)."""
    from jaxmode.pipeline._design import normalized_hv

    cfg, problem, space, ref = _uuv_setup()
    t0 = time.perf_counter()
    K = problem.evaluate(jm.uuv.paper_candidates())  # compiles (or loads) the evaluator
    eval_compile_s = time.perf_counter() - t0
    K_F = np.asarray(K.F)
    K_ok = np.all(np.asarray(K.G) <= 0, axis=1) & np.all(np.isfinite(K_F), axis=1)
    row = dict(problem="uuv", n_var=problem.n_params, n_obj=problem.n_obj, pop=UUV_POP)
    # the evaluator's compile (or cache load) and a first evaluation of the 5 candidates,
    # before any timed run: every optimizer's wall clock excludes it
    row.update(evals=UUV_EVALS, ref=ref.tolist(), evaluator_compile_s=eval_compile_s, algos={})
    for algo in algos:
        if algo not in UUV_ALGOS:
            raise ValueError(f"unknown UUV algorithm {algo!r} (known: {UUV_ALGOS})")
        hvs, walls, weak, cons, sizes = [], [], [], [], []
        compile_s = 0.0
        for s in seeds:
            t0 = time.perf_counter()
            if algo in ("jaxmode", "spmode"):
                over = {"seed": s} | ({"engine": "spmode"} if algo == "spmode" else {})
                c = jm.with_overrides(cfg, mode=over)
                m = c.mode
                assert m.runs * (m.generations + 1) * m.pop_size == UUV_EVALS
                res = jm.design(c, problem=problem)
                front = np.asarray(res.front.F)
                if s == seeds[0]:  # the engine's ask/tell compile: first generation − a later one
                    t = res.timings
                    later = (t["loop_s"] - t["first_generation_s"]) / m.generations
                    compile_s = max(t["first_generation_s"] - later, 0.0)
            else:
                F, n = _uuv_pymoo(algo, problem, space, s)
                assert n == UUV_EVALS, n
                front = _nondominated(F)
            walls.append(time.perf_counter() - t0)
            hvs.append(normalized_hv(front, ref))
            w, c_ = _dominance(front, K_F, K_ok)
            weak.append(w)
            cons.append(c_)
            sizes.append(len(front))
        row["algos"][algo] = _algo_entry(
            "uuv",
            algo,
            hvs,
            walls,
            compile_s,
            log,
            tail=f"  weakly dominates {weak}",
            front_size=sizes,
            weakly_dominates=weak,
            constraint_dominates=cons,
        )
    return row


def checks(rows, engine="jaxmode"):
    """The issue's three checks per problem, and the fraction of problems won."""
    out = []
    for r in rows:
        a = r["algos"]
        peers = {k: v for k, v in a.items() if k != engine}
        if engine not in a or not peers:
            continue
        best_name = max(peers, key=lambda k: peers[k]["median"])
        best = peers[best_name]["median"]
        me = a[engine]
        out.append(
            dict(
                problem=r["problem"],
                best_peer=best_name,
                best_peer_median=best,
                ratio=me["median"] / best if best > 0 else math.inf,
                wins=me["median"] >= best,
                within_95=me["median"] >= 0.95 * best,
                no_collapse=me["worst"] >= 0.5 * best,
            )
        )
    n = len(out)
    summary = dict(
        n_problems=n,
        win_fraction=sum(c["wins"] for c in out) / n if n else 0.0,
        all_within_95=all(c["within_95"] for c in out),
        no_collapse=all(c["no_collapse"] for c in out),
    )
    return out, summary


def markdown_table(rows, chk):
    by = {c["problem"]: c for c in chk}
    algos = [a for a in ALGOS + ("spmode",) if any(a in r["algos"] for r in rows)]
    head = "| problem | evals | " + " | ".join(algos) + " | ratio to best peer |"
    lines = [head, "|" + "---|" * (len(algos) + 3)]
    for r in rows:
        cells = []
        for a in algos:
            v = r["algos"].get(a)
            cells.append("—" if v is None else f"{v['median']:.4f} ({v['worst']:.4f})")
        c = by.get(r["problem"])
        ratio = "—" if c is None else f"{c['ratio']:.3f}"
        lines.append(f"| {r['problem']} | {r['evals']} | " + " | ".join(cells) + f" | {ratio} |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--problems", default="all", help="comma-separated names, or 'all'")
    ap.add_argument(
        "--algos",
        default=None,
        help=f"comma-separated (default: {','.join(ALGOS)}; on the UUV {','.join(UUV_ALGOS)})",
    )
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--pop", type=int, default=100)
    ap.add_argument("--gens", type=int, default=None, help="override every problem's budget")
    ap.add_argument("--json", default=None)
    ap.add_argument("--list", action="store_true")
    ap.add_argument(
        "--sms-max-obj",
        type=int,
        default=3,
        help="run SMS-EMOA only up to this many objectives (pymoo's 3-objective SMS-EMOA "
        "takes minutes per run: 142 s for 5 100 evaluations on this machine)",
    )
    args = ap.parse_args(argv)
    known = [*_PROBLEMS, "uuv"]
    if args.list:
        print("\n".join(known))
        return None
    names = known if args.problems == "all" else args.problems.split(",")
    unknown = [n for n in names if n not in known]
    if unknown:
        ap.error(f"unknown problem(s) {unknown}; --list shows them")
    given = None if args.algos is None else args.algos.split(",")
    rows = []
    for name in names:
        if name == "uuv":  # the paper's budget and population, whatever --pop / --gens say
            algos = list(UUV_ALGOS) if given is None else [a for a in given if a in UUV_ALGOS]
            rows.append(bench_uuv(algos, list(range(args.seeds))))
        else:
            rows.append(
                bench_problem(
                    name,
                    [a for a in (given or ALGOS) if a in ALGOS],
                    list(range(args.seeds)),
                    args.pop,
                    args.gens,
                    sms_max_obj=args.sms_max_obj,
                )
            )
        if args.json:  # written after every problem, so a cut run keeps what it measured
            chk, summary = checks(rows)
            out = dict(benchmark="suite", backend=jax.default_backend(), rows=rows)
            out.update(checks=chk, summary=summary)
            with open(args.json, "w") as fh:
                json.dump(out, fh, indent=2)
    chk, summary = checks(rows)
    print(markdown_table(rows, chk))
    print(json.dumps(summary))
    return rows, chk, summary


if __name__ == "__main__":
    main()
