"""Generalized stability margin b(P, K) and the E-H∞ robustness constraint (paper eqs. 23-26).

For a controller ``K'`` in POSITIVE feedback (``u = K' y``) the normalized-coprime-factor
stability margin is (McFarlane & Glover 1990; Skogestad & Postlethwaite 2005, §9.4.1)::

    b(P, K') = 1 / ‖ [I; K'] (I − P K')⁻¹ [I, P] ‖∞    if [P, K'] is internally stable,
             = 0                                      otherwise.

Negative feedback ``u = −K y`` is the same formula with ``K' = −K``: the routines here take
``sign`` like python-control's ``feedback`` (``u = sign · K y``) and use ``K' = sign · K``. The
block ``[I; K']`` may carry either sign of ``K'``: ``diag(I, −I)`` is unitary and leaves the norm
unchanged, so MATLAB's ``ncfmargin`` (negative feedback) and the LSDP literature (positive
feedback, ``[I; K](I − PK)⁻¹[I, P]``) agree once ``K'`` is formed.

Robust stability (Vinnicombe 2001, Thm. 3.8; the paper's corollary of eq. 26): a controller
with margin ``b(Ps, K∞)`` stabilizes every shaped plant within ν-gap ``< b`` of ``Ps``, so the
E-H∞ LSDP constraint of a candidate is ``max_i δν(Ps, Ps_i) − b(Ps, K∞) < 0``
(:func:`robustness_constraint`).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import slycot

from ..lti import _pairs
from ..lti._ss import SS
from ._nugap import (
    _UNROLL_MAX,
    _as_checked_ss,
    _ctranspose,
    _graph_factor,
    _lam_max_herm,
    _parabolic_peak,
)

Array = jax.Array


def _four_block(P: SS, K: SS, sign: float) -> tuple[np.ndarray, ...] | None:
    """Realization of ``[I; K'](I − P K')⁻¹[I, P]`` (``K' = sign K``), or None if ill-posed.

    Inputs ``(d1 [p], d2 [m])``, outputs ``(y [p], u [m])`` of the loop ``y = P (u + d2) + d1``,
    ``u = K' y``; states ``[x_P; x_K]``.
    """
    Ap, Bp, Cp, Dp = (np.asarray(M, dtype=float) for M in P)
    Ak, Bk, Ck, Dk = (np.asarray(M, dtype=float) for M in K)
    Bk, Ck, Dk = sign * Bk, Ck, sign * Dk  # K' = sign K (sign on the input side)
    p, m = Dp.shape
    npl, nk = Ap.shape[0], Ak.shape[0]
    E = np.eye(p) - Dp @ Dk  # (I − Dp Dk') y = Cp xp + Dp Ck xk + d1 + Dp d2
    if np.linalg.cond(E) > 1e12:
        return None
    Cy = np.linalg.solve(E, np.hstack([Cp, Dp @ Ck]))
    Dy = np.linalg.solve(E, np.hstack([np.eye(p), Dp]))
    Cu = np.hstack([np.zeros((m, npl)), Ck]) + Dk @ Cy
    Du = Dk @ Dy
    Bu = np.vstack([Bp, np.zeros((nk, m))])
    By = np.vstack([np.zeros((npl, p)), Bk])
    A = np.block([[Ap, np.zeros((npl, nk))], [np.zeros((nk, npl)), Ak]]) + Bu @ Cu + By @ Cy
    B = Bu @ (Du + np.hstack([np.zeros((m, p)), np.eye(m)])) + By @ Dy
    return A, B, np.vstack([Cy, Cu]), np.vstack([Dy, Du])


def _stable_four_block(P, K, sign, caller: str) -> tuple[np.ndarray, ...] | None:
    """The checked loop's :func:`_four_block`, or None where the loop is ill-posed or not
    internally stable (``b = 0``). Raises for inputs that are not one plant and one controller
    of matching sizes, or a sign other than ±1."""
    sign = _check_sign(sign)
    S_P = _as_checked_ss(P, "P")
    S_K = _as_checked_ss(K, "K")
    if S_P.batch_shape or S_K.batch_shape:
        raise ValueError(f"{caller} takes one plant and one controller, not batches")
    if (S_K.ninputs, S_K.noutputs) != (S_P.noutputs, S_P.ninputs):
        raise ValueError(
            f"K must map the plant's {S_P.noutputs} outputs to its {S_P.ninputs} inputs, "
            f"got {S_K.noutputs}x{S_K.ninputs}"
        )
    blk = _four_block(S_P, S_K, sign)
    if blk is None:
        return None
    lam = np.linalg.eigvals(blk[0]) if blk[0].shape[0] else np.zeros(0, complex)
    if np.any(lam.real >= -1e-12 * (1.0 + np.abs(lam))):
        return None
    return blk


def _check_sign(sign) -> float:
    if sign not in (-1, 1):
        raise ValueError(f"sign must be -1 (negative feedback) or +1 (positive), got {sign!r}")
    return float(sign)


def _hinf_norm(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray) -> tuple[float, float]:
    """``(‖G‖∞, ω_peak)`` of a STABLE realization by slycot's AB13DD.

    AB13DD (SLICOT; Bruinsma & Steinbuch, Syst. Control Lett. 14, 1990) iterates on the
    imaginary-axis eigenvalues of a Hamiltonian of ``G``: the norm comes out exact to its
    tolerance, with no frequency grid, so a pole of P or K at s = 0 (moved into the open left
    half plane by the stable loop) is no hazard. A zero-state system is its feedthrough ``σ̄(D)``.
    """
    if A.shape[0] == 0:
        return float(np.linalg.norm(D, 2)), math.inf
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    jobd = "D" if np.any(D) else "Z"
    gpeak, fpeak = slycot.ab13dd("C", "I", "S", jobd, n, m, p, A, np.eye(n), B, C, D, 1e-10)
    return float(gpeak), float(fpeak)


def ncfmargin(P, K, sign: int = -1) -> tuple[float, float]:
    """Normalized-coprime stability margin ``b(P, K)`` (MATLAB ``ncfmargin``) and its frequency.

    Parameters
    ----------
    P : control.StateSpace, control.TransferFunction, SS or array_like  # p outputs, m inputs
    K : same types  # m outputs, p inputs
    sign : {-1, +1}
        The loop is ``u = sign · K y``: -1 for negative feedback (python-control's default),
        +1 for positive feedback (the LSDP central controller of Skogestad & Postlethwaite
        eq. 9.80).

    Returns
    -------
    (b, omega_peak) : (float, float)
        ``b`` in ``[0, 1]`` and the frequency where the four-block transfer function peaks
        (``inf`` at infinite frequency). An internally unstable or ill-posed loop gives
        ``(0.0, nan)``.

    Raises
    ------
    TypeError
        If ``P`` or ``K`` is not an LTI system or array.
    ValueError
        If the sizes do not match or ``sign`` is not ±1.

    Examples
    --------
    >>> import control
    >>> import jaxmode as jm
    >>> b, w = jm.ncfmargin(control.tf([1.0], [1.0, 1.0]), 1.0)  # 1/(s+1) with u = -y
    >>> round(b, 6), w  # b(ω)² = (4 + ω²) / (2 (2 + ω²)) decreases to 1/2 as ω → ∞
    (0.707107, inf)
    """
    blk = _stable_four_block(P, K, sign, "ncfmargin")
    if blk is None:
        return 0.0, math.nan
    # b = 1/‖four block‖∞ with the norm exact (AB13DD), never from P(jω), K(jω) sampled
    # apart: an integrator in P or K makes those infinite at ω = 0 although the loop is fine
    g, w = _hinf_norm(*blk)
    if not (math.isfinite(g) and g > 0):  # pragma: no cover - a stable four block has g ≥ 1
        return 0.0, math.nan
    return min(1.0 / g, 1.0), w


def _margin_pointwise(P_jw: Array, Kp: Array) -> Array:
    """Pointwise ``b(ω)`` for ``P_jw [..., p, m]`` and ``Kp [..., m, p]`` (``K' = sign K``)."""
    p, m = P_jw.shape[-2:]
    X = jnp.eye(p) - P_jw @ Kp
    if max(p, m) <= _UNROLL_MAX:
        LP = _pairs.graph_factor(_pairs.ctranspose(_pairs.split(P_jw)))  # LP LP* = I + P P*
        LK = _pairs.graph_factor(_pairs.split(Kp))  # LK LK* = I + K'* K'
        T = _pairs.forward(LP, _pairs.split(X))  # L_P⁻¹ X
        Mh = _pairs.join(_pairs.forward(LK, _pairs.ctranspose(T)))  # L_K⁻¹ X* L_P⁻* = M*
    else:
        LP, LK = _graph_factor(_ctranspose(P_jw)), _graph_factor(Kp)
        T = jax.scipy.linalg.solve_triangular(LP, X, lower=True)
        Mh = jax.scipy.linalg.solve_triangular(LK, _ctranspose(T), lower=True)
    # b(ω)² = λ_min(M M*); λ_min(H) = −λ_max(−H) reuses the closed form
    lam_min = -_lam_max_herm(-(Mh @ _ctranspose(Mh)))
    b_w = jnp.sqrt(jnp.clip(lam_min, 0.0, 1.0))
    return jnp.where(jnp.isfinite(b_w), b_w, 0.0)


def ncfmargin_frd(
    P_jw: Array, K_jw: Array, omega: Array, sign: int = -1, stable: Array | bool = True
) -> tuple[Array, Array]:
    """``b(P, K)`` from frequency responses on a grid, for batched use (jittable; vmap at will).

    Pointwise ``b(ω) = σ_min(L_P⁻¹ (I − P K') L_K⁻*)`` with ``L_P L_P* = I + P P*`` and
    ``L_K L_K* = I + K'* K'`` (``K' = sign K``; graph QR factors as in the ν-gap): the
    inverse of the four-block gain at ``ω``, since ``L_P⁻¹ [I, P]`` has orthonormal rows and
    ``[I; −K'] L_K⁻*`` orthonormal columns.
    The infimum is the grid minimum refined by a parabola through its neighbours in log ω.
    Internal stability cannot be read off samples: pass it as ``stable`` (e.g. from the
    synthesis' Riccati certificates); ``b`` is 0 where it is False.

    Parameters
    ----------
    P_jw : Array  # [n_ω, p, m] complex
    K_jw : Array  # [n_ω, m, p] complex (p ≤ 4 uses unrolled arithmetic)
    omega : Array  # [n_ω], positive, increasing
    sign : {-1, +1}  # static; u = sign · K y
    stable : bool Array  # scalar

    Returns
    -------
    (b, omega_peak) : (Array, Array)  # scalars; non-finite samples give b = 0

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> w = jnp.logspace(-3, 3, 200)
    >>> P_jw = (1.0 / (1j * w + 1.0))[:, None, None]
    >>> b, _ = ncfmargin_frd(P_jw, jnp.ones_like(P_jw), w)
    >>> bool(abs(b - 2**-0.5) < 1e-3)  # reached at ω → ∞
    True
    """
    sign = _check_sign(sign)
    P_jw = jnp.asarray(P_jw).astype(jnp.complex128)
    Kp = sign * jnp.asarray(K_jw).astype(jnp.complex128)
    b_w = _margin_pointwise(P_jw, Kp)
    neg, logw = _parabolic_peak(jnp.log(omega), -b_w)
    b = jnp.where(stable, jnp.maximum(-neg, 0.0), 0.0)
    return b, jnp.exp(logw)


def robustness_constraint(nugap_max: Array, margin: Array) -> Array:
    """The E-H∞ LSDP robust-stability constraint ``g = max_i δν(Ps, Ps_i) − b(Ps, K∞)``.

    ``g < 0`` guarantees that the controller stabilizes every perturbed plant (paper eq. 26
    and its corollary); ``g ≤ 0`` is the optimizer's feasibility convention. A non-finite input
    or a margin ``≤ 0`` (unstable loop, failed synthesis) gives ``+inf``, never NaN.

    Parameters
    ----------
    nugap_max : Array  # [...], from shaped_nugap_max / nugap_population
    margin : Array  # [...], b(Ps, K∞) (ncfmargin, ncfmargin_frd or the synthesis)

    Returns
    -------
    Array  # [...], broadcast of the inputs

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> robustness_constraint(jnp.array([0.18, 0.33, 0.2]), jnp.array([0.31, 0.48, 0.0]))
    Array([-0.13, -0.15,   inf], dtype=float64)
    """
    nu = jnp.asarray(nugap_max, dtype=jnp.float64)
    b = jnp.asarray(margin, dtype=jnp.float64)
    ok = jnp.isfinite(nu) & jnp.isfinite(b) & (b > 0.0)
    return jnp.where(ok, nu - b, jnp.inf)
