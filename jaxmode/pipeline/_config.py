"""Design configuration: defaults for the paper's UUV case, and TOML files for other plants.

Every key of a TOML file is checked here, on the host, before anything is compiled: an unknown
key, a wrong shape, bounds upside down, a non-finite number or an unstable/unstabilizable nominal
plant stops at once with a :class:`ConfigError` that names the key and the problem.

The file format (every table and key optional: an omitted one takes the UUV default, except
where the plant decides it: with a ``[plant]`` table the integrators, ``exact_A``,
``B_column_groups``, ``track`` and ``[selection] limits`` follow that plant (see each key))::

    name = "column"         # identifier of the design (default "uuv", "custom" with a [plant])
    [plant]                 # continuous-time nominal plant dx = A x + B u, y = C x + D u
    A = [[...], ...]
    B = [[...], ...]
    C = [[...], ...]
    D = [[...], ...]        # default zeros
    state_names = [...]     # optional labels
    input_names = [...]
    output_names = [...]

    [uncertainty]           # real parametric uncertainty: each listed entry varies by ±percent
    percent = 30.0
    exact_A = [[3, 2]]      # 0-based (row, col) of nonzero A entries that are exact (kinematics)
    B_column_groups = [[0], [1, 2]]   # columns sharing one factor (default: one per column)
    n_plants = 64           # perturbed plants in the ν-gap constraint set (≤ 10 000)
    seed = 0

    [weights]               # diagonal lead/lag W1 (3 parameters per input), gains W2
    integrators = [false, false, true]   # integrator per input channel
    lower = [...]           # 3 m + p bounds, default 0
    upper = [...]           # default 500

    [synthesis]
    factor = 1.1            # controller built at γ = factor · γ_min
    gamma_max = 3.0         # constraint γ_min ≤ gamma_max (paper's β_c)

    [simulation]
    track = 2               # index of the tracked output (θ for the UUV)
    step = 0.2              # reference step amplitude
    horizon = 20.0          # seconds (its finest step, 5e-6 of it, must resolve the plant)
    n_steps = 2000          # ≤ 100 000

    [mode]
    engine = "default"      # or "spmode": the paper's algorithm (rand/1/bin, CR 0.5, F 0.5)
    search = "auto"         # "log": the engine searches log(θ + s), s = 1e-5·(upper − lower),
                            # from an initial population uniform in the user's box; "auto":
                            # log for the parameters with lower ≥ 0, linear for the others;
                            # "linear". Bounds and results stay in the user's units (README
                            # "Search engine": higher UUV hypervolume than linear, 4 of 6 seeds)
    runs = 1                # the paper's budget, 6 runs × (10 + 1) generations × 80 = 5 280
    generations = 65        # evaluations, spent as one run of 80 × (65 + 1); with engine =
                            # "spmode" the defaults are the paper's 6 runs × 10 (README
                            # "Search engine": HV 0.689 → 0.701 at equal evaluations)
    pop_size = 80           # runs × (2 pop_size + archive_size)² × 8 bytes ≤ 8 GiB
    CR = 0.5                # spmode only (the default engine self-adapts F and CR)
    F = 0.5
    alpha = 50
    archive_size = 80       # the default engine's elite archive; spmode: the paper's 50 kept
    reduce_to = 5
    seed = 0
    targets = ["K2"]        # designs to beat, searched inside the budget (default none): paper
                            # candidates K1..K5 (UUV) or lists of the objective values; each
                            # generation gives target_trials of its trials, shared in turn,
                            # to a (1 + λ) ES toward each target not yet reached
                            # (pipeline/_targets.py)
    target_trials = 8
    target_sigma = 0.2      # the ES's first step in the engine's coordinates: log θ where
                            # the search is log (the UUV's weights), user units where linear

    [selection]
    rule = "knee"           # or "priorities"
    priorities = [1, 1, 1, 1, 1]   # weights of the 5 objectives for rule = "priorities"
    # objective limits applied to the merged front before the reduction and the selection
    # (front members beyond a limit are removed, and the report lists them); UUV default:
    limits = { ts_theta = 10.0, overshoot = 30.0 }   # seconds, percent; {} for none
    # reference point of the reported hypervolume, in objective units (default: the horizon,
    # 100 %, the reference step, the horizon and an actuator peak of 1e5, the UUV's newtons;
    # set it for a plant whose input is on another scale). The δ of [mode] targets and of
    # jaxmode refine are fractions of it, so it also steers a search toward a target
    hv_reference = [20.0, 100.0, 0.2, 20.0, 1e5]
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg as sl

from ..plants import uuv


class ConfigError(ValueError):
    """A configuration value is missing, malformed or physically meaningless."""


OBJECTIVE_NAMES = ("ts_theta", "overshoot", "ess", "ts_offaxis", "max_du")
SELECTION_RULES = ("knee", "priorities")
#: The smallest normal float64: an HV reference entry below it is subnormal.
_TINY = float(np.finfo(np.float64).tiny)
ENGINES = ("default", "spmode")
# Each engine's runs, generations and archive where [mode] leaves them out. The budget is the
# paper's 6 runs × (10 + 1) generations × 80 = 5 280 evaluations (the initial population
# counts): spMODE keeps the paper's split and its 50 kept designs; the default engine spends
# them as one run of 80 × (65 + 1), with an archive (its elite for current-to-pbest/1 and
# rand/1's base vectors) of one population, as in the benchmark suite where its settings were
# chosen. Both reach a higher UUV hypervolume at the same wall time (README "Search engine",
# "The budget as one run", 2026-12-24)
ENGINE_DEFAULTS = {
    "default": {"runs": 1, "generations": 65, "archive_size": 80},
    "spmode": {"runs": 6, "generations": 10, "archive_size": 50},
}
SEARCH_SCALES = ("auto", "linear", "log")
# UUV defaults of [selection] limits: a pitch response still 27 % off at 20 s, or one with
# 90-120 % overshoot, is no design an engineer would keep (issue 16); 10 s is half the horizon
UUV_LIMITS = (("ts_theta", 10.0), ("overshoot", 30.0))


@dataclass(frozen=True, eq=False)
class PlantConfig:
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]


@dataclass(frozen=True)
class UncertaintyConfig:
    percent: float = 30.0
    exact_A: tuple[tuple[int, int], ...] = ((3, 2),)
    B_column_groups: tuple[tuple[int, ...], ...] = ((0,), (1, 2))
    n_plants: int = 64
    seed: int = 0


@dataclass(frozen=True)
class WeightsConfig:
    integrators: tuple[bool, ...] = (False, False, True)
    lower: tuple[float, ...] = tuple(uuv.BOUNDS[0])
    upper: tuple[float, ...] = tuple(uuv.BOUNDS[1])


@dataclass(frozen=True)
class SynthesisConfig:
    factor: float = 1.1
    gamma_max: float = 3.0


@dataclass(frozen=True)
class SimulationConfig:
    track: int = uuv.THETA_OUTPUT
    step: float = 0.2
    horizon: float = 20.0
    n_steps: int = 2000


@dataclass(frozen=True)
class ModeConfig:
    # runs, generations and archive_size default to the default engine's (ENGINE_DEFAULTS);
    # config_from_dict and with_overrides give another engine its own, dataclasses.replace
    # does not
    engine: str = "default"
    search: str = "auto"
    runs: int = ENGINE_DEFAULTS["default"]["runs"]
    generations: int = ENGINE_DEFAULTS["default"]["generations"]
    pop_size: int = 80
    CR: float = 0.5
    F: float = 0.5
    alpha: int = 50
    archive_size: int = ENGINE_DEFAULTS["default"]["archive_size"]
    reduce_to: int = 5
    seed: int = 0
    # aspiration points searched inside the budget (_targets.py): paper candidate names
    # ("K1".."K5", UUV only) or tuples of objective values; none by default
    targets: tuple[str | tuple[float, ...], ...] = ()
    target_trials: int = 8
    target_sigma: float = 0.2  # in the engine's coordinates (log θ for the UUV)


@dataclass(frozen=True)
class SelectionConfig:
    rule: str = "knee"
    priorities: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0, 1.0)
    limits: tuple[tuple[str, float], ...] = UUV_LIMITS
    # reference point of the HV (objective units; the targets' δ is 1e-4 of it); None:
    # hv_reference's default
    hv_reference: tuple[float, ...] | None = None


@dataclass(frozen=True, eq=False)
class DesignConfig:
    """Everything ``jaxmode design`` needs; :func:`default_config` is the paper's UUV case."""

    plant: PlantConfig
    uncertainty: UncertaintyConfig = field(default_factory=UncertaintyConfig)
    weights: WeightsConfig = field(default_factory=WeightsConfig)
    synthesis: SynthesisConfig = field(default_factory=SynthesisConfig)
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    mode: ModeConfig = field(default_factory=ModeConfig)
    selection: SelectionConfig = field(default_factory=SelectionConfig)
    name: str = "uuv"

    def to_dict(self) -> dict[str, Any]:
        """JSON-serializable view (matrices as nested lists)."""
        d = asdict(self)
        for k in ("A", "B", "C", "D"):
            d["plant"][k] = np.asarray(d["plant"][k]).tolist()
        # a target set through dataclasses.replace may be a numpy array
        d["mode"]["targets"] = [
            t if isinstance(t, str) else [float(v) for v in np.asarray(t).reshape(-1)]
            for t in d["mode"]["targets"]
        ]
        return d


def default_config() -> DesignConfig:
    """The paper's UUV case and budget of 5 280 evaluations.

    The evaluations of the initial population count: the default engine spends the budget as
    one run of population 80, the initial population and then 65 generations, 1 × 80 × (65 + 1)
    evaluations; with ``engine = "spmode"`` (:func:`with_overrides`, or ``[mode] engine`` in a
    file) the defaults are the paper's 6 runs × 80 × (10 + 1).

    Returns
    -------
    DesignConfig
        The UUV's nominal plant and every other table at its default (the module notes list
        them).

    Examples
    --------
    >>> import jaxmode as jm
    >>> md = jm.default_config().mode
    >>> md.engine, md.runs, md.pop_size, md.generations
    ('default', 1, 80, 65)
    >>> md.runs * md.pop_size * (md.generations + 1)  # the initial population counts
    5280
    >>> md = jm.with_overrides(jm.default_config(), mode={"engine": "spmode"}).mode
    >>> md.runs, md.pop_size, md.generations, md.runs * md.pop_size * (md.generations + 1)
    (6, 80, 10, 5280)
    """
    P = uuv.nominal_plant()
    plant = PlantConfig(
        A=np.asarray(P.A),
        B=np.asarray(P.B),
        C=np.asarray(P.C),
        D=np.asarray(P.D),
        state_names=uuv.STATE_NAMES,
        input_names=uuv.INPUT_NAMES,
        output_names=uuv.OUTPUT_NAMES,
    )
    return DesignConfig(plant=plant)


# --- validation ------------------------------------------------------------------------------

_SCHEMA: dict[str, set[str]] = {
    "plant": {"A", "B", "C", "D", "state_names", "input_names", "output_names"},
    "uncertainty": {"percent", "exact_A", "B_column_groups", "n_plants", "seed"},
    "weights": {"integrators", "lower", "upper"},
    "synthesis": {"factor", "gamma_max"},
    "simulation": {"track", "step", "horizon", "n_steps"},
    "mode": {
        "engine",
        "search",
        "runs",
        "generations",
        "pop_size",
        "CR",
        "F",
        "alpha",
        "archive_size",
        "reduce_to",
        "seed",
        "targets",
        "target_trials",
        "target_sigma",
    },
    "selection": {"rule", "priorities", "limits", "hv_reference"},
    "name": set(),
}


def _non_number(value: Any) -> Any:
    """The first entry of a nested list that is not a number (a string, a boolean, a table),
    or ``None``. ``numpy.asarray(…, dtype=float)`` would take ``"1"`` and ``true`` silently."""
    if isinstance(value, list | tuple):
        for v in value:
            bad = _non_number(v)
            if bad is not None:
                return bad
        return None
    if isinstance(value, np.ndarray):
        return None if np.issubdtype(value.dtype, np.number) else value
    if isinstance(value, bool) or not isinstance(value, int | float | np.number):
        return value
    return None


def _matrix(key: str, value: Any) -> np.ndarray:
    bad = _non_number(value)
    if bad is not None:
        raise ConfigError(f"{key}: expected a matrix of numbers, found {bad!r}")
    try:
        M = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ConfigError(f"{key}: expected a matrix of numbers ({exc})") from None
    if M.ndim != 2 or M.size == 0:
        raise ConfigError(f"{key}: expected a non-empty 2-D matrix, got shape {M.shape}")
    if not np.all(np.isfinite(M)):
        raise ConfigError(f"{key}: contains non-finite numbers (nan or inf)")
    return M


#: The largest count or seed a configuration takes: sizes index int32 arrays in the engine,
#: and seeds become int64 keys.
MAX_SIZE, MAX_SEED = 2**31 - 1, 2**63 - 1

# Upper bounds of the size settings: generous for real use, below what exhausts the memory of
# a large machine or never ends (a review, 2026-12-24: n_plants = 1e8 hung in
# ParametricSet.sample, with 1e8 × (n² + n m) × 8 bytes of plants still to come). Memory is
# the product of the sizes × 8 bytes (16 for complex):
#: ``uncertainty.n_plants``: building the problem holds about 3 MB a perturbed plant of the
#: UUV (its responses on the ν-gap's 4 097-point zoom grid, solved on the host as
#: ``n_plants × 4 097 × n² `` complex numbers), measured 3.4 GB for 1 000 plants: 10 000 take
#: about 30 GB. The paper uses 64, benchmarks/scaling.py at most 256.
MAX_PLANTS = 10_000
#: ``simulation.n_steps``: the simulation stage keeps every sample of a chunk of 16
#: candidates, ``16 × n_steps × (closed-loop states, outputs, inputs) × 8`` bytes and its
#: copies: measured, 16 UUV candidates took 0.22 GB more at 50 000 steps than at 2 000 (4.6 KB
#: a step), so 0.46 GB at the bound for each chunk running (one a CPU). Default 2 000.
MAX_STEPS = 100_000
#: ``mode.runs``: the runs are vmapped, one state each (the paper: 6).
MAX_RUNS = 1_000
#: ``mode.generations``: the histories ``hv`` and ``feasible`` are ``[runs, generations + 1]``
#: arrays, written to the checkpoint after every generation (default 65).
MAX_GENERATIONS = 100_000
#: ``mode.pop_size`` and ``mode.archive_size``: the engine's survival and archive compare every
#: pair of a pool of at most ``2 · pop_size + archive_size`` designs in float64, for all runs
#: at once (``runs × pool² × 8`` bytes a matrix; three such live at once: survival of a pool of
#: 8 000 measured 1.7 GB). 8 GiB a matrix admits one run of 16 000 (the default: 80); a
#: population of 10 000, the largest benchmarks/scaling.py evaluates, takes 3.2 GB a matrix.
MAX_PAIRWISE_BYTES = 8 * 2**30

# The time grid of a configured horizon h and n_steps N (pipeline._problem._sim_settings):
# N // 20 steps of h · _FINEST, N // 20 of h · 10 _FINEST, then N − N // 10 of
# h · _LAST_SPAN / (N − N // 10). The UUV's default grid (20 s, 2 000) has the same finest step
_FINEST = 5e-6
_LAST_SPAN = 0.99
#: ``−ln`` of the smallest normal float64 (708.4): ``exp(−x)`` underflows beyond it.
_LN_TINY = -math.log(float(np.finfo(np.float64).tiny))
#: The simulation's stability tolerance (``SimSettings.stab_tol``, 1/s): poles with
#: ``Re ≥ −_STAB_TOL`` count as unstable.
_STAB_TOL = 1e-6


def grid_segments(horizon: float, n_steps: int) -> tuple[tuple[float, int], ...]:
    """The graded time grid ``((step, count), ...)`` of a configured horizon and step count:
    5 % of the steps at 5e-6 of the horizon, 5 % at 5e-5, the rest spanning 99 % of it."""
    h, N = float(horizon), int(n_steps)
    last = N - N // 10
    return ((h * _FINEST, N // 20), (h * 10 * _FINEST, N // 20), (h * _LAST_SPAN / last, last))


def _check_horizon(plant: PlantConfig, horizon: float, n_steps: int) -> None:
    """Refuse a horizon whose time grid cannot simulate the plant (a review, 2026-12-24:
    ``horizon = 1e300`` designed to "no feasible candidate", and 1e9 s gave the five UUV
    candidates one settling time, 4 900 s, and one overshoot, 12.5 %).

    1. The grid's finest step must not carry every plant mode beyond float64: over a step of
       ``h`` a mode ``λ`` moves by ``exp(λ h)``, which underflows (or overflows) once
       ``|λ| h > 708``. Past that for the slowest mode the exact zero-order hold holds nothing
       of the plant's response from one sample to the next, at every step of the grid.
    2. The stability test reads ``exp(−stab_tol · h)`` (1e-6 1/s) on the longest step: beyond
       708 / 1e-6 s it underflows, and a loop with a pole just right of the tolerance counts
       as stable. This one binds a plant with no time constant (integrators only).
    """
    finest = horizon * _FINEST
    lam = np.abs(np.linalg.eigvals(plant.A))
    lam = lam[lam > 0]
    if lam.size:
        tau = 1.0 / float(lam.min())
        if finest > _LN_TINY * tau:
            raise ConfigError(
                f"simulation.horizon: {horizon:g} s is too long for this plant: the time "
                f"grid's finest step, horizon × {_FINEST:g} = {finest:.3g} s, is "
                f"{finest / tau:.3g} times the plant's slowest time constant ({tau:.3g} s, "
                f"1/|λ| of its slowest mode): every mode moves by exp(λ·step) with "
                f"|λ|·step > {_LN_TINY:.0f} from one sample to the next, which under- or "
                "overflows float64 (or turns over 100 times), so the samples resolve nothing of "
                f"the response; the horizon must be ≤ {_LN_TINY * tau / _FINEST:.3g} s"
            )
    longest = grid_segments(horizon, n_steps)[-1][0]
    if _STAB_TOL * longest > _LN_TINY:
        limit = _LN_TINY / _STAB_TOL * (n_steps - n_steps // 10) / _LAST_SPAN
        raise ConfigError(
            f"simulation.horizon: {horizon:g} s is too long for {n_steps} steps: the time "
            f"grid's longest step ({longest:.3g} s) exceeds {_LN_TINY / _STAB_TOL:.3g} s, "
            f"where the stability test's exp(−{_STAB_TOL:g}·step) underflows float64 and a "
            f"loop with a pole just right of −{_STAB_TOL:g} 1/s counts as stable; the "
            f"horizon must be ≤ {limit:.3g} s (or raise simulation.n_steps)"
        )


def tracked_state(plant: PlantConfig, track: int) -> tuple[int, float]:
    """``(i, c)`` of a tracked output ``y = c · x_i`` (``c ≠ 0``, no feedthrough).

    The objectives of eq. 34 are read on one plant state (its settling time, overshoot and
    steady-state error; the other states are the off-axis ones), so the tracked output must be
    one state, in any units (a sensor in degrees: ``C = [[57.3]]``): the problem measures that
    state in the output's units (:meth:`jaxmode.Problem.from_config`).
    """
    row, drow = np.asarray(plant.C[track], float), np.asarray(plant.D[track], float)
    nz = np.flatnonzero(row)
    if len(nz) != 1:
        raise ConfigError(
            f"simulation.track: output {track} must be one plant state times a nonzero gain "
            f"(y = c·x_i), but row {track} of C, {row.tolist()}, has {len(nz)} nonzero "
            "entries: the objectives of eq. 34 are read on one plant state (the others are "
            "its off-axis states); realize the plant with that output as a state"
        )
    if np.any(drow != 0):
        raise ConfigError(
            f"simulation.track: output {track} has a feedthrough (row {track} of D, "
            f"{drow.tolist()}, is nonzero): the tracked output must be a plant state times a "
            "gain (y = c·x_i), as the objectives of eq. 34 are read on that state"
        )
    return int(nz[0]), float(row[nz[0]])


def _number(
    key: str,
    value: Any,
    *,
    lo: float | None = None,
    integer: bool = False,
    hi: float | None = None,
    why: str = "",
) -> float:
    """``value`` checked: a finite number (an integer with ``integer``) in ``[lo, hi]``;
    ``why`` follows the upper bound in the message."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{key}: expected a number, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(f"{key}: must be finite, got {value!r}")
    if integer and int(value) != value:
        raise ConfigError(f"{key}: expected an integer, got {value!r}")
    if lo is not None and value < lo:
        raise ConfigError(f"{key}: must be ≥ {lo}, got {value!r}")
    if hi is None and integer:
        hi = MAX_SIZE
    if hi is not None and value > hi:
        raise ConfigError(f"{key}: must be ≤ {hi}{why}, got {value!r}")
    return int(value) if integer else float(value)


def _vector(key: str, value: Any, n: int) -> tuple[float, ...]:
    if not isinstance(value, list | tuple | np.ndarray):
        raise ConfigError(f"{key}: expected a list of {n} numbers")
    bad = _non_number(value)
    if bad is not None:
        raise ConfigError(f"{key}: expected a list of {n} numbers, found {bad!r}")
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        v = None  # ragged
    if v is None or v.ndim != 1:
        raise ConfigError(f"{key}: expected a list of {n} numbers")
    if v.shape[0] != n:
        raise ConfigError(f"{key}: expected {n} entries, got {v.shape[0]}")
    if not np.all(np.isfinite(v)):
        raise ConfigError(f"{key}: contains non-finite numbers")
    return tuple(float(x) for x in v)


def _is_embedded_uuv(plant: PlantConfig) -> bool:
    """Whether ``plant`` holds the embedded UUV's matrices (a results.json round trip does)."""
    P = uuv.nominal_plant()
    return all(
        np.shape(M) == np.shape(R) and np.allclose(M, R, rtol=1e-12, atol=0.0)
        for M, R in zip((plant.A, plant.B, plant.C, plant.D), (P.A, P.B, P.C, P.D), strict=True)
    )


def _reaches(plant: PlantConfig, row: int) -> bool:
    """Whether output ``row``'s transfer function from the inputs is nonzero: a nonzero
    Markov parameter ``D`` or ``C A^k B``, ``k < n`` (Cayley–Hamilton: the later ones are
    combinations of these). Each column ``A^k b_j`` is rescaled to a largest entry of 1 at
    every step (a path of small entries beside a large one, such as springs of 1e5 N/m and
    a force on the far mass, must not fade below the test), and ``c · x`` counts as zero when
    it is at rounding level of ``|c| · |x|`` (a realization whose transfer function cancels
    exactly)."""

    def unit(M: np.ndarray) -> np.ndarray:
        top = np.max(np.abs(M), axis=0, keepdims=True)
        return M / np.where(top > 0, top, 1.0)

    A, C, D = plant.A, plant.C[row], plant.D[row]
    if np.any(D != 0):
        return True
    c, X = unit(C[:, None])[:, 0], unit(np.asarray(plant.B, float))
    for _ in range(A.shape[0]):
        if np.any(np.abs(c @ X) > 1e-12 * (np.abs(c) @ np.abs(X))):
            return True
        X = unit(A @ X)
    return False


def check_plant(plant: PlantConfig) -> None:
    """Shapes agree; A is Hurwitz or at least (A, B) stabilizable and (C, A) detectable."""
    A, B, C, D = plant.A, plant.B, plant.C, plant.D
    n = A.shape[0]
    if A.shape != (n, n):
        raise ConfigError(f"plant.A: must be square, got shape {A.shape}")
    if B.shape[0] != n:
        raise ConfigError(f"plant.B: must have {n} rows (the size of A), got shape {B.shape}")
    if C.shape[1] != n:
        raise ConfigError(f"plant.C: must have {n} columns (the size of A), got shape {C.shape}")
    if D.shape != (C.shape[0], B.shape[1]):
        raise ConfigError(f"plant.D: must have shape {(C.shape[0], B.shape[1])}, got {D.shape}")
    for key, names, size in (
        ("plant.state_names", plant.state_names, n),
        ("plant.input_names", plant.input_names, B.shape[1]),
        ("plant.output_names", plant.output_names, C.shape[0]),
    ):
        if len(names) != size:
            raise ConfigError(f"{key}: expected {size} names, got {len(names)}")
    # PBH tests on the closed right half plane: rank [A - λI, B] = n and [A - λI; C] = n
    tol = 1e-9 * max(1.0, np.abs(A).max())
    for lam in np.linalg.eigvals(A):
        if lam.real < -tol:
            continue
        Mb = np.hstack([A - lam * np.eye(n), B])
        Mc = np.vstack([A - lam * np.eye(n), C])
        sb = sl.svdvals(Mb)
        sc = sl.svdvals(Mc)
        if sb[-1] <= 1e-10 * sb[0]:
            raise ConfigError(
                f"plant: (A, B) is not stabilizable — the mode λ = {lam:.4g} cannot be moved by "
                "any input"
            )
        if sc[-1] <= 1e-10 * sc[0]:
            raise ConfigError(
                f"plant: (C, A) is not detectable — the mode λ = {lam:.4g} is invisible at the "
                "outputs"
            )


def _names(key: str, value: Any) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ConfigError(f"{key}: expected a list of strings")
    return tuple(value)


def with_overrides(
    cfg: DesignConfig, mode: dict[str, Any] | None = None, selection: dict[str, Any] | None = None
) -> DesignConfig:
    """``cfg`` with some ``[mode]`` / ``[selection]`` keys replaced, validated like a file.

    What the CLI's ``--runs``, ``--generations``, ``--pop``, ``--seed``, ``--rule`` and
    ``--priorities`` do.

    Examples
    --------
    >>> import jaxmode as jm
    >>> cfg = jm.with_overrides(jm.default_config(), mode={"generations": 3})
    >>> cfg.mode.generations, cfg.mode.runs
    (3, 1)
    >>> cfg = jm.with_overrides(jm.default_config(), mode={"engine": "spmode"})
    >>> cfg.mode.runs, cfg.mode.generations
    (6, 10)
    """
    if not isinstance(cfg, DesignConfig):
        raise TypeError(f"with_overrides: cfg must be a DesignConfig, got {type(cfg).__name__}")
    for key, table in (("mode", mode), ("selection", selection)):
        if table is not None and not isinstance(table, dict):
            raise TypeError(f"with_overrides: {key} must be a dict, got {type(table).__name__}")
    raw = cfg.to_dict()
    mode = dict(mode or {})
    if mode.get("engine", cfg.mode.engine) != cfg.mode.engine:
        # a setting left at the old engine's default follows the new engine (`--engine spmode`
        # alone gives the paper's 6 runs × 10 and 50 kept); a setting made otherwise stays
        for k, v in ENGINE_DEFAULTS.get(cfg.mode.engine, {}).items():
            if k not in mode and raw["mode"][k] == v:
                del raw["mode"][k]
    merged = config_from_dict(
        {
            # the paper's candidates are targets of the UUV design only (a name set through
            # dataclasses.replace need not pass the file's identifier check)
            "name": cfg.name if cfg.name.isidentifier() else "custom",
            "mode": {**raw["mode"], **mode},
            "selection": {**raw["selection"], **(selection or {})},
        }
    )
    return replace(cfg, mode=merged.mode, selection=merged.selection)


def _targets(value: Any, name: str) -> tuple:
    """``mode.targets``: a list of paper candidate names (UUV) or of objective vectors."""
    if isinstance(value, str):
        value = [value]
    if isinstance(value, np.ndarray):
        value = list(value) if value.ndim == 2 else [value]
    if (
        isinstance(value, list | tuple)
        and value
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    ):
        raise ConfigError(
            f"mode.targets: a list of numbers is one target: wrap it, targets = [{list(value)}]"
        )
    if not isinstance(value, list | tuple):
        raise ConfigError(
            "mode.targets: expected a list of names (K1..K5) or of objective vectors, e.g. "
            '["K2"] or [[2.5, 0.0, 3e-4, 10.3, 3460.0]]'
        )
    out: list = []
    for i, t in enumerate(value):
        if isinstance(t, str):
            key = t.strip().upper()
            if key not in uuv.CANDIDATE_NAMES:
                raise ConfigError(
                    f"mode.targets[{i}]: unknown name {t!r} (the paper's candidates are "
                    f"{list(uuv.CANDIDATE_NAMES)}; otherwise give {len(OBJECTIVE_NAMES)} "
                    "objective values)"
                )
            if name != "uuv":
                raise ConfigError(
                    f"mode.targets[{i}]: {key} is a paper candidate of the UUV design only; "
                    f"give {len(OBJECTIVE_NAMES)} objective values for {name!r}"
                )
            out.append(key)
        else:
            v = _vector(f"mode.targets[{i}]", t, len(OBJECTIVE_NAMES))
            if min(v) < 0:  # settling times, overshoot, error and effort are never negative
                raise ConfigError(f"mode.targets[{i}]: objective values must be ≥ 0, got {v}")
            out.append(v)
    return tuple(out)


#: The least value of each integer key of ``[mode]`` (the CLI's flags check theirs by it).
MODE_MINIMUMS = {
    "runs": 1,
    "generations": 1,
    "pop_size": 4,
    "alpha": 1,
    "archive_size": len(OBJECTIVE_NAMES),  # the engine's spherical pruning needs n_obj
    "reduce_to": 1,
    "seed": 0,
    "target_trials": 1,
}


def _check_pairwise(md: ModeConfig) -> None:
    """``runs × (2 · pop_size + archive_size)² × 8`` bytes ≤ :data:`MAX_PAIRWISE_BYTES`."""
    pool = 2 * md.pop_size + md.archive_size
    need = md.runs * pool**2 * 8
    if need <= MAX_PAIRWISE_BYTES:
        return
    side = math.isqrt(MAX_PAIRWISE_BYTES // (8 * md.runs))  # the largest pool allowed
    least_pop, least_archive = MODE_MINIMUMS["pop_size"], MODE_MINIMUMS["archive_size"]
    if (side - md.archive_size) // 2 >= least_pop:
        fix = (
            f"with runs = {md.runs} and archive_size = {md.archive_size}, mode.pop_size must "
            f"be ≤ {(side - md.archive_size) // 2}"
        )
    elif side - 2 * md.pop_size >= least_archive:
        fix = (
            f"with runs = {md.runs} and pop_size = {md.pop_size}, mode.archive_size must be "
            f"≤ {side - 2 * md.pop_size}"
        )
    else:
        pool_min = 2 * least_pop + least_archive
        fix = f"mode.runs must be ≤ {MAX_PAIRWISE_BYTES // (8 * pool_min**2)}"
    raise ConfigError(
        f"mode.pop_size / archive_size / runs: the engine compares every pair of a pool of "
        f"2·pop_size + archive_size designs for each run at once, runs × pool² × 8 bytes = "
        f"{md.runs} × {pool}² × 8 = {need / 2**30:.3g} GiB, above the "
        f"{MAX_PAIRWISE_BYTES / 2**30:g} GiB allowed; {fix}"
    )


def config_from_dict(raw: dict[str, Any]) -> DesignConfig:
    """Build and validate a :class:`DesignConfig` from a parsed TOML dictionary."""
    if not isinstance(raw, dict):
        raise TypeError(f"config_from_dict: expected a dict of tables, got {type(raw).__name__}")
    for key, value in raw.items():
        if key not in _SCHEMA:
            raise ConfigError(f"unknown table or key {key!r} (known: {sorted(_SCHEMA)})")
        if key != "name":
            if not isinstance(value, dict):
                raise ConfigError(f"{key}: expected a table [{key}]")
            for sub in value:
                if sub not in _SCHEMA[key]:
                    raise ConfigError(f"unknown key {key}.{sub!r} (known: {sorted(_SCHEMA[key])})")
    cfg = default_config()
    name = raw.get("name", "custom" if "plant" in raw else "uuv")
    if not isinstance(name, str) or not name.isidentifier():
        raise ConfigError(f"name: expected an identifier-like string, got {name!r}")

    p = raw.get("plant", {})
    if "plant" in raw:
        missing = {"A", "B", "C"} - set(p)
        if missing:
            raise ConfigError(f"plant: missing key(s) {sorted(missing)}")
        A = _matrix("plant.A", p["A"])
        B = _matrix("plant.B", p["B"])
        C = _matrix("plant.C", p["C"])
        D = _matrix("plant.D", p["D"]) if "D" in p else np.zeros((C.shape[0], B.shape[1]))
        plant = PlantConfig(
            A,
            B,
            C,
            D,
            _names("plant.state_names", p["state_names"])
            if "state_names" in p
            else tuple(f"x{i + 1}" for i in range(A.shape[0])),
            _names("plant.input_names", p["input_names"])
            if "input_names" in p
            else tuple(f"u{i + 1}" for i in range(B.shape[1])),
            _names("plant.output_names", p["output_names"])
            if "output_names" in p
            else tuple(f"y{i + 1}" for i in range(C.shape[0])),
        )
        cfg = replace(cfg, plant=plant)
        if name == "uuv" and not _is_embedded_uuv(plant):
            # the paper's candidates, Table III's 12 parameters and the μ check's ureal model
            # are the embedded UUV's: on another plant they fail or mislead
            raise ConfigError('name: "uuv" is the embedded UUV case; give this plant another name')
    check_plant(cfg.plant)
    n, m = cfg.plant.B.shape
    p_out = cfg.plant.C.shape[0]

    u = raw.get("uncertainty", {})
    unc = cfg.uncertainty
    if p and "exact_A" not in u:
        unc = replace(unc, exact_A=())
    if p and "B_column_groups" not in u:
        unc = replace(unc, B_column_groups=tuple((j,) for j in range(m)))
    if "percent" in u:
        pct = _number("uncertainty.percent", u["percent"], lo=0.0)
        if pct <= 0.0:
            raise ConfigError(
                "uncertainty.percent: must be > 0 (the perturbed plants and the μ check need "
                "an uncertainty)"
            )
        if pct >= 100.0:
            raise ConfigError("uncertainty.percent: must be below 100 (a coefficient would vanish)")
        unc = replace(unc, percent=pct)
    if "exact_A" in u:
        pairs = []
        if not isinstance(u["exact_A"], list | tuple):
            raise ConfigError(
                f"uncertainty.exact_A: expected a list of [row, col] pairs, got {u['exact_A']!r}"
            )
        for e in u["exact_A"]:
            if not (isinstance(e, list) and len(e) == 2 and all(type(i) is int for i in e)):
                raise ConfigError("uncertainty.exact_A: expected a list of [row, col] pairs")
            if not (0 <= e[0] < n and 0 <= e[1] < n):
                raise ConfigError(f"uncertainty.exact_A: entry {e} is outside the {n}×{n} A")
            pairs.append((e[0], e[1]))
        unc = replace(unc, exact_A=tuple(pairs))
    if "B_column_groups" in u:
        groups = []
        seen: set[int] = set()
        if not isinstance(u["B_column_groups"], list | tuple):
            raise ConfigError(
                "uncertainty.B_column_groups: expected a list of lists of ints, got "
                f"{u['B_column_groups']!r}"
            )
        for g in u["B_column_groups"]:
            if not (isinstance(g, list) and g and all(type(i) is int for i in g)):
                raise ConfigError("uncertainty.B_column_groups: expected a list of lists of ints")
            for j in g:
                if not 0 <= j < m:
                    raise ConfigError(f"uncertainty.B_column_groups: column {j} outside 0..{m - 1}")
                if j in seen:
                    raise ConfigError(f"uncertainty.B_column_groups: column {j} appears twice")
                seen.add(j)
            groups.append(tuple(g))
        unc = replace(unc, B_column_groups=tuple(groups))
    if "n_plants" in u:
        why = " (each perturbed plant holds about 3 MB of frequency responses)"
        n_pl = _number(
            "uncertainty.n_plants", u["n_plants"], lo=1, integer=True, hi=MAX_PLANTS, why=why
        )
        unc = replace(unc, n_plants=n_pl)
    if "seed" in u:
        unc = replace(
            unc, seed=_number("uncertainty.seed", u["seed"], lo=0, integer=True, hi=MAX_SEED)
        )

    w = raw.get("weights", {})
    integ = cfg.weights.integrators if not p else (False,) * m
    if "integrators" in w:
        v = w["integrators"]
        if not (isinstance(v, list) and all(isinstance(b, bool) for b in v)):
            raise ConfigError("weights.integrators: expected a list of true/false, one per input")
        if len(v) != m:
            raise ConfigError(
                f"weights.integrators: expected {m} entries (one per input), got {len(v)}"
            )
        integ = tuple(v)
    n_par = 3 * m + p_out
    lower = _vector("weights.lower", w["lower"], n_par) if "lower" in w else (0.0,) * n_par
    upper = _vector("weights.upper", w["upper"], n_par) if "upper" in w else (500.0,) * n_par
    bad = [i for i in range(n_par) if not lower[i] < upper[i]]
    if bad:
        i = bad[0]
        raise ConfigError(
            f"weights.lower/upper: bounds upside down or empty at parameter {i} "
            f"(lower {lower[i]} ≥ upper {upper[i]})"
        )
    if min(lower) < 0:
        raise ConfigError("weights.lower: weight parameters must be ≥ 0 (gains, zeros, poles)")
    weights = WeightsConfig(integrators=integ, lower=lower, upper=upper)

    s = raw.get("synthesis", {})
    syn = SynthesisConfig(
        factor=_number("synthesis.factor", s.get("factor", cfg.synthesis.factor), lo=1.0),
        gamma_max=_number(
            "synthesis.gamma_max", s.get("gamma_max", cfg.synthesis.gamma_max), lo=1.0
        ),
    )

    sim_raw = raw.get("simulation", {})
    track_default = cfg.simulation.track if not p else p_out - 1
    track = _number("simulation.track", sim_raw.get("track", track_default), lo=0, integer=True)
    if track >= p_out:
        raise ConfigError(f"simulation.track: output index {track} outside 0..{p_out - 1}")
    if p and not _reaches(cfg.plant, track):
        # no weight can make a zero transfer function track anything: every candidate would
        # be infeasible, and the design would end advising wider bounds
        raise ConfigError(
            f"plant: no input reaches output {track} (simulation.track): its transfer "
            "function from the inputs is zero (B, C or D)"
        )
    sim = SimulationConfig(
        track=track,
        step=_number("simulation.step", sim_raw.get("step", cfg.simulation.step)),
        horizon=_number(
            "simulation.horizon", sim_raw.get("horizon", cfg.simulation.horizon), lo=1e-6
        ),
        n_steps=_number(
            "simulation.n_steps",
            sim_raw.get("n_steps", cfg.simulation.n_steps),
            lo=20,  # the graded time grid's 20 segments take one step each at least
            integer=True,
            hi=MAX_STEPS,
            why=" (the simulation keeps every sample of 16 candidates at a time)",
        ),
    )
    if sim.step == 0:
        raise ConfigError("simulation.step: the reference step must be nonzero")
    tracked_state(cfg.plant, track)
    _check_horizon(cfg.plant, sim.horizon, sim.n_steps)

    mo = raw.get("mode", {})
    md = cfg.mode
    ints = MODE_MINIMUMS
    kw: dict[str, Any] = {}
    from_engine: set[str] = set()
    # counts: MAX_SIZE, _number's default; pop_size and archive_size by their pairwise
    # memory, below
    his = {
        "seed": (MAX_SEED, ""),
        "runs": (MAX_RUNS, " (every run's population and archive are held at once)"),
        "generations": (
            MAX_GENERATIONS,
            " (the [runs, generations + 1] histories are saved after every generation)",
        ),
    }
    for k, lo in ints.items():
        if k in mo:
            hi, why = his.get(k, (None, ""))
            kw[k] = _number(f"mode.{k}", mo[k], lo=lo, integer=True, hi=hi, why=why)
    for k in ("CR", "F"):
        if k in mo:
            v = _number(f"mode.{k}", mo[k], lo=0.0)
            if k == "CR" and v > 1:
                raise ConfigError(f"mode.CR: must lie in [0, 1], got {v}")
            if k == "F" and not 0 < v <= 2:
                raise ConfigError(f"mode.F: must lie in (0, 2], got {v}")
            kw[k] = v
    if "engine" in mo:
        if mo["engine"] not in ENGINES:
            raise ConfigError(f"mode.engine: expected one of {ENGINES}, got {mo['engine']!r}")
        kw["engine"] = mo["engine"]
        # runs, generations and archive_size the table leaves out take the engine's
        for k, v in ENGINE_DEFAULTS[mo["engine"]].items():
            if k not in kw:
                kw[k] = v
                from_engine.add(k)
    if "search" in mo:
        if mo["search"] not in SEARCH_SCALES:
            raise ConfigError(f"mode.search: expected one of {SEARCH_SCALES}, got {mo['search']!r}")
        kw["search"] = mo["search"]
    if "target_sigma" in mo:
        kw["target_sigma"] = _number("mode.target_sigma", mo["target_sigma"], lo=0.0)
        if not 0.01 <= kw["target_sigma"] <= 10.0:  # above the ES's restart step (_targets.py)
            raise ConfigError(
                "mode.target_sigma: must lie in [0.01, 10] (the ES's first step in the engine's "
                f"coordinates, log θ for a log search), got {kw['target_sigma']}"
            )
    if "targets" in mo:
        kw["targets"] = _targets(mo["targets"], name)
    md = replace(md, **kw)
    _check_pairwise(md)
    if md.targets and md.target_trials >= md.pop_size:
        raise ConfigError(
            f"mode.target_trials ({md.target_trials}) must be below mode.pop_size "
            f"({md.pop_size}): the engine keeps trials of its own"
        )
    if md.reduce_to > md.archive_size:
        why = (
            f", the {md.engine!r} engine's default: set mode.archive_size"
            if "archive_size" in from_engine
            else ""
        )
        raise ConfigError(
            f"mode.reduce_to ({md.reduce_to}) cannot exceed mode.archive_size "
            f"({md.archive_size}{why})"
        )

    se = raw.get("selection", {})
    rule = se.get("rule", cfg.selection.rule)
    if rule not in SELECTION_RULES:
        raise ConfigError(f"selection.rule: expected one of {SELECTION_RULES}, got {rule!r}")
    prio = (
        _vector("selection.priorities", se["priorities"], len(OBJECTIVE_NAMES))
        if "priorities" in se
        else cfg.selection.priorities
    )
    if min(prio) < 0 or sum(prio) <= 0:
        raise ConfigError("selection.priorities: must be ≥ 0 with a positive sum")
    limits = cfg.selection.limits if not p else ()
    if "limits" in se:
        lim = se["limits"]
        if isinstance(lim, list | tuple):  # the to_dict() form: [[name, value], ...]
            try:
                lim = {str(k): v for k, v in lim}
            except (TypeError, ValueError):
                raise ConfigError("selection.limits: expected a table name = value") from None
        if not isinstance(lim, dict):
            raise ConfigError("selection.limits: expected a table, e.g. { ts_theta = 10.0 }")
        for k in lim:
            if k not in OBJECTIVE_NAMES:
                raise ConfigError(
                    f"selection.limits: unknown objective {k!r} (known: {list(OBJECTIVE_NAMES)})"
                )
        limits = tuple(
            (k, _number(f"selection.limits.{k}", lim[k])) for k in OBJECTIVE_NAMES if k in lim
        )
    hv_ref = cfg.selection.hv_reference
    if se.get("hv_reference") is not None:  # None: a results.json of the default
        hv_ref = _vector("selection.hv_reference", se["hv_reference"], len(OBJECTIVE_NAMES))
        if min(hv_ref) <= 0:
            raise ConfigError(
                f"selection.hv_reference: every entry must be > 0 (objective units), got "
                f"{list(hv_ref)}"
            )
        if min(hv_ref) < _TINY:  # objectives are divided by it: F / 1e-310 overflows to inf
            raise ConfigError(
                f"selection.hv_reference: every entry must be ≥ {_TINY:.3g} (a subnormal "
                f"number; the objectives are divided by it), got {list(hv_ref)}"
            )
    sel = SelectionConfig(rule=rule, priorities=prio, limits=limits, hv_reference=hv_ref)

    return DesignConfig(
        plant=cfg.plant,
        uncertainty=unc,
        weights=weights,
        synthesis=syn,
        simulation=sim,
        mode=md,
        selection=sel,
        name=name,
    )


def load_config(path: str | Path) -> DesignConfig:
    """Read and validate a TOML design file.

    Parameters
    ----------
    path : str or os.PathLike
        A UTF-8 TOML file in the format of the module notes: every table and key is
        optional, and those left out take the UUV defaults of :func:`default_config`.

    Returns
    -------
    DesignConfig
        The validated configuration (:func:`config_from_dict` of the file's tables).

    Raises
    ------
    TypeError
        If ``path`` is not a ``str`` or path-like object.
    FileNotFoundError
        If the file does not exist.
    ConfigError
        If ``path`` is a folder or cannot be read as UTF-8 text, for a TOML syntax error, or
        for any unknown or invalid key (the message names it).

    Examples
    --------
    >>> import pathlib
    >>> import shutil
    >>> import tempfile
    >>> import jaxmode as jm
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> path = folder / "design.toml"
    >>> _ = path.write_text('''
    ... [mode]
    ... generations = 3
    ... [selection]
    ... rule = "priorities"
    ... priorities = [4, 1, 1, 1, 1]
    ... ''', encoding="utf-8")
    >>> cfg = jm.load_config(path)
    >>> cfg.name, cfg.mode.runs, cfg.mode.generations, cfg.selection.rule
    ('uuv', 1, 3, 'priorities')
    >>> cfg.selection.priorities
    (4.0, 1.0, 1.0, 1.0, 1.0)
    >>> _ = path.write_text('''
    ... [mode]
    ... generation = 3
    ... ''', encoding="utf-8")
    >>> try:
    ...     jm.load_config(path)
    ... except jm.ConfigError as exc:
    ...     print(exc)  # doctest: +ELLIPSIS
    unknown key mode.'generation' (known: ['CR', 'F', ...])
    >>> shutil.rmtree(folder)
    """
    if not isinstance(path, str | os.PathLike):
        raise TypeError(f"load_config: path must be a str or Path, got {type(path).__name__}")
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{path}: is a folder, not a config file")
    if not path.is_file():
        raise FileNotFoundError(f"config file not found: {path}")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: cannot read the config file (not UTF-8 text)") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the config file ({exc.strerror or exc})") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    return config_from_dict(raw)
