"""The design pipeline end to end: independent MODE runs, merged front, reduced candidates,
selection, validation (paper Sections IV-V).

``design(cfg)`` runs ``cfg.mode.runs`` independent MODE runs at once (the run axis is vmapped,
so spMODE's 6 runs of 80 are one evaluation of 480 candidates per generation; the default
engine spends the same budget as one run of 80 over 65 generations), checkpoints the state
after every generation, keeps the non-dominated set of every feasible design evaluated as the
front (spMODE, the paper's engine: the merged final archives), reduces it to
``cfg.mode.reduce_to`` representatives and picks one by the selection rule.

Key schedule (so a resumed run is bit-identical to an uninterrupted one): run ``r`` uses
``key_r = fold_in(PRNGKey(seed), r)``, ``(k_init, k_loop) = split(key_r)``, ``init`` gets
``k_init`` and generation ``g`` (0 = the initial population) gets ``fold_in(k_loop, g)`` — the
schedule of :func:`jaxmode.mode_run`, so one run here equals ``mode_run`` with ``key_r``.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..moo import _mode
from ..moo._archive import nondominated_mask, reduce_front
from ..moo._hypervolume import hypervolume
from ..moo._mode import MODEConfig, MODEState
from ..moo._select import select
from . import _targets
from ._checkpoint import (
    fingerprint,
    load_checkpoint,
    read_arrays,
    read_meta,
    save_checkpoint,
    settings_diff,
)
from ._config import OBJECTIVE_NAMES, DesignConfig, default_config
from ._problem import Evaluation, Problem
from ._sharding import evaluate_on_mesh, population_mesh
from ._xlaflags import low_opt_options

Array = jax.Array


def hv_reference(problem: Problem) -> np.ndarray:
    """Reference point of the reported hypervolume, in objective units.

    ``[selection] hv_reference`` where the configuration sets it (``problem.hv_ref``); by
    default settling times at the horizon, 100 % overshoot, a steady-state error equal to the
    reference step, and an actuator peak of 1e5 (N for the UUV, four times the largest of the
    paper's candidates; a plant whose input peaks near 10 should set its own, or the fifth
    objective hardly counts). Objectives are divided by it before the hypervolume is taken, so
    HV lies in [0, 1] and is comparable between generations and runs. The targets' and
    refinement's δ are fractions of it.
    """
    if getattr(problem, "hv_ref", None) is not None:
        return np.asarray(problem.hv_ref, float)
    return _default_hv_reference(problem)


def _default_hv_reference(problem: Problem) -> np.ndarray:
    """:func:`hv_reference` where ``[selection] hv_reference`` is not set."""
    h = problem.sim.horizon
    return np.array([h, 100.0, abs(problem.sim.r_amplitude), h, 1e5])


def normalized_hv(F: np.ndarray, ref: np.ndarray, valid: np.ndarray | None = None) -> float:
    """Exact hypervolume of ``F / ref`` at reference point 1 (points beyond it count 0)."""
    F = np.asarray(F, float)
    valid = np.all(np.isfinite(F), axis=1) if valid is None else np.asarray(valid, bool)
    if not valid.any():
        return 0.0
    return float(hypervolume(F[valid] / ref, np.ones(F.shape[1])))


def mode_config(cfg: DesignConfig, problem: Problem) -> MODEConfig:
    """The engine of ``cfg.mode.engine`` with the configured sizes.

    Both repair bounds by ``'midpoint'``: a trial never lands exactly on the lower bound 0,
    where a weight would vanish. ``'spmode'`` is the paper's preset with the configured rates;
    ``'default'`` is :meth:`MODEConfig.default` (F and CR self-adapt; ``mode.F``/``mode.CR``
    are not used).
    """
    m = cfg.mode
    sizes = dict(
        n_var=problem.n_params,
        n_obj=problem.n_obj,
        n_con=problem.n_con,
        pop_size=m.pop_size,
        archive_size=m.archive_size,
        alpha=m.alpha,
    )
    if m.engine == "default":
        return MODEConfig.default(**sizes, bound_rule="midpoint")
    return MODEConfig.paper(**sizes, F=m.F, CR=m.CR)


def apply_limits(
    F: np.ndarray, limits: tuple[tuple[str, float], ...]
) -> tuple[tuple[tuple[int, str], ...], np.ndarray]:
    """Front rows within the objective limits, and the removed rows with the limit they break.

    Parameters
    ----------
    F : ndarray [n, 5], objectives in :data:`OBJECTIVE_NAMES` order
    limits : tuple of (name, value)
        A row is removed when ``F[:, name] > value`` for any limit.

    Returns
    -------
    (removed, within) : (tuple of (row, name), ndarray [n] bool)

    Examples
    --------
    >>> F = np.array([[5.0, 10, 0, 5, 1], [15.0, 10, 0, 5, 1], [5.0, 90, 0, 5, 1]])
    >>> apply_limits(F, (("ts_theta", 10.0), ("overshoot", 30.0)))
    (((1, 'ts_theta'), (2, 'overshoot')), array([ True, False, False]))
    """
    F = np.asarray(F, float)
    within = np.ones(len(F), bool)
    first: dict[int, str] = {}
    for name, value in limits:
        bad = F[:, OBJECTIVE_NAMES.index(name)] > value
        for i in np.flatnonzero(bad & within):
            first[int(i)] = name
        within &= ~bad
    return tuple(sorted(first.items())), within


# log-scale search: the engine works in z = log(θ + s), s = LOG_SHIFT · (upper − lower), so
# that the bound 0 of a weight maps to a finite z and a relative change of a corner frequency
# or a gain is one step size wherever it lies. For the UUV's [0, 500] bounds s = 0.005. The
# first version's 2e-3 (s = 1) squeezed every value below about 0.2 into the bottom 3 % of the
# box, and one of the designs found that beat paper K2 has four corner frequencies of
# 0.02–0.19 rad/s (README, "Search engine")
LOG_SHIFT = 1e-5


class SearchSpace(NamedTuple):
    """Map between the engine's coordinates and the user's parameters (bounds in user units).

    ``log`` says which parameters the engine searches as ``z = log(θ + s)``: one bool for all,
    or one per parameter (``[mode] search = "auto"``: those whose lower bound is ≥ 0)."""

    log: Any  # bool or [n_params] bool
    lower: np.ndarray  # user units
    upper: np.ndarray

    @property
    def mask(self) -> np.ndarray:
        return np.broadcast_to(np.asarray(self.log, bool), np.shape(self.lower))

    @property
    def any_log(self) -> bool:
        return bool(self.mask.any())

    @property
    def shift(self) -> np.ndarray:
        return LOG_SHIFT * (self.upper - self.lower)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The engine's box."""
        if not self.any_log:
            return self.lower, self.upper
        m, s = self.mask, self.shift
        lo = np.where(m, np.log(np.where(m, self.lower, 0.0) + s), self.lower)
        return lo, np.where(m, np.log(np.where(m, self.upper, 1.0) + s), self.upper)

    def initial(self, z):
        """The initial population: ``z`` drawn uniformly in the engine's box → the same draw
        uniform in the USER's box, mapped to engine coordinates (jax arrays).

        Log search thus starts from the designs a linear search starts from (for the same
        seed, the same parameters). Uniform in log θ, 80 % of the UUV's box [0.005, 500] lies
        below 50, where few weights are feasible (of 4 000 draws log-uniform in [0.001, 500],
        1.7 % were feasible; uniform in [0, 500], 89 %), and such a start lost hypervolume
        (README, "Search engine")."""
        if not self.any_log:
            return z
        zl, zh = (jnp.asarray(b) for b in self.bounds())
        lo, hi = jnp.asarray(self.lower), jnp.asarray(self.upper)
        theta = lo + (z - zl) / (zh - zl) * (hi - lo)
        m = jnp.asarray(self.mask)
        return jnp.where(m, jnp.log(jnp.where(m, theta, 1.0) + jnp.asarray(self.shift)), z)

    def to_user(self, z):
        """Engine coordinates → parameters, clipped into the user's box (works on jax and
        numpy arrays)."""
        if not self.any_log:
            return z
        xp = jnp if isinstance(z, jax.Array) else np
        m = xp.asarray(self.mask)
        theta = xp.clip(xp.exp(xp.where(m, z, 0.0)) - self.shift, self.lower, self.upper)
        return xp.where(m, theta, z)


def search_space(cfg: DesignConfig, problem: Problem) -> SearchSpace:
    lo, hi = (np.asarray(b, float) for b in problem.bounds)
    scale = cfg.mode.search
    if scale == "log" and np.any(lo < 0):
        raise ValueError("mode.search = 'log' needs weights.lower >= 0 (or use 'auto')")
    log = lo >= 0 if scale == "auto" else np.full(lo.shape, scale == "log")
    return SearchSpace(log, lo, hi)


class DesignState(NamedTuple):
    """Everything that must survive an interruption (a pytree; ``runs`` leading axis)."""

    mode: MODEState  # batched over runs
    hv: Array  # [runs, generations] exact normalized HV per generation (NaN = not yet)
    feasible: Array  # [runs, generations] feasible fraction of each told batch


@dataclass
class DesignResult:
    """Outcome of :func:`design` (host numpy arrays)."""

    config: DesignConfig
    problem: Problem
    state: DesignState
    front_x: np.ndarray  # [n_front, n_params] merged non-dominated front
    front: Evaluation  # of front_x (numpy leaves)
    reduced_index: np.ndarray  # [k] rows of the front kept by the reduction
    selected: int  # row of the front chosen by the selection rule
    timings: dict[str, float]
    hv_ref: np.ndarray
    # rows of the front removed by [selection] limits before the reduction (with the name of
    # the first limit each one exceeds)
    limited: tuple[tuple[int, str], ...] = ()
    # [mode] targets: per target its label, values, best achievement value, the generation
    # and wall time at which a run first reached it (None: not reached) and the trials spent
    targets: tuple[dict[str, Any], ...] = ()

    @property
    def reduced_x(self) -> np.ndarray:
        return self.front_x[self.reduced_index]

    @property
    def selected_x(self) -> np.ndarray:
        return self.front_x[self.selected]


def _keys(seed: int, runs: int) -> tuple[Array, Array]:
    base = jax.random.PRNGKey(seed)
    keys = jax.vmap(lambda r: jax.random.fold_in(base, r))(jnp.arange(runs))
    pairs = jax.vmap(jax.random.split)(keys)
    return pairs[:, 0], pairs[:, 1]


def _ask_one(state, k_loop, g):
    return _mode.ask(jax.random.fold_in(k_loop, g), state)


def _tell_one(x, F, G, state):
    return _mode.tell(x, F, G, state)  # looked up when traced (a test may wrap it)


@functools.cache
def _batched_ask_tell(opts: tuple) -> tuple[Callable, Callable]:
    """The design's ask and tell, vmapped over runs and jitted once a process (per compiler
    options, ``opts`` as sorted items): a later design of the same sizes reuses the compiled
    programs. Until 2026-12-24 every :func:`design` call jitted its own, so each compiled
    them again (about 3 s a design without the persistent cache: a test module's tiny designs,
    the benchmark suite's five seeds, a notebook's second run)."""
    options = dict(opts) or None
    ask = jax.jit(jax.vmap(_ask_one, in_axes=(0, 0, None)), compiler_options=options)
    tell = jax.jit(jax.vmap(_tell_one), compiler_options=options)
    return ask, tell


#: Tells compiled ahead of time in a first generation's thread (``_step_fn``), by compiler
#: options and argument signature: the AOT-compiled program does not enter the jit's own
#: cache, so it is kept here for the next design of the same sizes.
_COMPILED_TELLS: OrderedDict[tuple, Any] = OrderedDict()
_COMPILED_TELLS_LOCK = threading.Lock()
#: Programs kept in :data:`_COMPILED_TELLS` (the least recently used goes first: a sweep over
#: many engine settings in one process would otherwise keep every one of them).
_COMPILED_TELLS_MAX = 8


def _keep_tell(key: tuple, program) -> None:
    with _COMPILED_TELLS_LOCK:
        _COMPILED_TELLS[key] = program
        _COMPILED_TELLS.move_to_end(key)
        while len(_COMPILED_TELLS) > _COMPILED_TELLS_MAX:
            _COMPILED_TELLS.popitem(last=False)


def _kept_tell(key: tuple):
    with _COMPILED_TELLS_LOCK:
        program = _COMPILED_TELLS.get(key)
        if program is not None:
            _COMPILED_TELLS.move_to_end(key)
        return program


def _signature(*trees) -> tuple:
    leaves, treedef = jax.tree_util.tree_flatten(trees)
    # the tree structure itself, not its text: it compares the static fields too (the
    # MODEConfig of the state), so two engines of equal shapes never share a program; and
    # the leaves' placements, so a design under another default device gets its own
    return (
        treedef,
        tuple((tuple(np.shape(x)), str(jnp.result_type(x))) for x in leaves),
        tuple(getattr(x, "sharding", None) for x in leaves),
    )


def _step_fn(problem: Problem, runs: int, pop: int, mesh=None, space: SearchSpace | None = None):
    """One generation of every run: ask (jitted, vmapped over runs), evaluate all runs'
    trials as one population of ``runs · pop`` (split over ``mesh``'s devices when given,
    :mod:`jaxmode.pipeline._sharding`), tell (jitted, vmapped over runs).

    ``step(states, k_loop, g, redirect=None)`` returns the told states, the trials'
    :class:`Evaluation` and the trials in the user's units (``[runs · pop, n_params]``).
    ``redirect(trials)`` (``[runs, pop, n_var]`` engine coordinates, numpy) returns the trials
    to evaluate and tell instead and a ``[runs, pop]`` mask of the rows it replaced: the
    targets' searches (:class:`_Aim`)."""
    # at LLVM level 1 both compile sooner and run as fast (_xlaflags.low_opt_options): a
    # first generation compiles them one before and one after the evaluation
    opts = tuple(sorted(low_opt_options().items()))
    ask, tell = _batched_ask_tell(opts)
    compiled: dict = {}

    def step(states, k_loop, g, redirect=None):
        trials, states = ask(states, k_loop, g)
        if redirect is not None:  # some rows given to the targets' searches (_targets.py)
            new, taken = redirect(np.asarray(trials))
            if taken.any():
                # a taken row carries its member's own F, CR and strategy (jDE's "kept"
                # case): the ask drew them for a DE trial that is not evaluated
                keep = jnp.asarray(taken)
                states = dataclasses.replace(
                    states,
                    tFi=jnp.where(keep, states.Fi, states.tFi),
                    tCRi=jnp.where(keep, states.CRi, states.tCRi),
                    tSi=jnp.where(keep, states.Si, states.tSi),
                )
                trials = jnp.asarray(new)
        if mesh is None and "tell" not in compiled:
            f64 = jnp.result_type(float)
            shapes = (
                jax.ShapeDtypeStruct((runs, pop, problem.n_obj), f64),
                jax.ShapeDtypeStruct((runs, pop, problem.n_con), f64),
            )
            key = (opts, _signature(trials, shapes, states))
            done = _kept_tell(key)
            if done is not None:  # an earlier design of these sizes compiled it
                compiled["tell"] = done
            else:
                # the first generation compiles the tell in a thread while the evaluation is
                # compiled: the evaluation's compile starts with the synthesis's trace, which
                # holds Python's lock and leaves the second core idle for 2–3 s. The tell is
                # traced here, before it (traced in the thread, it slowed the synthesis's
                # trace)
                lowered = tell.lower(trials, *shapes, states)

                def compile_and_keep():
                    out = lowered.compile()
                    _keep_tell(key, out)
                    return out

                pool = ThreadPoolExecutor(1)
                compiled["tell"] = pool.submit(compile_and_keep)
                pool.shutdown(wait=False)
        flat = trials.reshape(runs * pop, -1)
        if space is not None:
            flat = space.to_user(flat)
        if mesh is None:
            ev = problem.evaluate_traced(flat)
        else:
            ev = evaluate_on_mesh(problem, flat, mesh)
        F = ev.F.reshape(runs, pop, -1)
        G = ev.G.reshape(runs, pop, -1)
        if isinstance(compiled.get("tell"), Future):
            try:
                compiled["tell"] = compiled["tell"].result()
            except Exception:  # noqa: BLE001 - compile it the ordinary way (it raises there)
                compiled["tell"] = tell
        told = compiled.get("tell", tell)
        return told(trials, F, G, states), ev, flat

    return step


def _feasible_rows(x: np.ndarray, ev: Evaluation) -> tuple[np.ndarray, Evaluation]:
    """The rows of a told batch that are feasible (every constraint ≤ 0, finite objectives),
    as host arrays."""
    ev = jax.tree_util.tree_map(np.asarray, ev)
    ok = np.all(ev.G <= 0.0, axis=1) & np.all(np.isfinite(ev.F), axis=1)
    return x[ok], jax.tree_util.tree_map(lambda a: a[ok], ev)


def _concat_rows(parts: list[tuple[np.ndarray, Evaluation]]) -> tuple[np.ndarray, Evaluation]:
    xs = [x for x, _ in parts]
    evs = [e for _, e in parts]
    return np.concatenate(xs), jax.tree_util.tree_map(lambda *a: np.concatenate(a), *evs)


def _dominated_by(A: np.ndarray, B: np.ndarray, tile: int = 1024) -> np.ndarray:
    """``[len(B)]`` bool: whether some row of ``A`` Pareto-dominates each row of ``B`` (all ≤,
    one <; equal rows do not dominate each other). Finite rows; host numpy.

    A row can dominate another only if its objective sum is not larger (rounding is monotone,
    so this holds for sums computed in the same order, left to right here): the rows of ``B``
    are taken in tiles by increasing sum, each against the rows of ``A`` whose sum is at most
    the tile's largest.
    The comparisons run one objective at a time on ``tile × tile`` planes (a ``[…, m]`` axis
    of 5 is slow in numpy): 18 ms to merge 480 trials into 2 000 kept designs, 0.6 s for 6 000
    into 8 000, 20 s for 60 000 into 20 000 (5 objectives, one core, 2026-12-23).
    """
    out = np.zeros(len(B), bool)
    if len(A) == 0 or len(B) == 0:
        return out

    def sums(X):  # left to right, whatever the memory layout (numpy's pairwise sum is not)
        s = X[:, 0].copy()
        for k in range(1, X.shape[1]):
            s += X[:, k]
        return s

    sa, sb = sums(A), sums(B)
    oa, ob = np.argsort(sa, kind="stable"), np.argsort(sb, kind="stable")
    A, sa, Bs = A[oa], sa[oa], B[ob]
    for j in range(0, len(B), tile):
        b = Bs[j : j + tile]
        n_a = int(np.searchsorted(sa, sb[ob[j : j + tile]].max(), side="right"))
        hit = np.zeros(len(b), bool)
        for i in range(0, n_a, tile):
            a = A[i : min(i + tile, n_a)]
            le = np.ones((len(a), len(b)), bool)
            lt = np.zeros((len(a), len(b)), bool)
            for k in range(A.shape[1]):
                ak, bk = a[:, k, None], b[None, :, k]
                le &= ak <= bk
                lt |= ak < bk
            hit |= (le & lt).any(axis=0)
        out[ob[j : j + tile]] = hit
    return out


def _merge_front(
    kept: tuple[np.ndarray, Evaluation] | None, new: tuple[np.ndarray, Evaluation]
) -> tuple[np.ndarray, Evaluation]:
    """The non-dominated rows of ``kept ∪ new`` (``kept`` non-dominated already): the new rows
    no other row dominates, and the kept rows no new row dominates."""
    (xn, en) = new
    keep_new = ~_dominated_by(en.F, en.F)
    if kept is not None:
        xk, ek = kept
        keep_new &= ~_dominated_by(ek.F, en.F)
        keep_old = ~_dominated_by(en.F[keep_new], ek.F)
        parts = [(xk[keep_old], jax.tree_util.tree_map(lambda a: a[keep_old], ek))]
    else:
        parts = []
    parts.append((xn[keep_new], jax.tree_util.tree_map(lambda a: a[keep_new], en)))
    return _concat_rows(parts)


#: Prefix of the checkpoint arrays that hold the feasible designs evaluated so far.
_SEEN = "seen_"


def _seen_arrays(rows: tuple[np.ndarray, Evaluation]) -> dict[str, np.ndarray]:
    x, ev = rows
    return {f"{_SEEN}x": x, **{f"{_SEEN}{k}": v for k, v in ev._asdict().items()}}


def _archived_rows(
    state: DesignState, space: SearchSpace, problem: Problem, populations: bool
) -> tuple[np.ndarray, Evaluation] | None:
    """The feasible archived points of every run (and, with ``populations``, the feasible
    members of the final populations), in user units, evaluated; None if there is none."""
    A = state.mode.archive
    X = np.asarray(A.x).reshape(-1, problem.n_params)
    valid = np.asarray(A.valid).reshape(-1)
    if populations:
        X = np.concatenate([X, np.asarray(state.mode.x).reshape(-1, problem.n_params)])
        valid = np.concatenate([valid, np.asarray(state.mode.v).reshape(-1) == 0.0])
    Xv = np.asarray(space.to_user(X[valid]))
    if Xv.shape[0] == 0:  # nothing feasible (evaluating no rows would fail)
        return None
    return Xv, jax.tree_util.tree_map(np.asarray, problem.evaluate(Xv))


def _resumed_seen(checkpoint, state: DesignState, space: SearchSpace, problem: Problem):
    """The front of the feasible designs evaluated before a checkpoint: stored in it since
    2026-12-23; for an older checkpoint, that of its archives and populations (re-evaluated;
    what they had dropped is lost); None if nothing was feasible."""
    arrays = read_arrays(checkpoint, _SEEN)
    if all(n in arrays for n in ("x", *Evaluation._fields)):  # stored: feasible, non-dominated
        return arrays["x"], Evaluation(*(arrays[n] for n in Evaluation._fields))
    rows = _archived_rows(state, space, problem, populations=True)
    return None if rows is None else _merge_front(None, _feasible_rows(*rows))


#: Settings of ``[mode] targets`` that matter only with a target: without one they are left
#: out of a checkpoint's settings, so checkpoints written before targets existed still resume.
_TARGET_KEYS = ("targets", "target_trials", "target_sigma")


def _fingerprinted(settings: dict, default_hv_ref=None) -> dict:
    """The settings a checkpoint records and compares (``cfg.to_dict()`` less the unused
    target settings, and less ``selection.hv_reference`` where it is the default, left out or
    written out as ``default_hv_ref``: checkpoints written before that key existed still
    resume, and spelling the default out changes nothing)."""
    ref = settings.get("selection", {}).get("hv_reference", 0)
    if ref is None or (
        default_hv_ref is not None
        and np.shape(ref) == np.shape(default_hv_ref)
        and np.array_equal(np.asarray(ref, float), np.asarray(default_hv_ref, float))
    ):
        sel = {k: v for k, v in settings["selection"].items() if k != "hv_reference"}
        settings = {**settings, "selection": sel}
    if settings["mode"].get("targets"):
        return settings
    mode = {k: v for k, v in settings["mode"].items() if k not in _TARGET_KEYS}
    return {**settings, "mode": mode}


_UNSET = object()


def _changed_settings(path, saved: dict, settings: dict) -> str:
    """The message for a resume with other settings, naming the keys that differ."""
    old = saved.get("settings")
    if not isinstance(old, dict):  # written before checkpoints recorded their settings
        return (
            f"checkpoint {path} was written with other settings (fingerprint "
            f"{saved.get('fingerprint')} ≠ {fingerprint(settings)}); remove it or run without "
            "--resume"
        )

    def short(v) -> str:
        if v is _UNSET:
            return "not set: the default"
        t = json.dumps(v, default=str)
        return t if len(t) <= 40 else t[:37] + "..."

    def get(d: dict, key: str):
        # a key a checkpoint does not record is one at its default (older versions did not
        # have it; hv_reference is recorded only where it is not the default)
        for part in key.split("."):
            d = d.get(part, _UNSET) if isinstance(d, dict) else _UNSET
        return d

    keys = settings_diff(old, settings)
    parts = [f"{k} (checkpoint {short(get(old, k))}, now {short(get(settings, k))})" for k in keys]
    return (
        f"checkpoint {path} was written with other settings: {'; '.join(parts)}. Resume with "
        "the same settings, or run without --resume to start afresh"
    )


class _Aim:
    """The design loop's side of ``[mode] targets`` (:mod:`._targets`): gives rows of each
    generation to the targets' searches and updates their champions from the told batch."""

    def __init__(self, cfg, problem, T, labels):
        self.cfg, self.T, self.labels = cfg, T, labels
        self.delta = _targets.target_delta(problem)
        self.search = self.times = self.lo = self.hi = None
        self.elapsed0 = 0.0  # wall time of the design before this process (a resume)
        self.elapsed = 0.0  # wall time of the design at the last told generation
        self.z_g = self.owner = None

    @classmethod
    def resolve(cls, cfg, problem) -> _Aim | None:
        """The targets' values (a paper candidate is evaluated here); None without targets."""
        if not cfg.mode.targets:
            return None
        T, labels = _targets.resolve_targets(cfg, problem)
        return cls(cfg, problem, T, labels)

    def start(self, space, checkpoint) -> None:
        """Fresh champions, or (``checkpoint`` given: a resume) those it saved."""
        runs, n = self.cfg.mode.runs, len(space.lower)
        self.lo, self.hi = (np.asarray(b, float) for b in space.bounds())
        self.search = _targets.init_search(runs, self.T, n, self.cfg.mode.target_sigma)
        self.times = np.full((runs, len(self.T)), np.nan)
        if checkpoint is not None:
            saved = read_arrays(checkpoint, "targets_")
            if saved:
                fields = _targets.TargetSearch._fields
                self.search = _targets.TargetSearch(*(saved[f] for f in fields))
                self.times = saved.get("seconds", self.times)
                self.elapsed0 = float(saved.get("elapsed", 0.0))
        self.elapsed = self.elapsed0

    def redirect(self, g: int):
        md = self.cfg.mode

        def apply(trials):
            self.z_g, self.owner = _targets.propose(
                self.search, trials, self.lo, self.hi, md.target_trials, md.seed, g
            )
            return self.z_g, self.owner >= 0

        return apply

    def told(self, ev, g: int, seconds: float) -> None:
        """Update the champions from generation ``g``'s evaluation; ``seconds`` since this
        process's design started (a resumed design adds the time before)."""
        seconds = self.elapsed0 + seconds
        self.elapsed = seconds
        runs, pop = self.owner.shape
        F = np.asarray(ev.F).reshape(runs, pop, -1)
        G = np.asarray(ev.G).reshape(runs, pop, -1)
        before = self.search.reached < 0
        self.search = _targets.update(
            self.search,
            self.z_g,
            self.owner,
            F,
            G,
            self.T,
            self.delta,
            self.cfg.mode.target_sigma,
            g,
        )
        self.times = np.where(before & (self.search.reached >= 0), seconds, self.times)

    def arrays(self) -> dict[str, np.ndarray]:
        fields = zip(self.search._fields, self.search, strict=True)
        out = {f"targets_{f}": np.asarray(v) for f, v in fields}
        out["targets_seconds"] = self.times
        out["targets_elapsed"] = np.asarray(self.elapsed)
        return out

    def summary(self) -> tuple[dict[str, Any], ...]:
        out = []
        for t, label in enumerate(self.labels):
            reached = self.search.reached[:, t]
            hit = reached >= 0
            # the run that reached it first (earliest generation, then earliest time)
            first = (
                min(np.flatnonzero(hit), key=lambda r: (reached[r], self.times[r, t]))
                if hit.any()
                else None
            )
            out.append(
                {
                    "target": label,
                    "values": self.T[t].tolist(),
                    "achievement": float(np.min(self.search.a[:, t])),
                    "reached_generation": None if first is None else int(reached[first]),
                    "reached_seconds": None if first is None else float(self.times[first, t]),
                    "trials": int(self.search.spent[:, t].sum()),
                }
            )
        return tuple(out)


def design(
    cfg: DesignConfig | None = None,
    checkpoint: str | Path | None = None,
    resume: bool = False,
    progress: Callable[[dict[str, Any]], None] | None = None,
    problem: Problem | None = None,
    devices: int | None = None,
) -> DesignResult:
    """Run the MODE-based E-H∞ LSDP design (paper Section IV) and select a controller.

    Parameters
    ----------
    cfg : DesignConfig, optional
        Default: the paper's UUV case at the paper's budget (one run of 80 × 65 generations;
        6 runs × 10 with ``engine = "spmode"``).
    checkpoint : path, optional
        Where the state is saved (atomically) after every generation.
    resume : bool
        Continue from ``checkpoint`` if it exists (the settings must be the same).
    progress : callable, optional
        Called after every generation with a dict (generation, hv, feasible, archive,
        seconds, archive_F: the feasible archived objectives of all runs).
    problem : Problem, optional
        A prebuilt problem for ``cfg`` (saves rebuilding it).
    devices : int, optional
        Split each generation's population over this many devices (0: all, across hosts
        under ``jax.distributed``; see :mod:`jaxmode.pipeline._sharding`). None: one device. The
        archive is the same either way.

    Returns
    -------
    DesignResult

    Raises
    ------
    ValueError
        When resuming from a checkpoint written with other settings.
    """
    cfg = cfg or default_config()
    if not isinstance(cfg, DesignConfig):
        raise TypeError(
            f"design: cfg must be a DesignConfig (load_config / default_config), got "
            f"{type(cfg).__name__}"
        )
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    problem = problem or Problem.from_config(cfg)
    mcfg = mode_config(cfg, problem)
    runs, n_gen = cfg.mode.runs, cfg.mode.generations
    k_init, k_loop = _keys(cfg.mode.seed, runs)
    space = search_space(cfg, problem)
    bounds = tuple(jnp.asarray(b) for b in space.bounds())
    aim = _Aim.resolve(cfg, problem)  # [mode] targets: checked and evaluated before any run

    def init_one(k):
        st = _mode.init(k, mcfg, bounds)
        return dataclasses.replace(st, x=space.initial(st.x)) if space.any_log else st

    init = jax.jit(jax.vmap(init_one))
    state = DesignState(
        mode=init(k_init),
        hv=jnp.full((runs, n_gen + 1), jnp.nan),
        feasible=jnp.full((runs, n_gen + 1), jnp.nan),
    )
    settings = _fingerprinted(cfg.to_dict(), _default_hv_reference(problem))
    meta = {"fingerprint": fingerprint(settings), "generation": 0, "settings": settings}
    start = 0
    if resume and checkpoint is not None and Path(checkpoint).exists():
        # the fingerprint first: changed settings would otherwise surface as a shape mismatch
        saved = read_meta(checkpoint)
        if saved.get("fingerprint") != meta["fingerprint"]:
            raise ValueError(_changed_settings(checkpoint, saved, settings))
        state, saved = load_checkpoint(checkpoint, state)
        try:
            start = int(saved["generation"])
        except (KeyError, TypeError, ValueError):
            raise ValueError(
                f"checkpoint {checkpoint} is damaged (no generation in its header); delete it "
                "or run without --resume"
            ) from None
        if not 0 <= start <= n_gen + 1:
            raise ValueError(f"checkpoint {checkpoint}: generation {start} is out of range")
    timings["setup_s"] = time.perf_counter() - t0
    hv_ref = hv_reference(problem)

    mesh = None if devices is None else population_mesh(devices)
    step = _step_fn(problem, runs, cfg.mode.pop_size, mesh, space)
    compile_s = 0.0
    # the front: the non-dominated set of every feasible design the default engine
    # evaluates, merged generation by generation (for the UUV about 1 900 of the 4 900
    # feasible designs of a default design); spMODE's front is its archive alone, as in the
    # paper
    keep_seen = cfg.mode.engine != "spmode"
    seen = None
    if keep_seen and start > 0:
        seen = _resumed_seen(checkpoint, state, space, problem)
    if aim is not None:
        aim.start(space, checkpoint if start > 0 else None)
    for g in range(start, n_gen + 1):
        tg = time.perf_counter()
        redirect = aim.redirect(g) if aim is not None else None
        mode_states, ev_g, x_g = step(state.mode, k_loop, g, redirect)
        jax.block_until_ready(mode_states)
        if aim is not None:
            aim.told(ev_g, g, time.perf_counter() - t0)
        if keep_seen:
            seen = _merge_front(seen, _feasible_rows(np.asarray(x_g), ev_g))
        if g == start:
            compile_s = time.perf_counter() - tg  # first call: compile + one generation
        A = mode_states.archive
        F_arch, valid = np.asarray(A.F), np.asarray(A.valid)
        hv_g = np.array([normalized_hv(F_arch[r], hv_ref, valid[r]) for r in range(runs)])
        feas = np.asarray(mode_states.metrics.feasible_frac)
        state = DesignState(
            mode=mode_states,
            hv=state.hv.at[:, g].set(hv_g),
            feasible=state.feasible.at[:, g].set(feas),
        )
        if checkpoint is not None:
            extra = _seen_arrays(seen) if keep_seen and seen is not None else None
            if aim is not None:
                extra = {**(extra or {}), **aim.arrays()}
            save_checkpoint(checkpoint, state, {**meta, "generation": g + 1}, extra)
        if progress is not None:
            progress(
                {
                    "generation": g,
                    "generations": n_gen,
                    "hv": float(np.mean(hv_g)),
                    "feasible": float(np.mean(feas)),
                    "archive": int(valid.sum()),
                    # the front so far (every non-dominated feasible design evaluated; the
                    # default engine only, else 0): its HV is reported at the end, as an
                    # exact HV of ~2 600 points costs ~50 ms, a fifth of a generation
                    "front": 0 if seen is None else int(seen[0].shape[0]),
                    "seconds": time.perf_counter() - tg,
                    # feasible archived points of every run, e.g. to see when they first
                    # dominate a given design (the front, every non-dominated feasible design
                    # evaluated so far, dominates at least as much)
                    "archive_F": F_arch[valid],
                }
            )
    timings["first_generation_s"] = compile_s
    timings["loop_s"] = time.perf_counter() - t0 - timings["setup_s"]

    if keep_seen:
        # every feasible design evaluated: the archives and final populations are among them,
        # and so are the non-dominated designs their capacity or the survival dropped
        # (seeds 0 / 1 / 2 of the default UUV design: HV 0.6832 / 0.6837 / 0.6848 from the
        # archives and populations, 0.6878 / 0.6870 / 0.6895 from every evaluation)
        rows = seen
    else:
        rows = _archived_rows(state, space, problem, populations=False)
    if rows is None or rows[0].shape[0] == 0:
        raise RuntimeError(
            "no feasible candidate was found in any run: widen the bounds, relax "
            "synthesis.gamma_max or increase the budget"
        )
    Xv, ev_all = rows
    if keep_seen:  # merged non-dominated generation by generation
        keep = np.ones(len(Xv), bool)
    else:
        keep = np.asarray(nondominated_mask(jnp.asarray(ev_all.F), jnp.ones(len(Xv), bool)))
    # deduplicate identical parameter vectors (the same point archived by two runs)
    idx = np.flatnonzero(keep)
    _, first = np.unique(Xv[idx], axis=0, return_index=True)
    idx = idx[np.sort(first)]
    front_x = Xv[idx]
    front = jax.tree_util.tree_map(lambda a: a[idx], ev_all)
    limited, within = apply_limits(front.F, cfg.selection.limits)
    if not within.any():  # nothing passes: keep the whole front (the report says so)
        within = np.ones(len(front.F), bool)
    rows = np.flatnonzero(within)
    k = min(cfg.mode.reduce_to, len(rows))
    reduced_index, _ = reduce_front(front.F[rows], k=k)
    reduced_index = rows[np.asarray(reduced_index)[:k]]
    pick = select(front.F[reduced_index], cfg.selection.rule, cfg.selection.priorities)
    timings["total_s"] = time.perf_counter() - t0
    return DesignResult(
        config=cfg,
        problem=problem,
        state=state,
        front_x=front_x,
        front=front,
        reduced_index=reduced_index,
        selected=int(reduced_index[pick]),
        timings=timings,
        hv_ref=hv_ref,
        limited=limited,
        targets=aim.summary() if aim is not None else (),
    )
