"""Closed forms of the pair arithmetic (jaxmode/lti/_pairs.py) against 50-digit references.

The ν-gap evaluates λ_max of a 3×3 Hermitian matrix at every (candidate, plant, frequency)
point by the trigonometric solution of its characteristic cubic, with ``cos(arccos(c)/3)`` as a
Chebyshev sum instead of XLA's ``arccos`` and ``cos``; these tests recompute that sum's
coefficients and check its error with mpmath, and λ_max against numpy's ``eigvalsh``.
"""

import jax
import jax.numpy as jnp
import mpmath
import numpy as np
import pytest

from jaxmode.lti import _pairs


@pytest.fixture(autouse=True)
def _fifty_digits():
    """mpmath at 50 digits inside this module's tests only (its precision is global)."""
    with mpmath.workdps(50):
        yield


def _cos_third_exact(c) -> mpmath.mpf:
    return mpmath.cos(mpmath.acos(mpmath.mpf(c)) / 3)


def test_cos_third_coefficients_are_the_chebyshev_interpolant():
    """_COS_THIRD is the interpolant of y(x) = cos((2/3)·arccos((x + 1)/2)) at the 20
    first-kind Chebyshev nodes (the discrete cosine transform of its values), to float64
    rounding of each coefficient."""
    n = len(_pairs._COS_THIRD)
    nodes = [mpmath.cos(mpmath.pi * (k + mpmath.mpf(1) / 2) / n) for k in range(n)]
    vals = [mpmath.cos(2 * mpmath.acos((x + 1) / 2) / 3) for x in nodes]
    for j, a in enumerate(_pairs._COS_THIRD):
        s = mpmath.fsum(
            v * mpmath.cos(mpmath.pi * j * (k + mpmath.mpf(1) / 2) / n) for k, v in enumerate(vals)
        )
        exact = s * (1 if j == 0 else 2) / n
        assert abs(float(exact - mpmath.mpf(a))) <= 1e-16 * max(abs(float(exact)), 1e-3), j


def test_cos_third_of_arccos_matches_mpmath_to_rounding():
    """Within 3e-16 of cos(arccos(c)/3) on [−1, 1], down to 1e-16 from either end (where
    the cubic's two largest roots meet, c → −1, and where arccos is steepest, c → 1)."""
    rng = np.random.default_rng(3)
    tiny = np.logspace(-16, -1, 60)
    c = np.concatenate([rng.uniform(-1, 1, 1500), np.linspace(-1, 1, 201), -1 + tiny, 1 - tiny])
    got = np.asarray(jax.jit(_pairs.cos_third_of_arccos)(jnp.asarray(c)))
    err = np.array(
        [
            abs(float(_cos_third_exact(x) - mpmath.mpf(float(g))))
            for x, g in zip(c, got, strict=True)
        ]
    )
    assert err.max() <= 3e-16, (c[err.argmax()], err.max())


def test_lam_max_herm_3x3_matches_eigvalsh():
    """Random Hermitian 3×3 matrices of scale 1e-6 to 1e6, positive semidefinite ones (the
    ν-gap's Y Y*), and ones whose two largest eigenvalues coincide or nearly do."""
    rng = np.random.default_rng(11)
    n = 600
    X = rng.standard_normal((n, 3, 3)) + 1j * rng.standard_normal((n, 3, 3))
    H = 0.5 * (X + np.conj(np.swapaxes(X, 1, 2))) * 10.0 ** rng.uniform(-6, 6, (n, 1, 1))
    psd = X @ np.conj(np.swapaxes(X, 1, 2))
    Q, _ = np.linalg.qr(rng.standard_normal((n, 3, 3)) + 1j * rng.standard_normal((n, 3, 3)))
    top = rng.uniform(0.1, 1.0, n)
    gap = np.where(np.arange(n) % 2 == 0, 0.0, top * 10.0 ** rng.uniform(-12, -2, n))
    lam = np.stack([top, top - gap, rng.uniform(-1.0, 0.05, n)], axis=1)
    double = Q @ (lam[:, :, None] * np.conj(np.swapaxes(Q, 1, 2)))
    fn = jax.jit(lambda M: _pairs.lam_max_herm(_pairs.split(M)))
    for M, rtol in ((H, 2e-14), (psd, 2e-14), (double, 2e-7)):
        got = np.asarray(fn(jnp.asarray(M)))
        ref = np.linalg.eigvalsh(M)[:, -1]
        scale = np.max(np.abs(np.linalg.eigvalsh(M)), axis=1)
        assert np.all(np.abs(got - ref) <= rtol * scale), np.max(np.abs(got - ref) / scale)
