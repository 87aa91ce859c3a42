"""ν-gap: textbook cases, an independent normalized-coprime-factor reference, identities, and
the batched frequency-response kernel against a loop over the exact routine on the UUV."""

import control
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg as sla
from scipy.optimize import minimize_scalar

import jaxmode as jm
from jaxmode.robust._nugap import (
    PoleCounts,
    chordal_distance,
    nugap,
    nugap_frd,
    nugap_population,
    pole_counts,
    shaped_nugap_max,
)
from tests.conftest import random_stable_ss

# --- independent reference: normalized coprime factors from scipy Riccati solutions --------


def _right_graph(A, B, C, D):
    """Normalized right coprime factors G = N M⁻¹ as one system with outputs [N; M].

    Zhou, Doyle & Glover, *Robust and Optimal Control*, Thm. 13.37 (D ≠ 0 form):
    X solves the LQR Riccati equation of cost |Cx + Du|² + |u|², F = −R⁻¹(DᵀC + BᵀX).
    """
    m = B.shape[1]
    R = np.eye(m) + D.T @ D
    X = sla.solve_continuous_are(A, B, C.T @ C, R, s=C.T @ D)
    F = -np.linalg.solve(R, D.T @ C + B.T @ X)
    Rm = np.linalg.inv(sla.sqrtm(R).real)
    return A + B @ F, B @ Rm, np.vstack([C + D @ F, F]), np.vstack([D @ Rm, Rm])


def _left_graph(A, B, C, D):
    """Normalized left coprime factors G = M̃⁻¹ Ñ as one system [Ñ, M̃] (inputs [u; y])."""
    p = C.shape[0]
    Rt = np.eye(p) + D @ D.T
    Z = sla.solve_continuous_are(A.T, C.T, B @ B.T, Rt, s=B @ D.T)
    H = -(Z @ C.T + B @ D.T) @ np.linalg.inv(Rt)
    Rtm = np.linalg.inv(sla.sqrtm(Rt).real)
    return A + H @ C, np.hstack([B + H @ D, H]), Rtm @ C, np.hstack([Rtm @ D, Rtm])


def _fr(sys, w):
    A, B, C, D = sys
    n = A.shape[0]
    X = np.linalg.solve(
        1j * w[:, None, None] * np.eye(n) - A, np.broadcast_to(B, (w.size, *B.shape))
    )
    return C @ X + D


def frd(G, w):
    """``G(jω)`` [n_ω, p, m] by NumPy solves; batched SS gives [batch, n_ω, p, m]. (A jitted,
    vmapped ``jnp.linalg.solve`` can deadlock XLA's CPU pool on 2 cores: see _nugap.SchurSS.)"""
    S = G if isinstance(G, jm.SS) else jm.as_ss(G)
    w = np.asarray(w)
    if S.A.ndim == 3:
        return jnp.stack([frd(S[k], w) for k in range(S.A.shape[0])])
    return jnp.asarray(_fr(tuple(np.asarray(M) for M in S), w))


def nugap_reference(G1, G2):
    """δν = ‖Ñ2 M1 − M̃2 N1‖∞ (slycot ab13dd) if det(G2* G1) ≠ 0 on jℝ and its winding number
    is 0 (Vinnicombe 2001, Def. 3.1 / Thm. 3.5, G_i = [N_i; M_i]), else 1. The winding number
    is the unwrapped phase of det(N2* N1 + M2* M1) on a dense grid: this function is continuous
    on the whole axis (the factors are stable), conjugate-symmetric and real at 0 and ∞."""
    s1 = [np.asarray(M) for M in (G1.A, G1.B, G1.C, G1.D)]
    s2 = [np.asarray(M) for M in (G2.A, G2.B, G2.C, G2.D)]
    p, m = s1[3].shape
    g1, g2 = _right_graph(*s1), _right_graph(*s2)
    w = np.concatenate([[0.0], np.logspace(-6, 6, 30000)])
    d = np.linalg.det(np.conj(np.swapaxes(_fr(g2, w), -1, -2)) @ _fr(g1, w))
    winding = np.sum(np.angle(d[1:] / d[:-1])) * 2 / (2 * np.pi)
    if np.min(np.abs(d)) < 1e-9 or abs(winding) > 0.5:
        return 1.0
    # Ψ = [Ñ2, M̃2] [M1; −N1]
    a, b, c, dd = g1
    g1r = control.ss(a, b, np.vstack([c[p:], -c[:p]]), np.vstack([dd[p:], -dd[:p]]))
    psi = control.ss(*_left_graph(*s2)) * g1r
    # slycot's ab13dd (control.linfnorm) under-reports on a few of these pairs, so the
    # reference is the larger of it and a dense grid refined by Brent's method
    psi_m = (psi.A, psi.B, psi.C, psi.D)
    ws = np.concatenate([[0.0], np.logspace(-5, 5, 4000)])
    sv = np.linalg.svd(_fr(psi_m, ws), compute_uv=False)[:, 0]
    k = int(np.argmax(sv))
    lo, hi = ws[max(k - 1, 0)], ws[min(k + 1, ws.size - 1)]
    res = minimize_scalar(
        lambda x: -np.linalg.svd(_fr(psi_m, np.array([x])), compute_uv=False)[0, 0],
        bounds=(lo, hi),
        method="bounded",
        options={"xatol": 1e-12 * max(hi, 1e-3)},
    )
    return max(float(control.linfnorm(psi)[0]), -res.fun, sv[k])


# --- seeded random pairs ----------------------------------------------------------------------


def _perturb(rng, sys, eps):
    A, B, C, D = (np.array(M) for M in (sys.A, sys.B, sys.C, sys.D))
    return control.ss(
        A + eps * rng.standard_normal(A.shape),
        B + eps * rng.standard_normal(B.shape),
        C + eps * rng.standard_normal(C.shape),
        D + eps * rng.standard_normal(D.shape),
    )


def _transpose(g):
    return control.ss(g.A.T, g.C.T, g.B.T, g.D.T)


def _inverse(g):
    Di = np.linalg.inv(g.D)
    return control.ss(g.A - g.B @ Di @ g.C, g.B @ Di, -Di @ g.C, Di)


def _integrate_first_input(sys):
    m = sys.ninputs
    w = control.ss([[0.0]], np.eye(1, m), np.eye(m, 1), np.diag(np.r_[0.0, np.ones(m - 1)]))
    return sys * w  # integrator on input channel 1


def _make_pairs():
    rng = np.random.default_rng(20260401)
    pairs = []
    for n, p, m in ((2, 1, 1), (3, 2, 2), (3, 3, 2)):
        for kind in ("stable", "unstable", "integrator"):
            for eps in (0.01, 0.05, 0.2, 0.5, 1.0, 2.0):
                base = random_stable_ss(rng, n, m, p)
                if kind == "unstable":  # push the slowest poles into the right half plane
                    lam = np.linalg.eigvals(base.A)
                    base = control.ss(
                        base.A + (0.3 - lam.real.max()) * np.eye(n), base.B, base.C, base.D
                    )
                other = _perturb(rng, base, eps)
                if kind == "integrator":
                    base, other = _integrate_first_input(base), _integrate_first_input(other)
                pairs.append((base, other))
    return pairs


PAIRS = _make_pairs()


@pytest.fixture(scope="module")
def exact_and_reference():
    ours = [nugap(g1, g2) for g1, g2 in PAIRS]
    refs = [nugap_reference(g1, g2) for g1, g2 in PAIRS]
    return ours, refs


# --- tests -----------------------------------------------------------------------------------


def test_matlab_gapmetric_example():
    # MATLAB gapmetric doc: P1 = 1/(s - 0.001), P2 = 1/(s + 0.001) -> nugap 0.0020. The chordal
    # distance is 0.002 / (ω² + 1 + 1e-6), so the supremum is 0.002 / (1 + 1e-6) at ω = 0.
    g1, g2 = control.tf([1.0], [1.0, -0.001]), control.tf([1.0], [1.0, 0.001])
    for a, b in ((g1, g2), (g2, g1)):
        v, w = nugap(a, b)
        assert round(v, 4) == 0.0020
        np.testing.assert_allclose(v, 0.002 / (1 + 1e-6), rtol=1e-9)
        assert w < 1e-6


def test_winding_failure_although_chordal_distance_is_small():
    # 1/(s+10) vs 1/(s-10): κ(ω) = 20 / (ω² + 101) ≤ 20/101 ≈ 0.198, yet δν = 1 because the
    # winding-number condition fails (η(G1) − η(G2) = −1 is not compensated).
    g1, g2 = control.tf([1.0], [1.0, 10.0]), control.tf([1.0], [1.0, -10.0])
    w = jnp.concatenate([jnp.zeros(1), jnp.logspace(-3, 3, 600)])
    kap = chordal_distance(frd(g1, w), frd(g2, w))
    sup_chordal = float(jnp.max(kap))
    value, w_peak = nugap(g1, g2)
    print(f"sup chordal distance = {sup_chordal:.6f}, nu-gap = {value}")
    np.testing.assert_allclose(sup_chordal, 20 / 101, rtol=1e-12)
    assert value == 1.0 and np.isnan(w_peak)
    assert nugap_reference(jm.as_ss(g1), jm.as_ss(g2)) == 1.0
    r = nugap_frd(
        frd(g1, w[1:]), frd(g2, w[1:]), w[1:],
        pole_counts(g1), pole_counts(g2),
    )  # fmt: skip
    assert float(r.value) == 1.0 and not bool(r.winding_ok)


def test_agreement_with_coprime_factor_reference(exact_and_reference):
    ours, refs = exact_and_reference
    assert len(PAIRS) >= 50
    vals = np.array([v for v, _ in ours])
    refs = np.array(refs)
    np.testing.assert_allclose(vals, refs, rtol=1e-6, atol=1e-9)
    # the set exercises both branches, including unstable pairs where the condition holds
    n_unstable_ok = sum(
        1
        for (g1, _), v in zip(PAIRS, vals, strict=True)
        if v < 1 and np.max(np.linalg.eigvals(g1.A).real) > 0
    )
    assert np.sum(vals == 1.0) >= 5 and np.sum(vals < 0.999) >= 30 and n_unstable_ok >= 5


@pytest.mark.parametrize(
    "g1, g2",
    [
        ([1.0], [1.0, 0.0, 1.0]),  # undamped oscillator vs a damped, shifted one
        ([1.0], [1.0, 0.0, 0.0]),  # double integrator vs a perturbed one
        ([2.0], [1.0, 0.0]),  # shared integrator, different gain
    ],
)
def test_imaginary_axis_poles(g1, g2):
    G1 = control.tf(g1, g2)
    den2 = np.array(g2, float) + np.r_[0.0, 0.05, 0.1][: len(g2)]
    G2 = control.tf(np.array(g1) * 1.1, den2)
    for a, b in ((G1, G2), (G2, G1), (G1, G1)):
        v, _ = nugap(a, b)
        ref = nugap_reference(jm.as_ss(a), jm.as_ss(b)) if a is not b else 0.0
        np.testing.assert_allclose(v, ref, rtol=1e-6, atol=1e-9)


def test_identities(exact_and_reference):
    ours, _ = exact_and_reference
    for (g1, g2), (v12, _) in list(zip(PAIRS, ours, strict=True))[::2]:
        assert 0.0 <= v12 <= 1.0
        assert nugap(g1, g1)[0] < 1e-7
        np.testing.assert_allclose(nugap(g2, g1)[0], v12, rtol=1e-7, atol=1e-10)
        np.testing.assert_allclose(
            nugap(_transpose(g1), _transpose(g2))[0], v12, rtol=1e-7, atol=1e-10
        )


def test_inverse_invariance():
    rng = np.random.default_rng(7)
    for p in (1, 2):
        for eps in (0.05, 0.3, 1.0):
            g = random_stable_ss(rng, 3, p, p)
            g = control.ss(g.A, g.B, g.C, g.D + 2.0 * np.eye(p))  # invertible D
            h = _perturb(rng, g, eps)
            np.testing.assert_allclose(
                nugap(_inverse(g), _inverse(h))[0],
                nugap(g, h)[0],
                rtol=1e-7,
                atol=1e-10,
            )


def test_frequency_response_kernel_matches_exact(exact_and_reference):
    # the batched kernel's winding test (phase of det, counts only) against the exact count,
    # and its parabolic peak against the golden-section one, on the same random pairs
    ours, _ = exact_and_reference
    w = jnp.logspace(-5, 5, 4000)
    groups: dict = {}
    for k, (g1, _) in enumerate(PAIRS):
        groups.setdefault((g1.noutputs, g1.ninputs), []).append(k)
    fn = jax.jit(jax.vmap(nugap_frd, in_axes=(0, 0, None, 0, 0)))
    for idx in groups.values():
        G1 = [jm.as_ss(PAIRS[k][0]) for k in idx]  # orders differ within a group
        G2 = [jm.as_ss(PAIRS[k][1]) for k in idx]
        stack = lambda cs: PoleCounts(*(jnp.stack(x) for x in zip(*cs, strict=True)))  # noqa: E731
        res = fn(
            jnp.stack([frd(g, w) for g in G1]),
            jnp.stack([frd(g, w) for g in G2]),
            w,
            stack([pole_counts(g) for g in G1]),
            stack([pole_counts(g) for g in G2]),
        )
        exact = np.array([ours[k][0] for k in idx])
        np.testing.assert_array_equal(np.asarray(res.winding_ok), exact < 1.0)
        np.testing.assert_allclose(np.asarray(res.value), exact, rtol=2e-5, atol=1e-9)


# --- UUV: batched population kernel vs a loop over nugap ------------------------------------


def uuv_corners(rng, n):
    """±30 % corners: the ten hydrodynamic entries of A independently, one factor per thruster
    column with thrusters 2 and 3 sharing one (B keeps rank 2) — ../shared/DESIGN.md."""
    A0, B0 = jm.uuv.A_PAPER, jm.uuv.B_PAPER
    hydro = (A0 != 0) & (np.arange(4)[:, None] < 3)  # row 4 is kinematic (θ' = q)
    assert hydro.sum() == 10
    out = []
    for _ in range(n):
        fa = rng.choice([0.7, 1.3], size=A0.shape)
        f1, f23 = rng.choice([0.7, 1.3], size=2)
        A = np.where(hydro, A0 * fa, A0)
        B = B0 * np.array([f1, f23, f23])
        out.append((A, B))
    return out


@pytest.fixture(scope="module")
def uuv_setup():
    rng = np.random.default_rng(4)
    plants = uuv_corners(rng, 6)
    A0 = jm.uuv.A_PAPER
    flip = np.ones((4, 4))
    flip[2, 2] = -1.0  # negative pitch damping: an unstable pair at 0.31 ± 0.15j
    plants.append((A0 * flip, jm.uuv.B_PAPER))
    plants.append((A0 + 0.06 * np.eye(4), jm.uuv.B_PAPER))  # pitch pair just unstable
    C, D = jm.uuv.C_PAPER, np.zeros((3, 3))
    P = jm.as_ss(jm.uuv.nominal_plant())
    Pi = [jm.ss(A, B, C, D) for A, B in plants]
    thetas = np.vstack(
        [
            jm.uuv.paper_candidates()[[1, 3, 4]],  # K2, K4, K5
            np.r_[jm.uuv.paper_candidates()[1][:2], 0.0, jm.uuv.paper_candidates()[1][3:]],
            rng.uniform(1.0, 500.0, 12),
        ]
    )
    return P, Pi, thetas


def test_population_kernel_matches_loop_over_nugap(uuv_setup):
    P, Pi, thetas = uuv_setup
    w = jnp.logspace(-4, 4, 512)
    P_jw = frd(P, w)
    Pi_ss = jm.SS(*(jnp.stack([getattr(g, f) for g in Pi]) for f in "ABCD"))
    Pi_jw = frd(Pi_ss, w)
    c0, ci = pole_counts(P), pole_counts(Pi_ss)
    assert int(ci.n_rhp[-2]) > 0 and int(ci.n_rhp[-1]) == 2  # two perturbed plants unstable
    weights = jm.PaperWeights()
    fn = jax.jit(lambda th: nugap_population(weights, th, P_jw, Pi_jw, w, c0, ci, batch_size=4))
    # degenerate candidates ride along: they must give finite values in [0, 1], never NaN
    bad = np.stack([np.zeros(12), np.full(12, np.nan), np.full(12, 1e300)])
    values, index = fn(jnp.asarray(np.vstack([thetas, bad])))
    assert np.all(np.isfinite(np.asarray(values))) and np.all((values >= 0) & (values <= 1))
    values, index = values[: len(thetas)], index[: len(thetas)]
    loop = np.zeros((len(thetas), len(Pi)))
    for a, th in enumerate(thetas):
        W1, W2 = weights(jnp.asarray(th))
        Ps = jm.series(jm.series(W1, P), W2)
        for i, g in enumerate(Pi):
            loop[a, i] = nugap(Ps, jm.series(jm.series(W1, g), W2))[0]
    print("max nu-gap per candidate (loop over nugap):", np.round(loop.max(axis=1), 4))
    np.testing.assert_allclose(np.asarray(values), loop.max(axis=1), rtol=1e-4)
    np.testing.assert_array_equal(np.asarray(index), loop.argmax(axis=1))
    # the unstable perturbed plants (last two) pass the winding test with δν < 1 here (the
    # failing branch is checked against the exact count on the random pairs above)
    assert np.any(loop[:, -2:] < 1.0)
    # full-matrix weights give the same numbers as the diagonal fast path
    W1f, W2f = weights.freqresp(jnp.asarray(thetas[1]), w)
    v_full, _ = shaped_nugap_max(P_jw, Pi_jw, w, c0, ci, W1f, W2f)
    np.testing.assert_allclose(float(v_full), float(values[1]), rtol=1e-12)


def test_input_validation():
    g = control.tf([1.0], [1.0, 1.0])
    with pytest.raises(ValueError, match="same I/O sizes"):
        nugap(g, control.ss(-np.eye(2), np.eye(2), np.eye(2), np.zeros((2, 2))))
    with pytest.raises(TypeError, match="G2"):
        nugap(g, "plant")
    with pytest.raises(ValueError, match="omega"):
        nugap(g, g, omega=[3.0, 2.0, 1.0])
    with pytest.raises(ValueError, match="nonzero frequency"):
        pole_counts(control.tf([1.0], [1.0, 0.0, 4.0]))


@pytest.mark.parametrize("shape", [(3, 3), (3, 2), (2, 3), (1, 3), (2, 2)])
def test_pair_arithmetic_chordal_matches_lapack_path(shape):
    """The (re, im)-pair kernel (jaxmode/lti/_pairs.py) against LAPACK QR + eigvalsh, including
    gains up to 1e8 in one direction (an integrator near ω = 0), where a factor of the formed
    Gram matrix I + G*G would lose its unit eigenvalues."""
    rng = np.random.default_rng(7)
    p, m = shape
    n = 400
    G1 = rng.standard_normal((n, p, m)) + 1j * rng.standard_normal((n, p, m))
    G2 = G1 + 10.0 ** rng.uniform(-3, 0.5, (n, 1, 1)) * (
        rng.standard_normal((n, p, m)) + 1j * rng.standard_normal((n, p, m))
    )
    scale = 10.0 ** rng.uniform(0, 8, (n, 1, 1))
    G1[:, :, 0:1] *= scale  # one huge column (input integrator) ...
    G2[:, :, 0:1] *= scale
    fast = np.asarray(chordal_distance(jnp.asarray(G1), jnp.asarray(G2)))
    ref = np.asarray(chordal_distance(jnp.asarray(G1), jnp.asarray(G2), unroll=False))
    assert np.all(np.isfinite(fast))
    # both factorizations are backward stable column by column (error ~ ε‖column‖), so the
    # problem itself is only determined to ~ε·scale: 2e-8 at a gain of 1e8
    tol = 1e-12 + 1e-15 * scale[:, 0, 0]
    assert np.all(np.abs(fast - ref) <= tol), np.max(np.abs(fast - ref) / tol)


def _winding_ok_by_arctan2(re, im, k0, d_axis, d_rhp):
    """Reference of the winding verdict: the sum of the principal phase steps by numpy's
    arctan2 (the form the kernel used before it counted crossings of the negative real axis),
    the ends snapped to their exact limits as in the module notes."""
    inc = np.arctan2(im[1:] * re[:-1] - re[1:] * im[:-1], re[1:] * re[:-1] + im[1:] * im[:-1])
    lo, hi = np.arctan2(im[0], re[0]), np.arctan2(im[-1], re[-1])
    d_hi = np.pi * np.round(hi / np.pi) - hi
    e_lo = lo + k0 * np.pi / 2
    d_lo = e_lo - np.pi * np.round(e_lo / np.pi)
    cond = -(inc.sum() + d_hi + d_lo) / np.pi + 0.5 * d_axis + d_rhp
    return abs(cond) < 0.5


def test_winding_by_crossings_equals_the_arctan2_sum():
    """Random phase walks of every winding from −3 to 3 turns, steps up to 0.95 π, moduli over
    12 decades, some samples exactly on the real axes (with +0.0 and −0.0 imaginary parts),
    and pole counts that shift the verdict: the crossing count gives the arctan2 sum's verdict."""
    from jaxmode.robust._nugap import _winding_ok_from_phase

    rng = np.random.default_rng(5)
    fn = jax.jit(lambda re, im, c1, c2: _winding_ok_from_phase(jm.lti._pairs.Cx(re, im), c1, c2))
    n, verdicts = 256, []
    for trial in range(300):
        turns = rng.integers(-3, 4) if trial % 2 else 0
        steps = rng.uniform(-0.95, 0.95, n - 1) * np.pi
        steps += (2 * np.pi * turns - steps.sum()) / (n - 1)
        steps = np.clip(steps, -0.95 * np.pi, 0.95 * np.pi)
        phi = rng.uniform(-np.pi, np.pi) + np.concatenate([[0.0], np.cumsum(steps)])
        if trial % 3 == 0:  # snap some samples to a multiple of π/2 (on an axis)
            k = rng.choice(n, 4, replace=False)
            phi[k] = np.pi / 2 * np.round(phi[k] / (np.pi / 2))
            if np.max(np.abs(np.diff(phi))) > 0.97 * np.pi:  # a step of ~π: grid unresolved,
                continue  # where the two sums may differ by 2π (documented)
        r = 10.0 ** rng.uniform(-6, 6, n)
        re, im = r * np.cos(phi), r * np.sin(phi)
        on_axis = np.abs(im) < 1e-9 * r
        im[on_axis] = np.where(rng.random(on_axis.sum()) < 0.5, 0.0, -0.0)
        re[np.abs(re) < 1e-9 * r] = 0.0
        (rhp1, rhp2), (axis1, axis2) = rng.integers(0, 3, 2), rng.integers(0, 2, 2)
        if trial % 2 == 0:  # equal counts: no net winding is the verdict's pass case
            rhp2, axis2 = rhp1, axis1
        c1 = PoleCounts(n_rhp=jnp.asarray(rhp1), n_axis=jnp.asarray(axis1))
        c2 = PoleCounts(n_rhp=jnp.asarray(rhp2), n_axis=jnp.asarray(axis2))
        want = _winding_ok_by_arctan2(re, im, axis1 + axis2, axis1 - axis2, rhp1 - rhp2)
        got = bool(fn(jnp.asarray(re), jnp.asarray(im), c1, c2))
        verdicts.append(want)
        assert got == want, (trial, turns)
    assert len(verdicts) > 250 and 0.2 < np.mean(verdicts) < 0.8  # both verdicts occur
    # an end point on the negative real axis with −0.0 or +0.0 imaginary part, the walk
    # entering or leaving the lower half plane there (arctan2 gives −π for −0.0, π for +0.0)
    t = np.linspace(0.0, 1.0, 64)
    for sign in (-0.0, 0.0):
        for leave in (True, False):
            phi = np.pi + (np.pi / 2) * (-t if leave else t)  # π → π/2 or π → 3π/2
            re, im = np.cos(phi), np.sin(phi)
            im[0] = sign
            for flip in (False, True):  # the same point at the high end of the grid
                r, i = (re[::-1].copy(), im[::-1].copy()) if flip else (re, im)
                for rhp2 in (0, 1):
                    c1 = PoleCounts(n_rhp=jnp.asarray(0), n_axis=jnp.asarray(0))
                    c2 = PoleCounts(n_rhp=jnp.asarray(rhp2), n_axis=jnp.asarray(0))
                    want = _winding_ok_by_arctan2(r, i, 0, 0, -rhp2)
                    got = bool(fn(jnp.asarray(r), jnp.asarray(i), c1, c2))
                    assert got == want, (sign, leave, flip, rhp2)


def test_a_caller_grid_through_poles_on_the_axis():
    # a review (2026-12-24): a grid the caller gives with ω = 0 for an integrator, or a point
    # on an undamped mode, sampled G where it is infinite and returned 1. Closed form for
    # 1/s against 1.1/s: κ(ω)² = 0.01 ω² / ((ω² + 1)(ω² + 1.21)), largest at ω² = 1.1, where
    # κ = 1/21 (S&P's SISO chordal distance)
    import control

    from jaxmode import nugap

    g1, g2 = control.tf([1.0], [1.0, 0.0]), control.tf([1.1], [1.0, 0.0])
    v, w = nugap(g1, g2, omega=np.linspace(0.0, 10.0, 101))
    assert v == pytest.approx(1.0 / 21.0, rel=1e-9) and w == pytest.approx(np.sqrt(1.1), rel=1e-6)
    # an undamped mode at ω = 1, a point of the caller's grid: the same value as the default
    # grid (which steps off the pole itself)
    h1, h2 = control.tf([1.0], [1.0, 0.0, 1.0]), control.tf([1.0], [1.0, 0.1, 1.2])
    v_user, _ = nugap(h1, h2, omega=np.linspace(0.0, 10.0, 1001))
    v_default, _ = nugap(h1, h2)
    assert 0.2 < v_user < 1.0 and v_user == pytest.approx(v_default, rel=1e-9)


def test_default_grid_reaches_a_slow_genuine_pole():
    # a review (2026-12-24): the default grid started at 1e-8 of the fastest pole, so a
    # lightly damped notch at 1e-4 rad/s beside a lag at 1e5 rad/s lay below it (0.333
    # against 0.885). A pole that slow now sets the start when its condition number says it
    # is genuine (a double integrator's split Jordan block does not: benchmarks.verify's
    # nugap check, 283 of 300 and 17 known defects, before and after). Reference: the
    # grid-free brackets of nugap_certify (Hamiltonian level sets)
    w0 = 1e-4
    notch = control.tf([1.0, 2 * 0.01 * w0, w0**2], [1.0, 2 * 0.5 * w0, w0**2])
    lag = control.tf([1.0], [1e-5, 1.0])
    ref = jm.nugap_certify(notch * lag, [2.0 * lag])
    assert ref.proven and ref.value > 0.88
    v, w = jm.nugap(notch * lag, 2.0 * lag)
    assert v == pytest.approx(ref.value, rel=1e-8) and w == pytest.approx(w0, rel=0.05)
    # the same with a repeated (defective) pole at −1e-4, ζ = 1: each copy's condition number
    # is infinite, the cluster's mean is not (a second review, the same day: 0.333 here)
    crit = control.tf([1.0, 2 * 0.01 * w0, w0**2], [1.0, 2 * w0, w0**2])
    ref2 = jm.nugap_certify(crit * lag, [2.0 * lag])
    assert jm.nugap(crit * lag, 2.0 * lag)[0] == pytest.approx(ref2.value, rel=1e-8)
    # a split Jordan block at 0 is not trusted: its eigenvalues are rounding, cond ~ 1/√ε
    from jaxmode.robust._nugap import _pole_classes

    def _well_conditioned_poles(S):
        lam, genuine, _ = _pole_classes(S)
        return np.abs(lam[genuine])

    T = np.array([[1.1, -2.3], [0.7, 3.1]])
    A = T @ np.array([[0.0, 1.0], [0.0, 0.0]]) @ np.linalg.inv(T)
    assert np.all(np.abs(np.linalg.eigvals(A)) > 1e-9)  # ±2.8e-9 from rounding
    dbl = jm.ss(A, T @ [[0.0], [1.0]], np.array([[1.0, 0.0]]) @ np.linalg.inv(T), [[0.0]])
    assert _well_conditioned_poles(jm.as_ss(dbl)).size == 0
    assert _well_conditioned_poles(jm.as_ss(control.ss(notch * lag))).size == 3


@pytest.mark.parametrize("seed", range(6))
def test_double_integrator_in_a_random_basis_matches_its_modal_form(seed):
    # A double pole at 0 written in a non-modal basis: rounding splits the Jordan block into
    # eigenvalues ±~1e-8, and G(jω) among them is rounding. nugap gave 0.99 where the
    # reference is 0.011, and κ = 1 at ω = 0 or 1e-8 rad/s, on 17 of benchmarks.verify's 300
    # systems (until 2026-12-24). Reference: benchmarks.verify's ν-gap of the same pair in
    # modal form (an exact Jordan block), from scipy's normalized coprime factors on a dense
    # grid with the winding test; and nugap of the modal pair.
    from benchmarks.verify import nugap_reference

    rng = np.random.default_rng(seed)
    p = m = 1 + seed % 2
    J = sla.block_diag([[0.0, 1.0], [0.0, 0.0]], np.diag(-rng.uniform(0.3, 3.0, 2)))
    Bj, Cj = rng.standard_normal((4, m)), rng.standard_normal((p, 4))
    D = rng.standard_normal((p, m)) * (seed % 3 == 0)
    Bj2 = Bj + 0.05 * rng.standard_normal(Bj.shape)
    Cj2 = Cj + 0.05 * rng.standard_normal(Cj.shape)
    T = rng.standard_normal((4, 4)) + 2.0 * np.eye(4)
    Ti = np.linalg.inv(T)
    A = T @ J @ Ti
    lam = np.linalg.eigvals(A)
    assert np.min(np.abs(lam)) > 1e-12  # the block is split: no exact zero eigenvalue
    v, w = jm.nugap(jm.ss(A, T @ Bj, Cj @ Ti, D), jm.ss(A, T @ Bj2, Cj2 @ Ti, D))
    v_modal, _ = jm.nugap(jm.ss(J, Bj, Cj, D), jm.ss(J, Bj2, Cj2, D))
    ref, dmin = nugap_reference(control.ss(J, Bj, Cj, D), control.ss(J, Bj2, Cj2, D))
    assert dmin > 1e-3  # the reference's winding verdict is not decided by rounding
    assert v == pytest.approx(v_modal, abs=1e-8)
    assert ref - 1e-12 <= v <= ref + 1e-5
    # a peak that is genuine, not among the split poles: at ω = 0 (the graphs' limit) or
    # above them; nan where the winding condition fails (in the reference too). Before the
    # fix, seeds 1 and 5 peaked at 3.0e-8 and 5.0e-8 rad/s, 0.2523 and 0.0496 against the
    # reference's 0.2224 and 0.0370
    assert np.isnan(w) if ref == 1.0 else (w == 0.0 or w > 1e-5)


def test_peak_frequency_is_never_negative():
    # a chordal peak at ω = 0 refined on the first (linear) interval: the parabola's vertex
    # fell below 0 and nugap reported ω = −3.0e-9 rad/s (13 of benchmarks.verify's 300 systems)
    A1 = [[-0.05266900910346955, -0.31197710068796364], [1.202587018057433, -1.3605526774128256]]
    A2 = [[-0.0516632564584559, -0.36129187087212306], [1.2674807590957742, -1.3430528736901186]]
    G1 = jm.ss(
        A1,
        [[0.03977351326601446], [0.3461098604958044]],
        [[0.23159282425337283, -0.5623656792066868]],
        [[0.0]],
    )
    G2 = jm.ss(
        A2,
        [[0.1345059187654414], [0.3260636603879211]],
        [[0.15819798266461832, -0.5688773449434551]],
        [[0.0]],
    )
    v, w = jm.nugap(G1, G2)
    assert w == 0.0 and v == pytest.approx(0.0705665115249224, rel=1e-9)
    assert v == pytest.approx(float(chordal_distance(jm.dcgain(G1), jm.dcgain(G2))), rel=1e-12)


@pytest.mark.parametrize("shape", [(1, 1), (2, 2), (3, 2), (2, 3), (3, 3), (4, 4), (9, 9)])
def test_graph_determinant_has_the_phase_of_det_i_plus(shape):
    # nugap_frd's winding phase comes from det(Q2* Q1) of orthonormal graph bases, not from
    # det(I + G2* G1) itself: the same phase (the factors between them are real positive)
    from jaxmode.robust._nugap import _graph_det

    rng = np.random.default_rng(sum(shape))
    p, m = shape
    G1 = rng.standard_normal((5, p, m)) + 1j * rng.standard_normal((5, p, m))
    G2 = G1 + 0.3 * (rng.standard_normal((5, p, m)) + 1j * rng.standard_normal((5, p, m)))
    f = np.linalg.det(np.eye(m) + np.conj(np.swapaxes(G2, -1, -2)) @ G1)
    g = np.asarray(_graph_det(jnp.asarray(G1), jnp.asarray(G2)))
    np.testing.assert_allclose(np.angle(g / f), 0.0, atol=1e-12)
    # |det(Q2* Q1)|: the product of the cosines of the principal angles (numpy's QR)
    k = min(p, m)
    # for m > p the graphs of G2*, G1* (Sylvester)
    H = lambda X: np.conj(np.swapaxes(X, -1, -2))  # noqa: E731
    A1, A2 = (G1, G2) if m <= p else (H(G2), H(G1))
    eye = np.broadcast_to(np.eye(k), (5, k, k))
    Q1 = np.linalg.qr(np.concatenate([eye, A1], axis=-2))[0]
    Q2 = np.linalg.qr(np.concatenate([eye, A2], axis=-2))[0]
    cos = np.linalg.svd(np.conj(np.swapaxes(Q2, -1, -2)) @ Q1, compute_uv=False)
    np.testing.assert_allclose(np.abs(g), np.prod(cos, axis=-1), rtol=1e-12)


def test_graph_determinant_keeps_its_phase_at_a_low_rank_high_gain():
    # a 2 × 2 response ~1e9 of rank one (a double integrator in one direction, at 1e-4 rad/s):
    # det(I + G2* G1) ~ 1e18 from 1e36-sized products is rounding in float64 (its sign flipped
    # between grid points: nugap_frd gave 1 for 0.012, benchmarks.verify). Reference: mpmath,
    # 50 digits, on the same float64 entries
    import mpmath

    from jaxmode.robust._nugap import _graph_det

    rng = np.random.default_rng(3)
    u, v = rng.standard_normal((2, 1)), rng.standard_normal((1, 2))
    G1 = 1e9 * (u @ v) + rng.standard_normal((2, 2)) + 1j * rng.standard_normal((2, 2))
    G2 = G1 + 0.05 * (rng.standard_normal((2, 2)) + 1j * rng.standard_normal((2, 2)))
    with mpmath.workdps(50):
        M1, M2 = (mpmath.matrix([[mpmath.mpc(complex(x)) for x in r] for r in G]) for G in (G1, G2))
        exact = complex(mpmath.det(mpmath.eye(2) + M2.H * M1))
    g = complex(_graph_det(jnp.asarray(G1[None]), jnp.asarray(G2[None]))[0])
    assert abs(np.angle(g / exact)) < 1e-6
    f = np.linalg.det(np.eye(2) + G2.conj().T @ G1)  # the direct product loses it
    assert abs(f - exact) > 1e-3 * abs(exact)


def test_slow_integrators_cross_over_on_the_grid():
    # k/s and 2k/s (with a lag at 1e3 rad/s): κ = k ω / √((ω² + k²)(ω² + 4k²)) peaks at 1/3 at
    # ω = √2 k (closed form). With k = 1e-7 the default grid started at 1e-8 of the fastest
    # pole and gave 0.098; the zeros ±√2 k of det(I + G2~ G1), genuine by their condition
    # numbers, now set the start as slow poles do (a review, 2026-12-24)
    k = 1e-7
    v, w = jm.nugap(control.tf([k * 1e3], [1, 1e3, 0]), control.tf([2 * k * 1e3], [1, 1e3, 0]))
    assert v == pytest.approx(1 / 3, rel=1e-8) and w == pytest.approx(np.sqrt(2) * k, rel=1e-3)


def test_two_realizations_of_one_plant_with_a_slow_pole():
    # one 2 × 2 transfer function (poles −1.1e-7 and −320 rad/s) in two bases: δν is ~0.
    # det(I + G2~ G1) has a mirror pair of zeros within rounding of the axis (±7e-7 j, 3e-14
    # off it): nugap(G1, G2) reads them as on the axis and says 1, the safe error (counting
    # them either side turned a true 1 into 0.913 elsewhere; a review, 2026-12-24), and
    # nugap_certify no longer calls that 1 proven. Which order's zeros come out decided (then
    # ~0) depends on the CPU's rounding: the machine of 2026-12-24 decided G2 → G1, an AVX-512
    # machine of the same day neither. Either answer is ~0 or the safe 1, never one between,
    # and a 1 is never called proven
    A = np.diag([-1.1081743735023419e-07, -3.2045706544065860e02])
    B = np.array(
        [[0.2284654457079825, 0.11266938480610143], [-0.5082536014848729, -0.29868210051896954]]
    )
    C = np.array(
        [
            [-5.0779508778645351e-08, -2.1752314406407606e02],
            [1.4340316814660791e-07, -6.4358731585351620e02],
        ]
    )
    T1 = np.array(
        [[1.346002259006144, -1.1777422636643677], [-0.7862472635332998, 2.420888241506915]]
    )
    T2 = np.array([[2.129736175536615, 0.027185609827515], [1.5396665273911485, 4.133976480887879]])
    G1, G2 = (
        jm.ss(T @ A @ np.linalg.inv(T), T @ B, C @ np.linalg.inv(T), np.zeros((2, 2)))
        for T in (T1, T2)
    )
    for Ga, Gb in ((G1, G2), (G2, G1)):
        v = jm.nugap(Ga, Gb)[0]
        assert v == 1.0 or v < 1e-6
        cert = jm.nugap_certify(Ga, [Gb])
        assert cert.bound < 1e-6 if cert.proven else cert.bound == 1.0 or cert.bound < 1e-6


@pytest.mark.parametrize("seed", [3, 9, 11])
def test_triple_integrator_in_a_random_basis_matches_its_modal_form(seed):
    # a Jordan block of order 3 at 0 splits by ε^(1/3) ≈ 6e-6; with the grid two decades above
    # the split, κ there was 1e-6..3e-5 too high (a review, 2026-12-24; seed 11: 4.8e-6 above
    # the reference at 2.7e-4 rad/s, where its peak is the limit ω → 0): SPLIT_GAP
    from benchmarks.verify import nugap_reference

    rng = np.random.default_rng(100 + seed)
    J = sla.block_diag(np.diag([1.0, 1.0], 1), np.diag(-rng.uniform(0.3, 3.0, 2)))
    Bj, Cj = rng.standard_normal((5, 2)), rng.standard_normal((2, 5))
    Bj2 = Bj + 0.05 * rng.standard_normal(Bj.shape)
    Cj2 = Cj + 0.05 * rng.standard_normal(Cj.shape)
    T = rng.standard_normal((5, 5)) + 2.0 * np.eye(5)
    Ti = np.linalg.inv(T)
    A, D = T @ J @ Ti, np.zeros((2, 2))
    v, _ = jm.nugap(jm.ss(A, T @ Bj, Cj @ Ti, D), jm.ss(A, T @ Bj2, Cj2 @ Ti, D))
    ref, dmin = nugap_reference(control.ss(J, Bj, Cj, D), control.ss(J, Bj2, Cj2, D))
    assert dmin > 1e-3
    assert ref - 1e-9 <= v <= ref + 1e-6


def test_a_non_normal_realization_is_no_split_block():
    # 1/((s + 1)(s + 2)) as a triangular realization with a 1e8 coupling: its poles lie within
    # their first-order error bounds of 0, yet float64 evaluates the response correctly. Read as
    # a split zero block, the grid started at 1e4 rad/s: 1.25e-7 against 0.0788 (a review,
    # 2026-12-24). Reference: the same pair with G1 in modal form (closed-form poles)
    G2 = control.tf([1.5], [1.0, 3.5, 3.0])  # 1.5 / ((s + 1.5)(s + 2))
    G1m = control.ss(np.diag([-1.0, -2.0]), [[1.0], [-1.0]], [[1.0, 1.0]], [[0.0]])
    ref, w_ref = jm.nugap(G1m, G2)
    for K in (1e6, 3e7, 1e8):
        G1 = control.ss([[-1.0, K], [0.0, -2.0]], [[0.0], [1.0 / K]], [[1.0, 0.0]], [[0.0]])
        v, w = jm.nugap(G1, G2)
        assert v == pytest.approx(ref, rel=1e-7) and w == pytest.approx(w_ref, rel=1e-3)
    assert ref == pytest.approx(0.078810718, abs=1e-9)


def test_pole_counts_of_a_split_triple_integrator():
    # the split cluster of a triple integrator reaches |λ| ~ 3.5e-5, and a complex member of
    # it was taken for an undamped oscillator: pole_counts raised (a review, 2026-12-24)
    rng = np.random.default_rng(7)
    J = sla.block_diag(np.diag([1.0, 1.0], 1), np.diag([-2.0, -0.7]))
    T = rng.standard_normal((5, 5)) + 2.0 * np.eye(5)
    A = T @ J @ np.linalg.inv(T)
    G = jm.ss(A, T @ rng.standard_normal((5, 2)), rng.standard_normal((2, 5)) @ np.linalg.inv(T))
    c = jm.pole_counts(G)
    assert int(c.n_axis) == 3 and int(c.n_rhp) == 0
