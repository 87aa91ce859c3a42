"""jaxmode: batched McFarlane-Glover H∞ loop shaping tuned by multiobjective differential
evolution (MODE), with a ν-gap robustness constraint and μ validation, in JAX.

The public API is listed explicitly in ``__all__``; modules whose names start with ``_`` are
private and may change.
"""

import jax

# float64 everywhere. The UUV's input matrix has entries ~1e-6 while the weights reach ~1e2,
# so the shaped plant spans ~10 decades; Riccati solutions, γ_min and ν-gaps computed in
# float32 are meaningless at those scales. This must run before any array is created.
jax.config.update("jax_enable_x64", True)

from ._version import __version__ as __version__  # noqa: E402
from .lti._riccati import CareInfo, CareStatus, care, is_hurwitz, lyap_sign, matrix_sign  # noqa: E402
from .lti._ss import (  # noqa: E402
    SS,
    append,
    as_ss,
    c2d_zoh,
    dcgain,
    evalfr,
    feedback,
    freqresp,
    is_stable,
    parallel,
    poles,
    series,
    ss,
    static_gain,
)
from .moo import _mode as mode  # noqa: E402  (evosax-style namespace: mode.init/ask/tell/run)
from .moo import problems
from .moo._archive import reduce_front  # noqa: E402
from .moo._hypervolume import hypervolume, hypervolume_mc  # noqa: E402
from .moo._mode import (  # noqa: E402
    PAPER_N_GEN,
    PAPER_N_REDUCED,
    GenerationInfo,
    MODEConfig,
    MODEMetrics,
    MODEParams,
    MODERun,
    MODEState,
)
from .moo._mode import ask as mode_ask  # noqa: E402
from .moo._mode import init as mode_init  # noqa: E402
from .moo._mode import run as mode_run  # noqa: E402
from .moo._mode import run_scan as mode_run_scan  # noqa: E402
from .moo._mode import tell as mode_tell  # noqa: E402
from .moo._select import select  # noqa: E402
from .pipeline._cache import CacheInfo, cache_info, disable_cache, enable_cache  # noqa: E402
from .pipeline._config import (  # noqa: E402
    ConfigError,
    DesignConfig,
    config_from_dict,
    default_config,
    load_config,
    with_overrides,
)
from .pipeline._design import DesignResult, design  # noqa: E402
from .pipeline._plots import plot_front, plot_hv_history, plot_parallel, plot_time_series  # noqa: E402
from .pipeline._problem import EvalReason, Evaluation, Problem  # noqa: E402
from .pipeline._refine import RefineResult, refine  # noqa: E402
from .pipeline._report import validate_and_report  # noqa: E402
from .pipeline._sharding import evaluate_sharded, population_mesh  # noqa: E402
from .pipeline._xlaflags import enable_fast_compile, fast_compile_reason  # noqa: E402
from .plants import uuv
from .robust._lsdp import (  # noqa: E402
    LSDPResult,
    NcfsynInfo,
    Reason,
    Synthesis,
    lsdp,
    margin_b,
    ncfsyn,
    synthesize,
)
from .robust._margin import ncfmargin, ncfmargin_frd, robustness_constraint  # noqa: E402
from .robust._mu import MuBounds, mussv  # noqa: E402
from .robust._nugap import (  # noqa: E402
    NugapFRD,
    PoleCounts,
    chordal_distance,
    nugap,
    nugap_frd,
    nugap_population,
    pole_counts,
    shaped_nugap_max,
)
from .robust._nugapproof import (  # noqa: E402
    Bracket,
    MarginCertificate,
    NugapCertificate,
    hinf_bracket,
    ncfmargin_certify,
    nugap_certify,
)
from .robust._robstab import RobStabResult, plot_mu, robstab  # noqa: E402
from .robust._uncertain import USS, UMat, UReal, ureal, uss  # noqa: E402
from .robust._weights import CustomWeights, LeadLagWeights, PaperWeights, WeightStructure  # noqa: E402
from .timedomain._objectives import (  # noqa: E402
    OBJECTIVE_NAMES,
    Objectives,
    SimSettings,
    evaluate_objectives,
    step_objectives,
)
from .timedomain._signals import (  # noqa: E402
    current_input_matrix,
    pitch_step,
    square_pitch,
    time_grid,
    wave_disturbance,
)
from .timedomain._simulate import ClosedLoop, SimResult, closed_loop, simulate  # noqa: E402

__all__ = [
    # the design pipeline (jaxmode design)
    "CacheInfo",
    "cache_info",
    "disable_cache",
    "enable_cache",
    "enable_fast_compile",
    "fast_compile_reason",
    "ConfigError",
    "DesignConfig",
    "DesignResult",
    "EvalReason",
    "Evaluation",
    "Problem",
    "config_from_dict",
    "default_config",
    "design",
    "evaluate_sharded",
    "load_config",
    "plot_front",
    "plot_hv_history",
    "plot_parallel",
    "plot_time_series",
    "population_mesh",
    "select",
    "validate_and_report",
    "with_overrides",
    "PAPER_N_GEN",
    "PAPER_N_REDUCED",
    "GenerationInfo",
    "MODEConfig",
    "MODEMetrics",
    "MODEParams",
    "MODERun",
    "MODEState",
    "hypervolume",
    "hypervolume_mc",
    "mode",
    "mode_ask",
    "mode_init",
    "mode_run",
    "mode_run_scan",
    "mode_tell",
    "problems",
    "reduce_front",
    "RefineResult",
    "refine",
    "MuBounds",
    "NugapFRD",
    "PoleCounts",
    "chordal_distance",
    "ncfmargin",
    "ncfmargin_frd",
    "nugap",
    "nugap_frd",
    "nugap_population",
    "pole_counts",
    "robustness_constraint",
    "shaped_nugap_max",
    "Bracket",
    "MarginCertificate",
    "NugapCertificate",
    "hinf_bracket",
    "ncfmargin_certify",
    "nugap_certify",
    "RobStabResult",
    "UMat",
    "UReal",
    "USS",
    "mussv",
    "plot_mu",
    "robstab",
    "ureal",
    "uss",
    "CareInfo",
    "CareStatus",
    "LSDPResult",
    "NcfsynInfo",
    "Reason",
    "Synthesis",
    "care",
    "is_hurwitz",
    "lsdp",
    "lyap_sign",
    "margin_b",
    "matrix_sign",
    "ncfsyn",
    "synthesize",
    "OBJECTIVE_NAMES",
    "ClosedLoop",
    "Objectives",
    "SimResult",
    "SimSettings",
    "closed_loop",
    "current_input_matrix",
    "evaluate_objectives",
    "pitch_step",
    "simulate",
    "square_pitch",
    "step_objectives",
    "time_grid",
    "wave_disturbance",
    "SS",
    "CustomWeights",
    "LeadLagWeights",
    "PaperWeights",
    "WeightStructure",
    "append",
    "as_ss",
    "c2d_zoh",
    "dcgain",
    "evalfr",
    "feedback",
    "freqresp",
    "is_stable",
    "parallel",
    "poles",
    "series",
    "ss",
    "static_gain",
    "uuv",
]
