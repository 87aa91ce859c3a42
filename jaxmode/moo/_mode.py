"""MODE: functional, vectorized multiobjective differential evolution (default, spMODE, GDE3).

:meth:`MODEConfig.default` is the default engine (self-adaptive DE with (μ + λ) survival,
:mod:`._survival`); :meth:`MODEConfig.paper` is the paper's spMODE, described next.

The optimizer of the paper (Section IV, ref. [22]): DE/rand/1/bin variation, one-to-one
parent/trial selection under constraint domination, and an external archive of feasible
non-dominated solutions pruned by spherical pruning — the spMODE algorithm of Reynoso-Meza,
Sanchis, Blasco & Martínez (EvoApplications 2010). GDE3 selection (Kukkonen & Lampinen, CEC
2005) is offered as an option to cross-check against pymoo/pymoode.

API, in the style of evosax (everything functional, the state an immutable pytree):

``init(key, config, bounds) -> state``
    samples the initial population (uniform in the box); nothing is evaluated yet.
``ask(key, state) -> (trials, state)``
    the first time (``state.generation == 0``) returns the initial population itself, so the
    first ``tell`` evaluates it; afterwards DE/rand/1/bin trial vectors.
``tell(trials, F, G, state) -> state``
    objectives ``F [pop, n_obj]`` (minimized) and constraints ``G [pop, n_con]`` (feasible
    when ``<= 0``) of the trials: selection, archive update, metrics.

So one generation is always ``ask → evaluate → tell`` and the first generation is the
evaluation of the initial population: ``n_gen`` DE generations cost ``pop · (n_gen + 1)``
evaluations. :class:`MODEConfig` holds the static sizes (hashable, a ``jit`` static
argument); the traced numbers F and CR live in ``state.params`` so they can be vmapped over.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._archive import (
    Archive,
    archive_empty,
    archive_update,
    constraint_dominates,
    crowding_distance,
    nondominated_rank,
    violation,
)
from ._hypervolume import hypervolume, hypervolume_mc
from ._survival import NICHINGS as _NICHINGS
from ._survival import reference_directions, survive

Array = jax.Array

__all__ = [
    "PAPER_N_GEN",
    "PAPER_N_REDUCED",
    "GenerationInfo",
    "MODEConfig",
    "MODEMetrics",
    "MODEParams",
    "MODERun",
    "MODEState",
    "ENGINES",
    "ask",
    "init",
    "run",
    "run_scan",
    "tell",
]

PAPER_N_GEN = 10  # paper Section IV: "generation size G = 10"
PAPER_N_REDUCED = 5  # "the final fifty non-dominated solutions ... reduced to five"

_SELECTIONS = ("spmode", "gde3", "survival")
_ADAPTS = ("none", "jde")
_VARIATIONS = ("rand1", "pbest1", "mix")
_BOUND_RULES = ("clip", "midpoint", "reflect")
ENGINES = ("default", "spmode")

# jDE (Brest, Greiner, Bošković, Žumer & Maučec, IEEE TEC 10(6), 2006, eq. 4-5): each member
# carries its own F and CR; a trial draws a fresh F in [F_l, F_l + F_u] with probability τ1 and
# a fresh CR in [0, 1] with probability τ2, and keeps its parent's otherwise
_JDE_TAU1 = 0.1
_JDE_TAU2 = 0.1
_JDE_FL = 0.1
_JDE_FU = 0.9


@dataclasses.dataclass(frozen=True)
class MODEConfig:
    """Static settings of a MODE run (hashable; sizes fixed at construction).

    Parameters
    ----------
    n_var, n_obj : int
        Decision variables and objectives.
    n_con : int
        Constraints (``0`` allowed).
    pop_size : int
        Population size (``>= 4``: DE/rand/1 needs three others).
    archive_size : int
        Capacity ``N_front`` of the external archive.
    alpha : int
        Spherical-pruning sectors per hyperspherical angle.
    selection : {'spmode', 'gde3', 'survival'}
        ``'spmode'``: the trial replaces its parent if it constraint-dominates it, or if neither
        dominates the other and the trial entered the archive (so the population follows the
        archive along the front instead of freezing, which in many objectives, where few
        trials dominate their parent, leaves the front's gaps unexplored). ``'gde3'``: the
        trial replaces a parent it constraint-dominates, is dropped if the parent dominates
        it, and otherwise both stay; the ``2·pop`` pool is cut back to ``pop`` by
        non-domination rank and crowding. ``'survival'`` (the default engine,
        :meth:`MODEConfig.default`): (μ + λ) survival of parents and trials by constraint-
        domination rank, the cut front thinned by least hypervolume contribution for 2
        objectives and for 3 or more by ``niching`` (:mod:`jaxmode.moo._survival`).
    F, CR : float
        Default DE scale factor and crossover rate, copied into ``state.params`` (traced).
    p_archive : float
        Default probability that the base vector of DE/rand/1 is drawn from the archive
        instead of the population (spMODE draws its parents from population and archive);
        copied into ``state.params``. ``0`` is textbook DE/rand/1. The default engine uses
        ``0.5`` for the rand/1 trials of ``variation='mix'``.
    bound_rule : {'clip', 'midpoint', 'reflect'}
        Repair of a trial component outside ``[lower, upper]``: ``'clip'`` saturates it (the
        default: optima on a bound, as in ZDT1 or at DTLZ2's front edges, are reached exactly);
        ``'midpoint'`` sets it halfway between the violated bound and the target parent's value
        (bounce-back; it never lands exactly on a bound, which matters where a bound of 0
        makes a weight vanish, as in the UUV problem); ``'reflect'`` mirrors it into the box.
    prune_norm : float
        p of the p-norm of the normalized objectives that picks the point kept in each sector
        (1, 2 or inf).
    tradeoff : float
        Archive filter: ``0`` keeps the Pareto non-dominated points; ``t`` in (0, 0.5) uses
        α-domination (Ikeda et al. 2001) on normalized objectives, which also drops points that
        are non-dominated only through a gain smaller than ``t/(1-t)`` times their losses (in
        5 objectives such points stay far from the front; ``0.05`` removes them).
    hv_ref : tuple of float, optional
        Reference point of the hypervolume metric; ``None`` disables it (metric ``hv`` = 0).
    n_mc : int
        Monte Carlo samples of the in-JAX hypervolume estimate.
    variation : {'rand1', 'pbest1', 'mix'}
        ``'rand1'``: DE/rand/1 (spMODE). ``'pbest1'``: DE/current-to-pbest/1, the elite a
        random archive member (JADE, Zhang & Sanderson 2009). ``'mix'`` (the default
        engine): each member carries one of the two strategies (``state.Si``: pbest/1 where
        true), drawn half and half at the start; with ``adapt='jde'`` a trial keeps its
        parent's strategy or, with probability τ = 0.1, draws one afresh, the way jDE adapts F
        and CR, so survival keeps the strategy that produces survivors on the problem at hand
        (without ``'jde'`` every trial draws it afresh).
    pm_eta : float
        Distribution index of polynomial mutation applied after crossover (rate 1/n_var);
        ``0`` (default) disables it.
    niching : {'sde', 'refdirs'}
        How ``'survival'`` cuts a front with 3 or more objectives: ``'sde'`` (default)
        removes, one at a time, the point whose nearest neighbours after the shift of
        SPEA2+SDE are closest (``sde_k`` of them; Li, Yang & Liu, IEEE TEC 18(3), 2014);
        ``'refdirs'`` is NSGA-III niching on Das–Dennis reference directions (the default
        engine's rule until 2026-12-22).
    sde_k : int
        Neighbours in the density of ``niching='sde'``: the point removed is the one with the
        least sum of its ``sde_k`` nearest shifted distances. ``1`` (the default here) is
        SPEA2+SDE's nearest neighbour; the default engine uses ``3`` (since 2026-12-24).
    adapt : {'none', 'jde'}
        ``'none'``: every trial uses ``params.F`` and ``params.CR``. ``'jde'``: self-adaptive
        F and CR per member (Brest et al., IEEE TEC 2006), initialized uniformly in
        [0.1, 1] and [0, 1]; ``params.F`` / ``params.CR`` are then unused.

    Examples
    --------
    >>> cfg = MODEConfig(n_var=30, n_obj=2, pop_size=80, archive_size=100, alpha=100)
    >>> MODEConfig.paper().pop_size
    80
    """

    n_var: int
    n_obj: int
    n_con: int = 0
    pop_size: int = 80
    archive_size: int = 50
    alpha: int = 50
    selection: str = "spmode"
    F: float = 0.5
    CR: float = 0.5
    p_archive: float = 0.0
    bound_rule: str = "clip"
    prune_norm: float = 2.0
    tradeoff: float = 0.0
    hv_ref: tuple[float, ...] | None = None
    n_mc: int = 4096
    adapt: str = "none"
    variation: str = "rand1"
    pm_eta: float = 0.0
    niching: str = "sde"
    sde_k: int = 1

    def __post_init__(self):
        for name in ("n_var", "n_obj", "pop_size", "archive_size", "alpha", "n_mc", "sde_k"):
            v = getattr(self, name)
            if not isinstance(v, int | np.integer) or isinstance(v, bool) or v < 1:
                raise ValueError(f"MODEConfig.{name} must be a positive integer, got {v!r}")
        if not isinstance(self.n_con, int | np.integer) or self.n_con < 0:
            raise ValueError(f"MODEConfig.n_con must be a non-negative integer, got {self.n_con}")
        if self.pop_size < 4:
            raise ValueError(f"MODEConfig.pop_size must be >= 4 for DE/rand/1, got {self.pop_size}")
        if self.sde_k > self.pop_size:
            raise ValueError(
                f"MODEConfig.sde_k must be <= pop_size ({self.pop_size}), got {self.sde_k}"
            )
        if self.archive_size < self.n_obj:
            raise ValueError("MODEConfig.archive_size must be >= n_obj (the extremes are kept)")
        if self.selection not in _SELECTIONS:
            raise ValueError(f"MODEConfig.selection must be one of {_SELECTIONS}")
        if self.variation not in _VARIATIONS:
            raise ValueError(f"MODEConfig.variation must be one of {_VARIATIONS}")
        if not (self.pm_eta >= 0.0 and math.isfinite(self.pm_eta)):
            raise ValueError(f"MODEConfig.pm_eta must be finite and >= 0, got {self.pm_eta}")
        if self.niching not in _NICHINGS:
            raise ValueError(f"MODEConfig.niching must be one of {_NICHINGS}")
        if self.adapt not in _ADAPTS:
            raise ValueError(f"MODEConfig.adapt must be one of {_ADAPTS}")
        if self.bound_rule not in _BOUND_RULES:
            raise ValueError(f"MODEConfig.bound_rule must be one of {_BOUND_RULES}")
        if self.prune_norm not in (1.0, 2.0, math.inf):
            raise ValueError(f"MODEConfig.prune_norm must be 1, 2 or inf, got {self.prune_norm}")
        if not (0.0 < self.F <= 2.0):
            raise ValueError(f"MODEConfig.F must lie in (0, 2], got {self.F}")
        if not (0.0 <= self.CR <= 1.0):
            raise ValueError(f"MODEConfig.CR must lie in [0, 1], got {self.CR}")
        if not (0.0 <= self.p_archive <= 1.0):
            raise ValueError(f"MODEConfig.p_archive must lie in [0, 1], got {self.p_archive}")
        if not (0.0 <= self.tradeoff < 0.5):
            raise ValueError(f"MODEConfig.tradeoff must lie in [0, 0.5), got {self.tradeoff}")
        if self.hv_ref is not None:
            ref = tuple(float(r) for r in self.hv_ref)
            if len(ref) != self.n_obj or not all(math.isfinite(r) for r in ref):
                raise ValueError(f"MODEConfig.hv_ref must be {self.n_obj} finite numbers")
            object.__setattr__(self, "hv_ref", ref)

    @classmethod
    def default(cls, n_var: int, n_obj: int, n_con: int = 0, **overrides) -> MODEConfig:
        """The default engine: a self-adapted choice per member between
        DE/current-to-pbest/1/bin (elite from the archive) and DE/rand/1/bin (base vector from
        the archive half of the time), jDE self-adaptive F and CR, polynomial mutation (η 20,
        rate 1/n_var), (μ + λ) survival by constraint-domination rank with
        hypervolume-contribution (2 objectives) or SPEA2+SDE (3 or more) truncation, and the
        spMODE archive beside it, of one population unless ``archive_size`` is given.

        Chosen by measurement against pymoo's NSGA-II, NSGA-III, MOEA/D, SMS-EMOA and
        pymoode's GDE3 (``benchmarks/suite.py``); the same settings for every problem class.

        Examples
        --------
        >>> cfg = MODEConfig.default(n_var=12, n_obj=3)
        >>> cfg.selection, cfg.adapt, cfg.archive_size == cfg.pop_size
        ('survival', 'jde', True)
        """
        # variation 'mix' since 2026-12-23 ('pbest1' before): on the issue-16 suite (31
        # problems, 5 seeds) 23 problems won instead of 21 and the lowest ratio to the best
        # peer 0.977 instead of 0.952; neither strategy alone does both (README "Search engine").
        # sde_k 3 since 2026-12-24 (1 before): of 10 seeds of the suite, 25 problems won
        # instead of 22 and the lowest ratio to the best peer 0.981 instead of 0.953 (README
        # "Suite"; 2 and 4 neighbours were measured too)
        base = dict(
            selection="survival",
            adapt="jde",
            variation="mix",
            p_archive=0.5,
            pm_eta=20.0,
            bound_rule="clip",
            sde_k=3,
        )
        base.update(overrides)
        # the archive (elite and base vectors) holds one population unless set: the suite
        # chose the settings so (archive_size = pop), and the UUV design gains by it (README
        # "The budget as one run"; 50, the class default, is spMODE's "50 kept")
        base.setdefault(
            "archive_size", base.get("pop_size", cls.__dataclass_fields__["pop_size"].default)
        )
        return cls(n_var=n_var, n_obj=n_obj, n_con=n_con, **base)

    @classmethod
    def engine(cls, name: str, n_var: int, n_obj: int, n_con: int = 0, **overrides) -> MODEConfig:
        """A named engine: ``'default'`` (:meth:`default`) or ``'spmode'`` (:meth:`paper`).

        Examples
        --------
        >>> MODEConfig.engine("spmode", 12, 5, 2).selection
        'spmode'
        """
        if name == "default":
            return cls.default(n_var, n_obj, n_con, **overrides)
        if name == "spmode":
            return cls.paper(n_var, n_obj, n_con, **overrides)
        raise ValueError(f"engine must be one of {ENGINES}, got {name!r}")

    @classmethod
    def paper(cls, n_var: int = 12, n_obj: int = 5, n_con: int = 2, **overrides) -> MODEConfig:
        """The paper's settings (Section IV): pop 80, CR 0.5, F 0.5, α 50, 50 kept.

        Bounds are repaired by ``'midpoint'``: the UUV decision bounds start at 0, where a
        weight vanishes, so trials are kept off the bound instead of clipped onto it. Run it
        for :data:`PAPER_N_GEN` = 10 generations and reduce the archive to
        :data:`PAPER_N_REDUCED` = 5 with :func:`jaxmode.reduce_front`. The UUV problem has 12
        decision variables, 5 objectives and 2 constraints (γ_min ≤ 3, ν-gap margin).
        """
        base = dict(
            pop_size=80,
            archive_size=50,
            alpha=50,
            F=0.5,
            CR=0.5,
            selection="spmode",
            bound_rule="midpoint",
        )
        base.update(overrides)
        return cls(n_var=n_var, n_obj=n_obj, n_con=n_con, **base)


class MODEParams(NamedTuple):
    """Traced DE numbers (scalars); replace them in ``state.params`` to vmap over settings."""

    F: Array  # scale factor
    CR: Array  # crossover rate
    p_archive: Array  # probability of an archive base vector


class MODEMetrics(NamedTuple):
    """Per-generation metrics, computed inside the jitted ``tell``."""

    generation: Array  # int, number of tells so far (1 after the initial population)
    n_evals: Array  # int, evaluations so far
    archive_size: Array  # int, valid archive entries
    feasible_frac: Array  # fraction of the batch just told that is feasible and finite
    hv: Array  # Monte Carlo hypervolume of the archive at config.hv_ref (0 if unset)
    best: Array  # [n_obj], best archived value of each objective (+inf if archive empty)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class MODEState:
    """Immutable state of a MODE run (a pytree; ``config`` is static metadata)."""

    config: MODEConfig = dataclasses.field(metadata=dict(static=True))
    params: MODEParams
    lower: Array  # [n_var]
    upper: Array  # [n_var]
    x: Array  # [pop, n_var], population
    F: Array  # [pop, n_obj], +inf until evaluated or where not finite
    G: Array  # [pop, n_con], +inf until evaluated or where not finite
    v: Array  # [pop], total constraint violation (0 feasible, +inf non-finite)
    archive: Archive
    Fi: Array  # [pop], jDE scale factor of each member (``params.F`` unless adapt='jde')
    CRi: Array  # [pop], jDE crossover rate of each member
    tFi: Array  # [pop], F of the trials of the last ask (carried to tell)
    tCRi: Array  # [pop], CR of the trials of the last ask
    Si: Array  # [pop] bool, member's strategy is current-to-pbest/1 (variation 'mix')
    tSi: Array  # [pop] bool, strategy of the trials of the last ask
    generation: Array  # int32 scalar, number of tells
    n_evals: Array  # int32 scalar
    hv_u: Array  # [n_mc, n_obj] fixed uniform samples of the MC hypervolume ([0, n_obj] if off)
    metrics: MODEMetrics


def _check_bounds(bounds, n_var: int) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(bounds, tuple | list) or len(bounds) != 2:
        raise ValueError("bounds must be a pair (lower, upper) of arrays of shape (n_var,)")
    lo, hi = (np.asarray(b, dtype=np.float64) for b in bounds)
    for name, b in (("lower", lo), ("upper", hi)):
        if b.shape != (n_var,):
            raise ValueError(f"bounds {name} must have shape ({n_var},), got {b.shape}")
        if not np.all(np.isfinite(b)):
            raise ValueError(f"bounds {name} must be finite")
    bad = np.flatnonzero(~(lo < hi))
    if bad.size:
        raise ValueError(f"bounds must satisfy lower < upper; violated at indices {bad.tolist()}")
    return lo, hi


def _is_traced(*xs) -> bool:
    return any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(xs))


def _metrics(state: MODEState, feasible_frac: Array) -> MODEMetrics:
    cfg, a = state.config, state.archive
    if cfg.hv_ref is None:
        hv = jnp.zeros(())
    else:
        hv = hypervolume_mc(a.F, a.valid, jnp.asarray(cfg.hv_ref), state.hv_u)
    return MODEMetrics(
        generation=state.generation,
        n_evals=state.n_evals,
        archive_size=jnp.sum(a.valid).astype(jnp.int32),
        feasible_frac=feasible_frac,
        hv=hv,
        best=jnp.min(jnp.where(a.valid[:, None], a.F, jnp.inf), axis=0),
    )


def init(key: Array, config: MODEConfig, bounds) -> MODEState:
    """Initial state: a population sampled uniformly in the box, not yet evaluated.

    Parameters
    ----------
    key : jax.random key
    config : MODEConfig
    bounds : (lower, upper)
        Arrays of shape ``(n_var,)``, finite, ``lower < upper`` (checked on the host when
        concrete).

    Returns
    -------
    MODEState
        ``generation == 0``: the next :func:`ask` returns the initial population.

    Raises
    ------
    TypeError
        If ``config`` is not a :class:`MODEConfig`.
    ValueError
        If ``bounds`` has the wrong shape, is not finite or is upside down.

    Examples
    --------
    >>> import jax, jax.numpy as jnp
    >>> from jaxmode import MODEConfig, mode_init, mode_ask, mode_tell
    >>> from jaxmode.moo.problems import zdt1
    >>> p = zdt1(5)
    >>> cfg = MODEConfig(n_var=5, n_obj=2, pop_size=8, archive_size=8)
    >>> state = mode_init(jax.random.key(0), cfg, p.bounds)
    >>> for g in range(3):
    ...     x, state = mode_ask(jax.random.key(g), state)
    ...     state = mode_tell(x, *p.evaluate(x), state)
    >>> int(state.generation), int(state.n_evals)
    (3, 24)
    """
    if not isinstance(config, MODEConfig):
        raise TypeError(f"config must be a MODEConfig, got {type(config).__name__}")
    if _is_traced(bounds):
        lo, hi = (jnp.asarray(b, dtype=jnp.float64) for b in bounds)
    else:
        lo, hi = (jnp.asarray(b) for b in _check_bounds(bounds, config.n_var))
    cfg = config
    n_mc = cfg.n_mc if cfg.hv_ref is not None else 0
    # one uniform draw for the population and the Monte Carlo samples (see ask)
    u = jax.random.uniform(key, (cfg.pop_size * cfg.n_var + n_mc * cfg.n_obj,))
    x = lo + u[: cfg.pop_size * cfg.n_var].reshape(cfg.pop_size, cfg.n_var) * (hi - lo)
    hv_u = u[cfg.pop_size * cfg.n_var :].reshape(n_mc, cfg.n_obj)
    archive = archive_empty(cfg.archive_size, cfg.n_var, cfg.n_obj, cfg.n_con)
    if cfg.adapt == "jde":
        # a separate stream, so the population matches that of the other engines
        uj = jax.random.uniform(jax.random.fold_in(key, 1), (2, cfg.pop_size))
        Fi, CRi = _JDE_FL + _JDE_FU * uj[0], uj[1]
    else:
        Fi = jnp.full(cfg.pop_size, cfg.F, jnp.float64)
        CRi = jnp.full(cfg.pop_size, cfg.CR, jnp.float64)
    # the strategy of each member under variation 'mix': a third stream, half of each
    Si = jax.random.uniform(jax.random.fold_in(key, 2), (cfg.pop_size,)) < 0.5
    zero = jnp.zeros((), jnp.int32)
    metrics = MODEMetrics(
        generation=zero,
        n_evals=zero,
        archive_size=zero,
        feasible_frac=jnp.zeros(()),
        hv=jnp.zeros(()),
        best=jnp.full(cfg.n_obj, jnp.inf, jnp.float64),
    )
    return MODEState(
        config=cfg,
        params=MODEParams(
            F=jnp.asarray(cfg.F, jnp.float64),
            CR=jnp.asarray(cfg.CR, jnp.float64),
            p_archive=jnp.asarray(cfg.p_archive, jnp.float64),
        ),
        lower=lo,
        upper=hi,
        x=x,
        # explicit dtypes: a Python-scalar fill is weakly typed, tell's outputs are not, and a
        # weak-typed first state made ask and tell compile twice (12-25 s more per design)
        F=jnp.full((cfg.pop_size, cfg.n_obj), jnp.inf, jnp.float64),
        G=jnp.full((cfg.pop_size, cfg.n_con), jnp.inf, jnp.float64),
        v=jnp.full(cfg.pop_size, jnp.inf, jnp.float64),
        archive=archive,
        Fi=Fi,
        CRi=CRi,
        tFi=Fi,
        tCRi=CRi,
        Si=Si,
        tSi=Si,
        generation=zero,
        n_evals=zero,
        hv_u=hv_u,
        metrics=metrics,
    )


def _draw_excluding(u: Array, excluded: list[Array]) -> Array:
    """Map ``u``, uniform in ``[0, n - k)``, to a uniform integer of ``{0..n-1}`` minus the
    ``k`` distinct values ``excluded``: step it over them in increasing order (no rejection)."""
    ex = list(excluded)
    # sorting network for k <= 3 (cheaper to compile than a sort op under vmap)
    for i in range(len(ex)):
        for j in range(len(ex) - 1 - i):
            ex[j], ex[j + 1] = jnp.minimum(ex[j], ex[j + 1]), jnp.maximum(ex[j], ex[j + 1])
    for s in ex:
        u = u + (u >= s)
    return u


class _DEDraws(NamedTuple):
    """Random numbers of one DE/rand/1/bin trial (drawn for the whole population at once)."""

    u1: Array  # int in [0, pop-1)
    u2: Array  # int in [0, pop-2)
    u3: Array  # int in [0, pop-3)
    slot_u: Array  # uniform [0, 1): which valid archive member
    arch_u: Array  # uniform [0, 1): archive base vector if < p_archive
    j_rand: Array  # int in [0, n_var): the forced gene
    cross_u: Array  # [n_var] uniform [0, 1)
    F: Array  # scale factor of this trial
    CR: Array  # crossover rate of this trial
    pbest: Array  # bool: this trial uses current-to-pbest/1 (variation 'mix')


def _de_trial(i: Array, d: _DEDraws, state: MODEState) -> Array:
    """DE/rand/1/bin trial vector for target ``i`` (one sample; vmapped over ``i``).

    v = x_r1 + F (x_r2 − x_r3) with r1, r2, r3 distinct and ≠ i (Storn & Price 1997); with
    probability ``p_archive`` the base vector is a uniformly drawn archive member instead of
    x_r1. With ``variation='pbest1'`` v is DE/current-to-pbest/1's instead, and with
    ``'mix'`` the trial's strategy (``d.pbest``) picks one of the two. Binomial crossover
    takes each gene from v with probability CR, and gene j_rand always, so the trial differs
    from its parent.
    """
    cfg, p = state.config, state.params
    r1 = _draw_excluding(d.u1, [i])
    r2 = _draw_excluding(d.u2, [i, r1])
    r3 = _draw_excluding(d.u3, [i, r1, r2])
    a = state.archive
    n_valid = jnp.sum(a.valid)
    # the u-th valid archive slot (valid slots are packed first, but do not rely on it)
    u = jnp.minimum(jnp.floor(d.slot_u * n_valid), jnp.maximum(n_valid - 1, 0))
    slot = jnp.argmax(jnp.cumsum(a.valid) > u)
    use_arch = (d.arch_u < p.p_archive) & (n_valid > 0)
    if cfg.variation in ("pbest1", "mix"):
        # DE/current-to-pbest/1 (Zhang & Sanderson, JADE, IEEE TEC 13(5), 2009, eq. 7) with
        # the elite drawn from the archive of non-dominated feasible points (the population
        # member r3 while the archive is empty)
        best = jnp.where(n_valid > 0, a.x[slot], state.x[r3])
        v = state.x[i] + d.F * (best - state.x[i]) + d.F * (state.x[r1] - state.x[r2])
    if cfg.variation in ("rand1", "mix"):
        base = jnp.where(use_arch, a.x[slot], state.x[r1])
        vr = base + d.F * (state.x[r2] - state.x[r3])
        v = vr if cfg.variation == "rand1" else jnp.where(d.pbest, v, vr)
    cross = (d.cross_u < d.CR) | (jnp.arange(cfg.n_var) == d.j_rand)
    t = jnp.where(cross, v, state.x[i])
    lo, hi, xi = state.lower, state.upper, state.x[i]
    if cfg.bound_rule == "midpoint":
        t = jnp.where(t < lo, 0.5 * (lo + xi), jnp.where(t > hi, 0.5 * (hi + xi), t))
    elif cfg.bound_rule == "reflect":
        w = hi - lo
        y = jnp.mod(t - lo, 2.0 * w)  # periodic reflection handles far excursions too
        t = lo + jnp.where(y > w, 2.0 * w - y, y)
    return jnp.clip(t, lo, hi)  # also guards rounding at the bounds


def _polynomial_mutation(x, u_apply, u, lo, hi, eta):
    """Polynomial mutation of each gene with probability 1/n_var (Deb & Goyal 1996; the
    bounded form of Deb & Deb, IJAISC 4(1), 2014, eq. 10-11, as in NSGA-II and pymoo's PM).

    Added after DE crossover to keep a little per-coordinate exploration when the population's
    differences have collapsed in some variables (multimodal distance functions, as DTLZ3's).
    """
    w = hi - lo
    d1 = (x - lo) / w
    d2 = (hi - x) / w
    p = 1.0 / (eta + 1.0)
    lo_side = u < 0.5
    val_lo = 2.0 * u + (1.0 - 2.0 * u) * (1.0 - d1) ** (eta + 1.0)
    val_hi = 2.0 * (1.0 - u) + 2.0 * (u - 0.5) * (1.0 - d2) ** (eta + 1.0)
    dq = jnp.where(lo_side, val_lo**p - 1.0, 1.0 - val_hi**p)
    y = jnp.clip(x + dq * w, lo, hi)
    return jnp.where(u_apply < 1.0 / x.shape[1], y, x)


@jax.jit
def ask(key: Array, state: MODEState) -> tuple[Array, MODEState]:
    """Points to evaluate next: the initial population first, then DE trial vectors
    (``config.variation``: rand/1, current-to-pbest/1 or each member's strategy, binomial
    crossover, optional polynomial mutation).

    Parameters
    ----------
    key : jax.random key
        Its draws are discarded when ``state.generation == 0`` (the trials are the initial
        population; the trial parameters drawn with them are what the first tell stores).
    state : MODEState

    Returns
    -------
    (trials, state) : (Array  # [pop, n_var], MODEState)
        Every trial lies inside the bounds. The state differs only in the trials' own
        parameters (``tFi``, ``tCRi``, ``tSi``), which :func:`tell` gives to the survivors.

    Jitted (the configuration is static metadata of the state); inside ``lax.scan`` or a
    larger ``jit`` it is inlined.
    """
    cfg = state.config
    n, nv = cfg.pop_size, cfg.n_var
    jde = cfg.adapt == "jde"
    # a single uniform draw for everything (threefry kernels are slow to compile on CPU);
    # an integer in [0, m) is floor(m u), whose bias for float64 u is below 2^-52 m
    pm = cfg.pm_eta > 0.0
    mix = cfg.variation == "mix"
    u = jax.random.uniform(key, (n, nv + (10 if jde else 6) + (2 * nv if pm else 0) + 2 * mix))
    to_int = lambda col, m: jnp.minimum(jnp.floor(u[:, col] * m), m - 1).astype(jnp.int32)  # noqa: E731
    draws = _DEDraws(
        u1=to_int(0, n - 1),
        u2=to_int(1, n - 2),
        u3=to_int(2, n - 3),
        slot_u=u[:, 3],
        arch_u=u[:, 4],
        j_rand=to_int(5, nv),
        cross_u=u[:, 6 : 6 + nv],
        F=jnp.broadcast_to(state.params.F, (n,)),
        CR=jnp.broadcast_to(state.params.CR, (n,)),
        pbest=jnp.zeros(n, bool),
    )
    if mix:  # the strategy, self-adapted as jDE adapts F and CR: kept, or redrawn with τ
        redraw = u[:, -2] < _JDE_TAU1 if jde else jnp.ones(n, bool)
        tS = jnp.where(redraw, u[:, -1] < 0.5, state.Si)
        draws = draws._replace(pbest=tS)
        state = dataclasses.replace(state, tSi=tS)
    if jde:  # jDE eq. (4)-(5): a trial keeps its parent's F / CR or draws new ones
        c = 6 + nv
        tF = jnp.where(u[:, c] < _JDE_TAU1, _JDE_FL + _JDE_FU * u[:, c + 1], state.Fi)
        tCR = jnp.where(u[:, c + 2] < _JDE_TAU2, u[:, c + 3], state.CRi)
        draws = draws._replace(F=tF, CR=tCR)
        state = dataclasses.replace(state, tFi=tF, tCRi=tCR)
    trials = jax.vmap(_de_trial, in_axes=(0, 0, None))(jnp.arange(n), draws, state)
    if pm:
        c = nv + (10 if jde else 6)
        trials = _polynomial_mutation(
            trials,
            u[:, c : c + nv],
            u[:, c + nv : c + 2 * nv],
            state.lower,
            state.upper,
            cfg.pm_eta,
        )
    trials = jnp.where(state.generation == 0, state.x, trials)
    return trials, state


def _ref_dirs(cfg: MODEConfig) -> np.ndarray | None:
    """Reference directions of the survival niching (static; none for 2 objectives and for
    the SDE truncation)."""
    if cfg.n_obj == 2 or cfg.niching != "refdirs":
        return None
    return reference_directions(cfg.n_obj, cfg.pop_size)


# Each selection rule returns the survivors as indices into the pool ``[parents; trials]``
# (``2 pop`` rows): ``tell`` gathers every per-member array (x, F, G, v and the member's own F,
# CR and strategy) with them, so a member's parameters always travel with it.


def _select_spmode(F, v, tF, tv, archived):
    # the trial wins if it constraint-dominates its parent, or if neither dominates the other
    # and the trial entered the archive (it then is a non-dominated, pruned-in point, so the
    # population follows the archive into the sectors it covers)
    trial_wins = constraint_dominates(tF, tv, F, v)
    parent_wins = constraint_dominates(F, v, tF, tv)
    keep = ~(trial_wins | (~parent_wins & archived))
    i = jnp.arange(F.shape[0])
    return jnp.where(keep, i, F.shape[0] + i)


def _select_gde3(F, v, tF, tv, pop):
    trial_wins = constraint_dominates(tF, tv, F, v)
    parent_wins = constraint_dominates(F, v, tF, tv)
    pF = jnp.concatenate([F, tF])
    pv = jnp.concatenate([v, tv])
    alive = jnp.concatenate([~trial_wins, ~parent_wins])
    rank = nondominated_rank(pF, pv, alive)
    crowd = crowding_distance(pF, rank, alive & (pv == 0.0))
    # lexicographic: alive first, then rank, then larger crowding (ties: lower index)
    return jnp.lexsort((-crowd, rank, ~alive))[:pop]


@jax.jit
def tell(trials: Array, F: Array, G: Array, state: MODEState) -> MODEState:
    """Take the evaluations of the trials: selection, archive update, metrics.

    Parameters
    ----------
    trials : Array  # [pop, n_var], as returned by :func:`ask`
    F : Array  # [pop, n_obj], minimized
    G : Array  # [pop, n_con], feasible when <= 0
    state : MODEState

    Returns
    -------
    MODEState
        With ``generation`` and ``n_evals`` advanced and ``metrics`` of this generation.
        Non-finite objectives or constraints make a point infeasible with violation ``+inf``
        (stored as ``+inf``, never NaN); such points never enter the archive.

    Raises
    ------
    ValueError
        If an array has the wrong shape (checked at trace time).
    """
    cfg = state.config
    shapes = {
        "trials": (trials, (cfg.pop_size, cfg.n_var)),
        "F": (F, (cfg.pop_size, cfg.n_obj)),
        "G": (G, (cfg.pop_size, cfg.n_con)),
    }
    for name, (a, shape) in shapes.items():
        if tuple(jnp.shape(a)) != shape:
            raise ValueError(f"{name} must have shape {shape}, got {tuple(jnp.shape(a))}")
    trials = jnp.asarray(trials, jnp.float64)
    F = jnp.asarray(F, jnp.float64)
    G = jnp.asarray(G, jnp.float64)
    tv = violation(F, G)
    tF = jnp.where(jnp.isfinite(F), F, jnp.inf)
    tG = jnp.where(jnp.isfinite(G), G, jnp.inf)
    first = state.generation == 0
    archive, archived = archive_update(
        state.archive, trials, tF, tG, cfg.alpha, cfg.prune_norm, cfg.tradeoff
    )

    if cfg.selection == "spmode":
        order = _select_spmode(state.F, state.v, tF, tv, archived)
    elif cfg.selection == "gde3":
        order = _select_gde3(state.F, state.v, tF, tv, cfg.pop_size)
    else:
        pF = jnp.concatenate([state.F, tF])
        pv = jnp.concatenate([state.v, tv])
        order = survive(pF, pv, cfg.pop_size, _ref_dirs(cfg), cfg.niching, cfg.sde_k)
    # the first tell takes the initial population whole
    order = jnp.where(first, cfg.pop_size + jnp.arange(cfg.pop_size), order)

    def survivors(parents, trial_rows):
        return jnp.concatenate([parents, trial_rows])[order]

    nx, nF, nG, nv = (
        survivors(a, t) for a, t in ((state.x, trials), (state.F, tF), (state.G, tG), (state.v, tv))
    )
    nFi, nCRi, nSi = (
        survivors(a, t)
        for a, t in ((state.Fi, state.tFi), (state.CRi, state.tCRi), (state.Si, state.tSi))
    )

    new = dataclasses.replace(
        state,
        x=nx,
        F=nF,
        G=nG,
        v=nv,
        archive=archive,
        Fi=nFi,
        CRi=nCRi,
        Si=nSi,
        generation=state.generation + 1,
        n_evals=state.n_evals + cfg.pop_size,
    )
    feasible_frac = jnp.mean((tv == 0.0).astype(jnp.float64))
    return dataclasses.replace(new, metrics=_metrics(new, feasible_frac))


# --------------------------------------------------------------------------- whole runs


def _generation(state: MODEState, key: Array, evaluate: Callable) -> MODEState:
    trials, state = ask(key, state)
    F, G = evaluate(trials)
    return tell(trials, F, G, state)


_generation_jit = jax.jit(_generation, static_argnames="evaluate")
_init_jit = jax.jit(init, static_argnums=1)


def _keys(key: Array) -> tuple[Array, Array]:
    """The key schedule shared by :func:`run` and :func:`run_scan` (so both give the same
    bits): ``init`` gets the first half of ``split(key)``, generation ``g`` (0 = the initial
    population) gets ``fold_in(second half, g)``."""
    k_init, k_loop = jax.random.split(key)
    return k_init, k_loop


def _check_evaluate(evaluate) -> None:
    if not callable(evaluate):
        raise TypeError(f"evaluate must be callable X[pop, n_var] -> (F, G), got {evaluate!r}")


def _check_n_gen(n_gen) -> int:
    if not isinstance(n_gen, int | np.integer) or isinstance(n_gen, bool) or n_gen < 0:
        raise ValueError(f"n_gen must be a non-negative integer, got {n_gen!r}")
    return int(n_gen)


def _run_scan_inner(key, bounds, config, evaluate, n_gen):
    k_init, k_loop = _keys(key)
    state = init(k_init, config, bounds)

    def body(st, g):
        st = _generation(st, jax.random.fold_in(k_loop, g), evaluate)
        return st, st.metrics

    return jax.lax.scan(body, state, jnp.arange(n_gen + 1))


_run_scan_jit = jax.jit(_run_scan_inner, static_argnames=("config", "evaluate", "n_gen"))


def run_scan(
    key: Array, config: MODEConfig, bounds, evaluate: Callable, n_gen: int
) -> tuple[MODEState, MODEMetrics]:
    """A whole MODE run in one ``lax.scan``, jitted (vmap it over keys to run several seeds).

    Parameters
    ----------
    key : jax.random key
    config : MODEConfig
    bounds : (lower, upper)
    evaluate : callable
        Jittable, batched: ``X [pop, n_var] -> (F [pop, n_obj], G [pop, n_con])`` (e.g.
        ``jax.vmap(kernel)`` or a :class:`jaxmode.moo.problems.Problem`'s ``evaluate``). It is a
        static argument: pass the same object to reuse the compiled run.
    n_gen : int
        DE generations after the initial population (``pop · (n_gen + 1)`` evaluations).

    Returns
    -------
    (state, metrics) : (MODEState, MODEMetrics)
        The final state and the metrics of every generation (leading axis ``n_gen + 1``).
        Bit-identical to :func:`run` with the same arguments.

    Examples
    --------
    >>> import jax
    >>> from jaxmode import MODEConfig, mode_run_scan as run_scan
    >>> from jaxmode.moo.problems import zdt1
    >>> p = zdt1(5)
    >>> cfg = MODEConfig(n_var=5, n_obj=2, pop_size=8, archive_size=8, hv_ref=(1.1, 1.1))
    >>> state, m = run_scan(jax.random.key(0), cfg, p.bounds, p.evaluate, 4)
    >>> m.hv.shape
    (5,)
    """
    if not isinstance(config, MODEConfig):
        raise TypeError(f"config must be a MODEConfig, got {type(config).__name__}")
    _check_evaluate(evaluate)
    n_gen = _check_n_gen(n_gen)
    if not _is_traced(bounds):
        bounds = _check_bounds(bounds, config.n_var)
    bounds = tuple(jnp.asarray(b, jnp.float64) for b in bounds)
    return _run_scan_jit(key, bounds, config=config, evaluate=evaluate, n_gen=n_gen)


class GenerationInfo(NamedTuple):
    """What :func:`run` hands its callback after each generation (host values)."""

    generation: int  # 1 after the initial population, n_gen + 1 at the end
    state: MODEState
    metrics: MODEMetrics  # numpy leaves
    hv_exact: float | None  # exact archive hypervolume (moocore) if requested


class MODERun(NamedTuple):
    """Result of :func:`run`."""

    state: MODEState
    metrics: MODEMetrics  # numpy leaves with leading axis = generations run
    hv_exact: np.ndarray | None  # [generations run] if ``exact_hv`` else None


def run(
    key: Array,
    config: MODEConfig,
    bounds,
    evaluate: Callable,
    n_gen: int,
    callback: Callable[[GenerationInfo], Any] | None = None,
    *,
    exact_hv: bool = False,
) -> MODERun:
    """Run MODE with one jitted generation step and a host loop between generations.

    Between generations the host may report progress, checkpoint ``info.state`` (a pytree of
    arrays) or stop early: ``callback(info)`` returning ``True`` ends the run. The result is
    bit-identical to :func:`run_scan` (same key schedule, same step).

    Parameters
    ----------
    key, config, bounds, evaluate, n_gen
        As in :func:`run_scan`.
    callback : callable, optional
        ``callback(GenerationInfo) -> bool | None``, called after every generation, the
        initial population included.
    exact_hv : bool
        Also compute the exact archive hypervolume at ``config.hv_ref`` on the host (moocore)
        after each generation. Requires ``config.hv_ref``.

    Returns
    -------
    MODERun
        ``(state, metrics, hv_exact)``.

    Raises
    ------
    TypeError, ValueError
        For a bad ``config``, ``bounds``, ``evaluate`` or ``n_gen``, or ``exact_hv`` without
        ``config.hv_ref``.

    Examples
    --------
    >>> import jax
    >>> from jaxmode import MODEConfig, mode_run as run
    >>> from jaxmode.moo.problems import zdt1
    >>> p = zdt1(5)
    >>> cfg = MODEConfig(n_var=5, n_obj=2, pop_size=8, archive_size=8, hv_ref=(1.1, 1.1))
    >>> res = run(jax.random.key(0), cfg, p.bounds, p.evaluate, 4, exact_hv=True)
    >>> res.hv_exact.shape, int(res.state.n_evals)
    ((5,), 40)
    """
    if not isinstance(config, MODEConfig):
        raise TypeError(f"config must be a MODEConfig, got {type(config).__name__}")
    _check_evaluate(evaluate)
    n_gen = _check_n_gen(n_gen)
    if callback is not None and not callable(callback):
        raise TypeError("callback must be callable or None")
    if exact_hv and config.hv_ref is None:
        raise ValueError("exact_hv=True needs config.hv_ref")
    lo, hi = _check_bounds(bounds, config.n_var)
    bounds = (jnp.asarray(lo), jnp.asarray(hi))
    k_init, k_loop = _keys(key)
    state = _init_jit(k_init, config, bounds)
    history, hvs = [], []
    for g in range(n_gen + 1):
        state = _generation_jit(state, jax.random.fold_in(k_loop, g), evaluate=evaluate)
        m = jax.tree_util.tree_map(np.asarray, state.metrics)
        history.append(m)
        hv = None
        if exact_hv:
            a = state.archive
            hv = hypervolume(np.asarray(a.F), config.hv_ref, np.asarray(a.valid))
            hvs.append(hv)
        if callback is not None and callback(GenerationInfo(g + 1, state, m, hv)) is True:
            break
    metrics = jax.tree_util.tree_map(lambda *xs: np.stack(xs), *history)
    return MODERun(state, metrics, np.asarray(hvs) if exact_hv else None)
