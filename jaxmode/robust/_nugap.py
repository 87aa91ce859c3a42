"""Vinnicombe's ν-gap metric: exact for state-space systems, batched from frequency responses.

The ν-gap between two plants ``G1, G2`` with ``p`` outputs and ``m`` inputs (Vinnicombe,
*Uncertainty and Feedback*, 2001, Def. 3.1; the paper's eq. 24 is its SISO form) is::

    δν(G1, G2) = sup_ω κ(G1(jω), G2(jω))   if  det(I + G2~ G1)(jω) ≠ 0 for all ω  and
                                              wno det(I + G2~ G1) + η(G1) − η(G2) − η0(G2) = 0,
               = 1                          otherwise,

with the pointwise chordal distance
``κ(G1, G2) = σ_max((I + G2 G2*)^(-1/2) (G2 − G1) (I + G1* G1)^(-1/2))``, ``η`` the number of
open right-half-plane poles, ``η0`` the number of imaginary-axis poles, and ``wno`` the winding
number about the origin, counted counterclockwise as ``s`` runs over the boundary of the right
half plane *indented into the right half plane* around imaginary-axis poles (so these lie
outside the contour). The test equals ``wno det(G2* G1) = 0`` for the normalized right graph
symbols ``G_i = [N_i; M_i]`` (Vinnicombe, Thm. 3.5); that form is the independent reference of
the tests.

Two implementations of the winding test, one per use:

* :func:`nugap` (host, exact). ``det(I + G2~ G1)(s) = det(D) det(sI − A×) / det(sI − A)`` for
  a realization ``(A, B, C, D)`` of ``I + G2~ G1`` with ``A× = A − B D⁻¹ C`` (Schur complement;
  exact for any realization). ``A`` is block triangular with blocks ``A1`` and ``−A2ᵀ``, so its
  open-RHP eigenvalue count is ``η(G1) + #stable(G2)`` and, on the indented contour,
  ``wno = Z − P = #RHP(A×) − η(G1) − #stable(G2)``. Substituting, the whole condition reduces
  to **#RHP(A×) = n2** (the order of ``G2``) with no eigenvalue of ``A×`` on the axis: an
  exact eigenvalue count, independent of any classification of the poles (imaginary-axis poles
  of ``G1`` or ``G2`` drop out; a slightly stable pole counted as marginal, or the reverse,
  changes ``P`` and ``η0`` by the same amount). An eigenvalue of ``A×`` on the axis is a zero of
  the determinant there, i.e. ``κ = 1`` at that frequency, and the gap is 1 either way.
  Realizations must be stabilizable and detectable (no hidden unstable or imaginary-axis
  modes), as for any loop-shaping plant; hidden stable modes are harmless.

* :func:`nugap_frd` / :func:`shaped_nugap_max` (jittable, from frequency responses only). The
  phase of ``f(jω) = det(I + G2(jω)* G1(jω))`` is accumulated over the positive grid (sum of
  principal increments, counted as the end-point difference plus 2π per crossing of the
  negative real axis), the two ends are snapped to their exact limits (``f(j∞)`` is real;
  near ``s = 0``, ``f ≈ c s^(−k0)`` with ``c`` real and ``k0 = η0(G1) + η0(G2)``, because
  ``det(M2~ M1 + N2~ N1)`` is finite and nonzero there), and the contour is indented to the
  right of the imaginary-axis poles at ``s = 0`` (contribution ``−k0 π``). By conjugate
  symmetry the test becomes ``−Δ₊/π + (η0(G1) − η0(G2))/2 + η(G1) − η(G2) = 0`` where ``Δ₊`` is
  the phase change of ``f`` from ``ω = 0⁺`` to ``∞``; the left side is an integer by
  construction. Poles shared by both plants (the weights' integrators) cancel out of it.
  Requirements (documented, not checkable from samples): the grid starts below and ends above
  the dynamics (phase error under π/2 at each end), resolves the phase (under π per step), and
  every imaginary-axis pole is at ``s = 0`` (:func:`pole_counts` enforces this for plants).

The chordal distance is computed without square roots of matrices: with triangular factors
``L1 L1* = I + G1* G1`` and ``L2 L2* = I + G2 G2*`` (the R factors of QR decompositions of the
graphs ``[I; G1]`` and ``[I; G2*]``, which stay accurate where ``G`` is huge, near a pole),
``L2⁻¹ = U (I + G2 G2*)^(-1/2)`` and ``L1⁻* = (I + G1* G1)^(-1/2) V`` with ``U, V`` unitary, so
``κ = σ_max(Y)`` for ``Y = L2⁻¹ (G2 − G1) L1⁻*``, and ``κ² = λ_max`` of the smaller of the
Hermitian matrices ``Y* Y``, ``Y Y*``. For up to 4×4 plants the factorizations (modified
Gram-Schmidt) and triangular solves are unrolled into elementwise arithmetic (cheap batched
complex algebra, fused by XLA on any backend, no per-point LAPACK call); ``λ_max`` of a
Hermitian matrix of size ≤ 3 has a closed form (trigonometric solution of the characteristic
cubic; absolute error ~1e-16·‖·‖, up to ~1e-8 relative when the two largest eigenvalues
coincide). Larger sizes use ``jnp.linalg``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg

from ..lti import _pairs, _smallla
from ..lti._peak import sup_over_frequency
from ..lti._ss import SS, as_checked_ss, as_ss

Array = jax.Array

#: Largest number of inputs/outputs with closed forms in the pair arithmetic (λ_max of the
#: Hermitian 3×3 by the cubic, cofactor determinants): the chordal distance and the winding
#: determinant at every frequency take the fused (re, im)-pair path up to it.
PAIR_CLOSED_MAX = 3
#: Pair arithmetic (no LAPACK, see jaxmode/lti/_smallla.py) up to this many inputs/outputs;
#: LAPACK QR and triangular solves beyond (code size grows with the square of the size).
_UNROLL_MAX = 8


# --- pointwise linear algebra on [..., n, n] stacks ---------------------------------------------


def _graph_factor(G: Array) -> Array:
    """``L [..., m, m]`` with ``L L* = I + G* G`` (LAPACK QR of ``[I; G]``, large sizes)."""
    m = G.shape[-1]
    eye = jnp.broadcast_to(jnp.eye(m, dtype=G.dtype), (*G.shape[:-2], m, m))
    R = jnp.linalg.qr(jnp.concatenate([eye, G], axis=-2), mode="r")
    return _ctranspose(R)


def _lam_max_herm(H: Array) -> Array:
    """Largest eigenvalue of Hermitian ``H [..., k, k]`` (closed form for k ≤ 3)."""
    if H.shape[-1] > 3:  # normalized squarings, no LAPACK (leading axes vmapped)
        f = _smallla.lam_max_herm
        for _ in range(H.ndim - 2):
            f = jax.vmap(f)
        return f(H)
    return _pairs.lam_max_herm(_pairs.split(H))


def _det_small(M: Array) -> Array:
    """Determinant of ``M [..., k, k]`` (explicit for k ≤ 3)."""
    if M.shape[-1] > 3:  # pivoted elimination, no LAPACK (leading axes vmapped)
        f = _smallla.det
        for _ in range(M.ndim - 2):
            f = jax.vmap(f)
        return f(M)
    return _pairs.det(_pairs.split(M)).to_complex()


def _ctranspose(X: Array) -> Array:
    return jnp.conj(jnp.swapaxes(X, -1, -2))


def chordal_distance(G1: Array, G2: Array, unroll: bool | None = None) -> Array:
    """Pointwise chordal distance κ(G1, G2) of two complex matrices ``[..., p, m]``.

    ``κ = σ_max((I + G2 G2*)^(-1/2) (G2 − G1) (I + G1* G1)^(-1/2))`` (Vinnicombe 2001, eq. 3.6),
    computed through QR factors of the graphs and a closed-form Hermitian eigenvalue (module notes);
    leading axes broadcast elementwise. Lies in ``[0, 1]``; non-finite input gives non-finite
    output (callers decide what that means). ``unroll`` (static) picks the elementwise
    arithmetic (fast to run, slower to compile; the default up to 4×4) or LAPACK calls.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> g1, g2 = jnp.array([[1.0 + 0j]]), jnp.array([[-1.0 + 0j]])
    >>> float(chordal_distance(g1, g2))  # |1 - (-1)| / sqrt(2 * 2)
    1.0
    """
    G1 = jnp.asarray(G1).astype(jnp.complex128)
    G2 = jnp.asarray(G2).astype(jnp.complex128)
    p, m = G1.shape[-2:]
    D = G2 - G1
    if unroll is None:
        unroll = max(p, m) <= _UNROLL_MAX
    if unroll and max(p, m) <= PAIR_CLOSED_MAX:
        # entries as real (re, im) pairs: fused elementwise loops (see jaxmode/lti/_pairs.py)
        lam = _pairs.chordal_sq(_pairs.split(G1), _pairs.split(G2))
        return jnp.sqrt(jnp.clip(lam, 0.0, 1.0))
    if unroll:  # 4 … 8: the pair factors, then λmax by normalized squarings
        L1 = _pairs.graph_factor(_pairs.split(G1))  # L1 L1* = I + G1* G1
        L2 = _pairs.graph_factor(_pairs.ctranspose(_pairs.split(G2)))  # L2 L2* = I + G2 G2*
        T = _pairs.forward(L2, _pairs.split(D))  # L2⁻¹ Δ  [p, m]
        W = _pairs.join(_pairs.forward(L1, _pairs.ctranspose(T)))  # L1⁻¹ T* = Y*  [m, p]
    else:
        L1, L2 = _graph_factor(G1), _graph_factor(_ctranspose(G2))
        T = jax.scipy.linalg.solve_triangular(L2, D, lower=True)
        W = jax.scipy.linalg.solve_triangular(L1, _ctranspose(T), lower=True)
    # κ² = λ_max(Y* Y) = λ_max(W W*) [m, m] or λ_max(Y Y*) = λ_max(W* W) [p, p]
    H = W @ _ctranspose(W) if m <= p else _ctranspose(W) @ W
    lam = _lam_max_herm(H) if unroll else jnp.linalg.eigvalsh(H)[..., -1]
    return jnp.sqrt(jnp.clip(lam, 0.0, 1.0))


def _det_i_plus(G1: Array, G2: Array) -> Array:
    """``det(I + G2* G1)`` (equal to ``det(I + G1 G2*)`` by Sylvester; the smaller is used)."""
    p, m = G1.shape[-2:]
    if max(p, m) <= PAIR_CLOSED_MAX:
        E1, E2 = _pairs.split(G1), _pairs.split(G2)
        M = _pairs.eye_plus_ah_b(E2, E1) if m <= p else _pairs.eye_plus_a_bh(E1, E2)
        return _pairs.det(M).to_complex()
    if m <= p:
        return _det_small(jnp.eye(m, dtype=G1.dtype) + _ctranspose(G2) @ G1)
    return _det_small(jnp.eye(p, dtype=G1.dtype) + G1 @ _ctranspose(G2))


def _graph_det(G1: Array, G2: Array) -> Array:
    """``det(Q2* Q1)`` for orthonormal bases ``Q_i = [I; G_i] R_i⁻¹`` of the graphs: the phase of
    ``det(I + G2* G1) = det(R2)* det(Q2* Q1) det(R1)``, whose triangular factors have real
    positive diagonals, without forming ``I + G2* G1``.

    That product cancels where a high gain has low rank: a 2 × 2 plant with a double
    integrator in one direction has ``|G| ~ 1e8`` at 1e-4 rad/s, and its determinant ~1e18 came
    out of 1e36-sized products as rounding noise, its sign flipping between grid points
    (``benchmarks.verify``: ν-gap 1 for 0.012). ``|det(Q2* Q1)| ≤ 1`` is the product of the
    cosines of the principal angles between the graphs. For ``m > p`` the graphs of
    ``G2*, G1*`` (Sylvester: ``det(I_m + G2* G1) = det(I_p + G1 G2*)``).
    """
    p, m = G1.shape[-2:]
    if m > p:
        G1, G2 = _ctranspose(G2), _ctranspose(G1)
        p, m = m, p
    if max(p, m) > _UNROLL_MAX:  # Householder QR; its R's diagonal has a sign (or phase)

        def basis(G):
            eye = jnp.broadcast_to(jnp.eye(m, dtype=G.dtype), (*G.shape[:-2], m, m))
            Q, R = jnp.linalg.qr(jnp.concatenate([eye, G], axis=-2))
            d = jnp.diagonal(R, axis1=-2, axis2=-1)
            return Q, jnp.prod(d / jnp.abs(d), axis=-1)

        (Q1, s1), (Q2, s2) = basis(G1), basis(G2)
        return jnp.linalg.det(_ctranspose(Q2) @ Q1) * s1 * jnp.conj(s2)
    one, zero = _pairs.Cx(1.0, 0.0), _pairs.Cx(0.0, 0.0)

    def basis_h(G):  # Q* = L⁻¹ [I  G*]  (m × (m + p)), L L* = I + G* G from the graph's MGS
        E = _pairs.split(G)
        Z = [
            [one if i == j else zero for j in range(m)] + [E[k][i].conj() for k in range(p)]
            for i in range(m)
        ]
        return _pairs.forward(_pairs.graph_factor(E), Z)

    Q1h, Q2h = basis_h(G1), basis_h(G2)
    M = [
        [_pairs._dot([Q2h[i][c] * Q1h[j][c].conj() for c in range(m + p)]) for j in range(m)]
        for i in range(m)
    ]
    if m > PAIR_CLOSED_MAX:  # 4 … 8: by elimination
        return _det_small(_pairs.join(M))
    return _pairs.det(M).to_complex()


# --- pole data (host) ----------------------------------------------------------------------


class PoleCounts(NamedTuple):
    """Pole data a frequency-response ν-gap needs: counts only, computed once on the host.

    Attributes
    ----------
    n_rhp : Array  # [...] int, poles in the open right half plane
    n_axis : Array  # [...] int, poles on the imaginary axis (all at s = 0, see pole_counts)
    """

    n_rhp: Array
    n_axis: Array


def pole_counts(G, tol: float = 1e-9) -> PoleCounts:
    """Count open-RHP and imaginary-axis poles of a system (host, from ``eig(A)``).

    A pole counts as on the axis when ``|Re λ| ≤ tol·(1 + |λ|)``, or when it is a pole at
    ``s = 0`` that rounding split off it (a double integrator in a non-modal basis has
    eigenvalues ±~1e-8, which nothing in the data tells from 0; :func:`nugap` treats them
    alike). The frequency-response
    kernels indent the contour at ``s = 0`` only, so an imaginary-axis pole at a nonzero
    frequency (an undamped oscillator) is rejected; :func:`nugap` handles those exactly.
    The realization must have no hidden unstable or imaginary-axis modes.

    Parameters
    ----------
    G : control.StateSpace, TransferFunction, SS or array
        One system, or an :class:`SS` batch (``A`` of shape ``[batch, n, n]``).
    tol : float
        Relative tolerance of the imaginary-axis test.

    Returns
    -------
    PoleCounts
        ``int32`` counts, shaped like the batch.

    Raises
    ------
    ValueError
        If ``G`` has an imaginary-axis pole away from ``s = 0``.

    Examples
    --------
    >>> import control
    >>> pole_counts(control.tf([1.0], [1.0, -1.0, 0.0]))
    PoleCounts(n_rhp=Array(1, dtype=int32), n_axis=Array(1, dtype=int32))
    """
    A = np.asarray(G.A if isinstance(G, SS) else as_ss(G).A)
    batch = A.shape[:-2]
    A = A.reshape((-1, *A.shape[-2:]))
    n_rhp = np.zeros(A.shape[0], np.int32)
    n_axis = np.zeros(A.shape[0], np.int32)
    for k, Ak in enumerate(A):
        if Ak.shape[0] == 0:
            continue
        lam, _, rounded, _ = _classify(np.asarray(Ak, float))
        # a pole at s = 0 that rounding split off it (a double integrator in a non-modal
        # basis: ±2.8e-9) is one at s = 0, as in nugap (_pole_classes)
        on_axis = rounded | (np.abs(lam.real) <= tol * (1.0 + np.abs(lam)))
        # (a split triple integrator's cluster reaches |λ| ~ 3.5e-5 > √tol: not an oscillator)
        if np.any(on_axis & ~rounded & (np.abs(lam) > math.sqrt(tol))):
            raise ValueError(
                "G has an imaginary-axis pole at a nonzero frequency "
                f"({lam[on_axis]}); the frequency-response ν-gap supports axis poles at s = 0 "
                "only, use jaxmode.nugap on the state space instead"
            )
        n_axis[k] = np.sum(on_axis)
        n_rhp[k] = np.sum(~on_axis & (lam.real > 0))
    return PoleCounts(jnp.asarray(n_rhp.reshape(batch)), jnp.asarray(n_axis.reshape(batch)))


# --- frequency-response ν-gap (jittable) ----------------------------------------------------


class NugapFRD(NamedTuple):
    """Result of :func:`nugap_frd` for one pair (scalars, or ``[...]`` under vmap).

    Attributes
    ----------
    value : Array  # δν estimate in [0, 1]; 1 when the winding test fails
    omega_peak : Array  # frequency of the (interpolated) chordal peak
    winding_ok : Array  # bool, the winding-number condition holds
    """

    value: Array
    omega_peak: Array
    winding_ok: Array


def _parabolic_peak(x: Array, y: Array) -> tuple[Array, Array]:
    """Grid maximum of ``y(x)`` refined by the parabola through it and its neighbours.

    Exact for a quadratic peak; otherwise the error is third order in the grid step. The
    correction is kept between the grid maximum and ``y_max + (y_max − min(neighbours))`` so a
    badly resolved peak is never extrapolated far; ends of the grid are not refined.
    """
    n = y.shape[0]
    k = jnp.argmax(y)
    km, kp = jnp.maximum(k - 1, 0), jnp.minimum(k + 1, n - 1)
    x0, x1, x2 = x[km], x[k], x[kp]
    y0, y1, y2 = y[km], y[k], y[kp]
    d01, d12 = (
        (y1 - y0) / jnp.where(x1 > x0, x1 - x0, 1.0),
        (y2 - y1) / jnp.where(x2 > x1, x2 - x1, 1.0),
    )
    a = (d12 - d01) / jnp.where(x2 > x0, x2 - x0, 1.0)  # second divided difference (< 0)
    b = d01 - a * (x0 + x1)
    inner = (k > 0) & (k < n - 1) & (a < 0.0)
    a_safe = jnp.where(inner, a, -1.0)
    xv = jnp.clip(-b / (2.0 * a_safe), x0, x2)
    yv = y1 + a_safe * (xv - x1) ** 2 + (2.0 * a_safe * x1 + b) * (xv - x1)
    cap = y1 + (y1 - jnp.minimum(y0, y2))
    yv = jnp.clip(yv, y1, cap)
    return jnp.where(inner, yv, y1), jnp.where(inner, xv, x1)


def _winding_ok_from_phase(
    f: Array | _pairs.Cx, c1: PoleCounts, c2: PoleCounts, extra: Array | float = 0.0
) -> Array:
    """Vinnicombe's winding test from ``f(jω) = det(I + G2* G1)`` on a positive grid (notes).

    ``extra`` is added to the phase change over the grid: the correction of steps resolved on
    a finer grid (:func:`jaxmode.robust._nugapzoom.shaped_nugap_max_zoom`).
    """
    if isinstance(f, _pairs.Cx):
        re, im = f.re, f.im
    else:
        re, im = jnp.real(f), jnp.imag(f)
    good = jnp.isfinite(re) & jnp.isfinite(im) & ((re != 0) | (im != 0))
    finite = jnp.all(good)
    re, im = jnp.where(good, re, 1.0), jnp.where(good, im, 0.0)
    # The sum of the principal phase steps arg(f[k+1] conj f[k]) ∈ (−π, π] without one arctan2
    # per step (XLA's CPU arctan2 costs ~24 ns an element, a seventh of the whole ν-gap):
    # Σ steps = arg f[-1] − arg f[0] + 2π·(signed count of steps that cross the negative real
    # axis). A step from the closed upper half plane (im ≥ 0, arg ∈ [0, π]) to the open lower
    # one crosses it when it turns counterclockwise (cross product ≥ 0; clockwise it crosses the
    # positive real axis), and the reverse step when it turns clockwise. Equal to the arctan2
    # sum except for a step of exactly ±π, which no resolved grid has.
    upper = im >= 0.0
    # −0.0 counts as upper (−0.0 >= 0); |im| there gives the end points' arctan2 the same
    # side: arg = π on the negative real axis, not −π (XLA folds ``x + 0.0`` to ``x``)
    im = jnp.where(upper, jnp.abs(im), im)
    cross = re[:-1] * im[1:] - im[:-1] * re[1:]
    ccw = upper[:-1] & ~upper[1:] & (cross >= 0.0)
    cw = ~upper[:-1] & upper[1:] & (cross < 0.0)
    n_cut = jnp.sum(ccw.astype(jnp.float64)) - jnp.sum(cw.astype(jnp.float64))
    k0 = (c1.n_axis + c2.n_axis).astype(jnp.float64)
    phi_lo, phi_hi = jnp.arctan2(im[0], re[0]), jnp.arctan2(im[-1], re[-1])
    # ω → ∞: f → det(I + D2ᵀ D1) is real, so the remaining phase change takes φ to a multiple of π
    d_hi = jnp.pi * jnp.round(phi_hi / jnp.pi) - phi_hi
    # ω → 0⁺: f ≈ c (jω)^(−k0), c real, so φ(0⁺) ≡ −k0 π/2 (mod π)
    e_lo = phi_lo + k0 * jnp.pi / 2.0
    d_lo = e_lo - jnp.pi * jnp.round(e_lo / jnp.pi)  # φ(ω_1) − φ(0⁺)
    delta_plus = (phi_hi - phi_lo) + 2.0 * jnp.pi * n_cut + extra + d_hi + d_lo
    cond = (
        -delta_plus / jnp.pi
        + 0.5 * (c1.n_axis - c2.n_axis).astype(jnp.float64)
        + (c1.n_rhp - c2.n_rhp).astype(jnp.float64)
    )
    return finite & (jnp.abs(cond) < 0.5)


def nugap_frd(
    G1_jw: Array, G2_jw: Array, omega: Array, counts1: PoleCounts, counts2: PoleCounts
) -> NugapFRD:
    """ν-gap of one pair of plants from their frequency responses on a shared grid (jittable).

    The supremum is the grid maximum of the chordal distance refined by parabolic
    interpolation in ``log ω`` through the neighbouring grid points (no extra evaluations; see
    ``benchmarks/nugap.py`` for its measured accuracy). The winding test accumulates the phase
    of ``det(I + G2* G1)`` over the grid (module notes, with the grid requirements).

    Parameters
    ----------
    G1_jw, G2_jw : Array  # [n_ω, p, m] complex
    omega : Array  # [n_ω], positive, increasing; below and above the dynamics
    counts1, counts2 : PoleCounts
        Scalar pole counts of ``G1`` and ``G2`` (:func:`pole_counts`).

    Returns
    -------
    NugapFRD
        ``value`` is 1 when the winding test fails; a non-finite sample counts as κ = 1.

    Examples
    --------
    >>> import control, jax.numpy as jnp
    >>> from jaxmode import freqresp, as_ss
    >>> w = jnp.logspace(-4, 4, 400)
    >>> g1, g2 = control.tf([1.0], [1.0, 10.0]), control.tf([1.0], [1.0, -10.0])
    >>> r = nugap_frd(freqresp(as_ss(g1), w), freqresp(as_ss(g2), w), w,
    ...               pole_counts(g1), pole_counts(g2))
    >>> float(r.value), bool(r.winding_ok)
    (1.0, False)
    """
    return _nugap_frd(G1_jw, G2_jw, omega, counts1, counts2, _graph_det)


def _nugap_frd(G1_jw, G2_jw, omega, counts1, counts2, det) -> NugapFRD:
    """:func:`nugap_frd` with the winding phase from ``det(G1_jw, G2_jw)``: the graph form
    (:func:`_graph_det`) for the public function, ``det(I + G2* G1)`` itself
    (:func:`_det_i_plus`, cheaper, the bits of before) for the pipeline's stage on plants of
    more than 3 channels (:func:`shaped_nugap_max`)."""
    kap = chordal_distance(G1_jw, G2_jw)
    kap = jnp.where(jnp.isfinite(kap), kap, 1.0)
    v, logw = _parabolic_peak(jnp.log(omega), kap)
    v = jnp.minimum(v, 1.0)  # κ ≤ 1; the parabola through a peak at 1 can overshoot
    ok = _winding_ok_from_phase(det(G1_jw, G2_jw), counts1, counts2)
    return NugapFRD(jnp.where(ok, v, 1.0), jnp.exp(logw), ok)


def _shape_plant(P_jw: Array, W1_jw: Array, W2_jw: Array) -> Array:
    """``W2(jω) P(jω) W1(jω)`` for ``P_jw [..., n_ω, p, m]``.

    ``W1_jw``: ``[n_ω, m]`` diagonal or ``[n_ω, m, m]`` full. ``W2_jw``: ``[p]`` constant
    diagonal, ``[n_ω, p]`` diagonal or ``[n_ω, p, p]`` full.
    """
    if W1_jw.ndim == 2:
        P_jw = P_jw * W1_jw[..., None, :]
    else:
        P_jw = P_jw @ W1_jw
    if W2_jw.ndim == 1:
        return W2_jw[:, None] * P_jw
    if W2_jw.ndim == 2:
        return W2_jw[..., :, None] * P_jw
    return W2_jw @ P_jw


def shaped_nugap_max(
    P_jw: Array,
    Pi_jw: Array,
    omega: Array,
    counts_nom: PoleCounts,
    counts_pert: PoleCounts,
    W1_jw: Array,
    W2_jw: Array,
) -> tuple[Array, Array]:
    """``max_i δν(W2 P W1, W2 P_i W1)`` for ONE weight candidate (jittable; vmap over θ).

    The optimizer's robustness kernel (paper eqs. 26-29, ../shared/DESIGN.md): plant responses
    are precomputed once, the weights reshape them elementwise, and every perturbed shaped
    plant gets the full ν-gap with its winding test, so a ``P_i`` that crosses into
    instability counts as 1 unless the winding condition really holds. The weights' poles are
    shared by both shaped plants and cancel out of the winding test (module notes); they need
    no counts, but the weights must have no imaginary-axis poles away from ``s = 0`` and no
    unstable or imaginary-axis pole–zero cancellation with the plant.

    Parameters
    ----------
    P_jw : Array  # [n_ω, p, m] complex, nominal plant
    Pi_jw : Array  # [n_pert, n_ω, p, m] complex, perturbed plants
    omega : Array  # [n_ω], positive, increasing
    counts_nom : PoleCounts  # scalars, of P
    counts_pert : PoleCounts  # [n_pert], of each P_i
    W1_jw : Array  # [n_ω, m] diagonal (e.g. PaperWeights.freqresp_diag) or [n_ω, m, m]
    W2_jw : Array  # [p] constant diagonal, [n_ω, p] diagonal or [n_ω, p, p]

    Returns
    -------
    (value, index) : (Array, Array)
        The largest ν-gap and the index of the perturbed plant that attains it. Non-finite
        samples count as κ = 1, so a degenerate candidate yields 1, never NaN.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from jaxmode import PaperWeights, freqresp, as_ss, uuv
    >>> w = jnp.logspace(-4, 4, 256)
    >>> P = as_ss(uuv.nominal_plant())
    >>> P_jw = freqresp(P, w)
    >>> Pi_jw = jnp.stack([freqresp(P._replace(A=P.A * s), w) for s in (0.9, 1.1)])
    >>> c0, ci = pole_counts(P), PoleCounts(jnp.zeros(2, int), jnp.zeros(2, int))
    >>> w1, w2 = PaperWeights().freqresp_diag(uuv.paper_candidates()[1], w)
    >>> value, index = shaped_nugap_max(P_jw, Pi_jw, w, c0, ci, w1, w2)
    """
    p, m = P_jw.shape[-2:]
    if max(p, m) > PAIR_CLOSED_MAX:
        Ps = _shape_plant(P_jw, W1_jw, W2_jw)
        Psi = _shape_plant(Pi_jw, W1_jw, W2_jw)
        per = jax.vmap(lambda G2, c2: _nugap_frd(Ps, G2, omega, counts_nom, c2, _det_i_plus))(
            Psi, counts_pert
        )
        idx = jnp.argmax(per.value)
        return per.value[idx], idx
    return shaped_nugap_max_planar(
        planar(P_jw), planar(Pi_jw), omega, counts_nom, counts_pert, W1_jw, W2_jw
    )


def planar(X: Array) -> Array:
    """``[..., p, m]`` complex → ``[2, p, m, ...]`` real: each entry's real and imaginary
    parts as contiguous arrays (the input of :func:`shaped_nugap_max_planar`)."""
    X = jnp.asarray(X)
    return jnp.stack(
        [jnp.moveaxis(jnp.real(X), (-2, -1), (0, 1)), jnp.moveaxis(jnp.imag(X), (-2, -1), (0, 1))]
    )


def shaped_nugap_max_planar(
    P_pl: Array,
    Pi_pl: Array,
    omega: Array,
    counts_nom: PoleCounts,
    counts_pert: PoleCounts,
    W1_jw: Array,
    W2_jw: Array,
) -> tuple[Array, Array]:
    """:func:`shaped_nugap_max` for plants of at most 3 inputs and outputs, their responses in
    :func:`planar` layout (``P_pl [2, p, m, n_ω]``, ``Pi_pl [2, p, m, n_pert, n_ω]``).

    The population stage passes responses split once on the host: read from a complex
    ``[..., p, m]`` array, every fused loop of the kernel loads each entry with a stride of
    ``2·p·m`` numbers, which XLA's CPU code does not vectorize (ν-gap stage for 80 UUV
    candidates, one core: 230 → 190 ms with the planar layout, 2026-12-20).
    """
    p, m = P_pl.shape[1:3]
    # Pair arithmetic over all (plant, frequency) points at once (jaxmode/lti/_pairs.py); the
    # nominal graph factor is computed once per frequency and shared by every perturbed plant.
    E1 = _shape_planar(P_pl, W1_jw, W2_jw)
    E2 = _shape_planar(Pi_pl, W1_jw, W2_jw)
    L1 = _pairs.graph_factor(E1)
    kap = jnp.sqrt(jnp.clip(_pairs.chordal_sq(E1, E2, L1), 0.0, 1.0))  # [n_pert, n_ω]
    M = _pairs.eye_plus_ah_b(E2, E1) if m <= p else _pairs.eye_plus_a_bh(E1, E2)
    f = _pairs.det(M)  # det(I + Psi* Ps), [n_pert, n_ω] pairs

    def one(k, f_re, f_im, c2):
        k = jnp.where(jnp.isfinite(k), k, 1.0)
        v, _ = _parabolic_peak(jnp.log(omega), k)
        ok = _winding_ok_from_phase(_pairs.Cx(f_re, f_im), counts_nom, c2)
        # κ ≤ 1: the parabola through a peak at 1 overshot to 1.007 on the 256-point grid
        return jnp.where(ok, jnp.minimum(v, 1.0), 1.0)

    values = jax.vmap(one)(kap, f.re, f.im, counts_pert)
    idx = jnp.argmax(values)
    return values[idx], idx


def _shape_planar(P_pl: Array, W1_jw: Array, W2_jw: Array) -> _pairs.CxMat:
    """:func:`_shape_plant` of a :func:`planar` response, as (re, im) pair entries."""
    p, m = P_pl.shape[1:3]
    E = [[_pairs.Cx(P_pl[0, i, j], P_pl[1, i, j]) for j in range(m)] for i in range(p)]
    if W1_jw.ndim != 2 or W2_jw.ndim > 2:  # full weight matrices: shape as complex arrays
        return _pairs.split(_shape_plant(_pairs.join(E), W1_jw, W2_jw))
    # real diagonal weights (the kept columns' norms, robust._nugapzoom.column_weights)
    # multiply as reals: half the products of a complex weight with a zero imaginary part
    w1 = [
        w if not jnp.iscomplexobj(W1_jw) else _pairs.Cx(jnp.real(w), jnp.imag(w))
        for w in jnp.moveaxis(W1_jw, -1, 0)
    ]
    w2 = [_pairs.Cx(jnp.real(w), jnp.imag(w)) for w in jnp.moveaxis(W2_jw, -1, 0)]
    if W2_jw.ndim == 1 and not jnp.iscomplexobj(W2_jw):
        return [[(E[i][j] * w1[j]) * W2_jw[i] for j in range(len(w1))] for i in range(len(E))]
    return [[(E[i][j] * w1[j]) * w2[i] for j in range(len(w1))] for i in range(len(E))]


def nugap_population(
    weights,
    thetas: Array,
    P_jw: Array,
    Pi_jw: Array,
    omega: Array,
    counts_nom: PoleCounts,
    counts_pert: PoleCounts,
    batch_size: int | None = 64,
) -> tuple[Array, Array]:
    """:func:`shaped_nugap_max` for a population ``thetas [pop, n_params]`` (jit this).

    Uses ``weights.freqresp_diag`` when the structure has one (:class:`PaperWeights`), else
    the generic ``weights.freqresp``. ``batch_size`` candidates are vmapped at a time
    (``lax.map``), which bounds memory at about ``batch_size × n_pert × n_ω × 1 kB``.

    Returns
    -------
    (values, indices) : (Array, Array)  # [pop], [pop]

    Examples
    --------
    >>> # with P_jw, Pi_jw, w, c0, ci as in shaped_nugap_max
    >>> f = jax.jit(lambda th: nugap_population(PaperWeights(), th, P_jw, Pi_jw, w, c0, ci))
    >>> values, idx = f(jnp.asarray(uuv.paper_candidates()))  # doctest: +SKIP
    """
    if hasattr(weights, "freqresp_diag"):
        wfun = lambda th: weights.freqresp_diag(th, omega)  # noqa: E731
    else:
        wfun = lambda th: weights.freqresp(th, omega)  # noqa: E731

    def one(th):
        W1_jw, W2_jw = wfun(th)
        return shaped_nugap_max(P_jw, Pi_jw, omega, counts_nom, counts_pert, W1_jw, W2_jw)

    return jax.lax.map(one, jnp.asarray(thetas), batch_size=batch_size)


# --- exact ν-gap of two state-space systems (user-facing) ---------------------------------


def _as_checked_ss(G, name: str) -> SS:
    try:
        S = as_checked_ss(G)
    except (TypeError, ValueError) as err:
        raise type(err)(f"{name}: {err}") from err
    if S.ninputs == 0 or S.noutputs == 0:
        raise ValueError(
            f"{name} must have at least one input and output, got {S.noutputs}x{S.ninputs}"
        )
    return S


def _numpy_ss(S: SS) -> tuple[np.ndarray, ...]:
    if S.batch_shape:
        raise ValueError(f"expected one system, got a batch of shape {S.batch_shape}")
    return tuple(np.asarray(M, dtype=float) for M in S)


class ExactWinding(NamedTuple):
    """:func:`_winding_exact`'s verdict and the data the default grid uses."""

    ok: bool  # Vinnicombe's condition holds
    proven: bool  # the verdict does not rest on a zero whose half plane rounding decides
    zeros: np.ndarray  # the eigenvalues of A× (the roots of det(I + G2~ G1))
    genuine: np.ndarray  # zeros that their condition numbers determine (:func:`_classify`)


def _winding_exact(S1: SS, S2: SS, tol: float = 1e-9) -> ExactWinding:
    """Vinnicombe's condition by exact eigenvalue counting: ``#RHP(A×) = n2`` (module notes).

    A zero of ``det(I + G2~ G1)`` within ``tol (1 + |z|)`` of the axis fails the condition
    (the determinant vanishes there, δν = 1). A zero whose real part lies within its own error
    bound (``|Re z| ≤ 10 ε ‖A×‖_F cond(z)``) has no determined half plane: the verdict then
    stands, but ``proven`` is False (:func:`jaxmode.nugap_certify` proves nothing for the
    pair). Counting such zeros as either side was tried (2026-12-24) and not kept: it mended a
    false 1 (two realizations of one plant with a slow pole, whose mirror pair of zeros came
    out 3e-14 off the axis) but turned a true 1 into 0.913 for a plant with a pole at −1e-9;
    a false 1 is the safe error.
    """
    A1, B1, C1, D1 = _numpy_ss(S1)
    A2, B2, C2, D2 = _numpy_ss(S2)
    n1, n2 = A1.shape[0], A2.shape[0]
    none = np.zeros(0, complex)
    # G2~(s) = G2(−s)ᵀ has realization (−A2ᵀ, −C2ᵀ, B2ᵀ, D2ᵀ); H = I + G2~ G1, states [x1; x2]
    A = np.block([[A1, np.zeros((n1, n2))], [-C2.T @ C1, -A2.T]])
    B = np.vstack([B1, -C2.T @ D1])
    C = np.hstack([D2.T @ C1, B2.T])
    D = np.eye(D1.shape[1]) + D2.T @ D1
    if np.linalg.cond(D) > 1e12:  # det(I + G2~ G1) vanishes at ω = ∞
        return ExactWinding(False, True, none, np.zeros(0, bool))
    if n1 + n2 == 0:
        return ExactWinding(True, True, none, np.zeros(0, bool))
    Ax = A - B @ np.linalg.solve(D, C)
    z, genuine, _, bound = _classify(Ax)
    on_axis = np.abs(z.real) <= tol * (1.0 + np.abs(z))
    ok = not np.any(on_axis) and int(np.sum(z.real > 0)) == n2
    undecided = on_axis | (np.abs(z.real) <= 10.0 * bound)
    return ExactWinding(ok, not np.any(undecided), z, genuine)


class SchurSS(NamedTuple):
    """``G(s) = C (sI − T)⁻¹ B + D`` with ``T`` upper triangular (complex Schur form of ``A``).

    Evaluating ``G(jω)`` is then a back substitution written as elementwise arithmetic. The
    jitted suprema here avoid ``jnp.linalg.solve``: batched LAPACK custom calls (``zgetrf``)
    fan out over XLA's intra-op thread pool from inside it and were seen to deadlock on a
    2-core machine when two of them run at once (jaxlib 0.10, ``ParallelBatchMap``).
    """

    T: Array  # [n, n] complex, upper triangular
    B: Array  # [n, m] complex
    C: Array  # [p, n] complex
    D: Array  # [p, m]


def schur_ss(S: SS) -> SchurSS:
    """Host: unitary similarity ``A = Z T Z*`` (``scipy.linalg.schur``, backward stable)."""
    A, B, C, D = (np.asarray(M, dtype=float) for M in S)
    if A.shape[0] == 0:
        T, Z = np.zeros((0, 0), complex), np.zeros((0, 0), complex)
    else:
        T, Z = scipy.linalg.schur(A, output="complex")
    return SchurSS(*(jnp.asarray(M) for M in (T, Z.conj().T @ B, C @ Z, D)))


def evalfr_schur(S: SchurSS, s: Array) -> Array:
    """``G(s)`` by back substitution on the triangular ``T`` (no LAPACK call; jittable)."""
    n = S.T.shape[0]
    rows: list[Array] = [None] * n  # type: ignore[list-item]
    for i in range(n - 1, -1, -1):  # (sI − T) X = B, from the last row up
        acc = S.B[i]
        for j in range(i + 1, n):
            acc = acc + S.T[i, j] * rows[j]
        rows[i] = acc / (s - S.T[i, i])
    if n == 0:
        return S.D.astype(jnp.complex128)
    return S.C @ jnp.stack(rows) + S.D


@jax.jit
def _chordal_sup(S1: SchurSS, S2: SchurSS, omega: Array) -> tuple[Array, Array]:
    def kappa(w):
        return chordal_distance(evalfr_schur(S1, 1j * w), evalfr_schur(S2, 1j * w))

    return sup_over_frequency(kappa, omega)


def _padded(S: SS, n: int, k: int) -> SS:
    """``S`` with ``n`` states and ``k`` inputs and outputs, padded without changing κ.

    Extra states are decoupled stable modes (``A = −I``, ``B = 0``, ``C = 0``); extra zero
    input columns and output rows leave the chordal distance unchanged (they add orthogonal
    directions to both graphs). Padding to a few bucket sizes keeps the number of compiled
    shapes small.
    """
    A, B, C, D = (np.asarray(M, dtype=float) for M in S)
    n0, (p, m) = A.shape[0], D.shape
    Ap = -np.eye(n)
    Ap[:n0, :n0] = A
    Bp, Cp, Dp = np.zeros((n, k)), np.zeros((k, n)), np.zeros((k, k))
    Bp[:n0, :m], Cp[:p, :n0], Dp[:p, :m] = B, C, D
    return SS(*(jnp.asarray(M) for M in (Ap, Bp, Cp, Dp)))


#: How far above the largest pole that rounding split off s = 0 the default grid starts: the
#: response evaluated in float64 near such a cluster is rounding's (a triple integrator in a
#: random basis splits by ε^(1/3) ≈ 6e-6; at 100 times that κ was 1e-5 too high, a review
#: 2026-12-24). Below, the limit ω → 0 of the graphs stands for the whole interval.
SPLIT_GAP = 1e4


def _default_grid(
    S1: SS, S2: SS, wind: ExactWinding, n_extra: int, n_base: int = 2000
) -> np.ndarray:
    """Log grid two decades beyond the poles on each side plus every pole's frequency.

    ``wind.zeros`` are the roots of ``det(I + G2~ G1)`` (the eigenvalues of ``A×``); their
    frequencies are added too, since the chordal distance changes fastest near them.

    ``n_base + n_extra + 1`` points, so the length depends only on the padded size. ω = 0 is
    included when neither system has a pole there (else :func:`_kappa_at_zero` supplies the
    limit ``ω → 0⁺``). Poles at ``s = 0`` that rounding split off it (:func:`_pole_classes`)
    count as poles there, and the grid starts :data:`SPLIT_GAP` times above them.
    """
    lam, genuine, rounded = _pole_classes(S1, S2)
    zeros = wind.zeros
    mags = np.abs(lam)
    nz = np.concatenate([mags[~rounded], np.abs(zeros)[np.abs(zeros) > 1e-9]])
    at_origin = bool(np.any(rounded))
    lo = max(nz.min() / 100.0, 1e-8 * nz.max()) if nz.size else 1e-2
    # below 1e-8 of the fastest, a pole may be a rounded zero eigenvalue: the grid starts
    # there unless the pole is genuine by its condition number. A slow notch beside a fast
    # lag (1e-4 and 1e5 rad/s) was missed otherwise (0.333 against the grid-free 0.885)
    # so do genuine zeros of det(I + G2~ G1): two integrators k/s and 2k/s cross over at
    # ω = √2 k, and with k = 1e-7 beside a pole at −1e3 the grid started at 1e-5 and gave
    # 0.098 instead of 1/3 (a review, 2026-12-24)
    slow = np.concatenate([mags[genuine], np.abs(zeros[wind.genuine])])
    slow = slow[slow > 1e-300]
    if slow.size:
        lo = min(lo, slow.min() / 100.0)
    if at_origin:
        # G(jω) near a split zero block is rounding: 0.99 instead of 0.011 for a double
        # integrator in a random basis (benchmarks.verify, 17 of 300 systems until 2026-12-24)
        lo = max(lo, SPLIT_GAP * mags[rounded].max())
    hi = max(nz.max() * 100.0 if nz.size else 1e2, 10.0 * lo)
    extra = np.abs(lam.imag)
    extra = extra[(extra >= lo) & ~_on_axis(lam)]  # resonances sit near |Im λ|
    extra = np.concatenate([extra, np.abs(zeros.imag)[np.abs(zeros.imag) >= lo]])
    grid = np.logspace(np.log10(lo), np.log10(hi), n_base + n_extra)
    # move the nearest log point onto each special frequency instead of inserting it: an
    # inserted point right beside a grid point would shrink the refinement bracket around it
    logg = np.log(grid)
    for w0 in extra[(extra > lo) & (extra < hi)]:
        k = int(np.argmin(np.abs(logg - np.log(w0))))
        if 0 < k < grid.size - 1:
            grid[k] = w0
    grid = _off_axis_poles(np.sort(grid), lam, at_origin)
    return np.concatenate([[lo / 10.0 if at_origin else 0.0], grid])


def _on_axis(lam: np.ndarray) -> np.ndarray:
    """Poles on the imaginary axis (``|Re λ| ≤ 1e-9 (1 + |λ|)``)."""
    return np.abs(lam.real) <= 1e-9 * (1.0 + np.abs(lam))


def _off_axis_poles(grid: np.ndarray, lam: np.ndarray, at_origin: bool) -> np.ndarray:
    """``grid`` with no point exactly at an imaginary-axis pole (``G`` is infinite there: the
    point would count as an unbounded peak, κ = 1): such a point moves by 1e-6 relative, and
    ω = 0 with a pole at the origin (``at_origin``, :func:`_pole_classes`) moves to a tenth of
    the next point (the limit ω → 0⁺ is then taken exactly, :func:`_kappa_at_zero`)."""
    grid = np.array(grid, dtype=float)
    mags = np.abs(lam)
    for w0 in np.abs(lam.imag[_on_axis(lam) & (mags > 1e-9)]):
        hit = np.abs(grid - w0) <= 1e-9 * w0
        grid[hit] = w0 * (1.0 + 1e-6)
    if grid.size > 1 and grid[0] == 0.0 and at_origin:
        grid[0] = grid[1] / 10.0
    return grid


def _pole_classes(*systems: SS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every system's poles, one array, with two masks: ``(λ, genuine, rounded_zero)``.

    *Genuine*: a simple pole whose first-order error bound ``ε ‖A‖_F cond(λ)`` (Wilkinson;
    ``cond(λ) = 1 / |y* x|`` for unit left and right eigenvectors) is below ``|λ| / 100``. A
    repeated defective pole has ``cond = ∞`` and rounding splits it into a cluster, so a
    cluster (eigenvalues within 10 % of each other) counts by its mean, which is well
    determined: genuine when the cluster's spread is below ``|mean| / 100``.

    *Rounded zero*: a pole at ``s = 0`` that rounding moved off it, so that nothing in the
    data tells it from 0: ``|λ| ≤ 1e-9``, or one of two or more eigenvalues of like size,
    each within ten times its own error bound of 0, whose mean is ~0 (:func:`_classify`). A
    zero Jordan block of order ``k`` in a non-modal basis splits into ``ε^(1/k)``-sized
    eigenvalues (a double integrator: ±2.8e-9, whose bound is about ``|λ| / 2``); ``G(jω)``
    below a few times ``|λ|`` is then rounding, and ``nugap`` treats such poles as the poles at
    ``s = 0`` they stand for (the grid stays above them, ``ω → 0`` is the limit of the graph).
    """
    parts = [_classify(np.asarray(S.A, float))[:3] for S in systems if S.nstates]
    if not parts:
        return np.zeros(0, complex), np.zeros(0, bool), np.zeros(0, bool)
    return tuple(np.concatenate(x) for x in zip(*parts, strict=True))


def _classify(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_pole_classes` of one state matrix ``A`` (``n ≥ 1``), and the eigenvalues'
    first-order error bounds: ``(λ, genuine, rounded_zero, bound)``. The bounds are in
    ``A``'s own basis: balancing first made them larger, not smaller, for the zeros ±1.4e-7
    of two slow integrators' ``A×`` (1.4e-8 against 2.2e-10)."""
    lam, yl, xr = scipy.linalg.eig(A, left=True, right=True)
    yl = yl / np.linalg.norm(yl, axis=0)
    xr = xr / np.linalg.norm(xr, axis=0)
    s = np.abs(np.sum(yl.conj() * xr, axis=0))
    mag = np.abs(lam)
    bound = np.finfo(float).eps * np.linalg.norm(A) / np.maximum(s, 1e-300)
    keep = bound < 0.01 * mag
    tiny = mag <= 1e-9
    for i in np.flatnonzero(~keep):
        near = np.abs(lam - lam[i]) <= 0.1 * np.maximum(mag, mag[i])
        if np.count_nonzero(near) < 2:
            continue
        mean = np.mean(lam[near])
        if np.max(np.abs(lam[near] - mean)) < 0.01 * abs(mean):
            keep[i] = True
    # a split zero block: two or more eigenvalues, each within ten times its error bound of 0,
    # of like size around the origin, whose mean (well determined: a sum of eigenvalues is a
    # trace) is ~0. An ill-conditioned eigenvalue alone is not one: a stable plant with a
    # 3e7 non-normal coupling has its poles near −1 within their bounds of 0, yet a response
    # that float64 evaluates correctly (a review, 2026-12-24: counted as a split block, the
    # grid started at 1e4 and missed the peak, 5e-7 against 0.0788)
    loose = ~keep & (mag <= 10.0 * bound)
    split = np.zeros_like(loose)
    for i in np.flatnonzero(loose & ~tiny):
        ring = loose & ~tiny & (mag <= 3.0 * mag[i]) & (mag >= mag[i] / 3.0)
        split[i] = np.count_nonzero(ring) >= 2 and abs(np.mean(lam[ring])) <= 0.1 * mag[i]
    return lam, keep & ~tiny, tiny | split, bound


def _graph_at_zero(S: SS) -> np.ndarray:
    """Orthonormal basis of the graph of ``G`` at ``s = 0``, also when ``G`` has poles there.

    ``G = N M⁻¹`` with ``M = I + F (sI − A − BF)⁻¹ B``, ``N = (C + DF)(sI − A − BF)⁻¹ B + D`` for a
    stabilizing ``F`` (the LQR gain of ``|Cx + Du|² + |u|²``, Zhou-Doyle-Glover §13.6), so the
    graph ``range [I; G(s)] = range [M; N](s)`` has the limit ``range [M(0); N(0)]``. Sampling
    ``G`` itself near an integrator loses the finite part of ``G`` to rounding (the LU error is
    ``~eps ‖G‖``), which is why the limit is computed here instead.
    """
    A, B, C, D = _numpy_ss(S)
    m = B.shape[1]
    if A.shape[0] == 0:  # a static gain: its graph is range [I; D] (no Riccati equation)
        return np.linalg.qr(np.vstack([np.eye(m), D]))[0]
    R = np.eye(m) + D.T @ D
    X = scipy.linalg.solve_continuous_are(A, B, C.T @ C, R, s=C.T @ D)
    F = -np.linalg.solve(R, D.T @ C + B.T @ X)
    Z = np.linalg.solve(A + B @ F, B)  # −(sI − A − BF)⁻¹ B at s = 0
    basis = np.vstack([np.eye(m) - F @ Z, D - (C + D @ F) @ Z])
    return np.linalg.qr(basis)[0]


def _kappa_at_zero(S1: SS, S2: SS) -> float:
    """κ(G1(j0⁺), G2(j0⁺)): the sine of the largest principal angle between the graphs."""
    Q1, Q2 = _graph_at_zero(S1), _graph_at_zero(S2)
    E = Q1 - Q2 @ (Q2.T.conj() @ Q1)  # (I − Q2 Q2*) Q1
    return float(min(np.linalg.svd(E, compute_uv=False)[0], 1.0))


def _check_omega(omega) -> np.ndarray:
    w = np.asarray(omega, dtype=float)
    if w.ndim != 1 or w.size < 3:
        raise ValueError(f"omega must be a 1-D grid of at least 3 points, got shape {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0) or np.any(np.diff(w) <= 0):
        raise ValueError("omega must be finite, non-negative and strictly increasing")
    return w


def nugap(G1, G2, omega=None) -> tuple[float, float]:
    """Vinnicombe's ν-gap ``δν(G1, G2)`` and the frequency of its peak (MATLAB ``gapmetric``).

    The winding-number condition is decided exactly by an eigenvalue count on the state space
    (module notes); the supremum of the chordal distance is found on a grid and refined by
    golden-section search (:func:`jaxmode.lti._peak.sup_over_frequency`), and ``ω = ∞`` is checked
    exactly. SISO and MIMO, square or not, stable or unstable, imaginary-axis poles included
    (the contour is indented into the right half plane around them).

    Parameters
    ----------
    G1, G2 : control.StateSpace, control.TransferFunction, SS or array_like
        Continuous-time systems with the same numbers of inputs and of outputs. Realizations
        must be stabilizable and detectable (no hidden unstable or imaginary-axis modes).
    omega : array_like, optional  # [n_ω]
        Search grid (non-negative, increasing). By default a log grid two decades beyond the
        poles of both systems, plus the frequency of every pole.

    Returns
    -------
    (value, omega_peak) : (float, float)
        ``value`` in ``[0, 1]``. ``omega_peak`` is where the chordal distance peaks (``inf``
        for a peak at infinite frequency) and ``nan`` when the winding condition fails (the
        gap is then 1 at no particular frequency).

    Raises
    ------
    TypeError
        If ``G1`` or ``G2`` is not an LTI system or array.
    ValueError
        If the sizes differ, a system is discrete-time or not finite, or ``omega`` is invalid.

    Examples
    --------
    >>> import control
    >>> import jaxmode as jm
    >>> G1 = control.tf([1.0], [1.0, -0.001])  # MATLAB's gapmetric documentation example
    >>> G2 = control.tf([1.0], [1.0, 0.001])
    >>> v, w = jm.nugap(G1, G2)
    >>> round(v, 4)
    0.002
    >>> jm.nugap(control.tf([1.0], [1.0, 10.0]), control.tf([1.0], [1.0, -10.0]))[0]
    1.0
    """
    S1 = _as_checked_ss(G1, "G1")
    S2 = _as_checked_ss(G2, "G2")
    _numpy_ss(S1), _numpy_ss(S2)
    if (S1.noutputs, S1.ninputs) != (S2.noutputs, S2.ninputs):
        raise ValueError(
            f"G1 and G2 must have the same I/O sizes, got {S1.noutputs}x{S1.ninputs} "
            f"and {S2.noutputs}x{S2.ninputs}"
        )
    wind = _winding_exact(S1, S2)
    if not wind.ok:
        return 1.0, math.nan
    n_pad = 8 * max(1, -(-max(S1.nstates, S2.nstates) // 8))
    k_pad = max(S1.noutputs, S1.ninputs)
    if omega is None:
        grid = _default_grid(S1, S2, wind, n_extra=4 * n_pad)
    else:
        # the caller's grid, kept off the poles on the axis (ω = 0 of an integrator gave 1)
        lam, _, rounded = _pole_classes(S1, S2)
        grid = _off_axis_poles(_check_omega(omega), lam, bool(np.any(rounded)))
    v, w = _chordal_sup(
        schur_ss(_padded(S1, n_pad, k_pad)), schur_ss(_padded(S2, n_pad, k_pad)), jnp.asarray(grid)
    )
    v, w = float(v), float(w)
    k_inf = float(chordal_distance(S1.D, S2.D))  # G(j∞) = D
    if k_inf > v:
        v, w = k_inf, math.inf
    if grid[0] > 0:  # a pole at s = 0: the grid stops short of it, take the limit exactly
        k_zero = _kappa_at_zero(S1, S2)
        if k_zero > v:
            v, w = k_zero, 0.0
    return min(v, 1.0), w
