"""Continuous-time algebraic Riccati equations by the matrix sign function, jittable and batched.

Solves, for ONE system (vmap for batches),

    A'X + XA - (XB + S) R^{-1} (B'X + S') + Q = 0,                                   (CARE)

the convention of ``scipy.linalg.solve_continuous_are`` (with ``e = I``), for the stabilizing
solution ``X`` (``A - B R^{-1}(B'X + S')`` Hurwitz). No eigen- or Schur decomposition is used,
only LU inverses, determinants, a Householder least-squares solve and matrix products, all
written as elementwise arithmetic (:mod:`jaxmode.lti._smallla`: no LAPACK custom calls), so the
kernel runs unchanged on CPU and GPU backends (no host callbacks).

Method (Byers 1987; Gardiner & Laub 1986; Higham, *Functions of Matrices*, 2008, ch. 5):

1. Eliminate the cross term: ``Ã = A - B R^{-1} S'``, ``Q̃ = Q - S R^{-1} S'``,
   ``G = B R^{-1} B'``; the CARE becomes ``Ã'X + XÃ - XGX + Q̃ = 0`` with Hamiltonian
   ``H = [[Ã, -G], [-Q̃, -Ã']]``, whose stable invariant subspace is ``range [I; X]``.
2. Scale: a symplectic diagonal similarity ``diag(D, D^{-1})`` (Osborne balancing of ``|H|``
   with the exponents of state ``i`` and co-state ``i`` tied together, powers of two, so no
   rounding error) and ``X = α X̂`` with ``α`` balancing ``‖G‖`` against ``‖Q̃‖``. The UUV's
   input matrix is ~1e-6 while the weights reach ~1e2; without scaling the Hamiltonian spans
   ~10 decades.
3. Newton iteration for ``W = sign(H)`` with determinant scaling
   ``H ← (μH + (μH)^{-1})/2``, ``μ = |det H|^{-1/2n}`` (switched off near convergence so the
   final steps are quadratic), in a ``lax.while_loop`` with a fixed maximum iteration count.
4. ``(W + I)[I; X] = 0`` gives the overdetermined ``[W12; W22 + I] X = -[W11 + I; W21]``,
   solved by least squares (QR); its conditioning tells whether the stable subspace is a graph
   (i.e. whether a stabilizing solution exists).
5. Newton/Kleinman refinement (Kleinman 1968): with ``Ac = Ã - GX`` solve the Lyapunov
   equation ``Ac'Δ + ΔAc + R(X) = 0`` (R the CARE residual) and set ``X ← X + Δ``; a step is
   kept only if it lowers the residual. The Lyapunov equation is solved by the sign function
   of ``[[Ac, 0], [R, -Ac']]`` in block form (Roberts 1980), which also certifies that ``Ac``
   is Hurwitz.

Failures are data: ``CareInfo.status`` says why a solution is not usable, ``X`` is never NaN
(zeros where the solve failed).
"""

from __future__ import annotations

import functools
from enum import IntEnum
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import _smallla
from ._carry import batched_like
from ._eager import eager_jit

Array = jax.Array

_EPS = float(jnp.finfo(jnp.float64).eps)


class CareStatus(IntEnum):
    """Why a CARE solution is (not) usable; ``CareInfo.status`` holds one of these."""

    OK = 0
    #: The sign iteration did not converge: the Hamiltonian has eigenvalues on (or numerically
    #: at) the imaginary axis, i.e. an uncontrollable/unobservable mode on the jω-axis.
    IMAGINARY_AXIS = 1
    #: The stable invariant subspace is not a graph: no stabilizing solution (e.g. an
    #: unstable mode that the input cannot reach).
    NO_STABILIZING_SOLUTION = 2
    #: A solution was found but its relative residual is above the tolerance.
    INACCURATE = 3
    #: Non-finite numbers appeared (singular Hamiltonian, overflow, non-finite input).
    NON_FINITE = 4


def _usable(status: Array) -> Array:
    """Whether a solve with this :class:`CareStatus` returns its X (OK, or INACCURATE: a
    solution above the residual tolerance); X is zeros otherwise, and so is its tangent."""
    return (status == CareStatus.OK) | (status == CareStatus.INACCURATE)


class CareInfo(NamedTuple):
    """Diagnostics of one CARE solve (all scalars; leading batch axes under vmap).

    Attributes
    ----------
    residual : Array  # float, ‖Ã'X + XÃ - XGX + Q̃‖_F / (‖Ã'X‖_F + ‖XÃ‖_F + ‖XGX‖_F + ‖Q̃‖_F)
    converged : Array  # bool, status == OK (residual ≤ tol, stabilizing, finite)
    iterations : Array  # int, Newton sign iterations on the Hamiltonian
    status : Array  # int, a :class:`CareStatus`
    """

    residual: Array
    converged: Array
    iterations: Array
    status: Array


# --- building blocks ---------------------------------------------------------------------------


def _norm1(M: Array) -> Array:
    return jnp.max(jnp.sum(jnp.abs(M), axis=-2), axis=-1)


def _inv_and_det_scale(M: Array, n: int) -> tuple[Array, Array]:
    """``(M⁻¹, |det M|^{-1/n})`` from ONE LU factorization, the log-determinant avoiding
    overflow for badly scaled M (:mod:`jaxmode.lti._smallla`: no LAPACK call, see there)."""
    Mi, logabsdet = _smallla.inv_logabsdet(M)
    return Mi, jnp.exp(-logabsdet / n)


@eager_jit(static_argnames=("max_iter", "tol"))
def matrix_sign(M: Array, max_iter: int = 100, tol: float = 1e-13) -> tuple[Array, Array, Array]:
    """Matrix sign function by the scaled Newton iteration (Higham 2008, alg. 5.14).

    ``M ← (μM + (μM)^{-1})/2`` with determinant scaling ``μ = |det M|^{-1/n}`` while the
    relative change exceeds 1e-2, unscaled afterwards (quadratic convergence). Stops when the
    relative 1-norm change falls below ``tol`` or stagnates in round-off.

    Returns
    -------
    (S, converged, iterations) : (Array [n, n], bool, int)
        ``converged`` is False if ``M`` has (numerically) imaginary-axis eigenvalues, which
        makes the iteration wander, or if non-finite numbers appeared.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> S, ok, _ = matrix_sign(jnp.array([[-2.0, 1.0], [0.0, 3.0]]))
    >>> bool(ok), bool(jnp.allclose(S, jnp.array([[-1.0, 0.4], [0.0, 1.0]])))
    (True, True)
    """
    n = M.shape[-1]

    def cond(c):
        _, k, done, _, _ = c
        return (k < max_iter) & ~done

    def body(c):
        S, k, _, prev, scaling = c
        Si, mu_det = _inv_and_det_scale(S, n)
        mu = jnp.where(scaling, mu_det, 1.0)
        S_new = 0.5 * (mu * S + Si / mu)
        change = _norm1(S_new - S) / _norm1(S_new)
        finite = jnp.all(jnp.isfinite(S_new))
        # round-off floor: once the change no longer shrinks (and is already small), stop
        stagnant = (~scaling) & (change < 1e-6) & (change >= 0.5 * prev)
        done = (change <= tol) | stagnant | ~finite
        return S_new, k + 1, done, change, scaling & (change > 1e-2)

    # the scalar carries batched from the start like M, so vmap traces the body once (_carry)
    init = (M, *(batched_like(v, M) for v in (0, False, jnp.inf, True)))
    S, k, done, change, _ = jax.lax.while_loop(cond, body, init)
    ok = done & jnp.all(jnp.isfinite(S)) & (change < 1e-6)
    return S, ok, k


@eager_jit(static_argnames=("max_iter",))
def lyap_sign(F: Array, Q: Array, max_iter: int = 100) -> tuple[Array, Array]:
    """Solve ``F'X + XF + Q = 0`` for Hurwitz ``F`` by the block sign iteration (Roberts 1980).

    The sign of ``[[F, 0], [Q, -F']]`` is ``[[-I, 0], [2X, I]]`` when ``F`` is Hurwitz; the
    iteration runs on the blocks (``F ← (μF + (μF)^{-1})/2``,
    ``E ← (μE + F^{-T} E F^{-1}/μ)/2``), so it costs n×n inverses only.

    Returns
    -------
    (X, hurwitz) : (Array [n, n], bool)
        ``hurwitz`` is True when the F-block converged to ``-I`` (all eigenvalues of ``F`` in
        the open left half plane); X is meaningful only then.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> X, ok = lyap_sign(jnp.array([[-1.0]]), jnp.array([[2.0]]))
    >>> float(X[0, 0]), bool(ok)
    (1.0, True)
    """
    n = F.shape[-1]
    eye = jnp.eye(n, dtype=F.dtype)

    def cond(c):
        _, _, k, done, _, _ = c
        return (k < max_iter) & ~done

    def body(c):
        Fk, Ek, k, _, prev, scaling = c
        Fi, mu_det = _inv_and_det_scale(Fk, n)
        mu = jnp.where(scaling, mu_det, 1.0)
        F_new = 0.5 * (mu * Fk + Fi / mu)
        E_new = 0.5 * (mu * Ek + (Fi.T @ Ek @ Fi) / mu)
        change = _norm1(F_new - Fk) / _norm1(F_new)
        # the stop depends on the F-block only (E's finiteness is checked after the loop): then
        # a batch of right-hand sides sharing one F (the tangents of care's implicit JVP under
        # jacfwd) keeps F unbatched instead of iterating it once per right-hand side
        finite = jnp.all(jnp.isfinite(F_new))
        stagnant = (~scaling) & (change < 1e-6) & (change >= 0.5 * prev)
        done = (change <= 1e-13) | stagnant | ~finite
        return F_new, E_new, k + 1, done, change, scaling & (change > 1e-2)

    # the scalar carries batched from the start like F (not like Q: see the stop above), so
    # vmap traces the body once (_carry)
    init = (F, Q, *(batched_like(v, F) for v in (0, False, jnp.inf, True)))
    Fs, Es, _, _, _, _ = jax.lax.while_loop(cond, body, init)
    finite = jnp.all(jnp.isfinite(Fs)) & jnp.all(jnp.isfinite(Es))
    hurwitz = finite & (_norm1(Fs + eye) < 1e-6)
    X = 0.5 * Es
    return 0.5 * (X + X.T), hurwitz


@eager_jit(static_argnames=("max_iter", "rel_margin", "balance"))
def is_hurwitz(
    A: Array, max_iter: int = 100, rel_margin: float = 0.0, balance: bool = False
) -> Array:
    """True when every eigenvalue of ``A`` has a real part below ``−rel_margin (1 + ‖A‖₁)``,
    by ``sign(A + rel_margin (1 + ‖A‖₁) I) = -I`` (``rel_margin = 0``: plain Hurwitz).

    Eigenvalue-free (runs on any backend). Eigenvalues within round-off of the imaginary axis
    make the sign iteration fail to converge and count as NOT Hurwitz (conservative); a
    positive ``rel_margin`` also rejects a pole that rounding put just left of the axis.
    ``balance``: first ``A ← D⁻¹ A D`` by :func:`_osborne_exponents` (exact, same
    eigenvalues), so the shift is relative to the balanced norm, which is the scale of the
    eigenvalues' rounding: on a badly scaled realization the unbalanced shift can pass a
    stable pole (a 3-state plant with states scaled by ``diag(1e-6, 1, 1e6)``: closed-loop
    ``‖A‖₁ = 4.8e12``, shift 4.8, slowest pole −1.84; ``tests/robust/test_lsdp.py``). Cost:
    1.11 → 1.37 ms for 16 matrices of order 16 (one core, 2026-12-24).

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> bool(is_hurwitz(jnp.array([[-1.0, 5.0], [0.0, -2.0]])))
    True
    """
    n = A.shape[-1]
    if n == 0:
        return jnp.asarray(True)
    if balance:
        d = jnp.exp2(_osborne_exponents(jnp.abs(A)))
        A = A * d[None, :] / d[:, None]
    if rel_margin:
        A = A + rel_margin * (1.0 + _norm1(A)) * jnp.eye(n, dtype=A.dtype)
    S, ok, _ = matrix_sign(A, max_iter)
    return ok & (_norm1(S + jnp.eye(n, dtype=A.dtype)) < 1e-6)


def _osborne_exponents(M: Array, sweeps: int = 6) -> Array:
    """Exponents ``e`` (integers, as floats) of ``D = diag(2^e)`` that equalize the off-diagonal
    row and column 1-norms of ``D⁻¹ M D`` for ``M ≥ 0`` elementwise (Osborne's iteration,
    Parlett & Reinsch 1969; LAPACK's ``gebal`` without the permutations). Powers of two, so
    the similarity is exact."""
    N = M.shape[-1]

    def step(t, carry):
        M, logd = carry
        i = t % N
        at_i = jnp.arange(N) == i
        off = 1.0 - at_i
        c = jnp.sum(M[:, i] * off)
        r = jnp.sum(M[i, :] * off)
        usable = (c > 0) & (r > 0) & jnp.isfinite(c) & jnp.isfinite(r)
        q = jnp.where(usable, r / c, 1.0)
        # r / c can overflow (or underflow) where r and c are finite: then the difference of
        # the logarithms (the quotient's where it is finite, so those bits do not move)
        wide = (q == 0) | ~jnp.isfinite(q)
        lg = jnp.where(
            wide,
            jnp.log2(jnp.where(usable, r, 1.0)) - jnp.log2(jnp.where(usable, c, 1.0)),
            jnp.log2(jnp.where(wide, 1.0, q)),
        )
        f = jnp.where(usable, jnp.round(0.5 * lg), 0.0)
        # M <- D^{-1} M D with d_i <- d_i 2^f: column i times 2^f, row i divided by 2^f (as
        # masked products, not scatters: exact either way, powers of two, and faster to compile)
        s = jnp.exp2(f)
        M = M * jnp.where(at_i, s, 1.0)[None, :] / jnp.where(at_i, s, 1.0)[:, None]
        return M, logd + jnp.where(at_i, f, 0.0)

    _, logd = jax.lax.fori_loop(0, sweeps * N, step, (M, jnp.zeros(N, M.dtype)))
    return logd


def _balance_hamiltonian(A: Array, G: Array, Q: Array, sweeps: int = 6) -> Array:
    """Exponents ``e`` (integers, as floats) of a symplectic scaling ``D = diag(2^e)``.

    Osborne's iteration (:func:`_osborne_exponents`) equalizes row and column 1-norms of
    ``|H|``, ``H = [[A, -G], [-Q, -A']]``, by a diagonal similarity. A Hamiltonian stays
    Hamiltonian only under ``diag(D, D^{-1})``, so the free exponents ``a`` (states) and
    ``b`` (co-states) are tied afterwards as ``e = round((a - b)/2)`` (the same tie scipy's
    ``solve_continuous_are(balanced=True)`` makes); the common part ``(a + b)/2`` is the
    ``α`` scaling of X, handled separately.
    """
    n = A.shape[-1]
    logd = _osborne_exponents(jnp.abs(jnp.block([[A, G], [Q, A.T]])), sweeps)
    return jnp.round(0.5 * (logd[:n] - logd[n:]))


# --- the solver -----------------------------------------------------------------------------


@eager_jit(static_argnames=("max_iter", "n_refine", "tol", "balance"))
def care(
    A: Array,
    B: Array,
    Q: Array,
    R: Array,
    S: Array | None = None,
    *,
    max_iter: int = 100,
    n_refine: int = 2,
    tol: float = 1e-9,
    balance: bool = True,
) -> tuple[Array, CareInfo]:
    """Stabilizing solution of ``A'X + XA - (XB + S) R^{-1} (B'X + S') + Q = 0``.

    Same convention as ``scipy.linalg.solve_continuous_are(A, B, Q, R, s=S)``. Written for ONE
    system and jittable; vmap it for batches. See the module docstring for the method.

    Parameters
    ----------
    A : Array  # [n, n]
    B : Array  # [n, m]; may be rank-deficient
    Q : Array  # [n, n], symmetric
    R : Array  # [m, m], symmetric positive definite
    S : Array, optional  # [n, m] cross term; zero if omitted
    max_iter : int
        Maximum Newton sign iterations (static); ~10 are typical.
    n_refine : int
        Newton/Kleinman refinement steps after the sign solve (static).
    tol : float
        Relative residual below which ``info.converged`` is True.
    balance : bool
        Apply the symplectic balancing and α scaling (static).

    Returns
    -------
    (X, info) : (Array [n, n], CareInfo)
        ``X`` symmetric. Where ``info.converged`` is False, X may be inaccurate (status
        INACCURATE) or zeros (other statuses) — never NaN. A stable subspace that is not a
        graph is reported as NO_STABILIZING_SOLUTION before any non-finite numbers.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> X, info = care(jnp.array([[0.0]]), jnp.array([[1.0]]), jnp.array([[1.0]]),
    ...                jnp.array([[1.0]]))  # X = 1 for the integrator, Q = R = 1
    >>> float(X[0, 0]), bool(info.converged)
    (1.0, True)
    """
    A = jnp.asarray(A, jnp.float64)
    B = jnp.asarray(B, jnp.float64)
    Q = jnp.asarray(Q, jnp.float64)
    R = jnp.asarray(R, jnp.float64)
    if A.shape[-1] == 0:  # no states (a static gain): X is empty, and exact
        zero = jnp.zeros((), jnp.float64)
        ok = jnp.asarray(CareStatus.OK, jnp.int32)
        return A, CareInfo(zero, jnp.asarray(True), jnp.asarray(0, jnp.int64), ok)

    # 1. eliminate the cross term (R is SPD: Cholesky solves)
    Rs = 0.5 * (R + R.T)
    RiBt = _smallla.solve(Rs, B.T)  # R^{-1} B' (R is SPD and small; pivoted LU is as good)
    G = B @ RiBt
    if S is None:
        At, Qt = A, Q
    else:
        S = jnp.asarray(S, jnp.float64)
        RiSt = _smallla.solve(Rs, S.T)
        At = A - B @ RiSt
        Qt = Q - S @ RiSt
    G = 0.5 * (G + G.T)
    Qt = 0.5 * (Qt + Qt.T)

    X, rel, status, iters = _care_reduced(At, G, Qt, max_iter, n_refine, tol, balance)
    info = CareInfo(
        residual=rel,
        converged=status == CareStatus.OK,
        iterations=iters,
        status=status,
    )
    return X, info


@functools.partial(jax.custom_jvp, nondiff_argnums=(3, 4, 5, 6))
def _care_reduced(
    At: Array, G: Array, Qt: Array, max_iter: int, n_refine: int, tol: float, balance: bool
) -> tuple[Array, Array, Array, Array]:
    """Steps 2-5 of :func:`care` on the reduced equation ``Ã'X + XÃ - XGX + Q̃ = 0``:
    ``(X, relative residual, CareStatus, sign iterations)``, X zeros where not usable.

    Differentiated implicitly (:func:`_care_reduced_jvp`), never through its iterations."""
    n = At.shape[-1]
    eye = jnp.eye(n, dtype=At.dtype)

    def residual(X):
        AX = At.T @ X
        XGX = X @ G @ X
        Res = AX + AX.T - XGX + Qt
        scale = 2.0 * jnp.linalg.norm(AX) + jnp.linalg.norm(XGX) + jnp.linalg.norm(Qt)
        rel = jnp.linalg.norm(Res) / jnp.maximum(scale, jnp.finfo(At.dtype).tiny)
        return Res, jnp.where(jnp.isfinite(rel), rel, jnp.inf)

    # 2. scaling: X = D^{-1} X̂s D^{-1} α  with  Â = D^{-1} Ã D, Ĝ = D^{-1} G D^{-1}, Q̂ = D Q̃ D
    if balance:
        e = _balance_hamiltonian(At, G, Qt)
        d = jnp.exp2(e)
    else:
        d = jnp.ones(n, At.dtype)
    As = At * d[None, :] / d[:, None]
    Gs = G / (d[:, None] * d[None, :])
    Qs = Qt * (d[:, None] * d[None, :])
    if balance:
        nq, ng = jnp.linalg.norm(Qs), jnp.linalg.norm(Gs)
        ok_n = (nq > 0) & (ng > 0) & jnp.isfinite(nq) & jnp.isfinite(ng)
        alpha = jnp.where(
            ok_n, jnp.exp2(jnp.round(0.5 * jnp.log2(jnp.where(ok_n, nq / ng, 1.0)))), 1.0
        )
    else:
        alpha = jnp.asarray(1.0, At.dtype)
    Gs = alpha * Gs
    Qs = Qs / alpha

    # 3. sign of the scaled Hamiltonian
    H = jnp.block([[As, -Gs], [-Qs, -As.T]])
    W, sign_ok, iters = matrix_sign(H, max_iter)

    # 4. (W + I)[I; X] = 0  ->  [W12; W22 + I] X = -[W11 + I; W21]
    lhs = jnp.concatenate([W[:n, n:], W[n:, n:] + eye], axis=0)
    rhs = -jnp.concatenate([W[:n, :n] + eye, W[n:, :n]], axis=0)
    lhs = jnp.where(jnp.isfinite(lhs), lhs, 0.0)
    rhs = jnp.where(jnp.isfinite(rhs), rhs, 0.0)
    # least squares by QR (the system is consistent up to round-off): [W12; W22 + I] has full
    # column rank iff the stable subspace is a graph; |diag(R)| tells (W is ±I-like, ‖W‖ ~ 1)
    Xs, rdiag = _smallla.qr_solve(lhs, rhs)  # Householder; a zero pivot is replaced by 1
    graph = jnp.min(rdiag) > 1e3 * 2 * n * _EPS * jnp.maximum(jnp.max(rdiag), 1.0)
    Xs = 0.5 * (Xs + Xs.T)
    X = alpha * Xs / (d[:, None] * d[None, :])

    # 5. Newton/Kleinman refinement in the original coordinates, each step kept only if better
    Res, rel = residual(X)

    def refine(_, carry):
        X, Res, rel, stab = carry
        Ac = At - G @ X
        Delta, hurwitz = lyap_sign(Ac, Res, max_iter)
        X_new = X + Delta
        X_new = 0.5 * (X_new + X_new.T)
        Res_new, rel_new = residual(X_new)
        take = hurwitz & (rel_new < rel) & jnp.all(jnp.isfinite(X_new))
        return (
            jnp.where(take, X_new, X),
            jnp.where(take, Res_new, Res),
            jnp.where(take, rel_new, rel),
            stab | hurwitz,
        )

    X, Res, rel, stabilizing = jax.lax.fori_loop(
        0, n_refine, refine, (X, Res, rel, batched_like(n_refine == 0, X, Res))
    )

    finite = jnp.all(jnp.isfinite(X)) & jnp.isfinite(rel)
    status = jnp.select(
        [~sign_ok, ~graph | ~stabilizing, ~finite, rel > tol],
        [
            CareStatus.IMAGINARY_AXIS,
            CareStatus.NO_STABILIZING_SOLUTION,
            CareStatus.NON_FINITE,
            CareStatus.INACCURATE,
        ],
        CareStatus.OK,
    ).astype(jnp.int32)
    usable = _usable(status)
    X = jnp.where(usable & finite, X, 0.0)
    return X, rel, status, iters


@_care_reduced.defjvp
def _care_reduced_jvp(max_iter, n_refine, tol, balance, primals, tangents):
    """Implicit-function tangent of the stabilizing solution (Kučera 1973; Kenney & Hewer,
    *The sensitivity of the algebraic and differential Riccati equations*, SIAM J. Control
    Optim. 28, 1990): differentiating ``Ã'X + XÃ - XGX + Q̃ = 0`` gives the Lyapunov equation

        Ac' Ẋ + Ẋ Ac + (dÃ' X + X dÃ - X dG X + dQ̃) = 0,    Ac = Ã - G X (Hurwitz),

    one n × n solve per tangent, whatever the iterations the primal took. Tracing tangents
    through the balancing, the Newton sign iteration on the 2n × 2n Hamiltonian and the
    Kleinman steps gives the same numbers (4.6e-9 relative) from a larger program: the
    surrogate Jacobian of ``jaxmode refine`` traces in 28.7 instead of 36.5 s and compiles in
    73.2 instead of 84.3 s (``python -m benchmarks.refine [--traced]``, one core, 2026-12-17).
    tests/lti/test_riccati.py checks the tangent against central differences. Where X is
    not usable (zeros) or Ac is not Hurwitz, the tangent is zero: failures stay data."""
    At, G, Qt = primals
    dAt, dG, dQt = tangents
    X, rel, status, iters = _care_reduced(At, G, Qt, max_iter, n_refine, tol, balance)
    XdA = X @ dAt
    rhs = XdA + XdA.T - X @ dG @ X + dQt
    dX, hurwitz = lyap_sign(At - G @ X, rhs, max_iter)
    usable = _usable(status)
    keep = usable & hurwitz & jnp.all(jnp.isfinite(dX))
    dX = jnp.where(keep, dX, 0.0)
    zero = np.zeros((), dtype=jax.dtypes.float0)
    return (X, rel, status, iters), (dX, jnp.zeros_like(rel), zero, zero)
