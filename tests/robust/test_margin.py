"""b(P, K) against a closed loop assembled with python-control and normed by slycot (ab13dd)."""

import control
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg as sla

from benchmarks import verify
from jaxmode.robust._margin import ncfmargin, ncfmargin_frd, robustness_constraint
from tests.conftest import random_stable_ss
from tests.robust.test_nugap import frd


def _observer_controller(P):
    """A stabilizing controller for ``u = K y`` (positive feedback): LQR + Kalman observer."""
    A, B, C, D = (np.asarray(M) for M in (P.A, P.B, P.C, P.D))
    X = sla.solve_continuous_are(A, B, C.T @ C, np.eye(B.shape[1]))
    F = -B.T @ X
    Y = sla.solve_continuous_are(A.T, C.T, B @ B.T, np.eye(C.shape[0]))
    L = -Y @ C.T
    # x̂' = A x̂ + B u + L (C x̂ + D u − y), u = F x̂  (separation principle: stable loop)
    return control.ss(A + B @ F + L @ C + L @ D @ F, -L, F, np.zeros((B.shape[1], C.shape[0])))


def _gain(M):
    return control.ss(np.zeros((0, 0)), np.zeros((0, M.shape[1])), np.zeros((M.shape[0], 0)), M)


def _reference_margin(P, K):
    """1/‖[I; −K](I + PK)⁻¹[I, P]‖∞ for u = −K y, built and normed with python-control."""
    p = P.noutputs
    S = control.feedback(_gain(np.eye(p)), P * K, sign=-1)  # (I + PK)⁻¹
    left = control.append(_gain(np.eye(p)), -K) * _gain(np.vstack([np.eye(p)] * 2))
    right = _gain(np.hstack([np.eye(p), np.eye(p)])) * control.append(_gain(np.eye(p)), P)
    H = left * S * right
    if np.max(control.feedback(P, K, sign=-1).poles().real) >= 0:
        return 0.0
    return 1.0 / control.linfnorm(H)[0]


def _four_block_lft(P, K, sign=-1):
    """``[I; K'](I − P K')⁻¹[I, P]`` (``K' = sign K``) as python-control's ``lft`` of the open
    loop: one copy of the states of P and of K, so the closed loop is stable even when P or K
    has a pole at s = 0 (the product form above duplicates them). The same reference as
    ``benchmarks/verify.py``."""
    return verify.four_block(control.ss(P), control.ss(K), sign)


def _b_slycot(P, K, sign=-1):
    """1/‖four block‖∞ by python-control's linfnorm (slycot AB13DD)."""
    return 1.0 / control.linfnorm(_four_block_lft(P, K, sign))[0]


def test_integrator_in_controller():
    # issue 17: the grid started at ω = 0 where K(j0) = ∞, and b came out as 0. Closed form
    # (SISO b(ω)² = |1 + PK|² / ((1 + |P|²)(1 + |K|²)), Vinnicombe 2001 §2.3) for P = 1/(s+1),
    # K = 1/s: b(ω)² = (1 − x + x²)/(x² + 3x + 2), x = ω², least at 4x² + 2x − 5 = 0
    x = (-2.0 + np.sqrt(84.0)) / 8.0
    b_exact = np.sqrt((1 - x + x * x) / (x * x + 3 * x + 2))
    P, K = control.tf([1.0], [1.0, 1.0]), control.tf([1.0], [1.0, 0.0])
    b, w = ncfmargin(P, K)
    assert b > 0.4
    np.testing.assert_allclose(b, b_exact, rtol=1e-9)
    np.testing.assert_allclose(b, _b_slycot(P, K), rtol=1e-6)
    np.testing.assert_allclose(w, np.sqrt(x), rtol=1e-4)


def test_imaginary_axis_poles_in_plant_and_controller():
    # double integrator plant, PD-like controller with an integrator; a pole pair at ±2j in P
    cases = [
        (control.tf([1.0], [1.0, 0.0, 0.0]), control.tf([3.0, 2.0, 0.5], [0.1, 1.0, 0.0])),
        (control.tf([1.0, 1.0], [1.0, 0.0, 4.0]), control.tf([2.0], [1.0, 3.0])),
        (control.tf([1.0], [1.0, 0.0]), control.tf([2.0], [1.0])),
    ]
    for P, K in cases:
        ref = _b_slycot(P, K)
        assert np.max(control.feedback(P, K).poles().real) < 0  # the loops are stable
        b, _ = ncfmargin(P, K)
        assert b > 0.01
        np.testing.assert_allclose(b, ref, rtol=1e-6)


def test_uuv_k2_margin_with_w1_integrator():
    # issue 17: with W1's integrator the public function gave 1e-29 for (Gs, K∞) and 1e-23 for
    # (P, K); the synthesis' own margin (paper K2 weights, Table III) is 0.316
    import jaxmode as jm
    from jaxmode.plants import uuv

    P = uuv.nominal_plant()
    W1, W2 = jm.PaperWeights()(uuv.paper_candidates()[1])
    K, _, info = jm.ncfsyn(P, W1.to_control(), W2.to_control())
    b, _ = ncfmargin(info.Gs, info.Kinf, sign=+1)
    assert abs(b - 0.316) < 5e-4
    np.testing.assert_allclose(b, info.margin, rtol=1e-6)
    np.testing.assert_allclose(b, _b_slycot(info.Gs, info.Kinf, sign=+1), rtol=1e-6)
    b_pk, _ = ncfmargin(P, K)  # unshaped: P ~ 1e-6, K ~ 1e5, so b(P, K) is small but positive
    assert b_pk > 1e-6
    np.testing.assert_allclose(b_pk, _b_slycot(P, K), rtol=1e-6)


def test_ncfmargin_matches_python_control_closed_loop():
    rng = np.random.default_rng(3)
    for p, m in ((1, 1), (2, 2), (3, 2)):
        for _ in range(3):
            P = random_stable_ss(rng, 3, m, p)
            P = control.ss(P.A + 0.5 * np.eye(3), P.B, P.C, P.D)  # often unstable
            Kpos = _observer_controller(P)  # u = Kpos y
            b_neg, _ = ncfmargin(P, -Kpos, sign=-1)
            b_pos, _ = ncfmargin(P, Kpos, sign=+1)
            ref = _reference_margin(P, -Kpos)
            assert ref > 0
            np.testing.assert_allclose(b_neg, ref, rtol=1e-6)
            np.testing.assert_allclose(b_pos, ref, rtol=1e-6)


def test_siso_closed_form():
    # b(P, K) = inf_ω |1 + P K| / sqrt((1 + |P|²)(1 + |K|²)) for u = −K y (Vinnicombe 2001 §2.3)
    P, K = control.tf([2.0], [1.0, 0.5, 4.0]), control.tf([1.0, 1.0], [1.0, 5.0])
    w = np.logspace(-3, 3, 200001)
    p, k = P(1j * w), K(1j * w)
    ref = np.min(np.abs(1 + p * k) / np.sqrt((1 + abs(p) ** 2) * (1 + abs(k) ** 2)))
    b, w_peak = ncfmargin(P, K)
    np.testing.assert_allclose(b, ref, rtol=1e-8)
    assert 1.0 < w_peak < 3.0


def test_unstable_loop_gives_zero():
    assert ncfmargin(control.tf([1.0], [1.0, -1.0]), 0.5) == (
        0.0,
        pytest.approx(np.nan, nan_ok=True),
    )
    # 1/(s+1)³ with gain 10: s³ + 3s² + 3s + 11 fails Routh-Hurwitz (3·3 < 11)
    assert ncfmargin(control.tf([1.0], [1.0, 3.0, 3.0, 1.0]), 10.0)[0] == 0.0
    # positive feedback of 1/(s+1) with unit gain puts a pole at s = 0
    assert ncfmargin(control.tf([1.0], [1.0, 1.0]), 1.0, sign=+1)[0] == 0.0


def test_frequency_response_margin_matches_state_space():
    rng = np.random.default_rng(5)
    w = jnp.logspace(-3, 3, 2000)
    for p, m in ((3, 3), (3, 3)):  # one compiled shape; two random plants
        P = random_stable_ss(rng, 4, m, p)
        K = _observer_controller(P)
        b_ss, _ = ncfmargin(P, K, sign=+1)
        b_fr, _ = ncfmargin_frd(frd(P, w), frd(K, w), w, +1)
        np.testing.assert_allclose(float(b_fr), b_ss, rtol=1e-6)
        b0, _ = ncfmargin_frd(frd(P, w), frd(K, w), w, +1, stable=False)
        assert float(b0) == 0.0


def test_robustness_constraint():
    g = robustness_constraint(
        jnp.array([0.18, 0.33, 0.5, jnp.nan, 0.1]), jnp.array([0.31, 0.48, 0.4, 0.3, 0.0])
    )
    np.testing.assert_allclose(np.asarray(g[:3]), [-0.13, -0.15, 0.1], atol=1e-15)
    assert np.all(np.isinf(np.asarray(g[3:])))


def test_input_validation():
    P = control.tf([1.0], [1.0, 1.0])
    with pytest.raises(ValueError, match="sign"):
        ncfmargin(P, 1.0, sign=0)
    with pytest.raises(ValueError, match="K must map"):
        ncfmargin(P, np.ones((2, 1)))
    with pytest.raises(TypeError, match="K"):
        ncfmargin(P, "controller")


def _margin_b(P, K):
    import jaxmode as jm

    b, w = jm.margin_b(jm.as_ss(P), jm.as_ss(K))
    return float(b), float(w)


def test_batched_margin_sees_a_dc_peak_below_its_grid():
    # G = 1/(s + 1e-5), K = 0: the four block is [[1, G], [0, 0]], σ̄ = sqrt(1 + |G|²), largest
    # at ω = 0 (G(0) = 1e5), far below the grid's first point 1e-4 rad/s where |G| = 9950:
    # the grid alone gave b ≈ 1.0e-4, ten times the exact 1/sqrt(1 + 1e10)
    G = control.ss(-1e-5, 1.0, 1.0, 0.0)
    b, w = _margin_b(G, _gain(np.zeros((1, 1))))
    assert b == pytest.approx(1.0 / np.sqrt(1.0 + 1e10), rel=1e-9) and w == 0.0
    assert b == pytest.approx(ncfmargin(G, _gain(np.zeros((1, 1))), sign=+1)[0], rel=1e-9)


def test_batched_margin_is_zero_with_a_hidden_integrator():
    # A non-square loop (1 output, 2 inputs) with an integrator on each input, designed for
    # P·(I/s): one integrator direction is neither seen nor moved by the loop, so the closed
    # loop keeps a pole at s = 0 (at ~1e-17 after rounding in this basis). Internally
    # unstable: b = 0. The eigenvalue-free test without a tolerance passed it (b ≈ 0.4).
    rng = np.random.default_rng(4)
    A = verify._stable_block(rng, 2)
    P = control.ss(A, rng.standard_normal((2, 2)), rng.standard_normal((1, 2)), 0.0)
    integ = control.ss(np.zeros((2, 2)), np.eye(2), np.eye(2), np.zeros((2, 2)))
    K = integ * verify.lqg_positive(P * integ)
    lam = np.linalg.eigvals(control.feedback(P, K, sign=1).A)
    assert np.min(np.abs(lam)) < 1e-12  # the hidden integrator
    assert ncfmargin(P, K, sign=+1)[0] == 0.0
    assert _margin_b(P, K)[0] == 0.0


def _margin_derivatives(G0, K, dA, dB, h=1e-4):
    """b(G(t), K) along G(t) = (A + t dA, B + t dB, C, D) at t = 0: the value and peak, the
    fourth-order central difference of the values, and the forward and reverse derivatives
    (one compiled program for every loop of the same shapes)."""
    import jax

    import jaxmode as jm

    def b_of(t):
        return jm.margin_b(G0._replace(A=G0.A + t * dA, B=G0.B + t * dB), K)[0]

    bm2, bm1, bp1, bp2 = jax.vmap(b_of)(jnp.array([-2 * h, -h, h, 2 * h]))
    fd = (-bp2 + 8 * bp1 - 8 * bm1 + bm2) / (12 * h)
    b0, w0 = jm.margin_b(G0, K)
    return b0, w0, fd, jax.jvp(b_of, (0.0,), (1.0,))[1], jax.grad(b_of)(0.0)


@pytest.mark.parametrize("seed, interior", [(7, True), (6, False)])
def test_batched_margin_derivative_is_the_envelope_derivative(seed, interior):
    """margin_b's tangent (forward and reverse mode) against fourth-order central differences
    of its own values, on SISO loops (2 plant states, an LQG controller) whose peak lies inside
    the grid (seed 7, ω ≈ 0.98) or at ω = 0 (seed 6). (A 2 × 2 loop of 3 states, seed 18,
    agrees as well; it made this test 18 s in the suite, against 8 s cold for these.)"""
    import jax

    import jaxmode as jm

    rng = np.random.default_rng(seed)
    A = verify._stable_block(rng, 2)
    P = control.ss(A, rng.standard_normal((2, 1)), rng.standard_normal((1, 2)), 0.0)
    K = jm.as_ss(verify.lqg_positive(P))
    dA, dB = rng.standard_normal((2, 2)), rng.standard_normal((2, 1))
    b0, w0, fd, fwd, rev = jax.jit(_margin_derivatives)(jm.as_ss(P), K, dA, dB)
    assert float(b0) > 0 and (float(w0) > 0) == interior
    assert abs(float(fd)) > 1e-3  # the comparison is not vacuous
    np.testing.assert_allclose(float(fwd), float(fd), rtol=1e-6)
    np.testing.assert_allclose(float(rev), float(fd), rtol=1e-6)


def test_batched_margin_derivative_at_a_dc_peak_has_its_closed_form():
    """G = 1/(s + a), K = 0: the four block is [[1, G], [0, 0]], its peak is at ω = 0 and
    b = a / sqrt(1 + a²), so db/da = (1 + a²)^(-3/2)."""
    import jax

    import jaxmode as jm

    zero = jm.as_ss(_gain(np.zeros((1, 1))))

    def b_dc(a):
        G = jm.SS(jnp.reshape(-a, (1, 1)), jnp.ones((1, 1)), jnp.ones((1, 1)), jnp.zeros((1, 1)))
        return jm.margin_b(G, zero)

    b_dc = jax.jit(b_dc)
    a = 0.5
    b, w = b_dc(a)
    assert float(w) == 0.0 and float(b) == pytest.approx(a / np.sqrt(1 + a * a), rel=1e-12)
    np.testing.assert_allclose(
        float(jax.grad(lambda a: b_dc(a)[0])(a)), (1 + a * a) ** -1.5, rtol=1e-9
    )
