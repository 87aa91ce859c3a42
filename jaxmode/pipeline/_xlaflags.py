"""XLA's CPU compiler settings for jaxmode's programs: the elemental IR emitters.

jaxmode's programs are made of many small ``while`` loops (the Riccati iterations, the
Hessenberg solves of the margin, the zoom rounds of every supremum over frequency, the
simulations' segments), and on the CPU most of their first-call time is XLA compiling them.
XLA's CPU backend emits element-wise fusions either through its MLIR fusion emitters (the
default of jaxlib 0.10) or through its older elemental IR emitters
(``--xla_cpu_use_fusion_emitters=false``). On these programs the older path compiles about a
quarter faster and the programs run as fast. Measured on the 2-core development machine
(jaxlib 0.10.2, one core each, both settings side by side, 2026-12-17):

* the UUV synthesis stage for 80 candidates: compile 21.8 / 19.3 s → 16.3 / 13.7 s, run
  149 / 142 ms → 160 / 137 ms;
* the ν-gap stage: compile 4.0 / 3.1 s → 1.9 / 1.6 s, run 654 / 576 → 687 / 631 ms;
* ``margin_b`` for 80 loops alone: compile 9.6 → 7.0 s, run 186 → 179 ms;
* the test suite on two workers, cold cache, one run after the other: 364 passed in 524 s
  instead of 765 s.

Results agree to rounding (the largest relative difference over the stages' outputs for 80
UUV candidates was 7e-9, on e_ss ≈ 3e-4: 2e-12 absolute); programs compiled one way and the
other are different cache entries (JAX's cache key includes ``XLA_FLAGS``). A search amplifies
rounding: the default ``jaxmode design`` (seed 0) ended one of its six runs on another path,
merged-front HV 0.6798 → 0.6786, and selected another front member (README, "XLA's CPU
emitters").

XLA reads ``XLA_FLAGS`` once, when JAX first initializes its backends, and an unknown flag
there aborts the process (it is not an exception). So the flag is only added before the first
computation, only for jaxlib versions in which it was checked to exist
(:data:`CHECKED_JAXLIB`), and never over a setting the user made in ``XLA_FLAGS``. The
command line and the benchmarks turn it on; the library leaves the process's XLA settings
alone unless asked (:func:`enable_fast_compile`), and ``JAXMODE_XLA_DEFAULTS=1`` keeps XLA's
defaults everywhere.
"""

from __future__ import annotations

import os

from ._cache import env_flag

#: The flag that selects the elemental IR emitters.
FLAG = "--xla_cpu_use_fusion_emitters=false"
#: ``(major, minor)`` series of jaxlib in which :data:`FLAG` was checked to exist.
CHECKED_JAXLIB = frozenset({(0, 10)})
#: Environment variable that keeps XLA's default emitters when set to 1/true/yes/on.
ENV_OFF = "JAXMODE_XLA_DEFAULTS"


def _backends_initialized() -> bool:
    """Whether JAX has created its backends (then ``XLA_FLAGS`` has been read already)."""
    try:
        from jax._src import xla_bridge

        return bool(xla_bridge.backends_are_initialized())
    except (ImportError, AttributeError):  # a jax without this probe: assume the worst
        return True


def _jaxlib_series() -> tuple[int, int] | None:
    try:
        import jaxlib

        major, minor = (int(x) for x in jaxlib.__version__.split(".")[:2])
    except (ImportError, AttributeError, ValueError):
        return None
    return major, minor


def _user_flags(name: str) -> list[str]:
    """The occurrences of flag ``name`` (``--xla_...``) in ``$XLA_FLAGS``, in order."""
    return [f for f in os.environ.get("XLA_FLAGS", "").split() if f.split("=")[0] == name]


#: :func:`fast_compile_reason`'s reason when nothing prevents :func:`enable_fast_compile`.
NOT_ENABLED = "not enabled in this process"


def fast_compile_reason() -> tuple[bool, str]:
    """Whether XLA's elemental IR emitters are selected in this process, and why (in words).

    Examples
    --------
    >>> import jaxmode as jm
    >>> jm.fast_compile_reason()  # doctest: +SKIP
    (True, 'XLA_FLAGS selects them')
    """
    mine = _user_flags(FLAG.split("=")[0])
    if mine:  # the last occurrence wins, as in XLA's parser
        if mine[-1].split("=", 1)[-1].strip().lower() in {"false", "0"}:
            return True, "XLA_FLAGS selects them"
        return False, f"XLA_FLAGS sets {mine[-1]}"
    if env_flag(ENV_OFF):
        return False, f"${ENV_OFF} is set"
    series = _jaxlib_series()
    if series not in CHECKED_JAXLIB:
        found = "unknown" if series is None else f"{series[0]}.{series[1]}"
        return False, f"jaxlib {found} is not a series the flag was checked in"
    return False, NOT_ENABLED


def fast_compile_info() -> dict:
    """:func:`fast_compile_reason` as ``{"on": bool, "reason": str}`` (for JSON records)."""
    on, reason = fast_compile_reason()
    return {"on": on, "reason": reason}


def enable_fast_compile() -> bool:
    """Compile with XLA's elemental IR emitters on the CPU (about a quarter faster here).

    Adds ``--xla_cpu_use_fusion_emitters=false`` to ``XLA_FLAGS`` when that can still take
    effect: before JAX's first computation in this process, for a jaxlib series in which the
    flag exists, unless ``XLA_FLAGS`` already sets it or ``$JAXMODE_XLA_DEFAULTS`` is set.
    Subprocesses started afterwards inherit it. It changes how XLA generates code, not what
    is computed: results agree to rounding (module notes). The flag is one of XLA's shared
    debug options, read by its CPU backend only (not tried on a GPU here).

    Returns
    -------
    bool
        Whether the flag is in effect for this process's compilations (also when the user's
        ``XLA_FLAGS`` already selected it).

    Examples
    --------
    >>> import jaxmode as jm
    >>> jm.enable_fast_compile()  # first thing, before any computation  # doctest: +SKIP
    True
    """
    on, why = fast_compile_reason()
    if on:
        return True
    if why != NOT_ENABLED or _backends_initialized():
        return False
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + FLAG).strip()
    return True


#: Per-program override that brings back XLA's fusion emitters (a ``jax.jit`` compiler option).
FUSION_EMITTERS = {"xla_cpu_use_fusion_emitters": True}


def fusion_emitter_options() -> dict:
    """``jax.jit`` compiler options for a program that runs faster with the fusion emitters.

    The dense ν-gap stage (a grid given by the user, or plants of more than 3 inputs or
    outputs) is one wide element-wise computation (the 3×3 chordal distance and
    ``det(I + Ps_i* Ps)`` at every perturbed plant and frequency); XLA's MLIR fusion emitters
    run it a third faster than the elemental ones, for 0.8 s more compile. Measured for 80
    UUV candidates, one core each, side by side (2026-12-20): ν-gap stage 300 → 205 ms, compile
    1.9 → 2.7 s; the other stages are not worth it (synthesis 72 → 64 ms for 12.9 → 18.2 s of
    compile; the step simulation 45 → 62 ms). So the elemental emitters stay the process's
    choice and this stage alone overrides them. The zoomed ν-gap of the default grid
    (:mod:`jaxmode.robust._nugapzoom`) is not overridden: it compiles in 4.3–5.1 instead of
    7.9–11.0 s and runs in 44–47 instead of 47–58 ms for 16 UUV candidates with the elemental
    emitters (one core each, side by side, 2026-12-22). Empty (nothing to override) unless the
    elemental emitters are in effect here (:func:`fast_compile_reason`), which implies a
    jaxlib series in which the option was checked to exist.
    """
    return dict(FUSION_EMITTERS) if fast_compile_reason()[0] else {}


#: Per-program override of LLVM's optimization level (XLA's default is 2).
LOW_OPT = {"xla_backend_optimization_level": 1}


def low_opt_options() -> dict:
    """``jax.jit`` compiler options of the programs that compile faster and run as fast with
    LLVM at optimization level 1: the synthesis and e_ss stages and the MODE ask and tell of
    a design.

    The synthesis stage (Riccati sign iterations, the margin's Hessenberg solves, all small
    ``while`` loops) is the longest compile of a design and sat on its critical path (then,
    2026-12-22, one thread compiled it while the other compiled every other stage;
    ``Problem._compile_side_by_side``). At level 1 it compiles 2.6–2.7 s sooner and runs
    as fast; measured for 16 random UUV candidates, one core each, the two settings side by
    side, twice (2026-12-22): trace + compile 14.7 / 14.8 → 12.0 / 12.2 s, run 17.9 / 16.2 →
    15.8 / 15.5 ms. Level 0 compiles in 2.9 s but runs 7× slower; the simulation stage at level
    1 ran 22 % slower and the ν-gap compiled no faster, so they keep XLA's level. The code
    differs, so results differ at rounding level (γ_min and the margin by < 1e-9 relative).

    The robust e_ss stage (a few DC-gain solves) compiles in 0.53 instead of 0.75 s at level 1
    and runs as fast (0.4 ms for 16 UUV candidates, one core, 2026-12-23), with the same bits.

    A design's first generation compiles its ask before the evaluation and its tell after
    it, each on the critical path. For 6 runs × 80 of the UUV design (2026-12-23, two runs
    of each): ask 0.64–1.40 → 0.23–0.26 s, tell 1.76–2.14 → 1.61–1.63 s, ask + tell 4.6–5.5 →
    3.5–4.2 ms a generation. The MODE engine's arithmetic is sorting, comparisons and
    selections, so the two levels give the same bits there.

    Empty (XLA's default) on other backends than the CPU, where this was not measured, when
    ``$JAXMODE_XLA_DEFAULTS`` is set, or when ``XLA_FLAGS`` sets the level itself.
    """
    import jax

    if env_flag(ENV_OFF) or _user_flags("--" + next(iter(LOW_OPT))):
        return {}
    return dict(LOW_OPT) if jax.default_backend() == "cpu" else {}


__all__ = [
    "enable_fast_compile",
    "fast_compile_info",
    "fast_compile_reason",
    "fusion_emitter_options",
    "low_opt_options",
]
