"""The sign-function CARE solver against scipy (the independent reference) and its failure codes."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg as sl

import jaxmode as jm
from jaxmode.lti._riccati import CareStatus, care, is_hurwitz, lyap_sign, matrix_sign
from jaxmode.plants import uuv

# (n, m, p) groups: 3 compiled shapes (compilation dominates the test time), 70 seeded systems
# each -> 210 systems of orders 2, 8 and 16; order 8 with 3 inputs is the UUV shaped plant's
# shape, so the UUV and bad-scaling tests below reuse those compilations
GROUPS = [(2, 1, 1), (8, 3, 2), (16, 4, 5)]
N_PER_GROUP = 70

_care_batched = jax.jit(jax.vmap(care))
_care_single = jax.jit(care)


def _random_problems(seed, n, m, p, k):
    """Stabilizable problems with [[Q, S], [S', R]] = [C D]'[C D] + diag(0, I) >= 0.

    Every fourth system repeats an input column (rank-deficient B, like the UUV's thrusters);
    every third has no cross term.
    """
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((k, n, n))
    B = rng.standard_normal((k, n, m))
    if m > 1:
        B[::4, :, -1] = B[::4, :, 0]
    C = rng.standard_normal((k, p, n))
    D = 0.5 * rng.standard_normal((k, p, m))
    D[::3] = 0.0
    Q = np.einsum("kpi,kpj->kij", C, C)
    S = np.einsum("kpi,kpj->kij", C, D)
    R = np.einsum("kpi,kpj->kij", D, D) + np.eye(m)
    return A, B, Q, R, S


@pytest.fixture(scope="module")
def solved():
    out = []
    for g, (n, m, p) in enumerate(GROUPS):
        A, B, Q, R, S = _random_problems(100 + g, n, m, p, N_PER_GROUP)
        X, info = _care_batched(A, B, Q, R, S)
        out.append(((A, B, Q, R, S), np.asarray(X), jax.device_get(info)))
    return out


def test_random_systems_match_scipy(solved):
    n_total = 0
    for (A, B, Q, R, S), X, info in solved:
        assert np.all(info.converged) and np.all(info.status == CareStatus.OK)
        assert np.max(info.residual) <= 1e-10
        assert np.max(info.iterations) < 30
        for k in range(A.shape[0]):
            Xr = sl.solve_continuous_are(A[k], B[k], Q[k], R[k], s=S[k])
            err = np.linalg.norm(X[k] - Xr) / np.linalg.norm(Xr)
            assert err < 1e-8, (A.shape, k, err)
            # stabilizing: A - B R^-1 (B'X + S') is Hurwitz (independent eigenvalue check)
            K = np.linalg.solve(R[k], B[k].T @ X[k] + S[k].T)
            assert np.max(np.linalg.eigvals(A[k] - B[k] @ K).real) < 0
            n_total += 1
    assert n_total >= 200


def test_unbatched_equals_batched_and_jit_equals_eager(solved):
    # one unbatched shape (order 8) keeps compilation short
    (A, B, Q, R, S), X, _ = solved[1]
    for k in (0, 1, 3):  # k = 0: rank-deficient B and no cross term
        Xk, info = _care_single(A[k], B[k], Q[k], R[k], S[k])
        np.testing.assert_allclose(Xk, X[k], rtol=1e-12, atol=1e-12 * np.abs(X[k]).max())
        assert bool(info.converged)
    (A, B, Q, R, S), X, _ = solved[0]
    Xe, info = care(A[1], B[1], Q[1], R[1], S[1])  # eager
    np.testing.assert_allclose(Xe, X[1], rtol=1e-12)
    assert bool(info.converged)


def test_badly_scaled_with_integrator():
    # UUV-like scales, order 8: two lead/lag weight channels and one integrator channel
    # (gains ~1e2) driving a 4-state plant through B ~ 1e-6 of rank 2 (paper eqs. 19-20, 35)
    Aw = sl.block_diag([[-50.0]], [[-90.0]], [[0.0, 1.0], [0.0, -40.0]])
    Cw = np.zeros((3, 4))
    Cw[0, 0], Cw[1, 1], Cw[2, 2:] = -2000.0, -900.0, (300.0 * 60.0, 300.0)
    Dw = np.diag([40.0, 25.0, 0.0])
    A = sl.block_diag(Aw, uuv.A_PAPER)
    A[4:, :4] = uuv.B_PAPER @ Cw
    B = np.concatenate([np.eye(4)[:, [0, 1, 3]], uuv.B_PAPER @ Dw], axis=0)
    C = np.concatenate([np.zeros((3, 4)), np.diag([80.0, 300.0, 400.0]) @ uuv.C_PAPER], axis=1)
    Q, R = C.T @ C, np.eye(3)
    X, info = _care_single(A, B, Q, R, np.zeros((8, 3)))
    Xr = sl.solve_continuous_are(A, B, Q, R)
    assert bool(info.converged) and float(info.residual) <= 1e-10
    np.testing.assert_allclose(X, Xr, rtol=1e-7, atol=1e-9 * np.abs(Xr).max())


def test_uuv_shaped_plants_rank_deficient_b(solved):
    P, ws = jm.as_ss(uuv.nominal_plant()), jm.PaperWeights()
    probs = []
    for th in uuv.paper_candidates():
        W1, W2 = ws(th)
        Gs = jm.series(jm.series(W1, P), W2)
        A, B, C = np.asarray(Gs.A), np.asarray(Gs.B), np.asarray(Gs.C)
        probs += [(A, B, C.T @ C), (A.T, C.T, B @ B.T)]  # control and filter CAREs
    A, B, Q = (np.stack(x) for x in zip(*probs, strict=True))
    # padded into the order-8 batch of the random test (same compiled solver)
    (Ar, Br, Qr, Rr, Sr), _, _ = solved[1]
    A, B, Q = (np.concatenate([x, y[10:]]) for x, y in ((A, Ar), (B, Br), (Q, Qr)))
    R = np.concatenate([np.broadcast_to(np.eye(3), (10, 3, 3)), Rr[10:]])
    S = np.concatenate([np.zeros((10, 8, 3)), Sr[10:]])
    X, info = _care_batched(A, B, Q, R, S)
    assert np.max(info.residual) <= 1e-10
    for k in range(10):
        Xr = sl.solve_continuous_are(A[k], B[k], Q[k], R[k])
        np.testing.assert_allclose(X[k], Xr, rtol=1e-9, atol=1e-9 * np.abs(Xr).max())


def test_failures_are_flags_not_nan(solved):
    # padded to the order-2 batch shape so the compiled solver is reused
    (A, B, Q, R, S), _, _ = solved[0]
    A, B, Q = A.copy(), B.copy(), Q.copy()
    # 0: uncontrollable integrator unseen by Q -> Hamiltonian eigenvalue at 0
    A[0], B[0], Q[0] = [[0.0, 0.0], [0.0, -1.0]], [[0.0], [1.0]], np.diag([0.0, 1.0])
    # 1: uncontrollable unstable mode -> the stable subspace is not a graph
    A[1], B[1], Q[1] = [[1.0, 0.0], [0.0, -1.0]], [[0.0], [1.0]], np.eye(2)
    # 2: uncontrollable undamped oscillator, weighted -> imaginary-axis Hamiltonian eigenvalues
    A[2], B[2], Q[2] = [[0.0, 1.0], [-1.0, 0.0]], [[0.0], [0.0]], np.eye(2)
    S = np.zeros_like(S)
    X, info = _care_batched(A, B, Q, R, S)
    assert int(info.status[0]) == CareStatus.IMAGINARY_AXIS
    assert int(info.status[1]) == CareStatus.NO_STABILIZING_SOLUTION
    assert int(info.status[2]) == CareStatus.IMAGINARY_AXIS
    assert not np.any(info.converged[:3]) and np.all(info.converged[3:])
    assert np.all(np.isfinite(X)) and not np.any(np.isnan(info.residual))


def test_tangent_is_the_derivative_of_scipys_solution(solved):
    """care's implicit-function JVP (_riccati._care_reduced_jvp) against fourth-order central
    differences of scipy's solve_continuous_are, the independent reference, along random
    directions of every input (A, B, Q, R and the cross term S). Order 2 (the formula does not
    depend on the order; its JVP program compiles in a fraction of order 8's time); the
    refinement's Jacobian through two UUV-sized CAREs is checked against differences in
    tests/pipeline/test_refine.py."""
    (A, B, Q, R, S), _, _ = solved[0]
    rng = np.random.default_rng(11)
    ks = (1, 2, 4, 5)  # with and without the cross term (every third system has none)

    def sym(M):
        return 0.5 * (M + np.swapaxes(M, -1, -2))

    dirs = [rng.standard_normal(x[list(ks)].shape) for x in (A, B, Q, R, S)]
    dirs[2], dirs[3] = sym(dirs[2]), sym(dirs[3])
    prim = [jnp.asarray(x[list(ks)]) for x in (A, B, Q, R, S)]
    tang = [jnp.asarray(d) for d in dirs]
    (X, info), (dX, dinfo) = jax.jit(jax.vmap(lambda *a: jax.jvp(care, a[:5], a[5:])))(*prim, *tang)
    assert np.all(np.asarray(info.converged))
    assert np.all(np.asarray(dinfo.residual) == 0.0)
    for j, k in enumerate(ks):
        args = [x[k] for x in (A, B, Q, R, S)]
        d = [x[j] for x in dirs]
        h = 1e-4

        def f(t, args=args, d=d):
            a, b, q, r, c = (x + t * dx for x, dx in zip(args, d, strict=True))
            return sl.solve_continuous_are(a, b, q, r, s=c)

        fd = (-f(2 * h) + 8 * f(h) - 8 * f(-h) + f(-2 * h)) / (12 * h)
        err = np.linalg.norm(np.asarray(dX[j]) - fd) / np.linalg.norm(fd)
        assert err < 1e-6, (k, err)


def test_sign_lyapunov_and_hurwitz_against_scipy():
    rng = np.random.default_rng(7)
    M = rng.standard_normal((6, 6)) + np.diag([3.0, -2.0, 1.0, -4.0, 0.5, -1.0])
    S, ok, _ = matrix_sign(jnp.asarray(M))
    # scipy.linalg.signm is the independent reference (it uses the Schur form)
    np.testing.assert_allclose(S, sl.signm(M).real, atol=1e-10)
    assert bool(ok)
    F = rng.standard_normal((6, 6)) - 4.0 * np.eye(6)
    assert np.max(np.linalg.eigvals(F).real) < 0
    Qm = rng.standard_normal((6, 6))
    Qm = Qm @ Qm.T
    X, hurwitz = lyap_sign(jnp.asarray(F), jnp.asarray(Qm))
    np.testing.assert_allclose(X, sl.solve_continuous_lyapunov(F.T, -Qm), rtol=1e-10, atol=1e-12)
    assert bool(hurwitz)
    assert bool(is_hurwitz(jnp.asarray(F)))
    assert not bool(is_hurwitz(jnp.asarray(F + 8.0 * np.eye(6))))
    assert not bool(is_hurwitz(jnp.asarray([[0.0, 1.0], [-1.0, 0.0]])))  # on the axis


def test_gauss_jordan_inverse_and_log_determinant_against_lapack():
    # the sign iterations' inverse (_smallla.inv_logabsdet) against numpy's LAPACK inv/slogdet
    from jaxmode.lti import _smallla

    rng = np.random.default_rng(11)
    real = rng.standard_normal((6, 7, 7))
    real[0, 0, :] = 0.0  # a zero first row: every pivot choice matters
    real[0, 0, 3] = 1e-3
    real[1] = np.diag(10.0 ** -np.arange(7.0)) @ real[1]  # graded rows, cond ~1e7
    cplx = rng.standard_normal((4, 5, 5)) + 1j * rng.standard_normal((4, 5, 5))
    for M in (real, cplx):
        X, logdet = jax.jit(jax.vmap(_smallla.inv_logabsdet))(jnp.asarray(M))
        ref = np.linalg.inv(M)
        err = np.linalg.norm(np.asarray(X) - ref, axis=(1, 2)) / np.linalg.norm(ref, axis=(1, 2))
        # forward error of a partial-pivoting inverse: a small multiple of n·ε·cond(M)
        assert np.all(err <= 100 * M.shape[-1] * 2.2e-16 * np.linalg.cond(M)), err
        np.testing.assert_allclose(logdet, np.linalg.slogdet(M)[1], rtol=0, atol=1e-12)
    # an exactly singular matrix: log|det| = -inf, which the sign iterations treat as failure
    _, logdet = _smallla.inv_logabsdet(jnp.array([[1.0, 2.0], [2.0, 4.0]]))
    assert float(logdet) == -np.inf
