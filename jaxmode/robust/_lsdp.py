"""McFarlane–Glover H∞ loop-shaping synthesis (LSDP), batched: the paper's Section III.

For a shaped plant ``Gs = W2·P·W1 = (A, B, C, D)`` (paper eq. 32 with the order of
../shared/DESIGN.md) the normalized-coprime-factor robust stabilization problem (paper
eqs. 21–23; Skogestad & Postlethwaite, *Multivariable Feedback Control*, 2nd ed., 2005,
§9.4.1–9.4.2; McFarlane & Glover, IEEE TAC 37(6), 1992) is solved in closed form from two
Riccati equations, with ``R = I + DD'``, ``S = I + D'D``::

    X:  (A - B S⁻¹D'C)'X + X(A - B S⁻¹D'C) - X B S⁻¹B' X + C'R⁻¹C = 0      (control CARE)
    Z:  (A - B S⁻¹D'C) Z + Z(A - B S⁻¹D'C)' - Z C'R⁻¹C Z + B S⁻¹B' = 0      (filter CARE)
    γ_min = sqrt(1 + λ_max(XZ))                                              (S&P §9.4.1)

and the central controller at ``γ = factor·γ_min`` (S&P eq. 9.80; its D ≠ 0 form is checked
against the published SLICOT SB10ID example in the tests),
``F = -S⁻¹(D'C + B'X)``, ``L = (1 - γ²)I + XZ``::

    K∞ = [ A + BF + γ² L'⁻¹ Z C'(C + DF) | γ² L'⁻¹ Z C' ]
         [ B'X                           | -D'          ]

stabilizes ``Gs`` in POSITIVE feedback, ``u_s = K∞ y_s``, with
``b(Gs, K∞) = 1/‖[I; K∞](I - Gs K∞)⁻¹[I  Gs]‖∞ ≥ 1/γ``.

Everything here is written for ONE plant / ONE θ and is jittable; the MODE loop vmaps
:func:`synthesize` over the population. Failures are data (``ok``, ``reason``), never NaN.
:func:`ncfsyn` is the user-facing, validating wrapper with python-control in and out.
"""

from __future__ import annotations

import functools
from enum import IntEnum
from typing import Any, NamedTuple

import control
import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np
import scipy.linalg

from ..lti import _pairs, _smallla
from ..lti._eager import eager_jit
from ..lti._hessfr import evalfr_jw, hessenberg
from ..lti._peak import sup_over_frequency
from ..lti._riccati import CareInfo, CareStatus, care, is_hurwitz
from ..lti._smallla import sigma_max
from ..lti._ss import SS, as_checked_ss, series, static_gain

Array = jax.Array

#: Default frequency grid [rad/s] for the margin b(Gs, K∞): 10 points a decade over
#: 1e-4 … 1e5 rad/s, refined by 3 zoom rounds of 16 points and a parabola around the peak
#: (jaxmode.lti._peak). It covers the UUV designs (plant poles ~0.1–1 rad/s, weight corners up to
#: ~500 rad/s, controller poles up to ~1e4 rad/s); pass your own grid for other plants. On 80
#: UUV candidates (5 paper + 75 random) the margins equal those of a 20-a-decade grid with 4
#: rounds of 24 to 1e-12: the four-block peak of a loop-shaping design is broad. On 1 959
#: feasible syntheses of 2 000 random UUV candidates (half log-uniform, 2026-12-22) 6 differ
#: from a 40-a-decade grid by more than 1e-9, by at most 9.6e-6 (a narrow peak the coarse
#: grid misses: b a little too large); 5 and 6.7 points a decade missed 16 and 13, by up to
#: 7.9e-4 and 1.2e-4.
DEFAULT_OMEGA = np.logspace(-4.0, 5.0, 91)
#: Zoom rounds and points per round of the margin's peak refinement.
MARGIN_ROUNDS, MARGIN_POINTS = 3, 16


class Reason(IntEnum):
    """Why a candidate is infeasible (``ok`` False); ``OK`` otherwise."""

    OK = 0
    #: A Riccati Hamiltonian has imaginary-axis eigenvalues or no stabilizing solution: the
    #: shaped plant is not stabilizable/detectable (e.g. a weight parameter of 0 cancels or
    #: disconnects the integrator of W1).
    NOT_STABILIZABLE = 1
    #: A Riccati solve ended above its residual tolerance.
    RICCATI_NO_CONVERGENCE = 2
    #: Non-finite numbers (overflow, a singular matrix where an inverse is needed).
    NON_FINITE = 3
    #: The loop [Gs, K∞] is not internally stable (numerically; should not happen in theory).
    CLOSED_LOOP_UNSTABLE = 4
    #: The nominal closed-loop DC gain from reference to tracked outputs is singular (or K∞(0),
    #: W2(0) are not finite), so the reference scaling of :func:`synthesize` does not exist.
    DC_GAIN_SINGULAR = 5
    #: factor = 1 with a multiple top eigenvalue of XZ: the optimal controller's descriptor
    #: form loses more than one state, which a static-shape kernel does not represent.
    OPTIMAL_DEGENERATE = 6


class LSDPResult(NamedTuple):
    """Loop-shaping synthesis for one shaped plant (leading batch axes under vmap).

    Where ``ok`` is False: matrices hold zeros (never NaN), ``margin`` is 0, and ``gamma_min``
    and ``gamma`` are +inf unless both Riccati equations were solved.

    Attributes
    ----------
    gamma_min : Array  # sqrt(1 + λ_max(XZ))
    gamma : Array  # factor · gamma_min, the level K∞ is built for
    X, Z : Array  # [n, n] control and filter Riccati solutions
    Kinf : SS  # central controller, POSITIVE feedback u_s = K∞ y_s; n states (n - 1 if factor=1)
    margin : Array  # b(Gs, K∞), 0 if the loop is unstable
    omega_peak : Array  # frequency of the peak defining the margin [rad/s]
    ok : Array  # bool
    reason : Array  # int, a :class:`Reason`
    X_info, Z_info : CareInfo
    """

    gamma_min: Array
    gamma: Array
    X: Array
    Z: Array
    Kinf: SS
    margin: Array
    omega_peak: Array
    ok: Array
    reason: Array
    X_info: CareInfo
    Z_info: CareInfo


class Synthesis(NamedTuple):
    """Everything the MODE loop needs from one θ (leading batch axes under vmap).

    Attributes
    ----------
    gamma_min, gamma, margin, ok, reason : Array  # as in :class:`LSDPResult`, ``ok`` also
        requires a nonsingular reference DC gain (``Reason.DC_GAIN_SINGULAR``)
    Gs : SS  # shaped plant W2·P·W1, states [x_W1; x_P; x_W2]
    Kinf : SS  # central controller of Gs, positive feedback
    Ks : SS  # final controller, NEGATIVE feedback u = -Ks y; Ks = -W1·K∞·W2
    K2dof : SS  # inputs [y (p); r (len(track))], output u (m): the plant input is u = K2dof [y; r]
    Kff : Array  # [m_s, len(track)], the constant reference gain K∞(0) W2(0) E S at W1's input
    S : Array  # [len(track), len(track)], reference scaling, inverse nominal DC gain r̃ → y[track]
    X, Z : Array  # Riccati solutions
    lsdp : LSDPResult
    """

    gamma_min: Array
    gamma: Array
    margin: Array
    ok: Array
    reason: Array
    Gs: SS
    Kinf: SS
    Ks: SS
    K2dof: SS
    Kff: Array
    S: Array
    X: Array
    Z: Array
    lsdp: LSDPResult


# --- helpers --------------------------------------------------------------------------------


def _zero_nonfinite(M: Array) -> Array:
    return jnp.where(jnp.isfinite(M), M, 0.0)


def _clean_ss(G: SS, keep: Array) -> SS:
    """Zero a system where ``keep`` is False or an entry is non-finite (never NaN out)."""
    return SS(*(jnp.where(keep, _zero_nonfinite(M), 0.0) for M in G))


def _check_factor(factor) -> float:
    if isinstance(factor, jax.core.Tracer):
        raise TypeError("factor must be a static Python float (it selects the formula)")
    if isinstance(factor, str | bool):  # float("2") would pass
        raise TypeError(f"factor must be a number >= 1, got {factor!r}")
    try:
        factor = float(factor)
    except (TypeError, ValueError):
        raise TypeError(f"factor must be a number >= 1, got {factor!r}") from None
    if not np.isfinite(factor) or factor < 1.0:
        raise ValueError(f"factor must be a finite number >= 1, got {factor}")
    return factor


def _dcgain(G: SS) -> Array:
    """``G(0) = D - C A⁻¹ B`` by a real linear solve (inf/NaN if A is singular)."""
    if G.nstates == 0:
        return G.D
    return G.D - G.C @ _smallla.solve(G.A, G.B)


def _care_reason(info: CareInfo) -> Array:
    s = info.status
    return jnp.select(
        [
            s == CareStatus.OK,
            (s == CareStatus.IMAGINARY_AXIS) | (s == CareStatus.NO_STABILIZING_SOLUTION),
            s == CareStatus.INACCURATE,
        ],
        [Reason.OK, Reason.NOT_STABILIZABLE, Reason.RICCATI_NO_CONVERGENCE],
        Reason.NON_FINITE,
    ).astype(jnp.int32)


def _four_block(G: SS, K: SS) -> SS:
    """``[I; K](I − G K)⁻¹[I  G]`` (positive feedback ``u = K y``) as ONE state-space system.

    Inputs ``[w1; w2]`` (added to ``y`` and to ``u``), outputs ``[y; u]``, states
    ``[x_G; x_K]``: ``y = w1 + G (w2 + u)``, ``u = K y``. The algebraic loop is solved with
    ``E = (I − D_G D_K)⁻¹``. Its state matrix is that of ``feedback(G, K, sign=+1)``.
    """
    p, m = G.noutputs, G.ninputs
    nk = K.nstates
    dt = G.A.dtype
    eye_p, eye_m = jnp.eye(p, dtype=dt), jnp.eye(m, dtype=dt)
    # y = E (C_G x_G + D_G C_K x_K + w1 + D_G w2)
    rhs = jnp.concatenate([G.C, G.D @ K.C, eye_p, G.D], axis=1)
    Ysol = _smallla.solve(eye_p - G.D @ K.D, rhs)
    Y, Yw = Ysol[:, : G.nstates + nk], Ysol[:, G.nstates + nk :]
    Ux = jnp.concatenate([jnp.zeros((m, G.nstates), dt), K.C], axis=1) + K.D @ Y
    Uw = K.D @ Yw
    A = jsl.block_diag(G.A, K.A) + jnp.concatenate([G.B @ Ux, K.B @ Y], axis=0)
    sel_w2 = jnp.concatenate([jnp.zeros((m, p), dt), eye_m], axis=1)
    B = jnp.concatenate([G.B @ (sel_w2 + Uw), K.B @ Yw], axis=0)
    return SS(A, B, jnp.concatenate([Y, Ux], axis=0), jnp.concatenate([Yw, Uw], axis=0))


@eager_jit()
def margin_b(G: SS, K: SS, omega: Array | None = None) -> tuple[Array, Array]:
    """Generalized stability margin ``b(G, K)`` for POSITIVE feedback ``u = K y``.

    ``b = 1 / sup_ω σ_max([I; K](I - G K)⁻¹[I  G])(jω)`` if the loop is internally stable,
    else 0 (S&P §9.4.1, written for positive feedback; McFarlane & Glover 1992).
    Stability is tested eigenvalue-free (:func:`jaxmode.lti._riccati.is_hurwitz`): a
    closed-loop pole within ``1e-12 (1 + ‖A‖₁)`` of the axis, ``A`` the closed loop's state
    matrix balanced by a diagonal similarity first (so a state scaling does not move the
    verdict), is unstable, b = 0 (an integrator the loop neither sees nor moves;
    :func:`jaxmode.ncfmargin` applies ``1e-12 (1 + |λ|)`` to eigenvalues). The supremum
    is a grid search with zoom refinement (:func:`jaxmode.lti._peak.sup_over_frequency`),
    and the two ends of the axis: ``ω = 0`` as the DC gain of the closed four-block system
    itself (never ``G(j0)``, ``K(j0)`` apart, which an integrator makes infinite) and
    ``ω = ∞`` as its feedthrough. A resonance narrower than the grid's spacing can be missed
    (a peak of damping ζ needs about ``1/ζ`` points a decade): :func:`jaxmode.ncfmargin` is
    exact. So is it beside an undamped mode of ``G`` or ``K``: evaluated apart, they are
    infinite at a pole on the axis (such a grid point is skipped, :func:`_skip_open_loop_poles`)
    and lose digits next to it (5e-4 relative for a 2 × 2 plant with a mode at 10 rad/s).

    Differentiable (forward and reverse mode) by the envelope theorem: ``b = 1 / max_ω f(ω)``,
    so ``ḃ = −b² ∂f/∂(G, K)`` at the peak frequency, with ``∂σ̄ = Re(u* Ṫ v)`` for the top
    singular pair ``(u, v)`` of the four-block ``T(jω_peak)`` (Danskin's theorem; the
    derivative exists where the peak and its singular value are simple). A tangent traced
    through the grid search and its zoom rounds gives the same number from a larger program:
    in the surrogate Jacobian of ``jaxmode refine`` the margin's part took 64 s to compile
    that way, 23 s this way.

    Returns
    -------
    (b, omega_peak) : (Array, Array)  # scalars

    Examples
    --------
    >>> import jax.numpy as jnp, jaxmode as jm
    >>> G = jm.ss([[-1.0]], [[1.0]], [[1.0]])
    >>> b, _ = jm.margin_b(G, jm.static_gain(jnp.array([[-1.0]])))
    >>> round(float(b), 4)  # 1/‖[1; -1](1 + G)^-1 [1 G]‖∞ at ω = 0
    0.7071
    """
    omega = jnp.asarray(DEFAULT_OMEGA if omega is None else omega)
    return _margin_b(G, K, omega)


def _skip_open_loop_poles(v: Array, open_finite: Array) -> Array:
    """The four-block's σ̄ where ``G(jω)`` and ``K(jω)`` are finite, else ``−inf`` (no value).

    ``G`` and ``K`` are evaluated apart, so a pole of either ON the axis at a grid frequency
    makes them infinite there (1/(s² + 1) at ω = 1, a point of :data:`DEFAULT_OMEGA`) while
    the closed four-block, bounded and continuous on the axis when the loop is stable, is not:
    counted as an unbounded peak, that one point made every such loop "unstable" (b = 0).
    Skipped, the supremum comes from the other points and the zoom beside them; an unstable
    loop still gets b = 0 from the closed loop's own test. A non-finite value from finite
    ``G``, ``K`` (``I − G K`` singular: a closed-loop pole on the axis) still counts as +inf.
    """
    return jnp.where(open_finite, v, -jnp.inf)


@jax.custom_jvp
def _margin_b(G: SS, K: SS, omega: Array) -> tuple[Array, Array]:
    p, m = G.noutputs, G.ninputs
    four = _four_block(G, K)
    stable = is_hurwitz(four.A, rel_margin=1e-12, balance=True)
    # ω = 0 and ω = ∞ from the closed loop's own DC gain and feedthrough (exact, integrators
    # in G or K included); an unstable loop has a singular or meaningless DC gain, masked below
    f_zero = sigma_max(_dcgain(four))
    f_inf = sigma_max(four.D)
    # Hessenberg forms once; every frequency is then an O(n²) solve (Laub 1981)
    Gh, Kh = hessenberg(G), hessenberg(K)
    one, zero = _pairs.Cx(1.0, 0.0), _pairs.Cx(0.0, 0.0)

    def f_general(w):  # one frequency; no closed-form σ̄ (p > 3): complex arrays, σ̄ by
        # normalized squarings (_smallla)
        Gc, Kc = _pairs.join(evalfr_jw(Gh, w)), _pairs.join(evalfr_jw(Kh, w))
        eye_p = jnp.eye(p, dtype=jnp.complex128)
        T = _smallla.solve(eye_p - Gc @ Kc, jnp.concatenate([eye_p, Gc], axis=1))
        v = sigma_max(jnp.concatenate([T, Kc @ T], axis=0))
        return _skip_open_loop_poles(v, jnp.all(jnp.isfinite(Gc)) & jnp.all(jnp.isfinite(Kc)))

    def f(w):
        # a vector of frequencies: every entry below is a [k] array, the frequencies last
        # (evalfr_jw), so each operation is one vectorized loop over them
        if p > 3:
            return jax.vmap(f_general)(w)
        Gj = evalfr_jw(Gh, w)  # p × m
        Kj = evalfr_jw(Kh, w)  # m × p
        Q = [
            [
                (one if i == j else zero) - sum((Gj[i][k] * Kj[k][j] for k in range(m)), zero)
                for j in range(p)
            ]
            for i in range(p)
        ]
        rhs = [[one if i == j else zero for j in range(p)] + Gj[i] for i in range(p)]
        T = _pairs.solve(Q, rhs)  # (I − G K)⁻¹ [I  G], p × (p + m)
        # σ̄([T; K T]) = σ̄(L* T) with L L* = I + K* K: a p × (p + m) matrix whose top
        # singular value has a closed form (p ≤ 3) — no SVD call
        L = _pairs.graph_factor(Kj)
        Y = [
            [sum((L[k][i].conj() * T[k][j] for k in range(i, p)), zero) for j in range(p + m)]
            for i in range(p)
        ]
        v = jnp.sqrt(jnp.maximum(_pairs.lam_max_herm(_pairs.matmul_h(Y)), 0.0))
        finite = [jnp.isfinite(z.re) & jnp.isfinite(z.im) for row in (*Gj, *Kj) for z in row]
        return _skip_open_loop_poles(v, functools.reduce(jnp.logical_and, finite))

    peak, w_peak = sup_over_frequency(
        f,
        omega,
        rounds=MARGIN_ROUNDS,
        points=MARGIN_POINTS,
        vectorized=True,
        like=(Gh.A, Gh.B, Gh.C, Kh.A, Kh.B, Kh.C),
    )
    # the two ends as candidates of their own: no search below the grid, where G(jω), K(jω)
    # evaluated apart lose digits (a double integrator: relative error ~ ε/ω²)
    at_zero = f_zero > peak
    peak, w_peak = jnp.where(at_zero, f_zero, peak), jnp.where(at_zero, 0.0, w_peak)
    at_inf = f_inf > peak
    peak, w_peak = jnp.where(at_inf, f_inf, peak), jnp.where(at_inf, jnp.inf, w_peak)
    good = stable & jnp.isfinite(peak) & (peak > 0)
    b = jnp.where(good, 1.0 / jnp.where(good, peak, 1.0), 0.0)
    return b, jnp.where(good, w_peak, 0.0)


@_margin_b.defjvp
def _margin_b_jvp(primals, tangents):
    """Envelope-theorem tangent of :func:`margin_b` (see its docstring); ``ω_peak``'s is 0."""
    G, K, omega = primals
    dG, dK, _ = tangents
    b, w = _margin_b(G, K, omega)
    # every mask below is a function of primal values only, so the tangent stays linear (and
    # transposes: reverse mode); b > 0 means a stable loop, so sI − A is invertible at s = jω
    ok = b > 0
    fin = jnp.isfinite(w)
    s = 1j * jnp.where(fin, w, 0.0)

    def four_at_peak(G, K):
        # T(s) = C (sI − A)⁻¹ B + D of the closed four-block at s = jω_peak (ω = 0: the DC
        # gain; ω = ∞: the feedthrough), a complex solve of the closed loop's order
        four = _four_block(G, K)
        n = four.A.shape[0]
        eye = jnp.eye(n, dtype=jnp.complex128)
        M = jnp.where(ok, s * eye - four.A.astype(jnp.complex128), eye)
        T = four.C @ jnp.linalg.solve(M, four.B.astype(jnp.complex128)) + four.D
        return jnp.where(fin, T, four.D.astype(jnp.complex128))

    T, dT = jax.jvp(four_at_peak, (G, K), (dG, dK))
    U, _, Vh = jnp.linalg.svd(jnp.where(ok & jnp.all(jnp.isfinite(T)), T, 0.0))
    u, v = jnp.where(ok, U[:, 0], 0.0), jnp.where(ok, jnp.conj(Vh[0, :]), 0.0)
    dsig = jnp.real(jnp.conj(u) @ dT @ v)
    return (b, w), (-(b * b) * dsig, jnp.zeros_like(w))


# --- the synthesis kernel -------------------------------------------------------------------


@eager_jit(static_argnames=("factor", "care_tol", "margin"))
def lsdp(
    Gs: SS,
    factor: float = 1.1,
    omega: Array | None = None,
    *,
    care_tol: float = 1e-9,
    margin: bool = True,
    XZ: tuple[Array, Array] | None = None,
) -> LSDPResult:
    """McFarlane–Glover loop-shaping synthesis for ONE shaped plant (general D).

    Parameters
    ----------
    Gs : SS  # [n, p, m], the shaped plant W2·P·W1
    factor : float
        Static. ``γ = factor · γ_min`` (≥ 1). For ``factor > 1`` the central controller of
        S&P eq. 9.80 (D ≠ 0 form in the module docstring), n states. ``factor == 1`` gives the
        optimal controller by the descriptor ("regularized") form of Glover & McFarlane
        (Safonov, Limebeer & Chiang 1989; the form SLICOT SB10ID uses): multiplying the state
        equation by ``L'`` gives ``L' ẋ = (L'(A + BF) + γ² Z C'(C + DF)) x + γ² Z C' y``, which
        needs no inverse of the singular ``L'``; the SVD of ``L'`` separates the one algebraic
        state, which is eliminated, leaving an (n - 1)-state proper controller with
        ``b = 1/γ_min``. A multiple top eigenvalue of XZ gives ``Reason.OPTIMAL_DEGENERATE``.
    omega : Array, optional  # [n_ω] grid for the margin, default :data:`DEFAULT_OMEGA`
        A traced argument (its length is static); with vmap pass it through a closure.
    care_tol : float
        Static. The relative residual each Riccati solution must reach
        (:func:`jaxmode.lti._riccati.care`).
    margin : bool
        Static. False: the margin b(Gs, K∞), and with it the closed loop's stability, is not
        computed (``margin`` and ``omega_peak`` are 0 and ``ok`` does not include
        stability); :func:`with_margin` completes the result from :func:`margin_b` of
        ``Gs`` and ``Kinf``. The optimizer's stages compile the two apart (the margin was
        6 of the synthesis's 10 s of compile).
    XZ : (X, Z), optional
        Riccati solutions from elsewhere (:func:`ncfsyn`'s fallback to scipy's Schur solver),
        taken as converged; the controller and γ_min are built from them as from jaxmode's.

    Returns
    -------
    LSDPResult

    Examples
    --------
    >>> import control, jaxmode as jm
    >>> G = jm.as_ss(control.tf([200.0], [10.0, 1.0]) * control.tf([1.0], [0.05, 1.0]) ** 2)
    >>> W1 = jm.as_ss(control.tf([1.0, 2.0], [1.0, 0.0]))
    >>> res = jm.lsdp(jm.series(W1, G))  # S&P Example 9.3
    >>> round(float(res.gamma_min), 2), bool(res.ok)
    (2.34, True)
    """
    factor = _check_factor(factor)
    A, B, C, D = (jnp.asarray(M, jnp.float64) for M in Gs)
    n, p, m = A.shape[-1], C.shape[-2], B.shape[-1]
    eye_n = jnp.eye(n, dtype=A.dtype)
    Rm = jnp.eye(p, dtype=A.dtype) + D @ D.T  # R = I + DD'
    Sm = jnp.eye(m, dtype=A.dtype) + D.T @ D  # S = I + D'D

    # control CARE in scipy's form: A'X + XA - (XB + C'D) S⁻¹ (B'X + D'C) + C'C = 0, which
    # expands to the X equation of the module docstring (I - D S⁻¹ D' = R⁻¹); filter dually.
    # Both are solved by ONE vmapped call (half the compiled code, twice the batch width): the
    # input dimension is padded to q = max(m, p) with zero columns of B (C') and identity
    # blocks of R, which leaves the equations unchanged (they add nothing to B R⁻¹ B').
    q = max(m, p)

    def pad(Bq, Rq, Sq):
        k = Bq.shape[1]
        Rp = jnp.eye(q, dtype=A.dtype).at[:k, :k].set(Rq)
        return (
            jnp.pad(Bq, ((0, 0), (0, q - k))),
            Rp,
            jnp.pad(Sq, ((0, 0), (0, q - k))),
        )

    Bx, Rx, Sx = pad(B, Sm, C.T @ D)
    Bz, Rz, Sz = pad(C.T, Rm, B @ D.T)
    if XZ is None:
        XZs, infos = jax.vmap(lambda *a: care(*a, tol=care_tol))(
            jnp.stack([A, A.T]),
            jnp.stack([Bx, Bz]),
            jnp.stack([C.T @ C, B @ B.T]),
            jnp.stack([Rx, Rz]),
            jnp.stack([Sx, Sz]),
        )
        X, Z = XZs[0], XZs[1]
        xi = jax.tree_util.tree_map(lambda v: v[0], infos)
        zi = jax.tree_util.tree_map(lambda v: v[1], infos)
    else:
        X, Z = (jnp.asarray(M, A.dtype) for M in XZ)
        zero = jnp.zeros((), A.dtype)
        status = jnp.asarray(CareStatus.OK, jnp.int32)
        xi = zi = CareInfo(zero, jnp.asarray(True), jnp.asarray(0, jnp.int64), status)
    riccati_ok = xi.converged & zi.converged

    # λ_max(XZ) (DESIGN.md) by normalized squarings of XZ (matrix products only; relative
    # error ≤ 3.5e-7 whatever the eigenvalue gap, see _smallla.lam_max_sym_product)
    lam_max = _smallla.lam_max_sym_product(X, Z)
    gamma_min = jnp.sqrt(1.0 + jnp.maximum(lam_max, 0.0))
    gamma = factor * gamma_min
    g2 = gamma**2

    F = -_smallla.solve(Sm, D.T @ C + B.T @ X)
    Lt = (1.0 - g2) * eye_n + Z @ X  # L' = ((1 - γ²)I + XZ)'
    Ad = Lt @ (A + B @ F) + g2 * Z @ C.T @ (C + D @ F)
    Bd = g2 * Z @ C.T
    Ck = B.T @ X
    Dk = -D.T
    if factor > 1.0:
        AkBk = _smallla.solve(Lt, jnp.concatenate([Ad, Bd], axis=1))
        Ak, Bk = AkBk[:, :n], AkBk[:, n:]
        Kinf = SS(Ak, Bk, Ck, Dk)
        degenerate = jnp.asarray(False)
    else:
        # descriptor form L' ẋ = Ad x + Bd y; L' = U Σ V', x = V ξ, the last ξ is algebraic
        U, sv, Vt = jnp.linalg.svd(Lt)
        V = Vt.T
        At_, Bt_, Ct_ = U.T @ Ad @ V, U.T @ Bd, Ck @ V
        k = n - 1
        a22 = At_[k, k]
        # ξ2 = -(a21 ξ1 + b2 y)/a22, substituted into the n - 1 regular equations
        a22_ok = jnp.abs(a22) > 1e3 * _tiny_rel(At_)
        a22s = jnp.where(a22_ok, a22, 1.0)
        Ar = At_[:k, :k] - jnp.outer(At_[:k, k], At_[k, :k]) / a22s
        Br = Bt_[:k] - jnp.outer(At_[:k, k], Bt_[k]) / a22s
        Cr = Ct_[:, :k] - jnp.outer(Ct_[:, k], At_[k, :k]) / a22s
        Dr = Dk - jnp.outer(Ct_[:, k], Bt_[k]) / a22s
        s1 = sv[:k]
        Kinf = SS(Ar / s1[:, None], Br / s1[:, None], Cr, Dr)
        # a second (numerically) zero singular value: the top eigenvalue is multiple
        degenerate = (sv[k - 1] <= 1e-9 * sv[0]) | ~a22_ok if k > 0 else ~a22_ok

    finite = jnp.isfinite(gamma_min) & jnp.all(jnp.stack([jnp.all(jnp.isfinite(M)) for M in Kinf]))
    if margin:
        b, w_peak = margin_b(Gs, _clean_ss(Kinf, finite), omega)
        stable = b > 0
    else:
        b = w_peak = jnp.zeros((), A.dtype)
        stable = jnp.asarray(True)
    reason = jnp.where(
        ~riccati_ok,
        jnp.where(xi.converged, _care_reason(zi), _care_reason(xi)),
        jnp.where(
            degenerate,
            Reason.OPTIMAL_DEGENERATE,
            jnp.where(
                ~finite,
                Reason.NON_FINITE,
                jnp.where(stable, Reason.OK, Reason.CLOSED_LOOP_UNSTABLE),
            ),
        ),
    ).astype(jnp.int32)
    ok = reason == Reason.OK
    gamma_min = jnp.where(riccati_ok & jnp.isfinite(gamma_min), gamma_min, jnp.inf)
    return LSDPResult(
        gamma_min=gamma_min,
        gamma=factor * gamma_min,
        X=jnp.where(riccati_ok, _zero_nonfinite(X), 0.0),
        Z=jnp.where(riccati_ok, _zero_nonfinite(Z), 0.0),
        Kinf=_clean_ss(Kinf, ok),
        margin=jnp.where(ok, b, 0.0),
        omega_peak=jnp.where(ok, w_peak, 0.0),
        ok=ok,
        reason=reason,
        X_info=xi,
        Z_info=zi,
    )


def _tiny_rel(M: Array) -> Array:
    return jnp.finfo(M.dtype).eps * jnp.maximum(jnp.max(jnp.abs(M)), jnp.finfo(M.dtype).tiny)


def _close_2dof(P: SS, K2: SS) -> SS:
    """Closed loop from ``r`` to ``y`` of plant ``P`` with ``u = K2 [y; r]`` (states [x_P; x_K])."""
    p = P.noutputs
    Bky, Bkr = K2.B[:, :p], K2.B[:, p:]
    Dky, Dkr = K2.D[:, :p], K2.D[:, p:]
    m = P.ninputs
    # u = Ck xk + Dky (C x + D u) + Dkr r  ->  (I - Dky D) u = Dky C x + Ck xk + Dkr r
    E = jnp.eye(m, dtype=P.A.dtype) - Dky @ P.D
    sol = _smallla.solve(E, jnp.concatenate([Dky @ P.C, K2.C, Dkr], axis=1))
    n = P.nstates
    Ux, Uk, Ur = sol[:, :n], sol[:, n : n + K2.nstates], sol[:, n + K2.nstates :]
    Cy = jnp.concatenate([P.C + P.D @ Ux, P.D @ Uk], axis=1)  # y = Cy [x; xk] + Dy r
    Dy = P.D @ Ur
    A = jnp.block([[P.A + P.B @ Ux, P.B @ Uk], [Bky @ (P.C + P.D @ Ux), K2.A + Bky @ P.D @ Uk]])
    B = jnp.concatenate([P.B @ Ur, Bkr + Bky @ Dy], axis=0)
    return SS(A, B, Cy, Dy)


@eager_jit(static_argnames=("weights", "factor", "track", "margin"))
def synthesize(
    P: SS,
    weights: Any,
    theta: Array,
    factor: float = 1.1,
    track: tuple[int, ...] = (2,),
    omega: Array | None = None,
    margin: bool = True,
) -> Synthesis:
    """Loop-shaping synthesis for ONE parameter vector θ: the kernel the MODE loop vmaps.

    Shapes the plant, ``Gs = W2·P·W1`` with ``(W1, W2) = weights(theta)``, runs
    :func:`lsdp`, and builds the controllers the rest of the pipeline consumes:

    * ``Ks = -W1·K∞·W2``: the final controller for NEGATIVE feedback ``u = -Ks y`` (the paper's
      eq. 32 "shaped controller"; the minus sign turns the positive-feedback K∞ around).
    * ``K2dof``: the two-degrees-of-freedom implementation, ONE state-space system with inputs
      ``[y; r]`` and output ``u`` (all signs inside, ``u = K2dof [y; r]``)::

          u = W1 ( K∞ W2 y  -  K∞(0) W2(0) E S r ),     Kff = K∞(0) W2(0) E S

      ``E`` [p, len(track)] places the references on the tracked outputs ``y[track]``;
      ``S = T0⁻¹``, where ``T0`` is the nominal closed-loop DC gain from ``r̃`` to ``y[track]``
      of the loop ``u = W1 (K∞ W2 y - K∞(0) W2(0) E r̃)``; with ``r̃ = S r`` the nominal DC
      gain from ``r`` to ``y[track]`` is exactly ``I``.

    Why this feedforward. Paper eq. 33, ``K_ff = lim_{s→0} K_s W_2``, is garbled: it mixes the
    final and the shaped controller and, with ``Ks = W2 K∞ W1``, cannot even be formed for
    non-square weights. What it is for is stated beside it: tracking. With the reference fed
    through the whole loop the UUV's θ does not track (DC gains 0.22 … 1.00 for K1–K5, because
    W1's only integrator sits on a thruster channel, not on the θ error; DESIGN.md). The
    Hyde (1991) scheme described by S&P (§9.4, implementation of loop-shaping controllers)
    injects the reference through the constant ``K∞(0) W2(0)`` instead of the dynamic
    ``K∞ W2``, so it does not excite the controller's fast modes directly; the static scaling
    ``S`` then makes the nominal steady-state tracking error exactly zero. It stays
    meaningful: for a perturbed plant or under a disturbance the steady-state error is no
    longer zero, so e_ss still ranks candidates. The feedback part, hence stability and
    robustness, is untouched by ``Kff`` and ``S``.

    Parameters
    ----------
    P : SS  # [n_P, p, m], the nominal plant
    weights : WeightStructure
        Static (hashable) object, ``weights(theta) -> (W1, W2)``.
    theta : Array  # [n_params]
    factor : float
        Static; see :func:`lsdp`.
    track : tuple of int
        Static; indices of the tracked outputs (UUV: ``(2,)``, θ among y = (u, q, θ)).
    omega : Array, optional
        Margin grid; see :func:`lsdp`.
    margin : bool
        Static; see :func:`lsdp`. False leaves the margin (and the closed loop's stability)
        to :func:`margin_b` of ``Gs`` and ``Kinf`` and :func:`with_margin`.

    Returns
    -------
    Synthesis
        ``ok`` False with ``reason`` for an infeasible candidate; no NaN anywhere.

    Examples
    --------
    >>> import jax, jaxmode as jm
    >>> from jaxmode import uuv
    >>> P, ws = jm.as_ss(uuv.nominal_plant()), jm.PaperWeights()
    >>> out = jax.vmap(jm.synthesize, in_axes=(None, None, 0))(P, ws, uuv.paper_candidates())
    >>> [round(float(g), 4) for g in out.gamma_min]
    [2.2674, 2.8948, 2.3021, 1.9136, 2.3915]
    """
    factor = _check_factor(factor)
    track = tuple(int(i) for i in track)
    p = P.noutputs
    if not track or len(set(track)) != len(track) or min(track) < 0 or max(track) >= p:
        raise ValueError(f"track must be distinct output indices in [0, {p}), got {track}")
    W1, W2 = weights(theta)
    Gs = series(series(W1, P), W2)
    res = lsdp(Gs, factor, omega, margin=margin)
    Kinf = res.Kinf
    nt = len(track)
    Emat = jnp.zeros((p, nt), Gs.A.dtype).at[jnp.array(track), jnp.arange(nt)].set(1.0)

    Kc = series(W2, Kinf)  # y -> u_s = K∞ W2 y
    Ks_pos = series(Kc, W1)  # y -> u = W1 K∞ W2 y (positive feedback)
    Ks = SS(Ks_pos.A, Ks_pos.B, -Ks_pos.C, -Ks_pos.D)

    def two_dof(Kff):
        Kyr = SS(
            Kc.A,
            jnp.concatenate([Kc.B, jnp.zeros((Kc.nstates, nt), Kc.A.dtype)], axis=1),
            Kc.C,
            jnp.concatenate([Kc.D, -Kff], axis=1),
        )
        return series(Kyr, W1)

    K0W20 = _dcgain(Kinf) @ _dcgain(W2)
    K2_unscaled = two_dof(K0W20 @ Emat)
    T0 = _dcgain(_close_2dof(P, K2_unscaled))[jnp.array(track)]  # [nt, nt]
    # extreme singular values without an SVD: σ_max(T0) and σ_min = 1/σ_max(T0⁻¹)
    T0_inv = _smallla.inv(jnp.where(jnp.all(jnp.isfinite(T0)), T0, jnp.eye(nt, dtype=T0.dtype)))
    s_max, s_inv = sigma_max(T0), sigma_max(T0_inv)
    s_min = jnp.where(jnp.isfinite(s_inv) & (s_inv > 0), 1.0 / s_inv, 0.0)
    dc_ok = (
        jnp.all(jnp.isfinite(K0W20))
        & jnp.isfinite(s_max)
        & jnp.all(jnp.isfinite(T0_inv))
        & (s_min > 1e-8)
        & (s_min > 1e-10 * s_max)
    )
    Sc = jnp.where(dc_ok, T0_inv, jnp.eye(nt, dtype=T0.dtype))
    Kff = K0W20 @ Emat @ Sc
    ok = res.ok & dc_ok
    reason = jnp.where(res.ok & ~dc_ok, Reason.DC_GAIN_SINGULAR, res.reason).astype(jnp.int32)
    Kff = jnp.where(ok, _zero_nonfinite(Kff), 0.0)
    return Synthesis(
        gamma_min=res.gamma_min,
        gamma=res.gamma,
        margin=res.margin,
        ok=ok,
        reason=reason,
        Gs=_clean_ss(Gs, True),
        Kinf=Kinf,
        Ks=_clean_ss(Ks, res.ok),
        K2dof=_clean_ss(two_dof(Kff), ok),
        Kff=Kff,
        S=jnp.where(ok, Sc, 0.0),
        X=res.X,
        Z=res.Z,
        lsdp=res,
    )


def with_margin(syn: Synthesis, b: Array, w_peak: Array) -> Synthesis:
    """A ``synthesize(..., margin=False)`` result completed by its margin, for ONE θ.

    ``(b, w_peak) = margin_b(syn.Gs, syn.Kinf)`` (the same call, on the same controller, as
    ``synthesize`` makes); the result equals ``synthesize(..., margin=True)``: where the
    loop is unstable (b = 0) after an otherwise successful synthesis, ``ok`` is False with
    ``Reason.CLOSED_LOOP_UNSTABLE`` and the controllers are zeros, as there.

    Examples
    --------
    >>> import jax, jaxmode as jm
    >>> from jaxmode import uuv
    >>> from jaxmode.robust._lsdp import with_margin
    >>> P, th = jm.as_ss(uuv.nominal_plant()), uuv.paper_candidates()[0]
    >>> s = jm.synthesize(P, jm.PaperWeights(), th, margin=False)
    >>> full = with_margin(s, *jm.margin_b(s.Gs, s.Kinf))
    >>> round(float(full.margin), 4), round(float(s.margin), 4)
    (0.4031, 0.0)
    """
    res = syn.lsdp
    stable = b > 0
    unstable = res.ok & ~stable  # a successful synthesis whose loop the margin finds unstable
    ok_l, ok = res.ok & stable, syn.ok & stable  # syn.ok implies res.ok
    res = res._replace(
        Kinf=_clean_ss(res.Kinf, ok_l),
        margin=jnp.where(ok_l, b, 0.0),
        omega_peak=jnp.where(ok_l, w_peak, 0.0),
        ok=ok_l,
        reason=jnp.where(unstable, Reason.CLOSED_LOOP_UNSTABLE, res.reason).astype(jnp.int32),
    )
    return syn._replace(
        margin=res.margin,
        ok=ok,
        reason=jnp.where(unstable, Reason.CLOSED_LOOP_UNSTABLE, syn.reason).astype(jnp.int32),
        Kinf=res.Kinf,
        Ks=_clean_ss(syn.Ks, ok_l),
        K2dof=_clean_ss(syn.K2dof, ok),
        Kff=jnp.where(ok, syn.Kff, 0.0),
        S=jnp.where(ok, syn.S, 0.0),
        lsdp=res,
    )


# --- user-facing ----------------------------------------------------------------------------


class NcfsynInfo(NamedTuple):
    """Details of :func:`ncfsyn` (plain numpy / python-control objects).

    Attributes
    ----------
    gamma_min : float  # optimal γ of the shaped plant, sqrt(1 + λ_max(XZ))
    margin : float  # achieved b(Gs, K∞) ∈ [1/γ, 1/γ_min]
    omega_peak : float  # frequency where the margin's peak sits [rad/s]
    Gs : control.StateSpace  # shaped plant W2·G·W1
    Ks : control.StateSpace  # final controller (negative feedback), the same system as K
    Kinf : control.StateSpace  # central controller of Gs, POSITIVE feedback u_s = K∞ y_s
    X, Z : np.ndarray  # control / filter Riccati solutions of Gs
    converged : bool  # both Riccati solves converged
    """

    gamma_min: float
    margin: float
    omega_peak: float
    Gs: control.StateSpace
    Ks: control.StateSpace
    Kinf: control.StateSpace
    X: np.ndarray
    Z: np.ndarray
    converged: bool


_lsdp_jit = jax.jit(lsdp, static_argnames=("factor", "care_tol", "margin"))
#: Riccati residual :func:`ncfsyn` accepts. The batched default 1e-9 is below the rounding
#: floor of some legitimate plants (a double integrator with γ_min = 67: residual ~2e-9 after
#: Newton refinement, γ_min within 2.2e-9 of a 50-digit solution, where scipy's CAREs are off
#: by 7e-9 to 3e-8 depending on the CPU; benchmarks/verify.py, gamma; tests/robust/test_lsdp.py).
_NCFSYN_CARE_TOL = 1e-8

_REASON_TEXT = {
    Reason.NOT_STABILIZABLE: (
        "the shaped plant W2·G·W1 is not stabilizable and detectable (a Riccati Hamiltonian "
        "has imaginary-axis eigenvalues or no stabilizing solution): check G and the weights "
        "for cancelled or disconnected modes, e.g. an integrator with zero gain"
    ),
    Reason.RICCATI_NO_CONVERGENCE: "a Riccati equation did not reach its residual tolerance",
    Reason.NON_FINITE: "non-finite numbers appeared (overflow or a singular matrix)",
    Reason.CLOSED_LOOP_UNSTABLE: "the computed controller does not stabilize the shaped plant",
    Reason.OPTIMAL_DEGENERATE: (
        "factor=1 with a multiple top eigenvalue of XZ is not supported; use factor > 1"
    ),
}


def _as_system(name: str, sys) -> SS:
    try:
        return as_checked_ss(sys)
    except (TypeError, ValueError) as exc:
        raise type(exc)(f"{name}: {exc}") from None


def _ncfsyn_result(Gs, W1s, W2s, Kinf: SS, gamma, **info):
    """``ncfsyn``'s return: ``Ks = −W1·K∞·W2`` for negative feedback, and the info."""
    Kp = series(series(W2s, Kinf), W1s)
    K = SS(Kp.A, Kp.B, -Kp.C, -Kp.D).to_control()
    return K, gamma, NcfsynInfo(Gs=Gs.to_control(), Ks=K, Kinf=Kinf.to_control(), **info)


def _ncfsyn_static(Gs: SS, W1s: SS, W2s: SS, factor: float):
    """:func:`ncfsyn` of a static shaped plant ``Gs = D``: its normalized coprime factors are
    static (``M = (I + DᵀD)^(-1/2)``, ``N = D M``), their Hankel norm is 0, so γ_min = 1, and
    ``K∞ = −Dᵀ`` (positive feedback) reaches the largest margin, b = 1: the four-block
    ``[I; −Dᵀ](I + D Dᵀ)⁻¹[I, D]`` is ``[I; −Dᵀ](I + D Dᵀ)^(-1/2)`` (orthonormal columns) times
    ``(I + D Dᵀ)^(-1/2)[I, D]`` (orthonormal rows), so its norm is exactly 1 at every
    frequency. (Taken from the closed form: ``ncfmargin`` declines a loop whose ``I − D K``
    has a condition number above 1e12, which a gain spread like diag(1e7, 1) reaches.)"""
    Kinf = static_gain(jnp.asarray(-np.asarray(Gs.D, float).T))
    return _ncfsyn_result(
        Gs, W1s, W2s, Kinf, float(factor), gamma_min=1.0, margin=1.0, omega_peak=0.0,
        X=np.zeros((0, 0)), Z=np.zeros((0, 0)), converged=True,
    )  # fmt: skip


def _care_data(Gs: SS) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
    """``(a, b, q, r, s)`` of :func:`lsdp`'s two Riccati equations (X's, then Z's), in
    scipy's ``solve_continuous_are`` convention."""
    A, B, C, D = (np.asarray(M, float) for M in Gs)
    S, R = np.eye(B.shape[1]) + D.T @ D, np.eye(C.shape[0]) + D @ D.T
    return (A, B, C.T @ C, S, C.T @ D), (A.T, C.T, B @ B.T, R, B @ D.T)


def _care_parts(a, b, q, r, s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Ã, G, Q̃)`` of ``ÃᵀX + XÃ − XGX + Q̃ = 0``: the cross term eliminated, as
    :func:`jaxmode.lti._riccati.care` does."""
    RiSt = np.linalg.solve(r, s.T)
    return a - b @ RiSt, b @ np.linalg.solve(r, b.T), q - s @ RiSt


def _care_residual(parts, X) -> tuple[np.ndarray, float]:
    """The residual of ``parts`` (:func:`_care_parts`) at ``X`` and the scale of its relative
    size, as :func:`jaxmode.lti._riccati.care` measures them."""
    At, G, Qt = parts
    AX, XGX = At.T @ X, X @ G @ X
    scale = 2.0 * np.linalg.norm(AX) + np.linalg.norm(XGX) + np.linalg.norm(Qt)
    return AX + AX.T - XGX + Qt, scale


def _scipy_care(eq, parts) -> np.ndarray | None:
    """One of :func:`lsdp`'s Riccati equations, ``eq = (a, b, q, r, s)`` with ``parts`` its
    :func:`_care_parts`, by scipy (host; Arnold & Laub's Schur method), or None when it raises
    or misses :data:`_NCFSYN_CARE_TOL` by the relative residual of
    :func:`jaxmode.lti._riccati.care`."""
    a, b, q, r, s = eq
    try:
        X = scipy.linalg.solve_continuous_are(a, b, q, r, s=s)
    except (np.linalg.LinAlgError, ValueError):
        return None
    res, scale = _care_residual(parts, X)
    At, G, _ = parts
    stable = np.all(np.linalg.eigvals(At - G @ X).real < 0)
    if not (np.all(np.isfinite(X)) and stable and np.linalg.norm(res) <= _NCFSYN_CARE_TOL * scale):
        return None
    return 0.5 * (X + X.T)


def _scipy_care_pair(Gs: SS) -> tuple[np.ndarray, np.ndarray] | None:
    """X and Z of :func:`lsdp` by scipy (:func:`_scipy_care`), or None when either fails."""
    X, Z = (_scipy_care(eq, _care_parts(*eq)) for eq in _care_data(Gs))
    return None if X is None or Z is None else (X, Z)


def _newton_step(parts, X) -> float:
    """Relative size ``‖ΔX‖/‖X‖`` of one Newton–Kleinman step from ``X`` (Kleinman, IEEE TAC
    13(1), 1968) on ``parts`` (:func:`_care_parts`): ``(Ã − GX)ᵀΔX + ΔX(Ã − GX) = −Res(X)``.
    Newton converges quadratically, so near the solution the step estimates ``X``'s forward
    error, which the residual does not: for an ill-conditioned equation two solutions with
    the same relative residual (2e-9, at the rounding floor of storing X) can be 4e-5 apart
    (``inf`` where the solve fails)."""
    At, G, _ = parts
    res, _ = _care_residual(parts, X)
    try:
        dX = scipy.linalg.solve_continuous_lyapunov((At - G @ X).T, -res)
    except (np.linalg.LinAlgError, ValueError):
        return np.inf
    size = np.linalg.norm(dX) / max(np.linalg.norm(X), np.finfo(float).tiny)
    return float(size) if np.isfinite(size) else np.inf


#: Relative difference between jaxmode's and scipy's solution of one Riccati equation above
#: which :func:`ncfsyn` keeps the one with the smaller Newton step (:func:`_newton_step`).
#: Well-conditioned plants agree far below it and keep jaxmode's solution, bit for bit.
_CARE_AGREE = 1e-8


def _more_accurate_pair(Gs: SS, X: np.ndarray, Z: np.ndarray):
    """``(X, Z)`` with each replaced by scipy's solution where the two disagree by more than
    :data:`_CARE_AGREE` and scipy's has the smaller Newton step; None where nothing changes.

    The matrix sign iteration and the Schur method reach the same residual on an
    ill-conditioned equation but not the same accuracy, and which is nearer depends on
    rounding: a triple integrator in a random basis (γ_min 1583.1335685 by a 50-digit
    solution of the same rounded data) gave 1583.16579 with XLA's elemental emitters and
    1583.13356 without (scipy: 1583.13355). Newton's step picks the nearer one."""
    out, changed = [], False
    for eq, mine in zip(_care_data(Gs), (X, Z), strict=True):
        scale = max(np.linalg.norm(mine), np.finfo(float).tiny)
        parts = _care_parts(*eq)
        theirs = _scipy_care(eq, parts)
        if theirs is not None and np.linalg.norm(theirs - mine) > _CARE_AGREE * scale:
            if _newton_step(parts, theirs) < _newton_step(parts, mine):
                mine, changed = theirs, True
        out.append(mine)
    return tuple(out) if changed else None


def ncfsyn(
    G, W1=None, W2=None, factor: float = 1.1, *, omega: Array | None = None
) -> tuple[control.StateSpace, float, NcfsynInfo]:
    """Glover–McFarlane H∞ loop-shaping controller (MATLAB ``ncfsyn``-style).

    Shapes ``Gs = W2·G·W1``, solves the loop-shaping problem for ``Gs`` at
    ``γ = factor·γ_min`` (:func:`lsdp`) and returns the final controller
    ``K = -W1·K∞·W2`` for NEGATIVE feedback, ``u = -K y`` (python-control's
    ``feedback(G, K)`` convention). Note: MATLAB's ``ncfsyn`` returns ``K = W1·Ks·W2`` for
    POSITIVE feedback; jaxmode's K is its negative. Square and non-square plants are accepted.

    Parameters
    ----------
    G : control.StateSpace, control.TransferFunction, SS or array  # p outputs, m inputs
    W1 : same types, optional  # pre-compensator, m outputs (identity if omitted)
    W2 : same types, optional  # post-compensator, p inputs (identity if omitted)
    factor : float
        ``γ/γ_min ≥ 1``; 1 gives the optimal (reduced-order) controller.
    omega : array, optional
        A frequency grid for the margin ``b(Gs, K∞)`` (:func:`margin_b`: the grid, a zoom
        around its peak and the two ends of the axis). By default the margin is exact:
        :func:`jaxmode.ncfmargin` of the closed loop (slycot's AB13DD), which also decides
        its stability (the grid's margin where ``ncfmargin`` declines as ill-posed a loop the
        grid found stable). The grid evaluates ``Gs(jω)`` and ``K∞(jω)`` apart and loses digits
        beside an undamped open-loop mode (1/(s² + 1) at ω ≈ 1: 5e-4 relative off for a
        2 × 2 plant with a mode at 10 rad/s).

    Returns
    -------
    K : control.StateSpace  # negative feedback u = -K y
    gamma : float  # factor · γ_min
    info : NcfsynInfo  # gamma_min, margin, Gs, Ks, Kinf, X, Z, converged

    Raises
    ------
    TypeError
        If G, W1 or W2 is not an LTI system or array.
    ValueError
        If shapes do not connect, factor < 1, or the shaped plant is not stabilizable and
        detectable.
    RuntimeError
        If the synthesis fails numerically (the message gives the reason).

    Examples
    --------
    >>> import control, jaxmode as jm
    >>> G = control.tf([200.0], [10.0, 1.0]) * control.tf([1.0], [0.05, 1.0]) ** 2
    >>> K, gamma, info = jm.ncfsyn(G, control.tf([1.0, 2.0], [1.0, 0.0]))  # S&P Ex. 9.3
    >>> round(info.gamma_min, 2)
    2.34
    >>> bool(max(control.poles(control.feedback(G, K)).real) < 0)
    True
    """
    factor = _check_factor(factor)
    Gss = _as_system("G", G)
    p, m = Gss.noutputs, Gss.ninputs
    if p == 0 or m == 0:
        raise ValueError(f"G must have at least one input and output, got {p}x{m}")
    W1s = static_gain(jnp.eye(m)) if W1 is None else _as_system("W1", W1)
    W2s = static_gain(jnp.eye(p)) if W2 is None else _as_system("W2", W2)
    if W1s.noutputs != m:
        raise ValueError(f"W1 must have {m} outputs (the inputs of G), got {W1s.noutputs}")
    if W2s.ninputs != p:
        raise ValueError(f"W2 must have {p} inputs (the outputs of G), got {W2s.ninputs}")
    if omega is not None:
        omega = np.asarray(omega, dtype=float)
        if (
            omega.ndim != 1
            or omega.size < 3
            or not np.all(np.isfinite(omega))
            or np.any(omega < 0)
            or np.any(np.diff(omega) <= 0)
        ):
            raise ValueError(
                "omega must be a 1-D increasing grid of >= 3 finite non-negative values"
            )
    Gs = series(series(W1s, Gss), W2s)
    if Gs.nstates == 0:
        return _ncfsyn_static(Gs, W1s, W2s, factor)
    exact = omega is None

    def synthesis(margin: bool, XZ=None):
        res = jax.device_get(
            _lsdp_jit(Gs, factor, omega, care_tol=_NCFSYN_CARE_TOL, margin=margin, XZ=XZ)
        )
        Kinf = SS(*(jnp.asarray(M) for M in res.Kinf))
        return res, Reason(int(res.reason)), Kinf, float(res.margin), float(res.omega_peak)

    XZ = None  # jaxmode's own solutions; scipy's where they are taken below
    res, reason, Kinf, b, w_peak = synthesis(margin=not exact)
    if reason == Reason.RICCATI_NO_CONVERGENCE:
        # the matrix sign iteration resolves a Hamiltonian eigenvalue near 0 poorly: integrators
        # in a random basis (γ_min 600–2 800) failed its residual test (a review, 2026-12-24).
        # scipy's Schur solutions (Arnold & Laub 1984) are taken when they pass the same test:
        # 1 of the review's 5 such plants; for the other 4, and for a pole at −2.4e-6 beside
        # one at −192 rad/s, scipy's miss it too and ncfsyn still raises
        XZ = _scipy_care_pair(Gs)
        if XZ is not None:
            res, reason, Kinf, b, w_peak = synthesis(margin=not exact, XZ=XZ)
    elif reason == Reason.OK:
        # both solutions pass the residual test; where they differ, the more accurate one
        XZ = _more_accurate_pair(Gs, np.asarray(res.X), np.asarray(res.Z))
        if XZ is not None:
            res, reason, Kinf, b, w_peak = synthesis(margin=not exact, XZ=XZ)
    if exact and reason == Reason.OK:
        # one system: the margin from the closed four-block itself (AB13DD), which also
        # decides its stability (a grid point on an undamped mode of Gs made the loop of
        # 1/(s² + 1) "unstable"). Where ncfmargin declines the loop (unstable, or I − D_G D_K
        # with a condition number above 1e12, which a feedthrough spread like diag(1e7, 1)
        # reaches in a well-posed loop), the grid's verdict and margin stand
        from ._margin import ncfmargin

        b, w_peak = ncfmargin(Gs, Kinf, sign=+1)
        if not b > 0:
            res, reason, Kinf, b, w_peak = synthesis(margin=True, XZ=XZ)
    if reason != Reason.OK:
        exc = ValueError if reason == Reason.NOT_STABILIZABLE else RuntimeError
        raise exc(f"ncfsyn failed ({reason.name}): {_REASON_TEXT[reason]}")
    return _ncfsyn_result(
        Gs, W1s, W2s, Kinf, float(res.gamma), gamma_min=float(res.gamma_min), margin=b,
        omega_peak=w_peak, X=np.asarray(res.X), Z=np.asarray(res.Z),
        converged=bool(res.X_info.converged & res.Z_info.converged),
    )  # fmt: skip
