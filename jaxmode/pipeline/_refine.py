"""Gradient refinement of Pareto candidates: optax Adam on smooth scalarizations, merged back.

MODE finds the front by sampling; near a good candidate a gradient step is far cheaper than a
generation. :func:`refine` starts from members of a front, descends scalarizations of the
smooth surrogates of :mod:`jaxmode.pipeline._surrogates` (forward-mode Jacobians through the
synthesis, the ZOH discretization and the simulation), batched over starting points ×
weightings at once, re-evaluates the TRUE objectives and constraints of the iterates with
:meth:`jaxmode.Problem.evaluate`, and merges them into the front. A refined point enters only
if it is feasible (``ok`` and ``G ≤ 0``), finite, and non-dominated by the merged set; the
merged front is therefore never worse than the original (its hypervolume cannot decrease).

Scalarizations (one per weight vector ``w`` on the simplex, ``r_k = log(S_k + δ_k)`` the log
surrogates, ``δ_k = 1e-3 ·`` the hypervolume reference point, so that objectives near zero
stay well conditioned):

* ``"chebyshev"`` (default): ``τ logsumexp_k(w_k n (r_k − r_k⁰)/τ)``, a smoothed augmented
  Tchebycheff scalarization (Miettinen, *Nonlinear Multiobjective Optimization*, 1999,
  §3.4) anchored at the start ``r⁰``: it lowers the worst weighted relative change, so the
  iterates tend to DOMINATE their start;
* ``"sum"``: ``Σ_k w_k r_k``, a weighted sum of log objectives, which trades objectives and
  may move along the front instead.

Both add ``μ Σ_j barrier(z_j)`` for the two constraints
(:func:`jaxmode.pipeline._surrogates.barrier`).

With a ``target`` (an aspiration point: a specification, or a design to beat) the Chebyshev
scalarization is anchored at the target instead of each start, the starts are the members
nearest to it, and ``search_rounds`` adds a derivative-free (1 + λ) evolution strategy on the
TRUE objectives' achievement value (:func:`refine`): the surrogates smooth small objective
values (an overshoot of 1e-4 %) that the true objectives resolve.
The iteration works on ``v = log θ`` (gains and corner frequencies are scale parameters;
Adam's steps are then relative changes) for coordinates whose lower bound is ≥ 0, linearly
scaled ``θ/(upper − lower)`` otherwise, and projects onto the bounds after each step (lower
bounds of 0 are raised to ``1e-3 ·`` upper, where a weight would vanish). An iterate whose
surrogates are not finite (synthesis failed, unstable loop) is sent back to the member's best
point and its step is halved.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from ..moo._archive import nondominated_mask, reduce_front
from ._design import hv_reference, normalized_hv
from ._problem import Problem
from ._report import limits_spec, md_cell
from ._surrogates import SurrogateSettings, barrier, chunked, make_value_and_jacobian
from ._targets import achievement

#: Largest batch of one jitted surrogate-Jacobian call (see make_value_and_jacobian).
JAC_CHUNK = 8


class RefineResult(NamedTuple):
    """Outcome of :func:`refine` (host numpy arrays; immutable).

    Attributes
    ----------
    front_x : np.ndarray  # [n_front, n_params] merged non-dominated front
    front_F : np.ndarray  # [n_front, n_obj] its TRUE objectives
    front_G : np.ndarray  # [n_front, n_con] its constraints (all ≤ 0)
    front_refined : np.ndarray  # [n_front] bool: the point comes from the refinement
    original_x, original_F, original_G : np.ndarray  # the front that was refined
    start_x : np.ndarray  # [n_starts, n_params] the starting points
    start_index : np.ndarray  # [n_members] row of start_x each member started from
    weights : np.ndarray  # [n_members, n_obj] scalarization weight of each member
    candidates_x, candidates_F, candidates_G : np.ndarray  # [n_cand, ...] every refined
        iterate that was re-evaluated (true objectives), feasible or not
    candidates_member : np.ndarray  # [n_cand] member that produced it
    candidates_feasible : np.ndarray  # [n_cand] bool: ok, finite and G ≤ 0
    entered : np.ndarray  # [n_cand] bool: the candidate is in the merged front
    dominates : np.ndarray  # [n_cand, n_original] bool: candidate dominates original point
    hv_before, hv_after : float  # normalized hypervolume (reference hv_ref)
    hv_ref : np.ndarray  # [n_obj] reference point, objective units (hv_reference(problem))
    seconds : float  # wall time of the refinement (compilation included)
    compile_seconds : float  # of which the first surrogate-Jacobian call
    surrogate_evaluations : int  # candidate-evaluations of value + Jacobian (12 tangents)
    true_evaluations : int  # candidates evaluated with problem.evaluate
    history : np.ndarray  # [steps + 1, n_members] scalarization value per step (inf: failed)
    target : np.ndarray or None  # [n_obj] the aspiration point aimed at (None: each start)
    target_reached_round : int or None  # first round of the search toward the target whose
        best point weakly dominates it (None: not reached, or no search)
    target_reached_seconds : float or None  # wall time from the start of refine until then
    """

    front_x: np.ndarray
    front_F: np.ndarray
    front_G: np.ndarray
    front_refined: np.ndarray
    original_x: np.ndarray
    original_F: np.ndarray
    original_G: np.ndarray
    start_x: np.ndarray
    start_index: np.ndarray
    weights: np.ndarray
    candidates_x: np.ndarray
    candidates_F: np.ndarray
    candidates_G: np.ndarray
    candidates_member: np.ndarray
    candidates_feasible: np.ndarray
    entered: np.ndarray
    dominates: np.ndarray
    hv_before: float
    hv_after: float
    hv_ref: np.ndarray
    seconds: float
    compile_seconds: float
    surrogate_evaluations: int
    true_evaluations: int
    history: np.ndarray
    target: np.ndarray | None = None
    target_reached_round: int | None = None
    target_reached_seconds: float | None = None

    @property
    def reached_target(self) -> np.ndarray:
        """``[n_cand]`` bool: a feasible refined iterate that weakly dominates ``target``
        (all False when no target was given)."""
        if self.target is None:
            return np.zeros(len(self.candidates_x), bool)
        return self.candidates_feasible & np.all(self.candidates_F <= self.target, axis=1)

    @property
    def n_entered(self) -> int:
        return int(self.entered.sum())

    @property
    def n_dominated_originals(self) -> int:
        """Original points dominated by at least one refined point of the merged front."""
        return int(self.dominates[self.entered].any(axis=0).sum())


def default_weightings(n_obj: int = 5) -> np.ndarray:
    """Equal weights, then each objective emphasized (0.6, the others sharing 0.4)."""
    W = [np.full(n_obj, 1.0 / n_obj)]
    for k in range(n_obj):
        w = np.full(n_obj, 0.4 / (n_obj - 1))
        w[k] = 0.6
        W.append(w)
    return np.array(W)


def feasible_mask(F: np.ndarray, G: np.ndarray, ok: np.ndarray | None = None) -> np.ndarray:
    """Rows that may be on a front: finite objectives and constraints, ``G ≤ 0``, ``ok``."""
    F, G = np.asarray(F, float), np.asarray(G, float)
    m = np.all(np.isfinite(F), axis=1) & np.all(np.isfinite(G), axis=1) & np.all(G <= 0, axis=1)
    return m if ok is None else m & np.asarray(ok, bool)


def _first_of_each_point(entered: np.ndarray, cF: np.ndarray, kept_F: np.ndarray) -> np.ndarray:
    """``entered`` less the candidates whose objective vector another entered candidate
    (earlier in order) or a kept original point already has: non-dominance lets copies of one
    point all survive, and a review found three copies counted as three that "entered" (two
    starts reaching one bound of the box give the same design). ``cF [n_cand, n_obj]``."""
    entered = np.array(entered, bool)
    seen = {tuple(f) for f in np.asarray(kept_F, float)}
    for i in np.flatnonzero(entered):
        key = tuple(np.asarray(cF[i], float))
        if key in seen:
            entered[i] = False
        else:
            seen.add(key)
    return entered


def _design_limits(settings: dict | None) -> dict[str, float]:
    """The design's ``[selection] limits`` from the settings of its results.json."""
    return dict((settings or {}).get("selection", {}).get("limits") or {})


def _limits_broken(F: np.ndarray, lim: dict[str, float]) -> list[list[str]]:
    """Per row of ``F``, the names of the limits ``lim`` (:func:`_design_limits`) it breaks."""
    from ._config import OBJECTIVE_NAMES

    cols = {k: OBJECTIVE_NAMES.index(k) for k in lim if k in OBJECTIVE_NAMES}
    return [[k for k, j in cols.items() if f[j] > lim[k]] for f in np.asarray(F, float)]


def _dominates(Fa: np.ndarray, Fb: np.ndarray) -> np.ndarray:
    """``[len(Fa), len(Fb)]``: row a dominates row b (minimization)."""
    le = np.all(Fa[:, None, :] <= Fb[None, :, :], axis=-1)
    lt = np.any(Fa[:, None, :] < Fb[None, :, :], axis=-1)
    return le & lt


def _transform(lower: np.ndarray, upper: np.ndarray):
    """Maps θ ↔ v (log for non-negative bounds, scaled linear otherwise) and v's box."""
    use_log = lower >= 0
    lo = np.where(use_log & (lower <= 0), 1e-3 * upper, lower)
    span = np.where(use_log, 1.0, upper - lower)

    def to_v(th):
        return np.where(use_log, np.log(np.maximum(th, lo)), th / span)

    def from_v(v):
        return np.where(use_log, np.exp(v), v * span)

    def dtheta_dv(th):
        return np.where(use_log, th, span)

    return to_v, from_v, dtheta_dv, to_v(lo), to_v(upper)


def _scalarize(
    S, z, dS, dz, w, r0, delta, kind: str, tau: float, mu: float
) -> tuple[np.ndarray, np.ndarray]:
    """Values ``[M]`` and gradients ``[M, n]`` of the scalarizations (numpy, per member)."""
    r = np.log(S + delta)  # [M, K]
    dr = dS / (S + delta)[..., None]  # [M, K, n]
    if kind == "sum":
        J = np.sum(w * r, axis=1)
        g = np.einsum("mk,mkn->mn", w, dr)
    else:
        K = w.shape[1]
        a = K * w * (r - r0) / tau
        amax = np.max(a, axis=1, keepdims=True)
        e = np.exp(a - amax)
        J = tau * (np.log(e.sum(axis=1)) + amax[:, 0])
        p = e / e.sum(axis=1, keepdims=True)  # softmax weights
        g = np.einsum("mk,mkn->mn", p * K * w, dr)
    zs = np.where(np.isfinite(z), z, -1e300)
    b = np.asarray(barrier(jnp.asarray(zs)))
    z0 = 1e-3
    db = np.where(zs >= z0, -1.0 / np.maximum(zs, z0), -1.0 / z0)
    J = J + mu * b.sum(axis=1)
    g = g + mu * np.einsum("mj,mjn->mn", db, dz)
    return J, g


def _achievement(F: np.ndarray, target: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """:func:`._targets.achievement` of the rows for one target (``[N]``): ≤ 0 where the row is
    at least as good as the target in every objective."""
    return achievement(F, np.asarray(target)[None], delta)[:, 0]


def _search_toward(
    problem,
    X,
    F,
    target,
    delta,
    to_v,
    from_v,
    v_lo,
    v_hi,
    *,
    n_parents,
    rounds,
    offspring,
    sigma,
    seed,
    progress,
    t_start,
):
    """(1 + λ) evolution strategies with the success rule, one per parent, on the achievement
    value of the TRUE objectives (infeasible: +inf); all offspring of a round are one batch.
    Returns every evaluated offspring (x, F, G, ok) and the first round (and its time) whose
    best point weakly dominates the target."""
    a = _achievement(F, target, delta)
    order = np.argsort(a, kind="stable")[: min(n_parents, len(a))]
    V, A = to_v(X[order]), a[order]
    n = len(V)
    # the rounds' batches (8 × 10) are cut like any population (chunks of 16, the design's
    # size); were a design's chunk larger than a round, padding each round into it would cost
    # up to three times as much (chunks of 240 for 80: 60 rounds ~180 s more, 2026-12-17)
    problem.reuse_chunk_of(n * offspring)
    sig = np.full(n, sigma)
    rng = np.random.default_rng(seed)
    out_x, out_F, out_G, out_ok = [], [], [], []
    reached_round = 0 if np.any(A <= 0) else None
    reached_s = (time.perf_counter() - t_start) if reached_round is not None else None
    for r in range(1, rounds + 1):
        t_r = time.perf_counter()
        Vc = V[:, None] + sig[:, None, None] * rng.standard_normal((n, offspring, V.shape[1]))
        Vc = np.clip(Vc, v_lo, v_hi).reshape(n * offspring, -1)
        Xc = from_v(Vc)
        ev = jax.tree_util.tree_map(np.asarray, problem.evaluate(Xc))
        feas = feasible_mask(ev.F, ev.G, ev.ok)
        ac = np.where(feas, _achievement(np.where(feas[:, None], ev.F, 1.0), target, delta), np.inf)
        ac = ac.reshape(n, offspring)
        k = np.argmin(ac, axis=1)
        a_best = ac[np.arange(n), k]
        win = a_best < A
        V[win] = Vc.reshape(n, offspring, -1)[np.arange(n), k][win]
        A[win] = a_best[win]
        sig = np.where(win, 1.5 * sig, 0.7 * sig)
        out_x.append(Xc)
        out_F.append(ev.F)
        out_G.append(ev.G)
        out_ok.append(ev.ok)
        if reached_round is None and np.any(A <= 0):
            reached_round, reached_s = r, time.perf_counter() - t_start
        if progress is not None:
            progress(
                {
                    "step": r,
                    "steps": rounds,
                    "phase": "search",
                    "best": float(np.min(A)),
                    "seconds": time.perf_counter() - t_r,
                }
            )
    return (
        np.concatenate(out_x),
        np.concatenate(out_F),
        np.concatenate(out_G),
        np.concatenate(out_ok),
        reached_round,
        reached_s,
    )


def refine(
    problem: Problem,
    theta0,
    *,
    F0=None,
    G0=None,
    n_starts: int | None = 8,
    starts=None,
    weightings=None,
    steps: int = 12,
    learning_rate: float = 0.05,
    scalarization: str = "chebyshev",
    target=None,
    search_rounds: int = 0,
    search_offspring: int = 10,
    search_sigma: float = 0.05,
    seed: int = 0,
    tau: float = 0.05,
    barrier_weight: float = 0.01,
    keep_path: bool = True,
    settings: SurrogateSettings | None = None,
    chunk: int = JAC_CHUNK,
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> RefineResult:
    """Refine members of a front by gradient descent on smooth scalarizations (optax Adam).

    Parameters
    ----------
    problem : Problem
    theta0 : array  # [n, n_params] the front to refine (e.g. ``DesignResult.front_x``)
    F0, G0 : array, optional  # [n, n_obj], [n, n_con] its true objectives and constraints;
        evaluated with ``problem.evaluate`` when omitted (counted in ``true_evaluations``)
    n_starts : int or None
        How many front members to start from, picked spread out over the front
        (:func:`jaxmode.reduce_front`); None: all of them.
    starts : array of int, optional
        Explicit rows of ``theta0`` to start from (overrides ``n_starts``).
    weightings : array, optional  # [n_w, n_obj] scalarization weights
        Default :func:`default_weightings` (equal, then each objective emphasized). Every
        start is run with every weighting: ``n_members = n_starts · n_w`` trajectories,
        batched.
    steps : int
        Adam steps per member (each costs one value + Jacobian evaluation per member); 0
        skips the gradient phase (then ``search_rounds`` must be > 0).
    learning_rate : float
        Adam step size in ``v = log θ``: 0.05 changes a parameter by about 5 % per step.
    scalarization : {"chebyshev", "sum"}
        See the module docstring.
    target : array, optional  # [n_obj]
        An aspiration point in objective units (a specification, or a design to beat). The
        Chebyshev scalarization is then anchored at ``log(target + δ)`` instead of each
        start, so it is negative exactly where every objective beats the target, and the
        default starts are the ``n_starts`` front members nearest to it (smallest
        achievement value ``max_k log((F_k + δ_k)/(target_k + δ_k))``, Wierzbicki 1980)
        instead of members spread over the front. :attr:`RefineResult.reached_target`
        marks the re-evaluated iterates that weakly dominate it. Chebyshev only.
    search_rounds : int
        With a target: rounds of a derivative-free search on the TRUE objectives after the
        gradient steps (0: none). Its parents are the ``n_starts`` points nearest to the target
        (achievement value) among the front and the refined iterates; each round every parent
        draws ``search_offspring`` log-normal perturbations ``v + σ N(0, I)`` (``v = log θ``,
        as the gradient phase), is replaced by its best feasible offspring if that is nearer
        to the target, and its ``σ`` grows by 1.5 on success and shrinks by 0.7 otherwise
        (Rechenberg's success rule, for a (1 + λ) evolution strategy; Beyer & Schwefel,
        *Natural Computing* 1, 2002). The surrogates cannot resolve an objective far below
        their smoothing (an overshoot of 1e-4 %), the true objectives can. Every evaluated
        offspring is a candidate for the front (``candidates_member`` −1).
    search_offspring : int
        λ, offspring per parent and round (``n_starts · λ`` true evaluations a round).
    search_sigma : float
        Initial step ``σ`` in ``v`` (0.05: about 5 % per parameter).
    seed : int
        Seed of the search's perturbations.
    tau : float
        Temperature of the smoothed Chebyshev maximum.
    barrier_weight : float
        ``μ`` of the constraint barriers.
    keep_path : bool
        Re-evaluate (true objectives) every feasible iterate of every member, not only each
        member's best by the surrogate: more candidates for the front at ``steps ·
        n_members`` extra true evaluations (about a quarter of the Jacobians' cost).
    settings : SurrogateSettings, optional
    chunk : int
        Candidates per jitted Jacobian call (the XLA CPU runtime of jaxlib 0.10.2 hangs on
        large batched LAPACK programs; 2 is safe here).
    progress : callable, optional
        Called after every step with a dict (step, steps, best, seconds).

    Returns
    -------
    RefineResult

    Raises
    ------
    ValueError
        If ``theta0`` is not ``[n, n_params]``, ``F0``/``G0``/``starts``/``weightings`` do not
        match it, no point of ``theta0`` is feasible, or an option is out of range.

    Examples
    --------
    >>> from jaxmode import Problem, refine, uuv                       # doctest: +SKIP
    >>> prob = Problem.from_config()                                   # doctest: +SKIP
    >>> res = refine(prob, uuv.paper_candidates()[1:], n_starts=2, steps=3)  # doctest: +SKIP
    >>> res.hv_after >= res.hv_before                                  # doctest: +SKIP
    True
    """
    t_start = time.perf_counter()
    n_par, n_obj, n_con = problem.n_params, problem.n_obj, problem.n_con
    X0 = np.asarray(theta0, float)
    if X0.ndim != 2 or X0.shape[1] != n_par or X0.shape[0] == 0:
        raise ValueError(f"theta0 must be [n >= 1, {n_par}], got shape {X0.shape}")
    if not np.all(np.isfinite(X0)):
        raise ValueError("theta0 holds non-finite values")
    if scalarization not in ("chebyshev", "sum"):
        raise ValueError(f"scalarization must be 'chebyshev' or 'sum', got {scalarization!r}")
    delta = 1e-3 * hv_reference(problem)
    if target is not None:
        target = np.asarray(target, float).reshape(-1)
        if target.shape != (n_obj,) or not np.all(np.isfinite(target)):
            raise ValueError(f"target must be {n_obj} finite objective values, got {target}")
        if np.any(target + delta <= 0):
            raise ValueError(f"target must be > -{delta.tolist()} (the log offsets δ)")
        if scalarization != "chebyshev":
            raise ValueError("a target needs scalarization='chebyshev'")
    if int(steps) != steps or steps < 0:
        raise ValueError(f"steps must be a non-negative integer, got {steps}")
    if int(search_rounds) != search_rounds or search_rounds < 0:
        raise ValueError(f"search_rounds must be a non-negative integer, got {search_rounds}")
    if search_rounds > 0 and target is None:
        raise ValueError(
            "search_rounds > 0 needs a target (the search minimizes the distance to it)"
        )
    if steps == 0 and search_rounds == 0:
        raise ValueError("nothing to do: steps = 0 and search_rounds = 0")
    if int(search_offspring) != search_offspring or search_offspring < 1 or not search_sigma > 0:
        raise ValueError("search_offspring must be a positive integer and search_sigma > 0")
    if not learning_rate > 0 or not tau > 0 or not barrier_weight >= 0:
        raise ValueError("learning_rate and tau must be > 0, barrier_weight >= 0")
    if int(chunk) != chunk or chunk < 1:
        raise ValueError(f"chunk must be a positive integer, got {chunk}")
    true_evals = 0
    if F0 is None or G0 is None:
        # theta0 as given: a point beyond the bounds is evaluated as it is (its start is
        # clipped into them below)
        ev0 = jax.tree_util.tree_map(np.asarray, problem.evaluate(X0, check_bounds=False))
        F0, G0, ok0 = ev0.F, ev0.G, ev0.ok
        true_evals += len(X0)
    else:
        F0, G0, ok0 = np.asarray(F0, float), np.asarray(G0, float), None
        if F0.shape != (len(X0), n_obj) or G0.shape != (len(X0), n_con):
            raise ValueError(
                f"F0 must be [{len(X0)}, {n_obj}] and G0 [{len(X0)}, {n_con}], got "
                f"{F0.shape} and {G0.shape}"
            )
    feas0 = feasible_mask(F0, G0, ok0)
    if not feas0.any():
        raise ValueError("no point of theta0 is feasible (finite, ok, G <= 0): nothing to refine")
    # the original front: its feasible, non-dominated points
    nd0 = np.asarray(
        nondominated_mask(jnp.asarray(np.where(feas0[:, None], F0, np.inf)), jnp.asarray(feas0))
    )
    keep0 = feas0 & nd0
    Xo, Fo, Go = X0[keep0], F0[keep0], G0[keep0]

    if starts is not None:
        starts = np.asarray(starts, int).reshape(-1)
        if starts.size == 0 or starts.min() < 0 or starts.max() >= len(X0):
            raise ValueError(f"starts must be rows of theta0 (0..{len(X0) - 1}), got {starts}")
        if not feas0[starts].all():
            raise ValueError("starts must be feasible rows of theta0")
        # rows of theta0 -> rows of the original front (a dominated start is refined too,
        # but only the front is reported as "original")
        start_x = X0[starts]
    else:
        k = len(Xo) if n_starts is None else min(int(n_starts), len(Xo))
        if k < 1:
            raise ValueError(f"n_starts must be >= 1, got {n_starts}")
        if k >= len(Xo):
            idx = np.arange(len(Xo))
        elif target is not None:  # the members nearest to the target (achievement value)
            idx = np.argsort(_achievement(Fo, target, delta), kind="stable")[:k]
        else:
            idx = np.asarray(reduce_front(Fo, k=k)[0])[:k]
        start_x = Xo[idx]
    W = default_weightings(n_obj) if weightings is None else np.asarray(weightings, float)
    if W.ndim != 2 or W.shape[1] != n_obj or np.any(W < 0) or np.any(W.sum(axis=1) <= 0):
        raise ValueError(f"weightings must be [n_w, {n_obj}] non-negative rows, got {W.shape}")
    W = W / W.sum(axis=1, keepdims=True)
    n_s, n_w = len(start_x), len(W)
    member_start = np.repeat(np.arange(n_s), n_w)
    Wm = np.tile(W, (n_s, 1))  # [M, K]
    M = n_s * n_w

    lower, upper = (np.asarray(b, float) for b in problem.bounds)
    to_v, from_v, dth_dv, v_lo, v_hi = _transform(lower, upper)
    v = np.clip(to_v(np.clip(start_x[member_start], lower, upper)), v_lo, v_hi)
    history = np.zeros((0, M))
    best_v, path_x, path_member = v.copy(), [], []
    surrogate_evals, compile_s = 0, 0.0
    if steps > 0:  # the gradient phase (steps = 0: the search toward a target only)
        vj = make_value_and_jacobian(problem, settings)

        opt = optax.adam(learning_rate)
        opt_state = opt.init(jnp.asarray(v))
        best_J = np.full(M, np.inf)
        scale = np.ones(M)
        r0 = None
        history = np.full((steps + 1, M), np.inf)
        for it in range(steps + 1):
            t_it = time.perf_counter()
            th = from_v(v)
            sj = chunked(vj, th, problem.data, int(chunk))
            surrogate_evals += M
            if it == 0:
                compile_s = time.perf_counter() - t_it
            good = sj.ok & np.all(np.isfinite(sj.S), axis=1)
            if r0 is None:
                if not good.any():
                    raise ValueError("the surrogates are not finite at any starting point")
                if target is None:  # each member anchored at its own start
                    r0 = np.log(np.where(good[:, None], sj.S, 1.0) + delta)
                else:
                    r0 = np.broadcast_to(np.log(target + delta), sj.S.shape)
            J, g_th = _scalarize(
                np.where(good[:, None], sj.S, 1.0),
                np.where(good[:, None], sj.z, 1.0),
                sj.dS,
                sj.dz,
                Wm,
                r0,
                delta,
                scalarization,
                tau,
                barrier_weight,
            )
            good &= np.isfinite(J) & np.all(np.isfinite(g_th), axis=1)
            J = np.where(good, J, np.inf)
            history[it] = J
            better = good & (J < best_J)
            best_v[better], best_J[better] = v[better], J[better]
            if it > 0 and keep_path:
                path_x.append(th[good])
                path_member.append(np.flatnonzero(good))
            if progress is not None:
                progress(
                    {
                        "step": it,
                        "steps": steps,
                        "best": float(np.mean(best_J[np.isfinite(best_J)])),
                        "seconds": time.perf_counter() - t_it,
                    }
                )
            if it == steps:
                break
            g_v = np.where(good[:, None], g_th * dth_dv(th), 0.0)
            upd, opt_state = opt.update(jnp.asarray(g_v), opt_state)
            scale = np.where(good, scale, 0.5 * scale)
            v_new = np.clip(
                np.where(good[:, None], v, best_v) + scale[:, None] * np.asarray(upd), v_lo, v_hi
            )
            v = v_new

    # ---- true objectives of the refined iterates, merged into the front -------------------
    cand_x = [from_v(best_v)]
    cand_m = [np.arange(M)]
    if keep_path:
        cand_x += path_x
        cand_m += path_member
    cx = np.concatenate(cand_x)
    cm = np.concatenate(cand_m)
    # drop exact duplicates and the unmoved starting points
    _, first = np.unique(np.round(cx, 12), axis=0, return_index=True)
    first = np.sort(first)
    cx, cm = cx[first], cm[first]
    moved = ~np.any(np.all(np.isclose(cx[:, None], start_x[None], rtol=0, atol=1e-12), -1), 1)
    cx, cm = cx[moved], cm[moved]
    if len(cx):
        evc = jax.tree_util.tree_map(np.asarray, problem.evaluate(cx))
        true_evals += len(cx)
        cF, cG, cok = evc.F, evc.G, evc.ok
    else:
        cF, cG, cok = np.zeros((0, n_obj)), np.zeros((0, n_con)), np.zeros(0, bool)
    cfeas = feasible_mask(cF, cG, cok)

    reached_round, reached_s = None, None
    if search_rounds > 0:  # derivative-free search on the TRUE objectives toward the target
        ex, eF, eG, eok, reached_round, reached_s = _search_toward(
            problem,
            np.concatenate([Xo, cx[cfeas]]),
            np.concatenate([Fo, cF[cfeas]]),
            target,
            delta,
            to_v,
            from_v,
            v_lo,
            v_hi,
            n_parents=len(start_x),
            rounds=int(search_rounds),
            offspring=int(search_offspring),
            sigma=float(search_sigma),
            seed=int(seed),
            progress=progress,
            t_start=t_start,
        )
        true_evals += len(ex)
        cx, cm = np.concatenate([cx, ex]), np.concatenate([cm, np.full(len(ex), -1)])
        cF, cG = np.concatenate([cF, eF]), np.concatenate([cG, eG])
        cfeas = np.concatenate([cfeas, feasible_mask(eF, eG, eok)])

    pool_F = np.concatenate([Fo, np.where(cfeas[:, None], cF, np.inf)])
    pool_valid = np.concatenate([np.ones(len(Fo), bool), cfeas])
    nd = np.asarray(nondominated_mask(jnp.asarray(pool_F), jnp.asarray(pool_valid))) & pool_valid
    keep_o, entered = nd[: len(Fo)], nd[len(Fo) :]
    entered = _first_of_each_point(entered, cF, Fo[keep_o])
    dom = _dominates(np.where(cfeas[:, None], cF, np.inf), Fo) & cfeas[:, None]
    front_x = np.concatenate([Xo[keep_o], cx[entered]])
    front_F = np.concatenate([Fo[keep_o], cF[entered]])
    front_G = np.concatenate([Go[keep_o], cG[entered]])
    front_refined = np.concatenate([np.zeros(keep_o.sum(), bool), np.ones(entered.sum(), bool)])
    ref = hv_reference(problem)
    return RefineResult(
        front_x=front_x,
        front_F=front_F,
        front_G=front_G,
        front_refined=front_refined,
        original_x=Xo,
        original_F=Fo,
        original_G=Go,
        start_x=start_x,
        start_index=member_start,
        weights=Wm,
        candidates_x=cx,
        candidates_F=cF,
        candidates_G=cG,
        candidates_member=cm,
        candidates_feasible=cfeas,
        entered=entered,
        dominates=dom,
        hv_before=normalized_hv(Fo, ref),
        hv_after=normalized_hv(front_F, ref),
        hv_ref=ref,
        seconds=time.perf_counter() - t_start,
        compile_seconds=compile_s,
        surrogate_evaluations=surrogate_evals,
        true_evaluations=true_evals,
        history=history,
        target=target,
        target_reached_round=reached_round,
        target_reached_seconds=reached_s,
    )


def target_outcome(res: RefineResult) -> str:
    """One line on the target: met by the front already, reached (when), or not reached."""
    hits = int(res.reached_target.sum())
    if res.target_reached_round == 0:
        text = "already met by a member of the front"
        return text + (f"; {hits} refined point(s) meet it too" if hits else "")
    if not hits:
        return "not reached (no feasible point is at least as good in every objective)"
    text = f"reached by {hits} refined point(s)"
    if res.target_reached_round is not None:
        text += (
            f", first after {res.target_reached_seconds:.1f} s (search round "
            f"{res.target_reached_round})"
        )
    return text


def hv_gain_percent(res: RefineResult) -> float | None:
    """The refinement's HV gain in per cent; None where the front's HV before is 0 (every
    member beyond a configured ``[selection] hv_reference``), where no ratio exists."""
    if not res.hv_before > 0:
        return None
    return 100.0 * (res.hv_after / res.hv_before - 1.0)


def gain_text(res: RefineResult) -> str:
    """:func:`hv_gain_percent` for a message: ``+0.110 %``, or why there is none."""
    g = hv_gain_percent(res)
    return "no ratio: the HV before is 0 at this reference point" if g is None else f"{g:+.3f} %"


def write_refine_report(
    res: RefineResult, out_dir, settings: dict | None = None, labels=None
) -> dict:
    """Write ``refine.json``, ``refine.md`` and ``refine.png`` (front before/after) into
    ``out_dir``; returns the JSON dictionary. Keys are documented in README.md. ``labels``:
    the five objectives' names for the figure (default: the UUV's;
    :func:`jaxmode.pipeline._report.objective_labels` gives a plant's own)."""
    import json
    from pathlib import Path

    import matplotlib.pyplot as plt

    from ._config import OBJECTIVE_NAMES
    from ._plots import OBJECTIVE_LABELS, _save

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    labels = OBJECTIVE_LABELS if labels is None else tuple(labels)
    names = list(OBJECTIVE_NAMES)
    ent = res.entered
    # the design's [selection] limits: an entered point beyond them is no design to keep
    lim = _design_limits(settings)
    broken = _limits_broken(res.candidates_F[ent], lim)
    n_beyond = sum(bool(b) for b in broken)
    limit_spec = limits_spec(lim)
    data = {
        "objective_names": names,
        "hv_reference": res.hv_ref.tolist(),
        "hv_before": res.hv_before,
        "hv_after": res.hv_after,
        "hv_gain_percent": hv_gain_percent(res),
        "seconds": res.seconds,
        "compile_seconds": res.compile_seconds,
        "surrogate_evaluations": res.surrogate_evaluations,
        "true_evaluations": res.true_evaluations,
        "n_original": int(len(res.original_x)),
        "n_members": int(len(res.weights)),
        "n_candidates": int(len(res.candidates_x)),
        "n_candidates_feasible": int(res.candidates_feasible.sum()),
        "n_entered": res.n_entered,
        "n_dominated_originals": res.n_dominated_originals,
        "weights": res.weights.tolist(),
        "start_x": res.start_x.tolist(),
        "front": {
            "theta": res.front_x.tolist(),
            "F": res.front_F.tolist(),
            "G": res.front_G.tolist(),
            "refined": res.front_refined.tolist(),
        },
        "entered": [
            {
                "theta": res.candidates_x[i].tolist(),
                "F": res.candidates_F[i].tolist(),
                "G": res.candidates_G[i].tolist(),
                "member": int(res.candidates_member[i]),
                "dominates_original": np.flatnonzero(res.dominates[i]).tolist(),
                "beyond_limits": broken[k],
            }
            for k, i in enumerate(np.flatnonzero(ent))
        ],
        "history": np.where(np.isfinite(res.history), res.history, None).tolist(),
    }
    if res.target is not None:
        hit = np.flatnonzero(res.reached_target)
        data["target"] = res.target.tolist()
        data["target_reached_round"] = res.target_reached_round
        data["target_reached_seconds"] = res.target_reached_seconds
        data["target_reached_by"] = [
            {"theta": res.candidates_x[i].tolist(), "F": res.candidates_F[i].tolist()} for i in hit
        ]
    if settings is not None:
        data["settings"] = settings
    (out / "refine.json").write_text(json.dumps(data, indent=1, default=float))

    # figure: three 2-D projections of the front before/after, and the HV bar
    pairs = [(0, 4), (0, 1), (2, 3)]
    fig, axes = plt.subplots(1, 4, figsize=(17, 4.2))
    for ax, (a, b) in zip(axes[:3], pairs, strict=True):
        ax.scatter(res.original_F[:, a], res.original_F[:, b], s=12, c="0.6", label="original")
        if ent.any():
            Fe = res.candidates_F[ent]
            ax.scatter(Fe[:, a], Fe[:, b], s=14, c="C3", marker="^", label="refined (entered)")
        if res.target is not None:
            ax.scatter(res.target[a], res.target[b], s=140, c="k", marker="*", label="target")
        ax.set_xlabel(labels[a])
        ax.set_ylabel(labels[b])
        if b == 4:
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[3].bar(["before", "after"], [res.hv_before, res.hv_after], color=["0.6", "C3"])
    lo = min(res.hv_before, res.hv_after)
    if max(res.hv_before, res.hv_after) > 0:
        axes[3].set_ylim(lo * 0.995, max(res.hv_before, res.hv_after) * 1.002)
    axes[3].set_ylabel("normalized hypervolume")
    axes[3].set_title(gain_text(res))
    fig.suptitle(
        f"{'Gradient refinement' if res.surrogate_evaluations else 'Search toward the target'}: "
        f"{res.n_entered} refined points entered, "
        f"{res.n_dominated_originals} originals dominated"
    )
    _save(fig, out / "refine.png")

    md = [
        "# Gradient refinement of the Pareto front"
        if res.surrogate_evaluations
        else "# Search toward a target from the Pareto front (no gradient steps)",
        "",
        f"- hypervolume (normalized, reference point {[float(v) for v in res.hv_ref]}): "
        f"**{res.hv_before:.6f} → {res.hv_after:.6f}** ({gain_text(res)})",
        f"- extra cost: {res.seconds:.1f} s"
        + (
            f" ({res.compile_seconds:.1f} s of it the first surrogate-Jacobian call), "
            if res.surrogate_evaluations
            else ", "
        )
        + f"{res.surrogate_evaluations} surrogate value+Jacobian evaluations, "
        f"{res.true_evaluations} true evaluations",
        (
            f"- {len(res.weights)} gradient trajectories ({len(res.start_x)} starts × "
            f"{len(res.weights) // max(len(res.start_x), 1)} weightings), "
            if res.surrogate_evaluations
            else f"- no gradient steps, a search from {len(res.start_x)} starts, "
        )
        + f"{len(res.candidates_x)} refined iterates re-evaluated, "
        f"{int(res.candidates_feasible.sum())} feasible",
        f"- {res.n_entered} entered the front ({len(res.front_x)} points now); they dominate "
        f"{res.n_dominated_originals} of the {len(res.original_x)} original points"
        + (
            f"; {n_beyond} of them break the design's objective limits ({limit_spec}), which "
            "its selection would remove"
            if n_beyond
            else ""
        ),
        "",
        "![front before/after](refine.png)",
        "",
    ]
    if res.target is not None:
        md[-3:-3] = [
            f"- target {[float(f'{v:.4g}') for v in res.target]}: {target_outcome(res)} "
            "(refine.json: `target_reached_by`)"
        ]
    if ent.any():
        md += [
            "| refined point | "
            + " | ".join(md_cell(lab) for lab in labels)
            + " | dominates originals | beyond the limits |",
            "|---" * (len(names) + 3) + "|",
        ]
        for k, i in enumerate(np.flatnonzero(ent)[:30]):
            md.append(
                f"| R{k + 1} | "
                + " | ".join(f"{v:.4g}" for v in res.candidates_F[i])
                + f" | {int(res.dominates[i].sum())} | {', '.join(broken[k]) or '—'} |"
            )
    (out / "refine.md").write_text("\n".join(md) + "\n")
    return data


__all__ = [
    "RefineResult",
    "default_weightings",
    "feasible_mask",
    "refine",
    "target_outcome",
    "write_refine_report",
]
