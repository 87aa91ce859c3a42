"""Loop-shaping synthesis against published numbers and independent python-control/slycot checks."""

import control
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxmode as jm
from jaxmode.plants import uuv
from jaxmode.robust._lsdp import Reason
from tests.conftest import uuv_problem

# Paper Table IV, RRNC column = γ_min (K3 from the unrounded parameters, see DESIGN.md)
GAMMA_MIN_TABLE_IV = [2.2674, 2.8948, 2.3021, 1.9136, 2.3915]
# DESIGN.md: b(Ps, K∞) at γ = 1.1 γ_min for K1..K5 (3 decimals)
MARGIN_DESIGN = [0.403, 0.316, 0.398, 0.477, 0.382]


def _uuv_thetas():
    """K1..K5, then K2 with θ7 = 0 (integrator gain), θ8 = 0 (zero cancels the integrator),
    θ12 = 0 (θ not fed back: no reference DC gain)."""
    th = uuv.paper_candidates()
    bad = np.repeat(th[1:2], 3, axis=0)
    bad[0, 6] = bad[1, 7] = bad[2, 11] = 0.0
    return np.concatenate([th, bad])


@pytest.fixture(scope="module")
def uuv_batch():
    # the pipeline's own batched synthesis (Problem.synthesize: vmap of jm.synthesize with the
    # default factor 1.1 and track (2,)) at its 8-row chunk, the program test_simulate,
    # test_ess and the quick generation benchmark run too: compiled once in the suite and
    # loaded from the persistent cache by the other processes
    prob = uuv_problem()
    return prob.data.plant, jax.device_get(prob.synthesize(_uuv_thetas()))


def _pick(tree, k):
    return jax.tree_util.tree_map(lambda v: np.asarray(v)[k], tree)


def _b_slycot(Gs: control.StateSpace, Kpos: control.StateSpace) -> float:
    """b(G, K) for positive feedback from python-control: the LFT of [y; u] w.r.t. [d1; d2]
    (y = G(u + d2) + d1, u = K y), its stability from poles, its H∞ norm by slycot ab13dd."""
    n, p, m = Gs.nstates, Gs.noutputs, Gs.ninputs
    A, B, C, D = Gs.A, Gs.B, Gs.C, Gs.D
    Baug = np.hstack([np.zeros((n, p)), B, B])
    Caug = np.vstack([C, np.zeros((m, n)), C])
    Daug = np.block(
        [
            [np.eye(p), D, D],
            [np.zeros((m, p)), np.zeros((m, m)), np.eye(m)],
            [np.eye(p), D, D],
        ]
    )
    # lower LFT P11 + P12 K (I - P22 K)^-1 P21 (S&P App. A.7): positive feedback
    cl = control.ss(A, Baug, Caug, Daug).lft(Kpos, nu=m, ny=p)
    if np.max(control.poles(cl).real) >= 0:
        return 0.0
    return 1.0 / control.norm(cl, "inf", tol=1e-10)


def test_uuv_gamma_min_reproduces_table_iv(uuv_batch):
    _, out = uuv_batch
    np.testing.assert_allclose(out.gamma_min[:5], GAMMA_MIN_TABLE_IV, atol=5e-4)
    np.testing.assert_allclose(out.gamma[:5], 1.1 * out.gamma_min[:5], rtol=1e-14)
    assert np.all(out.ok[:5]) and np.all(out.reason[:5] == Reason.OK)


def test_uuv_margins_and_closed_loops(uuv_batch):
    P, out = uuv_batch
    np.testing.assert_allclose(out.margin[:5], MARGIN_DESIGN, atol=6e-4)
    Pc = uuv.nominal_plant()
    for k in range(5):
        r = _pick(out, k)
        assert 1.0 / r.gamma - 1e-9 <= r.margin <= 1.0 / r.gamma_min + 1e-9
        # independent: python-control LFT + slycot H∞ norm (ab13dd)
        b_ref = _b_slycot(jm.SS(*r.Gs).to_control(), jm.SS(*r.Kinf).to_control())
        assert abs(r.margin - b_ref) <= 1e-6 * b_ref
        # Ks stabilizes the nominal plant in negative feedback (python-control's feedback)
        Ks = jm.SS(*r.Ks).to_control()
        assert np.max(control.poles(control.feedback(Pc, Ks)).real) < 0


def test_uuv_two_dof_tracks_theta(uuv_batch):
    _, out = uuv_batch
    Pc = uuv.nominal_plant()
    p, t = 3, uuv.THETA_OUTPUT
    sel = control.ss([], [], [], np.vstack([np.eye(p), np.zeros((1, p))]))  # y -> [y; 0]
    for k in range(5):
        r = _pick(out, k)
        K2 = jm.SS(*r.K2dof).to_control()
        assert K2.ninputs == p + 1 and K2.noutputs == 3
        # plant input u = K2dof [y; r] exactly: close y -> K2's first p inputs (python-control)
        cl = control.feedback(Pc * K2, sel, sign=1)
        assert np.max(control.poles(cl).real) < 0
        dc = control.dcgain(cl)[t, p]
        assert abs(dc - 1.0) <= 1e-8
        # the feedback part of K2dof is exactly -Ks (u = -Ks y when r = 0)
        Ks = jm.SS(*r.Ks).to_control()
        for w in (0.01, 1.0, 100.0):
            np.testing.assert_allclose(
                K2(1j * w)[:, :p], -Ks(1j * w), rtol=1e-9, atol=1e-9 * np.abs(Ks(1j * w)).max()
            )
        assert r.S.shape == (1, 1) and r.Kff.shape == (3, 1)


def test_zero_weights_are_infeasible_without_nan(uuv_batch):
    _, out = uuv_batch
    assert not np.any(out.ok[5:])
    assert list(out.reason[5:]) == [
        Reason.NOT_STABILIZABLE,  # θ7 = 0: W1's integrator unobservable
        Reason.NOT_STABILIZABLE,  # θ8 = 0: its zero at s = 0 cancels the integrator
        Reason.DC_GAIN_SINGULAR,  # θ12 = 0: θ not fed back, no steady-state tracking
    ]
    assert np.all(np.isinf(out.gamma_min[5:7])) and np.all(out.margin[5:7] == 0)
    for leaf in jax.tree_util.tree_leaves(out):
        assert not np.any(np.isnan(leaf))


def _assert_same(a_tree, b_tree, k=None):
    """Leaves equal to 1e-10; omega_peak, the argmax of a maximum that is flat (at ω → 0 for
    K2, K3, searched between ω = 0 and the grid's first point 1e-4), to 1e-2 or 1e-5 rad/s."""
    pa = jax.tree_util.tree_flatten_with_path(a_tree)[0]
    pb = jax.tree_util.tree_leaves(b_tree)
    for (path, a), b in zip(pa, pb, strict=True):
        b = np.asarray(b) if k is None else np.asarray(b)[k]
        peak = "omega_peak" in jax.tree_util.keystr(path)
        np.testing.assert_allclose(a, b, rtol=1e-2 if peak else 1e-10, atol=1e-5 if peak else 1e-10)


def test_batched_equals_loop(uuv_batch):
    P, out = uuv_batch
    ws = jm.PaperWeights()
    for k in (1, 5):  # a feasible and an infeasible candidate
        one = jax.device_get(jm.synthesize(P, ws, jnp.asarray(_uuv_thetas()[k])))  # jitted copy
        _assert_same(one, out, k)


def test_margin_apart_completes_to_the_whole_synthesis(uuv_batch):
    """The pipeline's synthesis stage leaves the margin out (``synthesize(..., margin=False)``);
    ``with_margin`` with ``margin_b`` of its own ``Gs`` and ``Kinf`` completes it to
    ``Problem.synthesize``, which test_batched_equals_loop holds equal to ``jm.synthesize``;
    a margin of 0 (a loop found unstable) turns every successful synthesis into
    ``CLOSED_LOOP_UNSTABLE`` with zero controllers, as ``synthesize`` makes it. The programs
    are the ones ``uuv_batch`` compiled (its 8-row chunk)."""
    from jaxmode.pipeline._problem import _with_margin

    _, out = uuv_batch
    prob = uuv_problem()
    syn, mar = prob._stages[:2]
    part = syn(jnp.asarray(_uuv_thetas()), prob.data.plant)
    assert not np.any(np.asarray(part.margin))  # not computed
    assert np.array_equal(np.asarray(part.ok), out.ok)  # the UUV rows' loops are all stable
    _assert_same(_with_margin(part, *mar(part.Gs, part.Kinf)), out)
    zero = jnp.zeros(part.ok.shape)
    bad = jax.device_get(_with_margin(part, zero, zero))
    was = out.lsdp.ok  # syntheses that succeeded
    assert np.any(was) and not np.any(bad.ok) and not np.any(bad.lsdp.ok)
    assert np.all(bad.reason[was] == Reason.CLOSED_LOOP_UNSTABLE)
    assert np.all(bad.lsdp.reason[was] == Reason.CLOSED_LOOP_UNSTABLE)
    np.testing.assert_array_equal(bad.reason[~was], out.reason[~was])  # earlier failures stay
    for M in (*bad.Kinf, *bad.Ks, *bad.K2dof, bad.Kff, bad.S, bad.margin):
        assert not np.any(M)
    np.testing.assert_array_equal(bad.Gs.A, out.Gs.A)  # the plant side is kept
    np.testing.assert_array_equal(bad.gamma_min, out.gamma_min)


def _sp_example_9_3():
    G = control.tf([200.0], [10.0, 1.0]) * control.tf([1.0], [0.05, 1.0]) ** 2
    return G, control.tf([1.0, 2.0], [1.0, 0.0])


def test_skogestad_postlethwaite_example_9_3():
    # Skogestad & Postlethwaite, Multivariable Feedback Control (2nd ed.), Example 9.3:
    # G = 200/((10s+1)(0.05s+1)^2), W1 = (s+2)/s gives γ_min = 2.34 (also the value
    # RobustAndOptimalControl.jl's glover_mcfarlane docs test)
    G, W1 = _sp_example_9_3()
    K, gamma, info = jm.ncfsyn(G, W1)
    assert abs(info.gamma_min - 2.34) < 5e-3
    assert gamma == pytest.approx(1.1 * info.gamma_min, rel=1e-14)
    assert info.converged
    assert np.max(control.poles(control.feedback(G, K)).real) < 0  # negative feedback
    assert 1.0 / gamma <= info.margin <= 1.0 / info.gamma_min
    assert info.margin == pytest.approx(_b_slycot(info.Gs, info.Kinf), rel=1e-6)
    # K = -W1 K∞ W2: the same transfer function built by python-control
    Kref = -(control.tf2ss(W1) * info.Kinf)
    for w in (0.1, 3.0, 50.0):
        np.testing.assert_allclose(K(1j * w), Kref(1j * w), rtol=1e-10)


# SLICOT SB10ID documentation example plant (N=6, M=2, NP=3, D ≠ 0): A, B, C, D
_SB10ID_PLANT = (
    [[-1, 0, 4, 5, -3, -2], [-2, 4, -7, -2, 0, 3], [-6, 9, -5, 0, 2, -1],
     [-8, 4, 7, -1, -3, 0], [2, 5, 8, -9, 1, -4], [3, -5, 8, 0, 2, -6]],
    [[-3, -4], [2, 0], [-5, -7], [4, -6], [-3, 9], [1, -2]],
    [[1, -1, 2, -4, 0, -3], [-3, 0, 5, -1, 1, 1], [-7, 5, 0, -8, 2, -2]],
    [[1, -2], [0, 4], [5, -3]],
)  # fmt: skip


def test_general_d_optimal_controller_matches_slicot_sb10id():
    # SLICOT SB10ID documentation example (N=6, M=2, NP=3, FACTOR=1): the published 5-state
    # positive-feedback controller, printed to 4 decimals, compared by frequency response
    a, b, c, d = _SB10ID_PLANT
    ak = [[-39.0671, 9.9293, 22.2322, -27.4113, 43.8655],
          [-6.6117, 3.0006, 11.0878, -11.4130, 15.4269],
          [33.6805, -6.6934, -23.9953, 14.1438, -33.4358],
          [-32.3191, 9.7316, 25.4033, -24.0473, 42.0517],
          [-44.1655, 18.7767, 34.8873, -42.4369, 50.8437]]  # fmt: skip
    bk = [[-10.2905, -16.5382, -10.9782], [-4.3598, -8.7525, -5.1447],
          [6.5962, 1.8975, 6.2316], [-9.8770, -14.7041, -11.8778],
          [-9.6726, -22.7309, -18.2692]]  # fmt: skip
    ck = [[-0.6647, -0.0599, -1.0376, 0.5619, 1.7297],
          [-8.4202, 3.9573, 7.3094, -7.6283, 10.6768]]  # fmt: skip
    dk = [[0.8466, 0.4979, -0.6993], [-1.2226, -4.8689, -4.5056]]
    Kref = control.ss(ak, bk, ck, dk)
    K, gamma, info = jm.ncfsyn(control.ss(a, b, c, d), factor=1.0)
    Kinf = info.Kinf
    assert Kinf.nstates == 5
    for w in (0.0, 0.3, 3.0, 30.0, 1e4):
        Kw, Rw = Kinf(1j * w), Kref(1j * w)
        assert np.max(np.abs(Kw - Rw)) <= 2e-4 * np.max(np.abs(Rw))
    assert info.margin == pytest.approx(1.0 / gamma, rel=1e-6)
    np.testing.assert_allclose(K.D, -info.Kinf.D, rtol=1e-12)  # W1 = W2 = I: K = -K∞


def test_random_plants_with_feedthrough():
    # 4-state SISO plants with D ≠ 0, mostly unstable: the shape of the S&P shaped plant, so
    # ncfsyn reuses that compilation; margins against python-control/slycot
    rng = np.random.default_rng(11)
    for _ in range(4):
        G = control.ss(rng.standard_normal((4, 4)), rng.standard_normal((4, 1)),
                       rng.standard_normal((1, 4)), [[rng.uniform(0.3, 2.0)]])  # fmt: skip
        K, gamma, info = jm.ncfsyn(G)
        assert info.converged
        assert 1.0 / gamma - 1e-9 <= info.margin <= 1.0 / info.gamma_min + 1e-9
        assert info.margin == pytest.approx(_b_slycot(G, info.Kinf), rel=1e-6)
        assert np.max(control.poles(control.feedback(G, K)).real) < 0


def test_ncfsyn_validates_input():
    G, W1 = _sp_example_9_3()
    with pytest.raises(TypeError, match="G:"):
        jm.ncfsyn("not a plant")
    with pytest.raises(ValueError, match="W1 must have 1 outputs"):
        jm.ncfsyn(G, np.eye(2))
    with pytest.raises(ValueError, match="W2 must have 1 inputs"):
        jm.ncfsyn(G, W1, np.ones((1, 3)))
    with pytest.raises(ValueError, match="factor"):
        jm.ncfsyn(G, W1, factor=0.9)
    with pytest.raises(ValueError, match="omega"):
        jm.ncfsyn(G, W1, omega=[1.0, 0.5, 2.0])
    # an uncontrollable integrator: not stabilizable (4 states, SISO: the S&P compilation)
    bad = control.ss(np.diag([0.0, -1.0, -2.0, -3.0]), [[0.0], [1.0], [1.0], [1.0]],
                     np.ones((1, 4)), [[0.0]])  # fmt: skip
    with pytest.raises(ValueError, match="NOT_STABILIZABLE"):
        jm.ncfsyn(bad)
    with pytest.raises(ValueError, match="track"):
        jm.synthesize(jm.as_ss(uuv.nominal_plant()), jm.PaperWeights(), jnp.ones(12), track=(3,))


def _gamma_min_mp(P, digits: int = 50) -> float:
    """γ_min = sqrt(1 + λmax(XZ)) (S&P eqs. 9.66-9.67) in ``digits``-digit arithmetic (mpmath):
    X and Z from the stable invariant subspaces of the two Hamiltonians (Laub 1979), an
    independent reference where float64 Riccati solvers are at their rounding floor."""
    import mpmath as mp

    with mp.workdps(digits):
        A, B, C, D = (mp.matrix(np.atleast_2d(np.asarray(M, float)).tolist()) for M in
                      (P.A, P.B, P.C, P.D))  # fmt: skip

        def care(A, B, Q, S, N):  # A'X + XA - (XB + N) S^-1 (B'X + N') + Q = 0
            n, Si = A.rows, mp.inverse(S)
            Ab = A - B * Si * N.T
            blocks = ((Ab, -B * Si * B.T), (-(Q - N * Si * N.T), -Ab.T))
            H = mp.matrix(2 * n, 2 * n)
            for bi, bj in np.ndindex(2, 2):
                for i, j in np.ndindex(n, n):
                    H[bi * n + i, bj * n + j] = blocks[bi][bj][i, j]
            E, V = mp.eig(H)
            stable = [k for k in range(2 * n) if mp.re(E[k]) < 0]
            assert len(stable) == n
            U1 = mp.matrix([[V[i, k] for k in stable] for i in range(n)])
            U2 = mp.matrix([[V[n + i, k] for k in stable] for i in range(n)])
            return U2 * mp.inverse(U1)

        S, R = mp.eye(B.cols) + D.T * D, mp.eye(C.rows) + D * D.T
        X = care(A, B, C.T * C, S, C.T * D)
        Z = care(A.T, C.T, B * B.T, R, B * D.T)
        lam = max(mp.re(e) for e in mp.eig(X * Z)[0])
        return float(mp.sqrt(1 + lam))


def test_high_precision_gamma_reference_on_closed_forms():
    # G = 1/s: X = Z = 1, γ_min = sqrt(2); G = 1/(s + 1): X = Z = sqrt(2) - 1,
    # γ_min = sqrt(1 + (sqrt(2) - 1)^2) (scalar CAREs 2aX - X^2 + 1 = 0 with a = -1)
    assert _gamma_min_mp(control.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]])) == pytest.approx(
        np.sqrt(2.0), rel=1e-15
    )
    x = np.sqrt(2.0) - 1.0
    assert _gamma_min_mp(control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]])) == pytest.approx(
        np.sqrt(1.0 + x * x), rel=1e-15
    )


def test_ncfsyn_double_integrator_at_the_riccati_rounding_floor():
    # benchmarks/verify.py's gamma check, plant 188 (a double integrator in a random basis,
    # γ_min = 66.6): the filter Riccati equation ends at a relative residual of 1.4e-9 after
    # Newton refinement, above the batched kernel's 1e-9; ncfsyn accepts 1e-8 (it used to raise
    # RICCATI_NO_CONVERGENCE). The reference is the 50-digit solution: scipy's CAREs are at
    # their own rounding floor here and move with the CPU (on an AMD EPYC 2026-12-16 they were
    # 2.7e-8 off it), so scipy is held to the looser 1e-6 of verify.py only. jaxmode is at its
    # floor too: 1.9e-10 off with LU inverses in the sign iterations, 2.2e-9 with Gauss–Jordan
    # (2026-12-17; the residuals 2.6e-9 and 1.8e-9). Over 8 random bases of the same plant both
    # are off by 1e-9 … 4e-6 (LU: max 4.3e-6, 2 of 8 above ncfsyn's residual tolerance; GJ: max
    # 2.0e-6, 1 of 8), so this basis is held to 2e-8: ten times its error, below scipy's.
    from benchmarks import verify

    rng = np.random.default_rng([17, len(verify.FAMILIES), len("gamma")])
    fam, P = verify._plants(rng, 189)[-1]
    assert fam == "double_integrator"
    exact = _gamma_min_mp(P)
    _, _, info = jm.ncfsyn(P)
    assert info.gamma_min == pytest.approx(exact, rel=2e-8)
    assert verify.gamma_reference(P) == pytest.approx(exact, rel=1e-6)


@pytest.mark.parametrize(
    "G",
    [
        control.tf([1.0], [1.0, 0.0, 1.0]),  # 1/(s² + 1): poles ±j, and ω = 1 is on the grid
        # a 2 × 2 plant with an undamped mode at ±10j (exactly: the rotation block) beside a
        # stable one
        control.ss(
            [[0.0, 10.0, 0.0], [-10.0, 0.0, 0.0], [0.0, 0.0, -1.0]],
            [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]],
            [[1.0, 0.0, 1.0], [0.0, 2.0, -1.0]],
            np.zeros((2, 2)),
        ),
    ],
    ids=["siso_1_rad_s", "mimo_10_rad_s"],
)
def test_ncfsyn_with_an_undamped_mode_at_a_grid_frequency(G):
    # margin_b evaluates G(jω) and K(jω) apart; at a grid frequency on an open-loop pole
    # (DEFAULT_OMEGA holds 1, 10, 100, ...) they were infinite, the point counted as an
    # unbounded peak, and ncfsyn raised CLOSED_LOOP_UNSTABLE for a stable loop (found by a
    # review, 2026-12-24). ncfsyn's margin is now ncfmargin's (exact). The references: γ_min
    # from the 50-digit Riccati solutions, b from slycot's AB13DD of the closed four-block
    # (which has no pole on the axis)
    from jaxmode.robust._lsdp import DEFAULT_OMEGA

    w_axis = np.abs(control.poles(G).imag).max()
    assert np.min(np.abs(DEFAULT_OMEGA / w_axis - 1.0)) < 1e-12
    K, _, info = jm.ncfsyn(G)
    assert info.gamma_min == pytest.approx(_gamma_min_mp(control.ss(G)), rel=1e-9)
    assert np.max(control.poles(control.feedback(G, K)).real) < 0
    assert info.margin == pytest.approx(_b_slycot(info.Gs, info.Kinf), rel=1e-9)
    # the batched kernel's grid margin: no longer 0 ("unstable"). Beside the undamped mode it
    # evaluates Gs(jω) ≈ R/(ω − ω0) and K∞(jω) apart and loses digits: 5e-4 relative off at
    # 10 rad/s, where the 2 × 2 four-block peaks within 0.7 % of the mode (ncfsyn's margin is
    # the exact one); at 1 rad/s the peak lies elsewhere and the grid is exact to 1e-13
    b, _ = jm.margin_b(jm.as_ss(info.Gs), jm.as_ss(info.Kinf))
    rel = 1e-9 if G.ninputs == 1 else 1e-3
    assert float(b) == pytest.approx(info.margin, rel=rel)


def test_static_gains_have_closed_forms():
    # a review (2026-12-24): static gains (arrays, documented inputs) crashed ncfsyn and care
    # (IndexError), and nugap with a grid or nugap_certify (scipy's QZ on an empty pencil).
    # Closed forms: a static D has normalized coprime factors of Hankel norm 0, so γ_min = 1,
    # and K = Dᵀ (u = −K y) gives b = 1; κ(2, 3) = |3 − 2| / √((1 + 4)(1 + 9)) = 1/√50
    for G in (2.0, np.array([[1.0, 2.0, 0.0], [0.0, 1.0, 3.0]])):
        K, gamma, info = jm.ncfsyn(G)
        D = np.atleast_2d(G)
        assert info.gamma_min == 1.0 and gamma == pytest.approx(1.1)
        np.testing.assert_allclose(np.asarray(K.D), D.T, rtol=0, atol=1e-15)
        assert info.margin == pytest.approx(1.0, rel=1e-12)
        assert jm.ncfmargin(G, K)[0] == pytest.approx(1.0, rel=1e-12)
    X, ci = jm.care(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((0, 0)), np.eye(1))
    assert X.shape == (0, 0) and bool(ci.converged) and int(ci.status) == 0
    w = np.logspace(-3.0, 3.0, 200)
    assert jm.nugap(2.0, 3.0, omega=w)[0] == pytest.approx(1.0 / np.sqrt(50.0), rel=1e-12)
    assert jm.nugap_certify(2.0, [3.0]).value == pytest.approx(1.0 / np.sqrt(50.0), rel=1e-9)
    # a static gain against a lag with the same DC gain: the peak is κ(2, 0) = 2/√5 at
    # ω → ∞ (G2(j∞) = 0)
    lag = control.tf([2.0], [0.01, 1.0])
    assert jm.nugap(2.0, lag, omega=w)[0] == pytest.approx(2.0 / np.sqrt(5.0), rel=1e-12)


def test_ncfsyn_with_a_feedthrough_spread_over_seven_decades():
    # a review (2026-12-24): ncfmargin declines a loop whose I − D_G D_K has a condition
    # number above 1e12 (ill-posed), and ncfsyn's exact margin then raised
    # CLOSED_LOOP_UNSTABLE for this stable, well-posed loop (σ_min(I − D_G D_K) = 2). The grid
    # margin stands there; the reference is slycot's AB13DD of python-control's closed loop.
    # A static gain with the same spread keeps its closed form b = 1
    G = control.ss(-np.eye(2), np.eye(2), np.eye(2), np.diag([1e7, 1.0]))
    K, _, info = jm.ncfsyn(G)
    assert np.max(control.poles(control.feedback(G, K)).real) < 0
    assert info.margin == pytest.approx(_b_slycot(info.Gs, info.Kinf), rel=1e-6)
    _, _, static = jm.ncfsyn(np.diag([1e7, 1.0]))
    assert static.gamma_min == 1.0 and static.margin == 1.0


def test_margin_b_is_invariant_under_a_state_scaling():
    # a review (2026-12-24): margin_b's stability shift 1e-12 (1 + ‖A_cl‖₁) grows with a badly
    # scaled realization, beyond the loop's slowest stable pole, and the loop counted as
    # unstable (b = 0). The closed-loop A is now balanced first (exact diagonal similarity,
    # powers of two). The same plant, its states scaled by diag(1e-e, 1, 1e+e): the same
    # transfer function, so the same margin, against slycot's AB13DD of the closed four-block
    from jaxmode.lti._riccati import is_hurwitz
    from jaxmode.robust._lsdp import _four_block

    A0 = np.array([[-1.0, 1.0, 0.0], [0.0, -2.0, 1.0], [0.0, 0.0, -5.0]])
    B0, C0 = np.ones((3, 1)), np.array([[1.0, 0.0, 1.0]])
    margins = []
    for e in (0, 6, 7):
        d = np.array([10.0**-e, 1.0, 10.0**e])
        G = jm.ss(A0 * d[None, :] / d[:, None], B0 / d[:, None], C0 * d[None, :], np.zeros((1, 1)))
        _, _, info = jm.ncfsyn(G)
        Gs, Kinf = jm.as_ss(info.Gs), jm.as_ss(info.Kinf)
        b, _ = jm.margin_b(Gs, Kinf)
        assert float(b) == pytest.approx(_b_slycot(info.Gs, info.Kinf), rel=1e-9)
        margins.append(float(b))
        A_cl = _four_block(Gs, Kinf).A  # slowest pole −1.84, ‖A_cl‖₁ = 4.8e12 for e = 6
        assert bool(is_hurwitz(A_cl, rel_margin=1e-12, balance=True))
        if e:  # the unbalanced shift (4.8 and 480) passes the slowest pole
            assert not bool(is_hurwitz(A_cl, rel_margin=1e-12))
    np.testing.assert_allclose(margins, margins[0], rtol=1e-9)


def test_ncfsyn_falls_back_to_scipy_riccati_solutions_that_pass_its_test():
    # a triple integrator (and two stable modes) in a random basis, γ_min ≈ 1583: jaxmode's
    # matrix sign iteration missed ncfsyn's residual tolerance and ncfsyn raised
    # RICCATI_NO_CONVERGENCE (a review, 2026-12-24); scipy's Schur solutions pass the same
    # test and are taken. On another CPU the same day the iteration passed the test with X 4e-5
    # off and γ_min 1583.16579; where the two solutions differ, the one with the smaller Newton
    # step is taken. References: γ_min of the modal form (jaxmode and scipy agree there), and
    # γ_min of these rounded matrices at 50 digits (_gamma_min_mp)
    A = np.zeros((5, 5))
    A[0, 1] = A[1, 2] = 1.0
    A[3:, 3:] = [
        [-1.1503161781955784, 0.3315088580139796],
        [-0.39310479274449345, -2.071596469429114],
    ]
    B = np.array([[-0.6376131246699738], [1.6697853513448409], [-0.06815293206538442],
                  [-0.07744677652252227], [-1.566428775493618]])  # fmt: skip
    C = np.array([[-0.7926080515985454, -0.36476661127941556, -1.13033591423529,
                   0.21940377740318404, 2.235512250291949]])  # fmt: skip
    D = np.array([[-0.38593476217057315]])
    T = np.array([
        [0.6424389209759271, -2.246143122167695, -0.6789878217334304, -0.02839512702584964,
         1.0362689703864654],
        [-1.6453547011708942, 1.6724451918939665, 1.186363815919226, 1.1302524791634423,
         0.4678832088355733],
        [-0.18046322866002276, 1.8858415907183188, 1.5750302862685939, 2.1208726269423335,
         0.6853248839110793],
        [0.9382052791217376, 0.28005725416781696, -0.9222575182373666, 2.511856187419177,
         -2.3796207745769054],
        [0.767243719104512, 0.5208403201306142, -1.2319352475882475, -0.16080786901370697,
         2.5049237716817983],
    ])  # fmt: skip
    Ti = np.linalg.inv(T)
    modal = jm.ncfsyn(control.ss(A, B, C, D))[2].gamma_min
    K, _, info = jm.ncfsyn(control.ss(T @ A @ Ti, T @ B, C @ Ti, D))
    assert info.gamma_min == pytest.approx(modal, rel=1e-7) and modal == pytest.approx(
        1583.1336, rel=1e-7
    )
    exact = _gamma_min_mp(control.ss(T @ A @ Ti, T @ B, C @ Ti, D))
    assert exact == pytest.approx(modal, rel=1e-8)
    assert info.gamma_min == pytest.approx(exact, rel=2e-8)  # 2e-5 off before
    assert info.margin > 0
