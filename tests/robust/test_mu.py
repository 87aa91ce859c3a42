"""mussv against slycot's AB13MD (Fan-Tits-Doyle upper bound) and S&P Example 8.5."""

import jax
import numpy as np
import pytest
import slycot

import jaxmode as jm

# (MATLAB blk, AB13MD nblock, AB13MD itype). AB13MD takes square complex blocks and real
# scalars; a non-repeated complex scalar is a 1x1 full block.
STRUCTURES = [
    ([[2, 2]], [2], [2]),
    ([[1, 0], [1, 0]], [1, 1], [2, 2]),
    ([[-1, 0], [-1, 0], [2, 2]], [1, 1, 2], [1, 1, 2]),
    ([[-1, 0], [1, 1], [-1, 0], [2, 2]], [1, 1, 1, 2], [1, 2, 1, 2]),
]
SP_EXAMPLE_8_5 = np.array([[2.0, 2.0], [-1.0, -1.0]])


@pytest.fixture(scope="module")
def results():
    """13 seeded random complex matrices per structure (52 in all), one batched call each;
    the first matrix of the two complex structures is S&P Example 8.5."""
    rng = np.random.default_rng(7)
    out = []
    for blk, nblock, itype in STRUCTURES:
        n = sum(nblock)
        Ms = rng.normal(size=(13, n, n)) + 1j * rng.normal(size=(13, n, n))
        Ms *= rng.uniform(0.1, 10.0, size=(13, 1, 1))  # scale does not matter to μ
        if n == 2:
            Ms[0] = SP_EXAMPLE_8_5
        r = jm.mussv(Ms, blk)
        ref = np.array([slycot.ab13md(M, np.array(nblock), np.array(itype))[0] for M in Ms])
        out.append((blk, Ms, r, ref))
    return out


def test_upper_bound_matches_ab13md(results):
    for blk, _, r, ref in results:
        ub = np.asarray(r.upper)
        np.testing.assert_allclose(ub, ref, rtol=1e-2, err_msg=f"blk={blk}")


def test_lower_never_above_upper_and_honest(results):
    for blk, Ms, r, _ in results:
        lb, ub, D = np.asarray(r.lower), np.asarray(r.upper), np.asarray(r.delta)
        assert np.all(lb >= 0) and np.all(lb <= ub * (1 + 1e-9)), blk
        for M, l, d in zip(Ms, lb, D, strict=True):
            if l > 0:  # det(I - M Δ) = 0 with σ̄(Δ) = 1/lb: the bound is certified
                s = np.linalg.svd(np.eye(M.shape[0]) - M @ d, compute_uv=False)
                assert s[-1] < 1e-9 * s[0], blk
                assert np.linalg.norm(d, 2) <= (1 + 1e-9) / l
        if all(b[1] != 0 for b in blk):  # purely complex: the power iteration is reliable
            assert np.all(lb >= 0.9 * ub), blk


def test_skogestad_postlethwaite_example_8_5(results):
    # S&P, Multivariable Feedback Control (2nd ed.), Example 8.5 / eq. (8.97)-(8.98):
    # full block μ = σ̄(M) = sqrt(10) = 3.162, two complex scalars μ = 3 (rank-one M)
    full, scalars = results[0][2], results[1][2]
    assert float(full.upper[0]) == pytest.approx(np.sqrt(10.0), abs=1e-6)
    assert float(full.lower[0]) == pytest.approx(np.sqrt(10.0), abs=1e-6)
    assert float(scalars.upper[0]) == pytest.approx(3.0, abs=1e-4)
    assert float(scalars.lower[0]) == pytest.approx(3.0, abs=1e-6)


def test_real_scalar_is_exact_on_real_matrices():
    # M rank one and real: real μ = Σ|a_i b_i| is reached at a vertex (det(I - MΔ) is
    # multi-affine); with the same structure as STRUCTURES[2] this reuses its compilation
    a, b = np.array([1.0, -2.0, 0.5, 1.0]), np.array([0.5, 1.0, -1.0, 2.0])
    M = np.broadcast_to(np.outer(a, b), (13, 4, 4)).astype(complex)  # same dtype: no recompile
    r = jm.mussv(M, STRUCTURES[2][0])
    assert float(r.lower[0]) == pytest.approx(np.sum(np.abs(a * b)), rel=1e-9)
    assert float(r.upper[0]) == pytest.approx(np.sum(np.abs(a * b)), rel=1e-3)


def test_nonfinite_matrix_is_an_error_on_the_host_and_inf_under_jit():
    M = np.tile(np.eye(2), (13, 1, 1)).astype(complex)
    M[3, 1, 0] = np.nan
    # issue 17: a NaN gave infinite bounds in silence; a concrete M is checked at the boundary
    with pytest.raises(ValueError, match=r"M contains 1 non-finite entries .* index \(3, 1, 0\)"):
        jm.mussv(M, STRUCTURES[0][0])
    # traced (batched use): failures are data, +inf bounds, the neighbours unaffected
    M[3, 1, 0] = np.inf
    r = jax.jit(lambda X: jm.mussv(X, STRUCTURES[0][0]))(M)
    assert np.isinf(float(r.upper[3])) and np.isinf(float(r.lower[3]))
    assert np.all(np.asarray(r.delta[3]) == 0)
    assert float(r.upper[1]) == pytest.approx(1.0)


def test_mussv_rejects_non_numeric_and_empty_m():
    with pytest.raises(TypeError, match="M must be a numeric array"):
        jm.mussv([["a", "b"]], [[1, 1]])
    with pytest.raises(ValueError, match="M is empty"):
        jm.mussv(np.zeros((0, 2, 2)), [[2, 2]])


@pytest.mark.parametrize(
    "blk, M",
    [
        ([[0, 0]], np.eye(1)),
        ([[-1, 2]], np.eye(2)),
        ([[1.5, 0]], np.eye(1)),
        ([[1, 0], [1, 0]], np.eye(3)),
    ],
)
def test_bad_input_raises(blk, M):
    with pytest.raises(ValueError, match="blk|M must"):
        jm.mussv(M, blk)


def test_complexified_lower_bound_against_ab13md():
    # issue 17: robstab's μ curve had a lower bound at ~10 % of the frequencies. The
    # complexified real structure (the one the plotted upper bound bounds) is
    # μ([[M, M], [εM, εM]]) for diag(real δ_i, complex δ_ci); AB13MD (slycot, Fan-Tits-Doyle)
    # gives an upper bound of it: the certified lower bound must lie below it, and near it
    from jaxmode.robust._mu import _REAL, _lower_complexified_kernel, _Struct

    rng = np.random.default_rng(11)
    eps = 0.05
    st = _Struct((_REAL,) * 3, (1, 1, 1), (1, 1, 1))
    Ms = rng.normal(size=(16, 3, 3)) + 1j * rng.normal(size=(16, 3, 3))
    lo = np.asarray(
        jax.jit(jax.vmap(lambda M: _lower_complexified_kernel(M, st, eps, 60, 8, 100)))(Ms)
    )
    ref = np.array(
        [
            slycot.ab13md(
                np.block([[M, M], [eps * M, eps * M]]), np.ones(6, int), np.array([1] * 3 + [2] * 3)
            )[0]
            for M in Ms
        ]
    )
    assert np.all(lo > 0)
    assert np.all(lo <= ref * (1 + 1e-6))
    # AB13MD is itself only an upper bound, loose for real blocks of complex matrices; measured
    # ratios 0.45-1.0, median 0.86. The real-μ iteration, and mussv on the augmented matrix,
    # give 0 on all 16
    assert np.median(lo / ref) >= 0.8, np.round(lo / ref, 3)
