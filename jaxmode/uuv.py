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
