"""The ν-gap verdict proved without a frequency grid: Hamiltonian level sets (host).

The optimizer's ν-gap stage and :func:`jaxmode.robust._nugap.nugap` take the supremum of the
chordal distance over frequency on a grid (refined around its peaks). A grid cannot show that
no frequency between or beyond its points is higher. Here the supremum is bracketed over the
whole axis, ``0 ≤ ω ≤ ∞``, with no grid:

* the chordal distance of two plants is a singular value of a stable transfer function,
  ``κ(G1, G2)(jω) = σ̄(Ψ(jω))`` with ``Ψ = Ñ2 M1 − M̃2 N1`` built from the normalized right
  coprime factors ``G1 = N1 M1⁻¹`` and the normalized left ones ``G2 = M̃2⁻¹ Ñ2``
  (Vinnicombe, *Uncertainty and Feedback*, 2001, eq. 3.6 and Thm. 3.5; on the axis
  ``M̃2 M̃2* = (I + G2 G2*)⁻¹`` and ``M1* M1 = (I + G1* G1)⁻¹``);
* ``‖Ψ‖∞ < γ`` exactly when the Hamiltonian matrix ``H(γ)`` of ``Ψ`` has no eigenvalue on the
  imaginary axis (Boyd, Balakrishnan & Kabamba, Math. Control Signals Syst. 2, 1989), and its
  imaginary eigenvalues ``jω`` are the frequencies where a singular value of ``Ψ(jω)`` equals
  ``γ``. :func:`hinf_bracket` iterates on them (Bruinsma & Steinbuch, Syst. Control Lett. 14,
  1990): a lower bound attained at a frequency, raised to the largest ``σ̄`` at the midpoints of
  the crossings, until ``H(lower · (1 + 2 rtol))`` has no imaginary eigenvalue; that ``γ`` is
  then a proven upper bound.

:func:`nugap_certify` applies it to a nominal plant and a set of plants (the winding-number
condition by the exact eigenvalue count of :func:`jaxmode.robust._nugap.nugap`), and
:func:`ncfmargin_certify` to the four-block transfer function of ``b(P, K)``: together they prove
``max δν < b`` (robust stability of the loop for every plant of the set, Vinnicombe Thm. 3.8)
or say that the proof failed. The design report runs both on the selected design.

Rounding: no eigenvalue is declared imaginary by a tolerance. Every eigenvalue of ``H(γ)`` with
``|Re λ| ≤ 1e-6 |λ|`` (or ``≤ 1e-10 ‖H‖₁``) is a candidate, and ``σ̄(G(jω))`` is evaluated at
its frequency ``ω = |Im λ|`` and at the midpoints between candidates. If ``σ̄ ≥ γ`` somewhere,
the lower bound rises to it and the iteration goes on; if not, none of the candidates is a
crossing (at a crossing a singular value equals γ, so ``σ̄ ≥ γ``) and ``γ`` is proven. Lightly
damped poles of ``G`` (eigenvalues near the axis that are no crossing) only cost evaluations.
What is assumed is that LAPACK's eigenvalues of ``H`` are accurate to better than ``1e-6 |λ|``
(or ``1e-10 ‖H‖₁``): an eigenvalue that ill-conditioned would have to move that far off the axis
for a crossing to go unseen.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import scipy.linalg as sla

from ._margin import _stable_four_block
from ._nugap import _as_checked_ss, _numpy_ss, _pole_classes, _winding_exact

#: Eigenvalues of ``H(γ)`` taken as near the imaginary axis: ``|Re λ| ≤ NEAR_REL |λ|`` or
#: ``≤ IMAG_TOL ‖H‖₁`` (module notes).
NEAR_REL = 1e-6
IMAG_TOL = 1e-10


class Bracket(NamedTuple):
    """``lower ≤ ‖G‖∞ ≤ upper``; ``lower = σ̄(G(jω))`` at ``omega`` (``inf``: at ω = ∞).
    ``upper`` is ``inf`` where the iteration did not prove a bound."""

    lower: float
    upper: float
    omega: float

    @property
    def proven(self) -> bool:
        return math.isfinite(self.upper)


def _sigma_max(A, B, C, D, w: float) -> float:
    if not math.isfinite(w) or A.shape[0] == 0:
        return float(np.linalg.norm(D, 2))
    G = C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B) + D
    return float(np.linalg.norm(G, 2))


def _near_axis(A, B, C, D, gam: float) -> np.ndarray:
    """Frequencies ``ω ≥ 0`` of the eigenvalues of ``H(γ)`` on or near the imaginary axis:
    every frequency where a singular value of ``G(jω)`` equals ``γ`` is among them."""
    m = B.shape[1]
    R = gam**2 * np.eye(m) - D.T @ D  # positive definite: γ > σ̄(D)
    Ri = np.linalg.inv(R)
    Ah = A + B @ Ri @ D.T @ C
    H = np.block(
        [
            [Ah, B @ Ri @ B.T],
            [-C.T @ (np.eye(C.shape[0]) + D @ Ri @ D.T) @ C, -Ah.T],
        ]
    )
    lam = np.linalg.eigvals(H)
    scale = max(float(np.linalg.norm(H, 1)), 1.0)
    near = np.abs(lam.real) <= np.maximum(NEAR_REL * np.abs(lam), IMAG_TOL * scale)
    return np.unique(np.abs(lam.imag[near]))


def hinf_bracket(A, B, C, D, rtol: float = 1e-6, max_iter: int = 60) -> Bracket:
    """Bracket ``‖G‖∞`` of a STABLE realization without a frequency grid (module notes).

    Parameters
    ----------
    A, B, C, D : array_like
        A stable continuous-time realization.
    rtol : float
        Relative width of the bracket: ``upper = lower · (1 + 2 rtol)`` (plus 1e-15).
    max_iter : int
        Level-set iterations before giving up (``upper = inf``).

    Returns
    -------
    Bracket

    Raises
    ------
    ValueError
        If ``A`` has an eigenvalue in the closed right half plane.

    Examples
    --------
    >>> import numpy as np
    >>> b = hinf_bracket([[-1.0]], [[1.0]], [[1.0]], [[0.0]])  # 1/(s+1): peak 1 at ω = 0
    >>> round(b.lower, 12), b.omega, b.proven
    (1.0, 0.0, True)
    """
    A, B, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, C, D))
    n = A.shape[0] if A.size else 0
    d = float(np.linalg.norm(D, 2)) if D.size else 0.0
    if n == 0:
        return Bracket(d, d, math.inf)
    lam = np.linalg.eigvals(A)
    if np.any(lam.real >= -1e-12 * (1.0 + np.abs(lam))):
        raise ValueError("hinf_bracket: the realization is not stable")
    # a first lower bound at ω = 0, ∞ and the poles' frequencies (Bruinsma & Steinbuch's start)
    start = np.unique(np.concatenate([[0.0], np.abs(lam), np.abs(lam.imag)]))
    sig = [_sigma_max(A, B, C, D, w) for w in start]
    k = int(np.argmax(sig))
    lo, w_lo = (sig[k], float(start[k])) if sig[k] >= d else (d, math.inf)
    for _ in range(max_iter):
        gam = lo * (1.0 + 2.0 * rtol) + 1e-15
        ws = _near_axis(A, B, C, D, gam)
        trial = np.concatenate([ws, (ws[:-1] + ws[1:]) / 2.0])
        s = np.array([_sigma_max(A, B, C, D, w) for w in trial])
        k = int(np.argmax(s)) if s.size else -1
        if k < 0 or s[k] < gam:
            # σ̄ < γ at every frequency where H(γ) has an eigenvalue near the axis, so none of
            # them is a crossing (at a crossing a singular value equals γ): ‖G‖∞ < γ
            if k >= 0 and s[k] > lo:
                lo, w_lo = float(s[k]), float(trial[k])
            return Bracket(lo, gam, w_lo)
        lo, w_lo = float(s[k]), float(trial[k])
    return Bracket(lo, math.inf, w_lo)


def _right_ncf(A, B, C, D):
    """Normalized right coprime factors ``G = N M⁻¹`` (Zhou, Doyle & Glover 1996, Thm. 13.37)
    as ONE stable system with outputs ``[M; N]``."""
    m = B.shape[1]
    R = np.eye(m) + D.T @ D
    # a static gain has no Riccati equation (scipy's QZ refuses the empty pencil): F is empty
    X = sla.solve_continuous_are(A, B, C.T @ C, R, s=C.T @ D) if A.shape[0] else A
    F = -np.linalg.solve(R, D.T @ C + B.T @ X)
    Rh = np.linalg.inv(np.real(sla.sqrtm(R)))  # R^(-1/2), symmetric
    return A + B @ F, B @ Rh, np.vstack([F, C + D @ F]), np.vstack([Rh, D @ Rh])


def _inner_residual(a, b, c, d, omega: np.ndarray) -> float:
    """``max_ω max_i |σ_i(H(jω)) − 1|`` for ``H = [M; N]`` from :func:`_right_ncf`, on ``omega``
    and at ω = 0: normalized factors are inner, every singular value 1 on the whole axis."""
    n = a.shape[0]
    if n == 0:
        return float(np.max(np.abs(np.linalg.svd(d, compute_uv=False) - 1.0)))
    w = np.concatenate([[0.0], omega])
    rhs = np.broadcast_to(b, (len(w), *b.shape))
    X = np.linalg.solve(1j * w[:, None, None] * np.eye(n) - a, rhs)
    sv = np.linalg.svd(c @ X + d, compute_uv=False)
    return float(np.max(np.abs(sv - 1.0)))


def _factor_grid(*factors) -> np.ndarray:
    """A log grid two decades beyond the poles of the factors (64 points a decade at most 800)."""
    mags = np.concatenate([np.abs(np.linalg.eigvals(f[0])) for f in factors if f[0].size] + [[1.0]])
    mags = mags[mags > 0]
    lo, hi = np.log10(mags.min()) - 2.0, np.log10(mags.max()) + 2.0
    return np.logspace(lo, hi, int(min(800, max(64, 16 * (hi - lo)))))


def _psi(S1, S2, right1=None, right2t=None) -> tuple[np.ndarray, ...]:
    """``Ψ = Ñ2 M1 − M̃2 N1``, whose largest singular value on the axis is ``κ(G1, G2)``.

    The left factors of ``G2`` are the transposed right factors of ``G2ᵀ``:
    ``G2ᵀ = Nt Mt⁻¹`` gives ``G2 = Mtᵀ⁻¹ Ntᵀ``, ``M̃2 = Mtᵀ``, ``Ñ2 = Ntᵀ``. ``right1``:
    ``_right_ncf(*S1)`` when the caller has it (one nominal plant against many).
    """
    A2, B2, C2, D2 = S2
    p = D2.shape[0]
    # outputs [M1 (m); N1 (p)]
    a, b, c, d = _right_ncf(*S1) if right1 is None else right1
    # G2ᵀ: outputs [Mt (p); Nt (m)]
    at, bt, ct, dt = _right_ncf(A2.T, C2.T, B2.T, D2.T) if right2t is None else right2t
    # [Ñ2, −M̃2] = [Ntᵀ, −Mtᵀ], inputs [M1-part (m); N1-part (p)]: transpose of [Nt; −Mt]
    cl = np.vstack([ct[p:], -ct[:p]])
    dl = np.vstack([dt[p:], -dt[:p]])
    AL, BL, CL, DL = at.T, cl.T, bt.T, dl.T
    n1, n2 = a.shape[0], AL.shape[0]
    # series: Ψ = L2 · G1, states [x_L; x_1]
    A = np.block([[AL, BL @ c], [np.zeros((n1, n2)), a]])
    B = np.vstack([BL @ d, b])
    C = np.hstack([CL, DL @ c])
    return A, B, C, DL @ d


class NugapCertificate(NamedTuple):
    """``max_i δν(G1, G2_i)``: attained and proven.

    Attributes
    ----------
    value : float  # the largest attained chordal distance (or 1), a lower bound
    bound : float  # δν(G1, G2_i) ≤ bound for every i (1 for a plant whose bracket failed)
    plant : int  # the plant of ``value``
    omega : float  # its frequency (``nan`` where the winding test fails)
    per_plant : np.ndarray  # [n] each plant's attained value
    winding_ok : np.ndarray  # [n] bool, Vinnicombe's condition by the exact eigenvalue count
    proven : bool  # every plant's bracket closed (``bound`` within 2 rtol of ``value``)
    """

    value: float
    bound: float
    plant: int
    omega: float
    per_plant: np.ndarray
    winding_ok: np.ndarray
    proven: bool


def nugap_certify(G1, G2s, rtol: float = 1e-6) -> NugapCertificate:
    """The ν-gap from ``G1`` to each plant of ``G2s``, bracketed with no frequency grid.

    Parameters
    ----------
    G1 : control.StateSpace, control.TransferFunction, SS or array_like
        The nominal plant (any stabilizable and detectable realization; imaginary-axis poles
        allowed, as for :func:`jaxmode.nugap`).
    G2s : sequence of the same types, or a batched SS
        The other plants, with ``G1``'s numbers of inputs and outputs.
    rtol : float
        Relative width of each plant's bracket (:func:`hinf_bracket`).

    Returns
    -------
    NugapCertificate

    Raises
    ------
    TypeError, ValueError
        As :func:`jaxmode.nugap` for a system that is not an LTI system, of other sizes,
        discrete-time or not finite; ``ValueError`` for an empty set.

    Examples
    --------
    >>> import control
    >>> c = nugap_certify(control.tf([1.0], [1.0, 0.0]), [control.tf([1.0], [1.0, 0.5])])
    >>> round(c.value, 9), c.omega, c.proven  # 0.5 / √(1 + 0.5²), at ω = 0
    (0.447213595, 0.0, True)
    """
    S1 = _as_checked_ss(G1, "G1")
    n1 = _numpy_ss(S1)
    right1 = None  # G1's normalized right coprime factors, once for all plants
    if hasattr(G2s, "batch_shape") and G2s.batch_shape:
        G2s = [type(G2s)(*(M[k] for M in G2s)) for k in range(G2s.batch_shape[0])]
    G2s = list(G2s)
    if not G2s:
        raise ValueError("nugap_certify: G2s is empty")
    vals, bounds, omegas, oks, closed = [], [], [], [], []
    # a pole that rounding split off s = 0 (a double integrator in a random basis: ±~1e-8)
    # sits within rounding of the axis, where the Riccati equations of the coprime factors
    # lose digits: such a pair "proved" δν ≤ 0.528633 where the ν-gap of the same float64
    # matrices is 0.528766 (a review, 2026-12-24). Exact integrators (|λ| ≤ 1e-9) are fine

    def split(S) -> bool:
        lam, _, rounded = _pole_classes(S)
        return bool(np.any(rounded & (np.abs(lam) > 1e-9)))

    split1 = split(S1)
    for i, G2 in enumerate(G2s):
        S2 = _as_checked_ss(G2, f"G2s[{i}]")
        n2 = _numpy_ss(S2)
        if (S2.noutputs, S2.ninputs) != (S1.noutputs, S1.ninputs):
            raise ValueError(
                f"G2s[{i}] is {S2.noutputs}x{S2.ninputs}, G1 is {S1.noutputs}x{S1.ninputs}"
            )
        wind = _winding_exact(S1, S2)
        ok = wind.ok
        oks.append(ok)
        if ok:
            right1 = _right_ncf(*n1) if right1 is None else right1
            A2, B2, C2, D2 = n2
            right2t = _right_ncf(A2.T, C2.T, B2.T, D2.T)
            try:
                br = hinf_bracket(*_psi(n1, n2, right1, right2t), rtol=rtol)
            except ValueError:  # the factors' realization came out unstable (a slow pole
                # beside a fast one, 2026-12-24): nothing attained, nothing proven
                br = Bracket(0.0, 1.0, math.nan)
            # the factors must be inner to working accuracy where they are sampled: with a
            # slow pole beside a fast one (−2.8e-6 and −189 rad/s) scipy's Riccati solutions
            # gave factors 1e-4 off, and brackets 1e-6..2e-3 below the true ν-gap were
            # "proven" (a review, 2026-12-24)
            grid = _factor_grid(right1, right2t)
            inner = max(_inner_residual(*right1, grid), _inner_residual(*right2t, grid)) <= 1e-8
            # ‖Ψ‖∞ ≤ 1 for normalized factors: an attained σ̄ above 1 means the Riccati
            # solutions did not normalize them to working accuracy (a plant of gain 1e13
            # with zeros at 1e-4 rad/s attained 1.0000 where the chordal distance is 0.705),
            # so nothing is proven for that plant
            # and a winding verdict that rests on a zero of det(I + G2~ G1) within rounding of
            # the axis proves nothing either (_nugap._winding_exact)
            closed.append(
                br.proven
                and br.lower <= 1.0 + 1e-6
                and wind.proven
                and inner
                and not (split1 or split(S2))
            )
            # κ ≤ 1 by construction: a bound above 1 proves no more than that
            br = Bracket(min(br.lower, 1.0), min(br.upper, 1.0), br.omega)
        else:  # δν = 1 exactly, unless the verdict rests on a zero rounding places
            br = Bracket(1.0, 1.0, math.nan)
            closed.append(wind.proven)
        vals.append(br.lower)
        bounds.append(br.upper)
        omegas.append(br.omega)
    k = int(np.argmax(vals))
    return NugapCertificate(
        float(vals[k]),
        float(max(bounds)),
        k,
        float(omegas[k]),
        np.asarray(vals),
        np.asarray(oks),
        all(closed),
    )


class MarginCertificate(NamedTuple):
    """``lower ≤ b(P, K) ≤ upper``: ``lower`` proven (0 where no bound was proven, or for an
    unstable or ill-posed loop), ``upper`` attained at ``omega``."""

    lower: float
    upper: float
    omega: float

    @property
    def proven(self) -> bool:
        return self.lower > 0.0


def ncfmargin_certify(P, K, sign: int = -1, rtol: float = 1e-6) -> MarginCertificate:
    """``b(P, K)`` bracketed with no frequency grid.

    The inverse of :func:`hinf_bracket` of the four-block transfer function of
    :func:`jaxmode.ncfmargin` (same loop and sign convention): ``lower = 1 / upper bound of
    the norm`` is proven, ``upper`` is attained at ``omega``. An unstable or ill-posed loop
    gives ``MarginCertificate(0, 0, nan)``.

    Examples
    --------
    >>> import control
    >>> b = ncfmargin_certify(control.tf([1.0], [1.0, 1.0]), 1.0)
    >>> round(b.upper, 6), b.lower <= b.upper  # 1/√2 at ω = ∞ (ncfmargin's example)
    (0.707107, True)
    """
    blk = _stable_four_block(P, K, sign, "ncfmargin_certify")
    if blk is None:
        return MarginCertificate(0.0, 0.0, math.nan)
    br = hinf_bracket(*blk, rtol=rtol)  # a stable four block has norm ≥ 1
    return MarginCertificate(min(1.0 / br.upper, 1.0), min(1.0 / br.lower, 1.0), br.omega)


__all__ = [
    "Bracket",
    "MarginCertificate",
    "NugapCertificate",
    "hinf_bracket",
    "ncfmargin_certify",
    "nugap_certify",
]
