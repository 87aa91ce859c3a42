"""The paper's case: pitch control of a squid-like UUV (longitudinal dynamics, eqs. 18-20).

Linearized about the operating point U0 = 1.5 m/s forward speed at a depth of 50 m
(paper Section II-B). States x = (u, w, q, θ): forward velocity [m/s], heave velocity [m/s],
pitch rate [rad/s], pitch angle [rad]. The paper's text lists the states as {u, v, w, θ}; row 4
of A is [0 0 1 0] (θ' = q), so the third state is the pitch rate q (see ../shared/DESIGN.md).
Inputs δ = (δT1, δT2, δT3): thrust changes of the three thrusters [N]. Measured outputs
y = (u, q, θ) (states 1, 3, 4).

Thrusters 2 and 3 have identical columns in B (they share geometry), so B has rank 2 and the
plant has normal rank 2. Thruster 1 pitches the vehicle the opposite way (Table II).
"""

from __future__ import annotations

import control
import numpy as np

from ..robust._perturb import ParametricSet

#: Operating point of the linearization (paper Section II-B).
OPERATING_POINT = {"U0_m_per_s": 1.5, "depth_m": 50.0}

STATE_NAMES = ("u", "w", "q", "theta")
INPUT_NAMES = ("dT1", "dT2", "dT3")
OUTPUT_NAMES = ("u", "q", "theta")

# Paper eq. (19)
A_PAPER = np.array(
    [
        [-0.6122, 0.0, 0.0, 0.2935],
        [-0.0019, -0.5633, 0.1113, 0.0066],
        [0.0570, 2.4393, -0.4531, -0.2014],
        [0.0, 0.0, 1.0, 0.0],
    ]
)
# Paper eq. (20)
B_PAPER = np.array(
    [
        [1.669225e-03, 1.669225e-03, 1.669225e-03],
        [8.90925e-06, -1.92728e-06, -1.92728e-06],
        [-2.73863e-04, 5.9243e-05, 5.9243e-05],
        [0.0, 0.0, 0.0],
    ]
)
# y = (u, q, θ)
C_PAPER = np.array(
    [
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
    ]
)

#: Index of the pitch angle θ among the outputs y = (u, q, θ).
THETA_OUTPUT = 2

# Paper Table III: decision parameters Φ1..Φ12 of the five selected candidates.
_TABLE_III = np.array(
    [
        [23.62, 93.98, 99.05, 23.84, 80.85, 94.46, 87.90, 67.14, 48.96, 83.96, 70.98, 66.28],
        [
            104.47,
            448.60,
            54.58,
            4.18,
            232.00,
            194.14,
            347.38,
            435.05,
            108.78,
            439.40,
            253.49,
            323.96,
        ],
        [384.55, 497.11, 10.80, 6.77, 120.64, 339.02, 406.99, 0.71, 478.58, 455.33, 66.89, 350.04],
        [
            20.87,
            149.12,
            473.79,
            36.44,
            223.16,
            263.92,
            132.99,
            54.41,
            41.06,
            448.15,
            467.87,
            476.73,
        ],
        [
            107.90,
            66.91,
            477.49,
            58.94,
            104.69,
            468.51,
            247.93,
            332.91,
            472.55,
            491.60,
            121.79,
            431.34,
        ],
    ]
)
CANDIDATE_NAMES = ("K1", "K2", "K3", "K4", "K5")

#: Paper Table IV (columns as printed; the headers are garbled, see ../shared/DESIGN.md).
#: RRNC is γ_min of the shaped plant; RRVG is NOT reproducible as a shaped-plant ν-gap.
TABLE_IV = {
    "K1": {
        "ts_theta": 1.2206,
        "os_theta": 0.1304,
        "col3": 0.0001,
        "col4": 0.9615,
        "max_delta": 410.3473,
        "RRNC": 2.2674,
        "RRVG": 0.0117,
    },
    "K2": {
        "ts_theta": 2.6284,
        "os_theta": 101.3464,
        "col3": 0.0000,
        "col4": 0.1107,
        "max_delta": 24947.7227,
        "RRNC": 2.8948,
        "RRVG": 0.0020,
    },
    "K3": {
        "ts_theta": 11.7484,
        "os_theta": 0.0000,
        "col3": 0.0003,
        "col4": 1.0050,
        "max_delta": 886.2954,
        "RRNC": 2.3018,
        "RRVG": 0.0010,
    },
    "K4": {
        "ts_theta": 0.6472,
        "os_theta": 0.0000,
        "col3": 0.0000,
        "col4": 1.4067,
        "max_delta": 4093.2812,
        "RRNC": 1.9136,
        "RRVG": 0.0107,
    },
    "K5": {
        "ts_theta": 0.6005,
        "os_theta": 0.0000,
        "col3": 0.0000,
        "col4": 1.0730,
        "max_delta": 2681.2168,
        "RRNC": 2.3915,
        "RRVG": 0.0039,
    },
}

#: Default decision bounds: Table III lies in about [0, 500] (the text's "upper bound 1" is
#: contradicted by the table). A lower bound of exactly 0 can make a weight vanish; such
#: candidates are infeasible, not crashes.
BOUNDS = (np.zeros(12), np.full(12, 500.0))


def nominal_plant() -> control.StateSpace:
    """The paper's linearized longitudinal model (eqs. 19-20) as a named ``control.StateSpace``.

    Examples
    --------
    >>> from jaxmode import uuv
    >>> P = uuv.nominal_plant()
    >>> P.nstates, P.ninputs, P.noutputs
    (4, 3, 3)
    """
    return control.ss(
        A_PAPER,
        B_PAPER,
        C_PAPER,
        np.zeros((3, 3)),
        states=list(STATE_NAMES),
        inputs=list(INPUT_NAMES),
        outputs=list(OUTPUT_NAMES),
        name="uuv_pitch",
    )


def paper_candidates() -> np.ndarray:
    """Table III as a ``(5, 12)`` array, rows K1..K5 (names in :data:`CANDIDATE_NAMES`)."""
    return _TABLE_III.copy()


# --- uncertainty model (issue 7; used by μ validation and by the ν-gap perturbed-plant set) -----

#: Entries of A that are exact: the kinematic θ' = q (row 4 of eq. 19).
EXACT_A = ((3, 2),)

#: How B is perturbed. "shared": one factor per thruster, thrusters 2 and 3 share one (their
#: identical columns come from one geometry, so B keeps rank 2); "columns": one factor per
#: thruster (B becomes rank 3); "entries": every nonzero entry on its own (rank 3, the most
#: pessimistic). DESIGN.md measured the ν-gap effect of the choice.
B_MODELS = ("shared", "columns", "entries")


def uncertain_plant(percent: float = 30.0, b_model: str = "shared"):
    """The UUV with real parametric uncertainty: ±``percent`` % on each physical coefficient.

    The paper varies "the nominal parameters" by δ = 0.3 without saying which. Here every
    hydrodynamic entry of A (the ten nonzero entries except the exact kinematic 1 of θ' = q)
    is an independent ``ureal`` named ``a_ij`` (1-based row/column), and B is perturbed by
    multiplicative thruster factors: with the default ``b_model="shared"`` one factor ``b_T1``
    for thruster 1 and one ``b_T23`` shared by thrusters 2 and 3, whose columns are identical
    because they share geometry — perturbing them separately would invent an independent third
    input direction (B rank 3) that the vehicle does not have, and makes the set needlessly
    pessimistic (../shared/DESIGN.md). ``"columns"`` (``b_T1, b_T2, b_T3``) and ``"entries"``
    (``b_ij``) are offered for comparison. A ``b_T`` factor has nominal 1 and range
    ``1 ± percent/100``.

    Returns
    -------
    USS
        States (u, w, q, θ), inputs (δT1, δT2, δT3), outputs y = (u, q, θ); 12 parameters
        with the default model, each entering once (affine, one Δ channel each).

    Raises
    ------
    ValueError
        For a non-positive ``percent`` or an unknown ``b_model``.

    Examples
    --------
    >>> from jaxmode import uuv
    >>> P = uuv.uncertain_plant()
    >>> len(P.blocks), P.nominal.nstates
    (12, 4)
    """
    return parametric_set(percent, b_model).uncertain(C_PAPER, np.zeros((3, 3)))


def parametric_set(percent: float = 30.0, b_model: str = "shared") -> ParametricSet:
    """The UUV's uncertainty as a :class:`~jaxmode.robust._perturb.ParametricSet`: the ten
    hydrodynamic entries of A (all but :data:`EXACT_A`) and B by ``b_model``
    (:data:`B_MODELS`). :func:`uncertain_plant` and :func:`perturbed_plants` are views of it,
    and the default design configuration describes the same set.

    Raises
    ------
    ValueError
        For a non-positive or non-finite ``percent`` or an unknown ``b_model``.

    Examples
    --------
    >>> from jaxmode import uuv
    >>> uuv.parametric_set().names[-3:]
    ('a_34', 'b_T1', 'b_T23')
    """
    pct = float(percent)
    if not (np.isfinite(pct) and pct > 0):
        raise ValueError(f"percent must be a positive number, got {percent!r}")
    if b_model not in B_MODELS:
        raise ValueError(f"b_model must be one of {B_MODELS}, got {b_model!r}")
    groups = {"shared": ((0,), (1, 2)), "columns": ((0,), (1,), (2,)), "entries": "entries"}
    return ParametricSet.from_exact(A_PAPER, B_PAPER, pct, EXACT_A, groups[b_model])


def perturbed_plants(
    n: int,
    seed: int = 0,
    percent: float = 30.0,
    corners: float = 0.5,
    b_model: str = "shared",
    as_control: bool = False,
):
    """``n`` perturbed UUV models drawn from :func:`parametric_set` (host side, seeded).

    ``⌊corners·n⌋`` of them sit at random vertices of the parameter box (where the worst case
    of a multi-affine dependence tends to lie), the rest is uniform inside.

    Returns
    -------
    (A, B) : (np.ndarray [n, 4, 4], np.ndarray [n, 4, 3])
        Or, with ``as_control=True``, a list of ``control.StateSpace`` (C, D nominal).

    Examples
    --------
    >>> from jaxmode import uuv
    >>> A, B = uuv.perturbed_plants(8, seed=1)
    >>> A.shape, B.shape
    ((8, 4, 4), (8, 4, 3))
    """
    if not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"n must be a positive int, got {n!r}")
    if not 0.0 <= float(corners) <= 1.0:
        raise ValueError(f"corners must be a fraction in [0, 1], got {corners!r}")
    A, B = parametric_set(percent, b_model).sample(int(n), seed, corners)
    if as_control:
        return [control.ss(a, b, C_PAPER, np.zeros((3, 3))) for a, b in zip(A, B, strict=True)]
    return A, B
