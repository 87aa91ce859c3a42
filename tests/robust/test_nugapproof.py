"""The grid-free brackets of robust._nugapproof against analytic values, slycot's AB13DD, the
chordal distance written out, MATLAB's documented ν-gap and the pipeline's ν-gap stage."""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.linalg as sla

import jaxmode as jm
from jaxmode.robust._margin import _hinf_norm
from jaxmode.robust._nugapproof import (
    _psi,
    hinf_bracket,
    ncfmargin_certify,
    nugap_certify,
)
from tests.conftest import random_stable_ss


def _np(sys):
    s = control.ss(sys)
    return s.A, s.B, s.C, s.D


@pytest.mark.parametrize("zeta", [0.3, 0.01, 1e-4])
def test_resonant_peak_analytic(zeta):
    # ω_n² / (s² + 2ζω_n s + ω_n²): |G|² = ω_n⁴ / ((ω_n² − ω²)² + 4ζ²ω_n²ω²) peaks where the
    # denominator's derivative in ω² vanishes, ω² = ω_n² (1 − 2ζ²), at 1 / (2ζ √(1 − ζ²)).
    # At ζ = 1e-4 the peak is 2e-4 wide in ω: a 4 097-point log grid over 7 decades steps 0.4 %
    wn = 3.0
    b = hinf_bracket(*_np(control.tf([wn**2], [1.0, 2 * zeta * wn, wn**2])), rtol=1e-9)
    peak = 1.0 / (2 * zeta * np.sqrt(1 - zeta**2))
    assert b.proven
    assert b.lower <= peak * (1 + 1e-9) and b.upper >= peak * (1 - 1e-12)
    assert b.upper <= b.lower * (1 + 2e-9) + 1e-15
    assert b.omega == pytest.approx(wn * np.sqrt(1 - 2 * zeta**2), rel=1e-4)
    grid = np.logspace(-3, 4, 4097)
    on_grid = np.abs(wn**2 / (wn**2 - grid**2 + 2j * zeta * wn * grid)).max()
    if zeta < 1e-3:
        assert on_grid < 0.5 * b.lower  # what a grid misses, the bracket does not


def test_bracket_contains_slycot_ab13dd(rng):
    for _ in range(25):
        n, m, p = (int(x) for x in rng.integers(1, 7, 3))
        A, B, C, D = _np(random_stable_ss(rng, n, m, p))
        ref, _ = _hinf_norm(A, B, C, D)  # SLICOT AB13DD, tolerance 1e-10
        b = hinf_bracket(A, B, C, D)
        assert b.proven
        assert b.lower <= ref * (1 + 1e-8) and b.upper >= ref * (1 - 1e-8)
        assert b.upper <= b.lower * (1 + 2e-6) + 1e-15


def test_bracket_input_errors():
    with pytest.raises(ValueError, match="not stable"):
        hinf_bracket([[1.0]], [[1.0]], [[1.0]], [[0.0]])
    with pytest.raises(ValueError, match="not stable"):
        hinf_bracket([[0.0]], [[1.0]], [[1.0]], [[0.0]])  # an integrator: the norm is infinite
    b = hinf_bracket(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), [[3.0, 4.0]])
    assert (b.lower, b.upper) == (5.0, 5.0)  # a static gain


def _chordal(P1, P2):
    """Vinnicombe 2001, eq. 3.6, with matrix square roots (scipy)."""
    p, m = P1.shape
    L = sla.sqrtm(np.linalg.inv(np.eye(p) + P2 @ P2.conj().T))
    R = sla.sqrtm(np.linalg.inv(np.eye(m) + P1.conj().T @ P1))
    return np.linalg.norm(L @ (P2 - P1) @ R, 2)


def _fr(S, w):
    A, B, C, D = S
    return C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B) + D


def test_psi_singular_value_is_the_chordal_distance(rng):
    # MIMO, non-square, one plant unstable and one with an integrator
    for _ in range(6):
        p, m = (int(x) for x in rng.integers(1, 4, 2))
        G1 = _np(random_stable_ss(rng, 4, m, p))
        A2, B2, C2, D2 = _np(random_stable_ss(rng, 3, m, p))
        A2 = A2 + 0.5 * np.abs(np.linalg.eigvals(A2).real).max() * np.eye(3) * rng.integers(0, 2)
        Ai = np.zeros((1, 1))
        G2 = (
            sla.block_diag(A2, Ai),
            np.vstack([B2, np.ones((1, m))]),
            np.hstack([C2, np.ones((p, 1))]),
            D2,
        )
        Psi = _psi(G1, G2)
        for w in (1e-3, 0.37, 2.0, 55.0):
            sv = np.linalg.norm(_fr(Psi, w), 2)
            assert sv == pytest.approx(_chordal(_fr(G1, w), _fr(G2, w)), abs=1e-10)


def test_nugap_textbook_and_matlab():
    # δν(1/s, 1/(s+a)): κ(ω) = a / √((1 + ω²)(1 + a² + ω²)), largest at ω = 0 (written out
    # from eq. 3.6), which no grid reaches
    for a in (0.5, 0.05):
        c = nugap_certify(control.tf([1.0], [1.0, 0.0]), [control.tf([1.0], [1.0, a])])
        assert c.proven and c.omega == 0.0
        assert c.value == pytest.approx(a / np.sqrt(1 + a**2), rel=1e-12)
    # MATLAB gapmetric documentation: 1/(s − 0.001) and 1/(s + 0.001) are 0.0020 apart
    c = nugap_certify(control.tf([1.0], [1.0, -0.001]), [control.tf([1.0], [1.0, 0.001])])
    assert c.proven and round(c.value, 4) == 0.002 and c.bound <= 0.002 * (1 + 3e-6)
    # a stable and an unstable pole at 10: the winding condition fails, δν = 1
    c = nugap_certify(
        control.tf([1.0], [1.0, 10.0]),
        [control.tf([1.0], [1.0, -10.0]), control.tf([1.0], [1.0, 11.0])],
    )
    assert c.value == 1.0 and c.bound == 1.0 and c.plant == 0 and np.isnan(c.omega)
    assert list(c.winding_ok) == [False, True] and 0 < c.per_plant[1] < 0.1


def test_nugap_certify_brackets_jaxmode_nugap(rng):
    G1 = random_stable_ss(rng, 4, 2, 2)
    others = [
        control.ss(G1.A + 0.2 * rng.standard_normal((4, 4)), G1.B, G1.C, G1.D) for _ in range(5)
    ]
    c = nugap_certify(G1, others)
    for i, G2 in enumerate(others):
        v, _ = jm.nugap(G1, G2)  # grid + golden section from the state space
        if c.winding_ok[i]:
            assert c.per_plant[i] >= v - 1e-9 and c.bound >= v
            assert c.per_plant[i] == pytest.approx(v, abs=1e-7)
        else:
            assert v == 1.0
    assert c.value == max(c.per_plant)


def test_nugap_certify_input_errors():
    with pytest.raises(ValueError, match="empty"):
        nugap_certify(control.tf([1.0], [1.0, 1.0]), [])
    with pytest.raises(ValueError, match=r"G2s\[1\] is 2x1"):
        nugap_certify(
            control.tf([1.0], [1.0, 1.0]),
            [control.tf([1.0], [1.0, 2.0]), control.ss(-np.eye(1), [[1.0]], [[1.0], [1.0]], 0)],
        )
    with pytest.raises(TypeError, match="G2s"):
        nugap_certify(control.tf([1.0], [1.0, 1.0]), ["not a system"])


def test_ncfmargin_certify_brackets_ncfmargin(rng):
    n_ok = 0
    for _ in range(20):
        P = random_stable_ss(rng, 3, 2, 2)
        K = control.ss([], [], [], 0.3 * rng.standard_normal((2, 2)))
        b, _ = jm.ncfmargin(P, K)  # AB13DD on the same four block
        cert = ncfmargin_certify(P, K)
        if b == 0.0:
            assert cert.lower == cert.upper == 0.0 and np.isnan(cert.omega)
            continue
        n_ok += 1
        assert cert.proven and cert.lower <= b * (1 + 1e-8) and cert.upper >= b * (1 - 1e-8)
        assert cert.upper <= cert.lower * (1 + 3e-6)
    assert n_ok >= 10
    # unstable loop: 1/(s − 1) with u = −0.5 y
    cert = ncfmargin_certify(control.tf([1.0], [1.0, -1.0]), 0.5)
    assert (cert.lower, cert.upper, cert.proven) == (0.0, 0.0, False)


def test_factors_not_normalized_prove_nothing():
    # a review (2026-12-24): for a plant of gain up to 1e13 with lightly damped zeros at 1e-4
    # rad/s, the Riccati solutions left the coprime factors far from normalized, σ̄(Ψ) reached
    # 1.898 (it is ≤ 1 for normalized factors), and the certificate claimed δν = 1 "proven".
    # The chordal distance there is 0.705 (jaxmode.nugap, its default grid and a dense one
    # of 20 001 points agree). Such a bracket now proves nothing
    w0 = 1e-4
    H = control.tf([2.0], [1.0, 3.0, 2.0]) * control.tf([1.0], [1e-5, 1.0])
    G1 = 1e8 * control.tf([1.0, 2 * 0.01 * w0, w0**2], [1.0]) * H
    G2 = 1e8 * control.tf([1.0, 2 * 0.5 * w0, w0**2], [1.0]) * H
    c = jm.nugap_certify(G1, [G2])
    assert not c.proven
    v, _ = jm.nugap(G1, G2)
    assert v == pytest.approx(jm.nugap(G1, G2, omega=np.logspace(-9, 9, 20001))[0], rel=1e-6)
    assert 0.70 < v < 0.71


def test_a_split_double_integrator_proves_nothing():
    # a SISO double integrator in two random bases (poles split off 0 by rounding, ±~1e-8):
    # nugap_certify "proved" δν ≤ 0.528633 where the ν-gap of these float64 matrices is
    # 0.528766 (jm.nugap, the coprime-factor reference of benchmarks.verify on the modal form,
    # mpmath on the stored matrices; a review, 2026-12-24). The Riccati factors lose digits
    # with poles within rounding of the axis, so no proof is claimed; the modal pair is proven

    J = np.array([[0.0, 1.0], [0.0, 0.0]])
    D = np.array([[1.0933040057775474]])
    B1, C1 = (
        np.array([[0.5190817873516882], [-0.0025525943460012208]]),
        np.array([[-0.13141742869926645, -0.3451078199337533]]),
    )
    B2, C2 = (
        np.array([[0.49743286799378966], [-0.033866565580579704]]),
        np.array([[-0.14815927771979048, -0.34553176261937174]]),
    )
    T1 = np.array(
        [[3.1425687269229474, 0.5560215511199352], [-1.6525211010741434, -0.3024400990018048]]
    )
    T2 = np.array(
        [[2.8780470035013144, 1.4921246337787286], [-0.3751952865311596, 2.535797042025096]]
    )

    def in_basis(B, C, T):
        Ti = np.linalg.inv(T)
        return control.ss(T @ J @ Ti, T @ B, C @ Ti, D)

    G1, G2 = in_basis(B1, C1, T1), in_basis(B2, C2, T2)
    assert not jm.nugap_certify(G1, [G2]).proven
    assert jm.nugap(G1, G2)[0] == pytest.approx(0.528765732, abs=1e-8)
    modal = jm.nugap_certify(control.ss(J, B1, C1, D), [control.ss(J, B2, C2, D)])
    assert modal.proven and modal.value - 1e-9 <= 0.528765732 <= modal.bound


def test_factors_that_are_not_inner_prove_nothing():
    # a slow pole beside a fast one (−6.6e-7 and −442 rad/s), SISO, random bases: scipy's
    # Riccati solutions gave coprime factors that are not inner to working accuracy, and a
    # bracket [0.96731, 0.96731] was "proven" where the ν-gap is 0.969186 (the modal form,
    # benchmarks.verify's reference, mpmath on the stored matrices; a review, 2026-12-24).
    # The factors' singular values are now checked on a grid: not 1 to 1e-8, no proof
    A1 = np.diag([-6.598830307153349e-07, -4.416976753173733e02])
    B1, C1 = (
        np.array([[1.20882837497676], [-1.0075624536548788]]),
        np.array([[-3.9317109294450856e-07, 1.1139283192267277e02]]),
    )
    A2 = np.diag([-6.276802225590646e-07, -4.465722370613995e02])
    B2, C2 = (
        np.array([[1.2033950854921687], [-0.9891646055169195]]),
        np.array([[-7.1051799729624929e-02, 1.1140545186664517e02]]),
    )
    D1, D2 = np.zeros((1, 1)), np.array([[0.00632307288781292]])
    T1 = np.array(
        [[0.2962857823207732, 0.46132694084477743], [0.3477560405742926, 0.9508648946582714]]
    )
    T2 = np.array(
        [[0.7415609239687513, 0.2500827203251652], [-0.15061555116968708, 2.100541083033469]]
    )

    def in_basis(A, B, C, D, T):
        Ti = np.linalg.inv(T)
        return control.ss(T @ A @ Ti, T @ B, C @ Ti, D)

    cert = jm.nugap_certify(in_basis(A1, B1, C1, D1, T1), [in_basis(A2, B2, C2, D2, T2)])
    assert not cert.proven
    modal = jm.nugap_certify(control.ss(A1, B1, C1, D1), [control.ss(A2, B2, C2, D2)])
    assert modal.proven and modal.value - 1e-9 <= 0.969186057 <= modal.bound
