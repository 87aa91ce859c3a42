"""Hessenberg-form frequency responses (jaxmode.lti._hessfr) and the pair solve
(jaxmode.lti._pairs).

References: python-control's ``StateSpace.__call__`` (a dense complex solve per point) and
numpy's LAPACK ``solve``; scipy's ``hessenberg`` for the reduction's structure.
"""

import control
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from jaxmode.lti import _hessfr, _pairs
from jaxmode.lti._ss import SS, ss

OMEGA = np.array([0.0, 1e-3, 0.37, 1.0, 2.9, 40.0, 1e4])


def _random_system(rng, n, p, m):
    A = rng.standard_normal((n, n)) - 0.5 * n * np.eye(n) * rng.random()
    return A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), rng.standard_normal((p, m))


@pytest.mark.parametrize(("n", "p", "m"), [(1, 1, 1), (2, 1, 2), (3, 3, 3), (8, 3, 3), (13, 2, 3)])
def test_evalfr_jw_matches_python_control(n, p, m):
    rng = np.random.default_rng(100 + 7 * n + p + m)
    systems = [_random_system(rng, n, p, m) for _ in range(6)]
    G = SS(*(jnp.asarray(np.stack(M)) for M in zip(*systems, strict=True)))

    def resp(Gk):
        Gh = _hessfr.hessenberg(Gk)
        return jax.vmap(lambda w: _pairs.join(_hessfr.evalfr_jw(Gh, w)))(jnp.asarray(OMEGA))

    got = np.asarray(jax.jit(jax.vmap(resp))(G))
    for k, (A, B, C, D) in enumerate(systems):
        ref = np.stack([control.ss(A, B, C, D)(1j * w) for w in OMEGA]).reshape(len(OMEGA), p, m)
        err = np.abs(got[k] - ref) / (1.0 + np.abs(ref))
        assert err.max() < 1e-10, (k, err.max())


@pytest.mark.parametrize(("n", "p", "m"), [(1, 1, 1), (8, 3, 3), (0, 2, 3)])
def test_evalfr_jw_on_a_frequency_vector_equals_the_scalar_path(n, p, m):
    # frequencies as the last axis (one solve for all) vs one solve per frequency, vmapped:
    # the same operations in the same order, so the same bits; and python-control agrees
    rng = np.random.default_rng(300 + n)
    A, B, C, D = _random_system(rng, n, p, m)
    Gh = _hessfr.hessenberg(ss(A, B, C, D))
    w = jnp.asarray(OMEGA)
    vec = jax.jit(lambda G, w: _pairs.join(_hessfr.evalfr_jw(G, w)))(Gh, w)  # [k, p, m]
    one = jax.jit(jax.vmap(lambda w: _pairs.join(_hessfr.evalfr_jw(Gh, w))))(w)  # [k, p, m]
    assert vec.shape == (len(OMEGA), p, m)
    np.testing.assert_array_equal(np.asarray(vec), np.asarray(one))
    ref = np.stack([control.ss(A, B, C, D)(1j * x) for x in OMEGA]).reshape(len(OMEGA), p, m)
    err = np.abs(np.asarray(vec) - ref) / (1.0 + np.abs(ref))
    assert err.max() < 1e-10


def test_hessenberg_is_an_orthogonal_similarity():
    rng = np.random.default_rng(5)
    A, B, C, D = _random_system(rng, 9, 2, 2)
    Gh = jax.jit(_hessfr.hessenberg)(ss(A, B, C, D))
    H = np.asarray(Gh.A)
    assert np.all(np.tril(H, -2) == 0.0)  # exact structural zeros
    # same spectrum and same subdiagonal magnitudes as scipy's (LAPACK gehrd) reduction
    ref = scipy.linalg.hessenberg(A)
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(H)), np.sort_complex(np.linalg.eigvals(A)), atol=1e-10
    )
    np.testing.assert_allclose(np.abs(np.diag(H, -1)), np.abs(np.diag(ref, -1)), rtol=1e-9)
    # Q'AQ, Q'B, CQ: the Gramian-free invariants C B and C A B are unchanged
    np.testing.assert_allclose(np.asarray(Gh.C @ Gh.B), C @ B, atol=1e-12)
    np.testing.assert_allclose(np.asarray(Gh.C @ Gh.A @ Gh.B), C @ A @ B, atol=1e-11)


def test_evalfr_jw_pole_on_axis_is_non_finite_and_static_gain_passes():
    # an integrator at ω = 0: the solve has a zero pivot, the caller masks non-finite values
    G = _hessfr.hessenberg(ss([[0.0]], [[1.0]], [[1.0]]))
    v = _hessfr.evalfr_jw(G, jnp.asarray(0.0))[0][0]
    assert not np.isfinite(float(v.re)) or not np.isfinite(float(v.im))
    K = _hessfr.hessenberg(ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), [[2.0, -1.0]]))
    row = _hessfr.evalfr_jw(K, jnp.asarray(3.0))[0]
    assert [float(c.re) for c in row] == [2.0, -1.0]


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_pair_solve_matches_numpy_including_pivoting(n):
    rng = np.random.default_rng(n)
    for trial in range(20):
        A = rng.standard_normal((n, n)) + 1j * rng.standard_normal((n, n))
        if trial % 2 and n > 1:
            A[0, 0] = 0.0  # unpivoted elimination would divide by zero
        B = rng.standard_normal((n, 3)) + 1j * rng.standard_normal((n, 3))
        X = np.asarray(_pairs.join(_pairs.solve(_pairs.split(A), _pairs.split(B))))
        ref = np.linalg.solve(A, B)
        assert np.abs(X - ref).max() < 1e-11 * np.linalg.cond(A) * (1 + np.abs(ref).max())


@pytest.mark.parametrize("k", [4, 5, 7])
def test_lapack_free_eigen_det_sigma_match_numpy(k):
    """_smallla.lam_max_herm / sigma_max / det (the >3 sizes of the margin and ν-gap)
    against numpy's LAPACK: indefinite, clustered and rank-deficient cases included."""
    from jaxmode.lti import _smallla

    rng = np.random.default_rng(k)
    # jitted once each: called eagerly, their loops would compile again on every call
    lam_max, sigma_max, det = (
        jax.jit(f) for f in (_smallla.lam_max_herm, _smallla.sigma_max, _smallla.det)
    )
    for trial in range(12):
        X = rng.standard_normal((k, k)) + 1j * rng.standard_normal((k, k))
        H = X + X.conj().T  # indefinite Hermitian
        if trial % 3 == 1:  # two equal top eigenvalues
            Q, _ = np.linalg.qr(X)
            ev = np.r_[2.0, 2.0, rng.uniform(-1, 1, k - 2)]
            H = (Q * ev) @ Q.conj().T
        if trial % 3 == 2:  # PSD of rank 2 (a Gram matrix of a thin factor)
            Y = X[:, :2]
            H = Y @ Y.conj().T
        lam = float(lam_max(jnp.asarray(H)))
        ref = np.linalg.eigvalsh(H)[-1]
        s = np.abs(H).sum(axis=1).max()
        assert abs(lam - ref) <= 1e-9 * s, (trial, lam, ref)
        M = X[:, : k - 1] if trial % 2 else X
        np.testing.assert_allclose(
            float(sigma_max(jnp.asarray(M))),
            np.linalg.svd(M, compute_uv=False)[0],
            rtol=1e-9,
        )
        np.testing.assert_allclose(complex(det(jnp.asarray(X))), np.linalg.det(X), rtol=1e-11)
    A = rng.standard_normal((k, k))
    A[[0, 1]] = A[[1, 0]]
    A[0, 0] = 0.0  # pivoting and a row swap's sign
    np.testing.assert_allclose(float(det(jnp.asarray(A))), np.linalg.det(A), rtol=1e-11)


def test_margin_of_a_four_output_loop_matches_slycot():
    """margin_b for p = m = 4 (σ̄ by normalized squarings, no closed form) against the
    python-control LFT normed by slycot ab13dd."""
    from jaxmode.robust._lsdp import lsdp
    from tests.robust.test_lsdp import _b_slycot

    rng = np.random.default_rng(11)
    A = -np.eye(5) + 0.4 * rng.standard_normal((5, 5))
    G = ss(A, rng.standard_normal((5, 4)), rng.standard_normal((4, 5)))
    res = jax.jit(lsdp)(G)
    assert bool(res.ok)
    Kc = SS(*(np.asarray(M) for M in res.Kinf)).to_control()
    ref = _b_slycot(G.to_control(), Kc)
    np.testing.assert_allclose(float(res.margin), ref, rtol=1e-6)
