"""The design problem: plant, uncertainty set, weights, objectives and constraints, evaluated
for a whole population in one jitted call (paper Section IV, eqs. 30-36, Figure 3).

For each candidate θ (one row of ``theta [pop, n_params]``):

1. synthesis (:func:`jaxmode.synthesize`): shaped plant ``Ps = W2·P·W1``, ``γ_min``, the central
   controller at ``factor·γ_min``, its margin ``b(Ps, K∞)`` and the 2-DOF controller;
2. robustness (:func:`jaxmode.shaped_nugap_max`): ``max_i δν(W2 P W1, W2 P_i W1)`` over the
   perturbed plant set, from frequency responses precomputed once;
3. performance (:func:`jaxmode.step_objectives`): the five objectives of eq. 34 from the
   closed-loop response to the reference step, except the steady-state error, which is the
   worst over the perturbed plant set (:func:`robust_ess`: nominally it is zero by
   construction of the 2-DOF reference scaling).

Constraints (``G ≤ 0`` feasible), the paper's E-H∞ LSDP:

* ``g1 = γ_min − γ_max`` (``β_c = 3.0``: ε = 1/γ_min ≥ 1/3, above the 0.25 rule of thumb);
* ``g2 = max_i δν(Ps, Ps_i) − b(Ps, K∞)``: every perturbed plant lies inside the ball the
  controller provably stabilizes (Vinnicombe; paper eq. 26 and its corollary).

A candidate whose synthesis or simulation fails gets ``F = G = +inf`` and a reason code
(:class:`EvalReason`); no NaN leaves :meth:`Problem.evaluate`.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from enum import IntEnum
from functools import cached_property
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..lti import _smallla
from ..lti._ss import SS, freqresp, ss
from ..robust._lsdp import Reason, Synthesis, margin_b, synthesize, with_margin
from ..robust._nugap import (
    _UNROLL_MAX,
    PAIR_CLOSED_MAX,
    PoleCounts,
    _shape_plant,
    chordal_distance,
    planar,
    pole_counts,
    shaped_nugap_max,
    shaped_nugap_max_planar,
)
from ..robust._nugapzoom import (
    ZOOM_ENDS,
    ZOOM_OMEGA,
    ZoomGrid,
    input_columns,
    kept_columns,
    shaped_nugap_max_zoom,
    zoom_stride,
)
from ..robust._perturb import ParametricSet
from ..robust._weights import LeadLagWeights, PaperWeights, WeightStructure
from ..timedomain._objectives import SimSettings, step_objectives
from ..timedomain._simulate import closed_loop
from ._config import DesignConfig, default_config, grid_segments, tracked_state
from ._exported import StoredStage, static_fingerprint
from ._xlaflags import fusion_emitter_options, low_opt_options

Array = jax.Array

#: Default ν-gap grid: 256 points over 7 decades (the shaped UUV plants have all their
#: structure between 1e-3 and 1e4 rad/s; the peak is refined by parabolic interpolation).
DEFAULT_NUGAP_OMEGA = np.logspace(-3.0, 4.0, 256)

#: Largest batch one compiled stage evaluates at a time. Small chunks are faster on the CPU:
#: the ν-gap's element-wise loops pass ``chunk × 64 × 256`` arrays from one to the next, which
#: stay in the caches for a chunk of 16 (2 MB each) and not for 240 (31 MB). The default
#: design's 480 trials of a generation, one core: 2.06 s in chunks of 240, 1.47 s in chunks of
#: 16; two cores (the chunks side by side, :meth:`Problem.evaluate_traced`): 1.20 s → 0.86 s
#: (2026-12-20; 24, 32 and 40 rows were in between). The size does not depend on the machine,
#: so neither do the compiled programs nor the results.
CHUNK = 16
#: A population larger than every compiled chunk size reuses the largest one if it needs at
#: most this many chunks of it, or at most :data:`REUSE_ROWS` rows in all (instead of
#: compiling its own size).
REUSE_CHUNKS = 4
REUSE_ROWS = 256


def _new_chunk_size(pop: int) -> tuple[int, int]:
    """``(rows per chunk, that rounded up to a multiple of 8)`` for ``ceil(pop / CHUNK)``
    equal chunks."""
    n_chunks = -(-pop // CHUNK)
    need = -(-pop // n_chunks)
    return need, -(-need // 8) * 8


class EvalReason(IntEnum):
    """Why a candidate is infeasible (0 = evaluated). Synthesis codes are :class:`Reason`'s;
    simulation failures are offset by 100."""

    OK = 0
    SIM_UNSTABLE = 101
    SIM_NONFINITE = 102


class ProblemData(NamedTuple):
    """The arrays of a problem (a pytree, passed to the jitted kernel as an argument).

    Attributes
    ----------
    plant : SS  # nominal plant
    omega : Array  # [n_ω] ν-gap grid
    P_jw : Array  # [n_ω, p, m] nominal frequency response
    Pi_jw : Array  # [n_pert, n_ω, p, m] perturbed frequency responses
    P_pl, Pi_pl : Array  # the same, planar: [2, p, m, (n_pert,) n_ω] (robust._nugap.planar)
    counts_nom : PoleCounts  # pole counts of P
    counts_pert : PoleCounts  # [n_pert] of each P_i
    pert_A : Array  # [n_pert, n, n] perturbed state matrices (for the steady-state error)
    pert_B : Array  # [n_pert, n, m]
    nom_dc : Array  # [p, m] DC gain P(0) = D − C A⁻¹ B of the nominal plant (NaN: A singular)
    pert_dc : Array  # [n_pert, p, m] DC gains P_i(0)
    pert_xdc : Array  # [n_pert, n, m] DC state maps −A_i⁻¹ B_i (x∞ = pert_xdc u∞)
    zoom : ZoomGrid or None  # the ν-gap's fine grid and its coarse copies (robust._nugapzoom);
        # None: the ν-gap is evaluated on every point of ``omega``
    omega_e : Array or None  # [2] :data:`ZOOM_ENDS`, the limits beyond any grid where the
        # ν-gap stage and its surrogate also evaluate κ (the zoom grid holds a planar copy)
    P_e, Pi_e : Array or None  # [2, p, m], [n_pert, 2, p, m] complex responses there
    cols : Array or None  # [r, m]: ``P_pl``, ``Pi_pl`` (and the zoom grid) hold r < m input
        # columns, ``P = P_r cols`` in every plant (robust._nugapzoom.input_columns)
    """

    plant: SS
    omega: Array
    P_jw: Array
    Pi_jw: Array
    P_pl: Array
    Pi_pl: Array
    counts_nom: PoleCounts
    counts_pert: PoleCounts
    pert_A: Array
    pert_B: Array
    nom_dc: Array
    pert_dc: Array
    pert_xdc: Array
    zoom: ZoomGrid | None = None
    omega_e: Array | None = None
    P_e: Array | None = None
    Pi_e: Array | None = None
    cols: Array | None = None

    @property
    def dc_ok(self) -> bool:
        """Host: every plant's ``A`` is invertible, so :func:`robust_ess` may use the DC gains."""
        return bool(np.all(np.isfinite(np.asarray(self.pert_xdc)))) and bool(
            np.all(np.isfinite(np.asarray(self.nom_dc)))
        )


class Evaluation(NamedTuple):
    """Per-candidate results of :meth:`Problem.evaluate` (leading axis ``[pop]``).

    Attributes
    ----------
    F : Array  # [pop, 5] objectives (eq. 34), +inf when infeasible
    G : Array  # [pop, 2] constraints [γ_min − γ_max, max δν − b], ≤ 0 feasible, +inf on failure
    gamma_min : Array  # [pop]
    margin : Array  # [pop] b(Ps, K∞) at γ = factor·γ_min
    nugap : Array  # [pop] max_i δν(Ps, Ps_i)
    nugap_index : Array  # [pop] the perturbed plant attaining it
    ok : Array  # [pop] bool: synthesis and simulation succeeded (constraints may still fail)
    reason : Array  # [pop] int, EvalReason / Reason code
    """

    F: Array
    G: Array
    gamma_min: Array
    margin: Array
    nugap: Array
    nugap_index: Array
    ok: Array
    reason: Array


@dataclass(frozen=True, eq=False)
class Problem:
    """A loop-shaping design problem, ready to evaluate populations.

    Build it with :meth:`from_config` (the UUV default: ``Problem.from_config()``).

    Attributes
    ----------
    weights : WeightStructure  # θ → (W1, W2)
    bounds : (lower, upper)  # [n_params] each
    data : ProblemData
    factor : float  # controller built at factor·γ_min
    gamma_max : float  # constraint γ_min ≤ gamma_max
    track : tuple[int, ...]  # tracked outputs
    sim : SimSettings
    parametric : ParametricSet  # where the perturbed plants come from
    hv_ref : tuple[float, ...] or None  # ``[selection] hv_reference``

    Examples
    --------
    >>> from jaxmode import Problem, uuv
    >>> prob = Problem.from_config()
    >>> ev = prob.evaluate(uuv.paper_candidates())
    >>> ev.F.shape, ev.G.shape
    ((5, 5), (5, 2))
    """

    weights: WeightStructure
    bounds: tuple[np.ndarray, np.ndarray]
    data: ProblemData
    factor: float = 1.1
    gamma_max: float = 3.0
    track: tuple[int, ...] = (2,)
    sim: SimSettings = field(default_factory=SimSettings)
    parametric: ParametricSet | None = None
    n_obj: int = 5
    n_con: int = 2
    # the hypervolume's reference point (``[selection] hv_reference``; None: the default of
    # jaxmode.pipeline._design.hv_reference). No kernel reads it; the targets' and refine's δ
    # are fractions of it, so it steers a design with targets
    hv_ref: tuple[float, ...] | None = None

    @staticmethod
    def from_config(cfg: DesignConfig | None = None, omega=None) -> Problem:
        """Build the problem of a :class:`DesignConfig` (default: the paper's UUV case).

        A tracked output ``y = c · x_i`` with ``c ≠ 1`` (``C = [[57.3]]``: degrees of a state
        in radians) makes ``data.plant`` measure ``x_i`` in the output's units (``c · x_i``),
        so that the objectives, read on that state, are the output's; the controllers and
        the ν-gap do not depend on state coordinates.
        """
        cfg = default_config() if cfg is None else cfg
        if not isinstance(cfg, DesignConfig):
            hint = " (read a file with jaxmode.load_config)" if isinstance(cfg, str) else ""
            raise TypeError(
                f"Problem.from_config: expected a DesignConfig, got {type(cfg).__name__}{hint}"
            )
        pc = cfg.plant
        A, B, C = (np.asarray(M, float) for M in (pc.A, pc.B, pc.C))
        i, c = tracked_state(pc, cfg.simulation.track)
        if c != 1.0:
            # the tracked output is c·x_i (a sensor in other units, C = [[57.3]] for degrees):
            # x_i is measured in the output's units, x̃_i = c·x_i, so that the objectives read
            # on it are the output's (its steady-state error in the reference's units) and the
            # reports plot it against the reference. A change of state coordinates: the
            # input-output behaviour, hence the controller and the ν-gap, is the same, and so
            # is the parametric set (entry-wise factors commute with a diagonal scaling)
            A, B, C = A.copy(), B.copy(), C.copy()
            A[i, :] *= c
            A[:, i] /= c
            B[i, :] *= c
            C[:, i] /= c
        P = ss(A, B, C, pc.D)
        m, p = pc.B.shape[1], pc.C.shape[0]
        if (m, p) == (3, 3) and cfg.weights.integrators == (False, False, True):
            weights: WeightStructure = PaperWeights()
        else:
            weights = LeadLagWeights(n_inputs=m, n_outputs=p, integrators=cfg.weights.integrators)
        unc = cfg.uncertainty
        pset = ParametricSet.from_exact(A, B, unc.percent, unc.exact_A, unc.B_column_groups)
        Ai, Bi = pset.sample(unc.n_plants, unc.seed)
        # The ν-gap on the fine zoom grid where its kernel applies (≤ 3 outputs and kept input
        # columns, make_data); a grid the caller gives is evaluated on every point instead.
        zoom = omega is None
        omega = np.asarray(DEFAULT_NUGAP_OMEGA if omega is None else omega, float)
        data = make_data(P, Ai, Bi, omega, zoom=zoom)
        _check_integrators(cfg.weights.integrators, data.cols)
        sim = _sim_settings(cfg, i)
        return Problem(
            weights=weights,
            bounds=(np.asarray(cfg.weights.lower, float), np.asarray(cfg.weights.upper, float)),
            data=data,
            factor=cfg.synthesis.factor,
            gamma_max=cfg.synthesis.gamma_max,
            track=(cfg.simulation.track,),
            sim=sim,
            parametric=pset,
            hv_ref=cfg.selection.hv_reference,
        )

    @property
    def n_params(self) -> int:
        return self.weights.n_params

    @cached_property
    def _stage_functions(self):
        """The vmapped stages (:data:`STAGES`: synthesis, margin, ν-gap, simulation, robust
        e_ss, merge) before ``jax.jit``, and the XLA compiler options each is to be compiled
        with (None or a dict).

        The margin b(Ps, K∞) is a stage of its own (``synthesize(..., margin=False)``, then
        :func:`~jaxmode.robust._lsdp.margin_b` of its ``Gs`` and ``Kinf``; the merge applies
        the closed loop's stability as :func:`~jaxmode.robust._lsdp.with_margin` does): it
        was 6 of the synthesis program's 10 s of compile, and a first generation compiles the
        two side by side (:meth:`_compile_side_by_side`).

        ``jax.jit`` takes compiler options at the top level only, so a caller that wraps a
        stage in a program of its own (``_sharding``'s ``shard_map``) takes the functions and
        puts the options on its outer ``jax.jit``.
        """
        weights, factor, track, sim, gmax = (
            self.weights,
            self.factor,
            self.track,
            self.sim,
            self.gamma_max,
        )
        syn = jax.vmap(
            lambda th, P: synthesize(P, weights, th, factor, track, margin=False),
            in_axes=(0, None),
        )
        mar = jax.vmap(lambda G, K: margin_b(G, K))
        nug = jax.vmap(lambda th, data: nugap_stage(th, data, weights), in_axes=(0, None))
        obj = jax.vmap(lambda K, P: step_objectives(P, K, sim), in_axes=(0, None))
        ess_fn = robust_ess if self.data.dc_ok else robust_ess_closed_loop
        ess = jax.vmap(lambda K, data: ess_fn(K, data, sim), in_axes=(0, None))
        merge = jax.vmap(lambda s, b, n, o, e: merge_stages(s, b, n, o, e, gmax))
        # the dense ν-gap runs a third faster with XLA's fusion emitters (_xlaflags); the
        # zoomed one does not: with the elemental emitters it compiles in 4.3–5.1 s instead
        # of 7.9–11.0 s and runs in 44–47 instead of 47–58 ms for 16 UUV candidates (one core
        # each, side by side, 2026-12-22): its coarse loops are short, and the emitters'
        # gain was on the long dense ones
        nug_opts = (fusion_emitter_options() or None) if self.data.zoom is None else None
        # the synthesis, its margin and the e_ss compile sooner at LLVM's level 1 and run as
        # fast (_xlaflags.low_opt_options); the simulation does not (22 % slower)
        low = low_opt_options() or None
        opts = (low, low, nug_opts, None, low, None)
        return (syn, mar, nug, obj, ess, merge), opts

    @cached_property
    def _stages(self):
        """Jitted, vmapped stages (synthesis, margin, ν-gap, simulation, robust e_ss) and their
        merge.

        Compiled as separate programs: each compiles faster than the fused whole, and the
        intermediate arrays are small (controllers of order ~16). None contains a LAPACK
        call (:mod:`jaxmode.lti._smallla` says why: batched LAPACK custom calls deadlocked XLA's
        CPU thread pool on 2 cores, jaxlib 0.10.2); the ``cc`` check in
        ``tests/pipeline/test_pipeline.py`` keeps it that way.
        """
        fns, opts = self._stage_functions
        return tuple(jax.jit(f, compiler_options=o) for f, o in zip(fns, opts, strict=True))

    @cached_property
    def _stored_stages(self):
        """:attr:`_stages` as :class:`~jaxmode.pipeline._exported.StoredStage` s: while the
        cache stores stages (``enable_cache(store_stages=True)``), a second process loads
        their programs instead of tracing them."""
        fp = static_fingerprint(
            self.weights, self.factor, self.track, self.sim, self.gamma_max, self.data.dc_ok
        )
        names = STAGES
        opts = self._stage_functions[1]
        return tuple(
            StoredStage(n, f, fp, o) for n, f, o in zip(names, self._stages, opts, strict=True)
        )

    def evaluate(self, theta, *, check_bounds: bool = True) -> Evaluation:
        """Evaluate a population ``theta [pop, n_params]`` (batched, jitted stages).

        ``check_bounds=False`` evaluates points outside :attr:`bounds` too (the paper's
        candidates on a design whose ``[weights]`` bounds exclude them: a report's comparison,
        a target); the search never leaves them.

        Raises
        ------
        ValueError
            If ``theta`` is not ``[pop, n_params]`` or is empty, or (``check_bounds``) a
            finite entry lies outside :attr:`bounds` (by more than 1e-9 of the box's width: a
            log search's ``exp(z) − s`` can sit a rounding step beyond its bound). Non-finite
            entries are evaluated (as infeasible candidates), not rejected.

        Examples
        --------
        The paper's five candidates (Table III) on the UUV problem. Skipped when doctests
        run: building the problem takes seconds and the first evaluation compiles the stages
        for tens of seconds.

        >>> import jaxmode as jm
        >>> prob = jm.Problem.from_config()  # doctest: +SKIP
        >>> ev = prob.evaluate(jm.uuv.paper_candidates())  # doctest: +SKIP
        >>> ev.F.shape, ev.G.shape, ev.ok.tolist()  # doctest: +SKIP
        ((5, 5), (5, 2), [True, True, True, True, True])
        """
        theta = self._checked_theta(theta)
        if check_bounds:
            self._check_bounds(theta)
        return self.evaluate_traced(theta)

    def _check_bounds(self, theta: Array) -> None:
        """Host: every finite entry of ``theta`` inside :attr:`bounds` (within rounding)."""
        th = np.asarray(theta)
        lo, hi = (np.asarray(b, float) for b in self.bounds)
        tol = 1e-9 * (hi - lo)
        out = np.isfinite(th) & ((th < lo - tol) | (th > hi + tol))
        if out.any():
            r, j = (int(k) for k in np.argwhere(out)[0])
            raise ValueError(
                f"theta[{r}, {j}] = {th[r, j]:g} lies outside parameter {j}'s bounds "
                f"[{lo[j]:g}, {hi[j]:g}] (weights.lower / upper; {int(out.any(axis=1).sum())} "
                f"of {th.shape[0]} rows outside); pass check_bounds=False to evaluate it anyway"
            )

    def _checked_theta(self, theta) -> Array:
        theta = jnp.asarray(theta, jnp.float64)
        if theta.ndim != 2 or theta.shape[1] != self.n_params:
            raise ValueError(
                f"theta must be [pop, {self.n_params}], got shape {tuple(theta.shape)}"
            )
        if theta.shape[0] == 0:
            raise ValueError("theta must hold at least one candidate")
        return theta

    def reuse_chunk_of(self, pop: int) -> int:
        """Evaluate later populations in the chunk size a population of ``pop`` gets (e.g. a
        design's ``runs · pop_size`` trials), as if one had been evaluated; returns the size.

        A new process (``jaxmode refine`` after ``jaxmode design``) then evaluates a single
        target and a front of any length with the design's program, which the persistent
        compilation cache holds, instead of compiling one size for each (15–60 s apiece)."""
        size = _new_chunk_size(int(pop))[1]
        self._compiled_sizes.add(size)
        return size

    @cached_property
    def _compiled_sizes(self) -> set[int]:
        """Chunk sizes the stages have been compiled for (grows as populations arrive)."""
        return set()

    def _chunks(self, theta: Array) -> tuple[list[Array], int]:
        """``theta`` cut into equal chunks (the last padded with copies of the first row).

        A population of ``pop`` is cut into ``ceil(pop / CHUNK)`` equal chunks, each rounded up
        to a multiple of 8 (the UUV design's 6 × 80 = 480 trials: 30 chunks of 16, no padding;
        the paper's 5 candidates: one chunk of 8). A population that fits a chunk size compiled
        before reuses it instead, and so does a larger one that the largest compiled size
        covers in at most :data:`REUSE_CHUNKS` chunks, or in at most :data:`REUSE_ROWS` rows
        (a module that compiled 8 rows evaluates 24 as three chunks of 8, not two of 16):
        evaluating padding rows or a few more chunks costs far less than compiling a
        new shape (a chunk of 16 runs in ~50 ms; compiling the synthesis stage for a new size
        takes 10–25 s on 2 cores).
        """
        pop = theta.shape[0]
        need, default = _new_chunk_size(pop)
        fits = [s for s in self._compiled_sizes if s >= need]
        largest = max(self._compiled_sizes, default=0)
        if fits:
            size = min(fits)
        elif largest and -(-pop // largest) * largest <= max(REUSE_CHUNKS * largest, REUSE_ROWS):
            size = largest
        else:
            size = default
        self._compiled_sizes.add(size)
        total = -(-pop // size) * size
        theta = jnp.concatenate([theta, jnp.broadcast_to(theta[:1], (total - pop, theta.shape[1]))])
        return [theta[c * size : (c + 1) * size] for c in range(total // size)], pop

    def evaluate_traced(self, theta: Array) -> Evaluation:
        """:meth:`evaluate` without the host-side checks (a JAX array ``[pop, n]``).

        The population is evaluated in chunks of at most :data:`CHUNK` candidates: the ν-gap
        stage's ``chunk × n_pert × n_ω`` arrays then stay in the caches, and the chunks run
        side by side on the usable CPUs (:meth:`_evaluate_chunks`).
        """
        chunks, pop = self._chunks(theta)
        return _concat(self._evaluate_chunks(chunks), pop)

    def _evaluate_chunks(
        self, chunks: list[Array], data: ProblemData | None = None
    ) -> list[Evaluation]:
        """Equal-sized chunks through the stages, finished on return, in order (``data``:
        another plant set of this problem's structure, as ``benchmarks.scaling`` sweeps)."""
        data = self.data if data is None else data
        overlap = self._stages_may_overlap

        def run(th):
            return evaluate_chunk(self._stored_stages, data, th, overlap)

        workers = min(len(chunks), _usable_cpus()) if overlap else 1
        if workers <= 1:
            return [run(th) for th in chunks]
        # The chunks side by side, one thread each: the synthesis and simulation loops use one
        # core per program, and XLA's CPU client runs the programs of one thread one after the
        # other (two syntheses of 80 dispatched together: 150 ms; from two threads: 102 ms;
        # 2026-12-20). A shape not seen before is compiled (or loaded) first, before two
        # threads could ask for the same program; the workers run under this thread's JAX
        # settings (default device, matmul precision, dtype promotion), which are thread-local.
        here = _in_this_threads_settings()
        key = (chunks[0].shape, data.Pi_jw.shape)
        if key not in self._warmed:
            self._compile_side_by_side(chunks[0], data, here)
            self._warmed.add(key)
        with ThreadPoolExecutor(workers) as pool:
            return list(pool.map(here(run), chunks))

    @cached_property
    def _warmed(self) -> set[tuple]:
        """(chunk shape, plant-set shape) pairs :meth:`_compile_side_by_side` has compiled."""
        return set()

    def _compile_side_by_side(self, theta: Array, data: ProblemData, here) -> None:
        """Compile (or load) the six stages for ``theta``'s shape, two compiles at a time.

        This thread traces and lowers the stages one after the other
        (:meth:`~jaxmode.pipeline._exported.StoredStage.prepare`), each stage's XLA compile
        starting in one of two worker threads as soon as it is lowered; the stages after the
        synthesis are prepared on zeros of its output's shapes. Then the merge. Tracing and
        lowering hold Python's lock and XLA's compile does not: until 2026-12-23 each of two
        threads traced, lowered and compiled its own stages (the synthesis, simulation and
        e_ss; the ν-gap and the margin), so the two traces contended for the lock and the
        margin's trace waited for the ν-gap's compile. First step of ``benchmarks.generation``'s
        problem, cold (``JAXMODE_NO_CACHE=1``), the two codes alternating three times: 18.7 /
        20.8 / 17.6 → 16.9 / 19.1 / 16.2 s on a slow afternoon (15.2 / 16.0 / 16.9 → 13.8 /
        14.6 / 15.1 s an hour before); with the stage store on and empty, as a first ``jaxmode
        design``: 21.9 / 20.8 → 19.3 / 17.2 s. ``here`` wraps what the threads run in the
        caller's JAX settings (:func:`_in_this_threads_settings`)."""
        syn, mar, nug, obj, ess, merge = self._stored_stages
        # from the stored program where there is one: tracing the synthesis for its output
        # shapes took 2–4 s of a second process's first generation
        shapes = syn.eval_shape(theta, data.plant)
        # host zeros: ``jnp.zeros`` compiled a small program for each of the synthesis's
        # output shapes, 16 of them, on this thread, on the first generation's critical path
        # (and again in every process: each compiles below the persistent cache's threshold)
        zeros = jax.tree.map(lambda a: np.zeros(a.shape, a.dtype), shapes)
        jobs = (
            (syn, (theta, data.plant)),
            (nug, (theta, data)),
            (mar, (zeros.Gs, zeros.Kinf)),
            (obj, (zeros.K2dof, data.plant)),
            (ess, (zeros.K2dof, data)),
        )
        with ThreadPoolExecutor(2) as pool:
            # each stage's compile starts as soon as this thread has traced and lowered it
            compiles = [pool.submit(here(stage.prepare(*args))) for stage, args in jobs]
            for c in compiles:
                c.result()
        m, n = mar(zeros.Gs, zeros.Kinf), nug(theta, data)
        o, e = obj(zeros.K2dof, data.plant), ess(zeros.K2dof, data)
        jax.block_until_ready(merge(zeros, m, n, o, e))

    @cached_property
    def _stages_may_overlap(self) -> bool:
        """Whether a chunk's stages may be dispatched without waiting for each other.

        The ν-gap needs only θ, so it can run beside the synthesis, whose loops use one thread
        of XLA's CPU pool while the ν-gap's element-wise loops take the others (a generation of
        80 on 2 cores: 241 → 194 ms, 2026-12-20). That is safe when no stage calls LAPACK:
        batched LAPACK custom calls running concurrently deadlocked XLA's CPU pool (jaxlib
        0.10.2, :mod:`jaxmode.lti._smallla`). jaxmode's own kernels call none for plants of up
        to ``_nugap._UNROLL_MAX`` inputs and outputs (tests/pipeline/test_pipeline.py lowers
        the stages and looks); a user's :class:`CustomWeights` might, so its stages are awaited
        one by one as before.
        """
        p, m = self.data.P_jw.shape[-2:]
        return isinstance(self.weights, LeadLagWeights) and max(p, m) <= _UNROLL_MAX

    def synthesize(self, theta) -> Synthesis:
        """The synthesis stage alone for ``theta [pop, n_params]`` (controllers, γ_min, margin).

        Uses the same compiled program as :meth:`evaluate` (validation and reports call it
        after a design without compiling anything new).
        """
        syn, mar = self._stored_stages[:2]
        chunks, pop = self._chunks(self._checked_theta(theta))
        parts = []
        for th in chunks:
            s = syn(th, self.data.plant)
            parts.append(jax.block_until_ready(_with_margin(s, *mar(s.Gs, s.Kinf))))
        return _concat(parts, pop)


def _usable_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # no affinity masks (macOS, Windows)
        return os.cpu_count() or 1


def _in_this_threads_settings():
    """A wrapper that runs a function, in another thread, under this thread's JAX settings
    (default device, matmul precision, dtype promotion: thread-local in JAX, so a worker
    thread would otherwise run with the defaults)."""
    dev = jax.config.jax_default_device
    prec = jax.config.jax_default_matmul_precision
    promo = jax.config.jax_numpy_dtype_promotion

    def wrap(fn):
        def call(*args):
            with (
                jax.default_device(dev),
                jax.default_matmul_precision(prec),
                jax.numpy_dtype_promotion(promo),
            ):
                return fn(*args)

        return call

    return wrap


#: The population stages in the order :func:`evaluate_chunk` runs them (and their names in
#: the stage store, :mod:`jaxmode.pipeline._exported`).
STAGES = ("synthesis", "margin", "nugap", "simulation", "ess", "merge")

#: :func:`~jaxmode.robust._lsdp.with_margin` over a batch (:meth:`Problem.synthesize`).
_with_margin = jax.jit(jax.vmap(with_margin))


def evaluate_chunk(stages, data: ProblemData, theta: Array, overlap: bool) -> Evaluation:
    """One chunk through the stages (:data:`STAGES`), finished on return. With ``overlap``
    (:attr:`Problem._stages_may_overlap`) the stages are dispatched at once and XLA runs the
    independent ones side by side; without, each is awaited before the next is dispatched."""
    syn, mar, nug, obj, ess, merge = stages
    wait = (lambda x: x) if overlap else jax.block_until_ready
    s = wait(syn(theta, data.plant))
    n = wait(nug(theta, data))
    m = wait(mar(s.Gs, s.Kinf))
    o = wait(obj(s.K2dof, data.plant))
    e = wait(ess(s.K2dof, data))
    return jax.block_until_ready(merge(s, m, n, o, e))


def _concat(parts: list, pop: int):
    """The chunks' results joined along the population axis, padding rows dropped."""
    return jax.tree_util.tree_map(lambda *xs: jnp.concatenate(xs)[:pop], *parts)


def _check_integrators(integrators, cols) -> None:
    """Refuse integrators on two inputs whose columns of ``[B; D]`` are proportional in every
    plant (``cols``, :func:`~jaxmode.robust._nugapzoom.input_columns`): the plant sees one
    combination of the two integrators' states, the other is an integrator no controller
    reaches, and every candidate's synthesis fails (found 2026-12-24: all infeasible)."""
    if cols is None:
        return
    integ = np.asarray(integrators, bool)
    for row in np.asarray(cols):
        group = np.flatnonzero(row != 0.0)
        both = group[integ[group]]
        if both.size > 1:
            raise ValueError(
                f"weights.integrators: inputs {both.tolist()} have proportional columns of B "
                "(and D) in every plant and each has an integrator; the plant sees one "
                "combination of them, so the other is an integrator no controller can "
                f"stabilize. Keep one integrator among inputs {group.tolist()}"
            )


def _sim_settings(cfg: DesignConfig, tracked: int) -> SimSettings:
    """Objective settings; ``tracked`` is the plant state the tracked output reads
    (:func:`~jaxmode.pipeline._config.tracked_state`)."""
    n = cfg.plant.A.shape[0]
    off = tuple(i for i in range(n) if i != tracked)
    h = cfg.simulation.horizon
    N = cfg.simulation.n_steps
    if cfg.name == "uuv" and (h, N) == (20.0, 2000):
        segments = SimSettings().segments  # the graded default grid (fast modes resolved)
    else:
        # the same grading scaled to the requested horizon and sample count
        segments = grid_segments(h, N)
    return SimSettings(
        r_amplitude=cfg.simulation.step,
        segments=segments,
        tracked_state=tracked,
        offaxis_states=off,
    ).validated(n_states=n, n_ref=1)


def make_data(
    P: SS, Ai: np.ndarray, Bi: np.ndarray, omega: np.ndarray, zoom: bool = False
) -> ProblemData:
    """Precompute the plant-side frequency responses and pole counts (host, once).

    ``zoom``: also the responses on :data:`ZOOM_OMEGA` for the ν-gap stage
    (:class:`ZoomGrid`, coarse step from :func:`zoom_stride` of the nominal plant), where the
    plant has at most 3 outputs and 3 kept input columns (:func:`input_columns`).
    """

    def responses(w):
        fr = jax.jit(jax.vmap(lambda A, B: freqresp(SS(A, B, P.C, P.D), w)))
        return jax.jit(lambda G: freqresp(G, w))(P), fr(jnp.asarray(Ai), jnp.asarray(Bi))

    P_jw, Pi_jw = responses(omega)
    grid = None
    A, B, C, D = (np.asarray(x, float) for x in P)
    As = np.concatenate([A[None], np.asarray(Ai, float)])
    Bs = np.concatenate([B[None], np.asarray(Bi, float)])
    # the limits at ω → 0 and ∞ for every plant (the supremum of κ can sit there, beyond any
    # grid: ZOOM_ENDS)
    R_e = _freqresp_np(As, Bs, C, D, ZOOM_ENDS)
    # inputs with proportional columns in every plant (the UUV's thrusters 2 and 3) are one
    # column of the ν-gap's responses: the same κ and windings from smaller matrices, and a
    # determinant that does not cancel (robust._nugapzoom.input_columns)
    T = input_columns(Bs, np.broadcast_to(D, (len(Bs), *D.shape)))
    keep = slice(None) if T is None else np.argmax(T != 0.0, axis=1)  # each group's first
    # the zoom's kernel has closed forms up to 3 × 3: a plant of 4 inputs in 2 proportional
    # pairs qualifies by its kept columns
    kept = B.shape[1] if T is None else T.shape[0]
    if zoom and max(C.shape[0], kept) <= PAIR_CLOSED_MAX:
        # by NumPy: a jitted freqresp of 4 097 points compiles anew for every plant count
        # (1.6–2.5 s a problem), a batched solve takes a few ms

        def planar_np(R):  # planar: [k, n_ω, p, m] complex → [2, p, m, k, n_ω]
            return np.moveaxis(np.stack([R.real, R.imag]), (3, 4), (1, 2))

        pl, pe = planar_np(_freqresp_np(As, Bs, C, D, ZOOM_OMEGA)), planar_np(R_e)
        stride = zoom_stride(A, B, C, D)
        pl, pe = pl[:, :, keep], pe[:, :, keep]
        ends = (ZOOM_ENDS, pe[:, :, :, 0], pe[:, :, :, 1:])
        grid = ZoomGrid.from_fine(ZOOM_OMEGA, pl[:, :, :, 0], pl[:, :, :, 1:], stride, ends, T)
    counts_pert = pole_counts(
        SS(
            jnp.asarray(Ai),
            jnp.asarray(Bi),
            jnp.broadcast_to(P.C, (len(Ai), *P.C.shape)),
            jnp.broadcast_to(P.D, (len(Ai), *P.D.shape)),
        )
    )
    nom_dc, _ = _dc_maps(np.asarray(P.A), np.asarray(P.B), np.asarray(P.C), np.asarray(P.D))
    dcs = [_dc_maps(a, b, np.asarray(P.C), np.asarray(P.D)) for a, b in zip(Ai, Bi, strict=True)]
    return ProblemData(
        plant=P,
        omega=jnp.asarray(omega),
        P_jw=P_jw,
        Pi_jw=Pi_jw,
        P_pl=planar(P_jw)[:, :, keep],
        Pi_pl=planar(Pi_jw)[:, :, keep],
        counts_nom=pole_counts(P),
        counts_pert=counts_pert,
        pert_A=jnp.asarray(Ai),
        pert_B=jnp.asarray(Bi),
        nom_dc=jnp.asarray(nom_dc),
        pert_dc=jnp.asarray(np.stack([g for g, _ in dcs])),
        pert_xdc=jnp.asarray(np.stack([h for _, h in dcs])),
        zoom=grid,
        omega_e=jnp.asarray(ZOOM_ENDS),
        P_e=jnp.asarray(R_e[0]),
        Pi_e=jnp.asarray(R_e[1:]),
        cols=None if T is None else jnp.asarray(T),
    )


def _freqresp_np(As, Bs, C, D, w) -> np.ndarray:
    """Host: ``C (jωI − A_k)⁻¹ B_k + D`` for stacks ``As [k, n, n]``, ``Bs [k, n, m]``,
    as ``[k, n_ω, p, m]`` complex (one batched LAPACK solve)."""
    k, n = As.shape[:2]
    if n == 0:
        return np.broadcast_to(D.astype(complex), (k, len(w), *D.shape)).copy()
    M = 1j * np.asarray(w)[None, :, None, None] * np.eye(n) - As[:, None]
    X = np.linalg.solve(M, np.broadcast_to(Bs[:, None], (k, len(w), *Bs.shape[1:])))
    return C @ X + D


def _dc_maps(A, B, C, D) -> tuple[np.ndarray, np.ndarray]:
    """Host: ``(P(0), −A⁻¹ B)`` of one plant, NaN when ``A`` is (numerically) singular."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    if A.shape[0] and np.linalg.cond(A) < 1e12:
        H = -np.linalg.solve(A, B)
    else:
        H = np.full(B.shape, np.nan if A.shape[0] else 0.0)
    return np.asarray(C, float) @ H + np.asarray(D, float), H


def nugap_stage(theta: Array, data: ProblemData, weights: WeightStructure) -> tuple[Array, Array]:
    """``max_i δν(W2 P W1, W2 P_i W1)`` and its index for ONE candidate (traceable)."""
    if data.zoom is not None:  # fine grid, evaluated where it matters (robust._nugapzoom)
        at = weights.freqresp_diag if hasattr(weights, "freqresp_diag") else weights.freqresp
        return shaped_nugap_max_zoom(
            data.zoom, data.counts_nom, data.counts_pert, lambda om: at(theta, om)
        )
    at = weights.freqresp_diag if hasattr(weights, "freqresp_diag") else weights.freqresp
    W1_jw, W2_jw = at(theta, data.omega)
    if max(data.P_jw.shape[-2:]) <= PAIR_CLOSED_MAX:  # responses split on the host
        w1, P_pl, Pi_pl = kept_columns(W1_jw, W2_jw, data.cols, data.P_pl, data.Pi_pl)
        value, idx = shaped_nugap_max_planar(
            P_pl, Pi_pl, data.omega, data.counts_nom, data.counts_pert, w1, W2_jw
        )
    else:
        value, idx = shaped_nugap_max(
            data.P_jw, data.Pi_jw, data.omega, data.counts_nom, data.counts_pert, W1_jw, W2_jw
        )
    if data.omega_e is None:
        return value, idx
    # κ at the limits beyond the grid (ω = 1e-9 and 1e12 rad/s) for every plant. The
    # supremum over plants of max(grid value, κ at the ends) is the larger of the two maxima:
    # a plant that fails the winding test already counts 1 ≥ κ. Non-finite: 1, as on the grid.
    W1_e, W2_e = at(theta, data.omega_e)
    k_e = chordal_distance(
        _shape_plant(data.P_e, W1_e, W2_e), _shape_plant(data.Pi_e, W1_e, W2_e)
    )  # [n_pert, 2]
    k_e = jnp.max(jnp.where(jnp.isfinite(k_e), k_e, 1.0), axis=1)
    i_e = jnp.argmax(k_e)
    beyond = k_e[i_e] > value
    return jnp.where(beyond, k_e[i_e], value), jnp.where(beyond, i_e, idx)


def robust_ess(K2dof: SS, data: ProblemData, sim: SimSettings) -> Array:
    """Worst steady-state error of the tracked state over the perturbed plant set.

    The 2-DOF reference scaling makes the NOMINAL steady-state error zero by construction
    (its computed value is rounding noise, ~1e-16, which would make the objective a random
    tie-breaker). What distinguishes candidates is how much tracking degrades when the plant
    is off nominal: with W1's single integrator on a thruster channel, perturbed plants track
    with an offset. So eq. 34's e_ss is taken as ``max_i |r0 − x∞_i|`` over the same perturbed
    plants as the ν-gap constraint, each final value exact from the DC equations of the loop.
    A perturbed loop that is singular at DC gives +inf (stability is not tested here, as in
    :func:`robust_ess_closed_loop`, its reference).

    Why not one ``(n + n_k)``-state solve per plant (:func:`robust_ess_closed_loop`): the
    plant's DC equations ``0 = A_i x + B_i u``, ``y = C x + D u`` give ``x = H_i u`` and
    ``y = P_i(0) u`` (``H_i = −A_i⁻¹ B_i``, precomputed, candidate-independent), and the
    controller's ``0 = A_k x_k + B_ky y + B_kr r``, ``u = C_k x_k + D_ky y + D_kr r`` leave the
    ``(n_k + m)`` unknowns ``v = [x_k; u]`` with ``M_i v = −[B_kr; D_kr] r`` and
    ``M_i = M_0 + U Δ_i V``, ``U = [B_ky; D_ky]``, ``V = [0  I_m]``, ``Δ_i = P_i(0) − P(0)``.
    One factorization of the nominal ``M_0`` per candidate, then Woodbury's identity
    (Golub & Van Loan, *Matrix Computations*, 4th ed., §2.1.4) for each plant:
    ``u_i = u_0 − X_u (I_p + Δ_i X_u)⁻¹ Δ_i u_0`` with ``X = M_0⁻¹ U``, ``u_0 = V M_0⁻¹ b``: a
    ``p × p`` solve per plant instead of an ``(n + n_k)``-state one. By the determinant lemma
    ``det M_i = det M_0 · det(I_p + Δ_i X_u)``, so a singular perturbed loop is exactly a
    singular ``p × p`` system here. Needs every ``A_i`` invertible (:attr:`ProblemData.dc_ok`;
    :class:`Problem` falls back to :func:`robust_ess_closed_loop` otherwise).
    """
    P = data.plant
    n_y, n_u = P.noutputs, P.ninputs
    w = jnp.zeros(K2dof.ninputs - n_y).at[sim.reference_channel].set(sim.r_amplitude)
    Ak, Bk, Ck, Dk = K2dof
    Bky, Bkr, Dky, Dkr = Bk[:, :n_y], Bk[:, n_y:], Dk[:, :n_y], Dk[:, n_y:]
    n_k = Ak.shape[0]
    G0 = data.nom_dc
    M0 = jnp.block([[Ak, Bky @ G0], [Ck, Dky @ G0 - jnp.eye(n_u)]])
    U = jnp.concatenate([Bky, Dky], axis=0)  # [n_k + m, p]
    b = -jnp.concatenate([Bkr @ w, Dkr @ w])
    X = _smallla.solve(M0, jnp.concatenate([U, b[:, None]], axis=1))
    Xu, u0 = X[n_k:, :n_y], X[n_k:, n_y]  # V M0⁻¹ U [m, p], V M0⁻¹ b [m]

    def one(G_i, H_i):
        dG = G_i - G0
        c = _smallla.solve(jnp.eye(n_y) + dG @ Xu, dG @ u0)
        u = u0 - Xu @ c
        return jnp.abs(sim.r_amplitude - H_i[sim.tracked_state] @ u)

    e = jnp.max(jax.vmap(one)(data.pert_dc, data.pert_xdc))
    return jnp.where(jnp.isfinite(e), e, jnp.inf)


def robust_ess_closed_loop(K2dof: SS, data: ProblemData, sim: SimSettings) -> Array:
    """:func:`robust_ess` by one closed-loop DC solve per perturbed plant (any ``A_i``).

    The same quantity (see :func:`robust_ess` for why e_ss is the worst case over the
    perturbed plants), each final value exact from the closed-loop DC gain
    (``0 = A_cl z∞ + B_cl r0``). A perturbed loop that is unstable or singular gives +inf.
    """
    P = data.plant
    w = jnp.zeros(K2dof.ninputs - P.noutputs).at[sim.reference_channel].set(sim.r_amplitude)

    def one(A, B):
        cl = closed_loop(SS(A, B, P.C, P.D), K2dof)
        z = -_smallla.solve(cl.sys.A, cl.sys.B @ w)
        x = (cl.sys.C @ z + cl.sys.D @ w)[sim.tracked_state]
        return jnp.abs(sim.r_amplitude - x)

    e = jnp.max(jax.vmap(one)(data.pert_A, data.pert_B))
    return jnp.where(jnp.isfinite(e), e, jnp.inf)


def merge_stages(syn, margin, nug, obj, ess, gamma_max: float) -> Evaluation:
    """Objectives, constraints and reason codes of ONE candidate from the stages (``syn`` from
    ``synthesize(..., margin=False)``, ``margin = margin_b(syn.Gs, syn.Kinf)``)."""
    syn = with_margin(syn, *margin)  # the closed loop's stability, ok and reason with it
    nu, nu_idx = nug
    obj = obj._replace(F=obj.F.at[2].set(ess))
    ok = syn.ok & obj.feasible
    reason = jnp.where(
        ~syn.ok,
        syn.reason,
        jnp.where(~obj.feasible, 100 + obj.status, EvalReason.OK),
    ).astype(jnp.int32)
    F = jnp.where(ok & jnp.isfinite(obj.F), obj.F, jnp.inf)
    G = jnp.stack([syn.gamma_min - gamma_max, nu - syn.margin])
    G = jnp.where(ok & jnp.all(jnp.isfinite(G)), G, jnp.inf)
    return Evaluation(
        F=F,
        G=G,
        gamma_min=jnp.where(syn.ok, syn.gamma_min, jnp.inf),
        margin=jnp.where(syn.ok, syn.margin, 0.0),
        nugap=jnp.where(jnp.isfinite(nu), nu, 1.0),
        nugap_index=nu_idx.astype(jnp.int32),
        ok=ok,
        reason=reason,
    )


__all__ = ["STAGES", "EvalReason", "Evaluation", "Problem", "ProblemData", "Reason"]
