"""Aspiration points inside the design's budget: ``[mode] targets`` (``jaxmode design --target``).

A designer often has a design to beat (the paper's K2, a controller in service) or a
specification. With targets, each generation of every run gives ``target_trials`` of its
``pop_size`` trials, shared in turn, to a (1 + λ) evolution strategy per target that is not
yet reached: its parent, the *champion*, is the feasible design evaluated so far with the
least achievement value (Wierzbicki's achievement function, on a log scale)

    a(F) = max_k log((F_k + δ_k) / (t_k + δ_k)),   δ = 1e-4 · the HV reference point,

which is ≤ 0 where ``F`` is at least as good as the target ``t`` in every objective (it
ranks the rows; *reached* is decided by ``F ≤ t`` itself, which rounding cannot blur).
Every trial of the generation, the engine's own included, can become the champion. The ES
draws mirrored pairs ``z ± σ N(0, I)`` in the engine's coordinates (``log(θ + s)`` where the
search is in log scale, as for the UUV's weights; the user's units where it is linear). σ
grows by 1.5 when the generation's new champion is one of its draws and shrinks by 0.8
otherwise, and starts again from ``target_sigma`` when it falls below ``SIGMA_MIN`` (a stalled
step). A target no longer draws trials once reached, so its rows go back to the engine. The
ES's trials are told to the engine like its own (with the F, CR and strategy of the member
whose row they took, so jDE's self-adaptation is not credited with them): survival decides
whether they stay.

Measured on the default UUV design at the paper's budget (one run of 80 × 65 generations;
README "Beating K2 inside the budget"): with ``targets = ["K2"]`` and 8 trials a generation
the front weakly dominates K2 in 8 of seeds 0–9 (none without; 3 to 8 of 10 in versions that
differed in small ways), at a mean HV cost of 0.0010.

The draws use ``numpy.random.default_rng((seed, run, generation, 0x7A26))``: a resumed design
draws what an uninterrupted one draws, and the state below is saved in the checkpoint.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

#: σ's growth on a success and its shrink otherwise (a (1 + λ) success rule; 0.9 instead of
#: 0.8 kept σ too large to close the last 1 % on the UUV, 2026-12-24).
SIGMA_GROW, SIGMA_SHRINK = 1.5, 0.8
#: Below this σ (engine coordinates) the ES starts again from ``target_sigma``: without the
#: restart some UUV seeds stalled at σ ≈ 0.002, 2 % from K2.
SIGMA_MIN = 5e-3
#: δ of the achievement value, as a fraction of the HV reference point (for the UUV
#: (0.002 s, 0.01 %, 2e-5, 0.002 s, 10 N)). With refine's 1e-3 the overshoot and e_ss that K2
#: is made of weigh less: 5 instead of 8 of seeds 0–9 reached K2 (2026-12-24).
DELTA_FRACTION = 1e-4


class TargetSearch(NamedTuple):
    """State of the targets' searches (numpy; leading axis ``runs``)."""

    z: np.ndarray  # [runs, T, n_var] champion in engine coordinates (NaN: none yet)
    a: np.ndarray  # [runs, T] its achievement value (+inf: none yet)
    sigma: np.ndarray  # [runs, T] step of its ES
    reached: np.ndarray  # [runs, T] generation at which a design first had F ≤ t (-1: not yet)
    spent: np.ndarray  # [runs, T] trials drawn for it so far


def achievement(F: np.ndarray, targets: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """``[N, T]`` achievement values of rows ``F`` (``[N, n_obj]``) for each target.

    Examples
    --------
    >>> import numpy as np
    >>> a = achievement(np.array([[1.0, 2.0]]), np.array([[1.0, 3.0]]), np.array([0.0, 0.0]))
    >>> bool(a[0, 0] <= 0)
    True
    """
    F = np.asarray(F, float)
    return np.max(np.log((F[:, None, :] + delta) / (targets[None] + delta)), axis=-1)


def init_search(runs: int, targets: np.ndarray, n_var: int, sigma0: float) -> TargetSearch:
    T = len(targets)
    return TargetSearch(
        z=np.full((runs, T, n_var), np.nan),
        a=np.full((runs, T), np.inf),
        sigma=np.full((runs, T), float(sigma0)),
        reached=np.full((runs, T), -1, np.int64),
        spent=np.zeros((runs, T), np.int64),
    )


def _active(ts: TargetSearch, r: int) -> np.ndarray:
    """Targets of run ``r`` that draw trials: a champion exists and none has reached them."""
    return np.flatnonzero(np.isfinite(ts.a[r]) & (ts.reached[r] < 0))


def propose(
    ts: TargetSearch,
    trials: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    n_trials: int,
    seed: int,
    generation: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Replace the last ``n_trials`` rows of each run's trials by the ES's draws.

    Returns the trials (``[runs, pop, n_var]``, a copy) and ``[runs, pop]`` the target each
    row was drawn for (``-1``: the engine's trial). The active targets share the rows in
    turn."""
    trials = np.array(trials, float)
    runs, pop, n = trials.shape
    owner = np.full((runs, pop), -1, np.int64)
    for r in range(runs):
        act = _active(ts, r)
        if act.size == 0:
            continue
        rng = np.random.default_rng((int(seed), r, int(generation), 0x7A26))
        prev = {}
        for j in range(min(n_trials, pop)):
            # in turn, from a start that moves with the generation: with more targets than
            # rows, each still gets rows (a fixed start would starve the last ones)
            t = act[(j + int(generation)) % act.size]
            row = pop - 1 - j
            # mirrored sampling: a target's draws come in pairs d, −d (Brockhoff, Auger,
            # Hansen, Arnold & Hohm, PPSN 2010: a (1 + λ)-ES needs fewer evaluations so). UUV
            # seeds 0–9 with K2: 8 of 10 reached, mean HV 0.7005, against 6 of 10 and 0.6999
            # with independent draws (2026-12-24)
            if (j // act.size) % 2 == 1:
                step = -prev[t]
            else:
                step = ts.sigma[r, t] * rng.standard_normal(n)
            prev[t] = step
            trials[r, row] = np.clip(ts.z[r, t] + step, lo, hi)
            owner[r, row] = t
    return trials, owner


def update(
    ts: TargetSearch,
    trials: np.ndarray,
    owner: np.ndarray,
    F: np.ndarray,
    G: np.ndarray,
    targets: np.ndarray,
    delta: np.ndarray,
    sigma0: float,
    generation: int,
) -> TargetSearch:
    """The champions after a told generation (``trials`` ``[runs, pop, n_var]`` in engine
    coordinates, ``F``/``G`` ``[runs, pop, ·]``); infeasible or non-finite rows never
    become champions."""
    z, a, sigma, reached, spent = (np.array(x) for x in ts)
    F, G = np.asarray(F, float), np.asarray(G, float)
    for r in range(trials.shape[0]):
        feas = np.all(G[r] <= 0.0, axis=1) & np.all(np.isfinite(F[r]), axis=1)
        A = np.full((len(feas), len(targets)), np.inf)
        meets = np.zeros((len(feas), len(targets)), bool)
        if feas.any():
            with np.errstate(invalid="ignore"):  # a NaN never ranks first
                A[feas] = np.nan_to_num(achievement(F[r][feas], targets, delta), nan=np.inf)
            meets[feas] = np.all(F[r][feas][:, None, :] <= targets[None], axis=-1)
        for t in range(len(targets)):
            drew = owner[r] == t
            spent[r, t] += int(drew.sum())
            k = int(np.argmin(A[:, t]))
            improved = bool(A[k, t] < a[r, t])
            if drew.any():  # success: the new champion is one of the ES's own draws
                won = improved and bool(drew[k])
                sigma[r, t] *= SIGMA_GROW if won else SIGMA_SHRINK
                if sigma[r, t] < SIGMA_MIN:
                    sigma[r, t] = sigma0
            if improved:
                a[r, t], z[r, t] = A[k, t], trials[r, k]
            if reached[r, t] < 0 and meets[:, t].any():
                reached[r, t] = generation
    return TargetSearch(z, a, sigma, reached, spent)


def resolve_targets(cfg, problem) -> tuple[np.ndarray, tuple[str, ...]]:
    """``cfg.mode.targets`` as ``[T, n_obj]`` objective values and their labels: a paper
    candidate's name is evaluated under the design's own settings (its objectives then match
    the front's), a vector is taken as given.

    Raises
    ------
    ValueError
        For a name outside the UUV design, a candidate whose objectives are not finite under
        these settings, a vector of the wrong length or non-finite, or a value ≤ −δ.
    """
    from ..plants import uuv

    entries = tuple(cfg.mode.targets)
    n_obj = problem.n_obj
    rows: list[np.ndarray] = []
    labels: list[str] = []
    names = [t for t in entries if isinstance(t, str)]
    if names and cfg.name != "uuv":
        raise ValueError(
            f"mode.targets: {names[0]} is a paper candidate of the UUV design only; give "
            f"{n_obj} objective values for {cfg.name!r}"
        )
    cand_F = None
    if names:
        K = uuv.paper_candidates()
        if K.shape[1] != np.shape(problem.bounds[0])[0]:
            raise ValueError(
                f"mode.targets: {names[0]} has {K.shape[1]} parameters (Table III), this "
                f"design {np.shape(problem.bounds[0])[0]}: give {n_obj} objective values"
            )
        # the candidates as given, inside the design's [weights] bounds or not
        cand_F = np.asarray(problem.evaluate(K, check_bounds=False).F)
    for t in entries:
        if isinstance(t, str):
            key = t.strip().upper()
            if key not in uuv.CANDIDATE_NAMES:
                raise ValueError(f"mode.targets: unknown name {t!r} (K1..K5)")
            F = cand_F[uuv.CANDIDATE_NAMES.index(key)]
            if not np.all(np.isfinite(F)):
                raise ValueError(
                    f"mode.targets: {key}'s objectives are not finite under this design's settings"
                )
            rows.append(F)
            labels.append(key)
        else:
            F = np.asarray(t, float).reshape(-1)
            if F.shape != (n_obj,) or not np.all(np.isfinite(F)):
                raise ValueError(f"mode.targets: expected {n_obj} finite objective values, got {t}")
            rows.append(F)
            labels.append("(" + ", ".join(f"{v:.4g}" for v in F) + ")")
    T = np.asarray(rows, float).reshape(len(rows), n_obj)
    delta = target_delta(problem)
    if np.any(T + delta <= 0):
        raise ValueError(f"mode.targets: every value must be > -δ = {(-delta).tolist()}")
    return T, tuple(labels)


def target_delta(problem) -> np.ndarray:
    """δ of the achievement value for ``problem`` (``DELTA_FRACTION`` · HV reference)."""
    from ._design import hv_reference

    return DELTA_FRACTION * np.asarray(hv_reference(problem), float)
