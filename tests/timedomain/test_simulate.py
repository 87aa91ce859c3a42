"""Closed-loop simulation against python-control's forced_response, plus the paper's signals.

Reference closed loops are built by ``control.interconnect`` from the same plant and controller
matrices (an independent implementation of the loop algebra). Constant inputs are compared with
the continuous-time ``forced_response`` (its linear interpolation is exact for them); arbitrary
held inputs with ``forced_response`` of python-control's own ZOH discretization (scipy's
``cont2discrete``), since the continuous path interpolates inputs linearly between samples.
"""

import functools

import control
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxmode as jm
from jaxmode.plants import uuv
from jaxmode.timedomain._simulate import (
    STATUS_NONFINITE,
    STATUS_OK,
    STATUS_UNSTABLE,
    spectral_abscissa_zoh,
)
from tests.conftest import random_stable_ss, uuv_problem

RTOL = 1e-8
DT = 0.01
N = 2001  # 20 s


@functools.cache
def uuv_k2dof():
    """K1-K5 (Table III) from the synthesis kernel (``_lsdp.synthesize``, γ = 1.1 γ_min), one
    vmapped call per test process, as a list of ``control.StateSpace`` 2-DOF controllers.

    The call is the pipeline's own compiled synthesis stage (:func:`tests.conftest.uuv_problem`),
    which other modules and processes share through the persistent cache."""
    syn = uuv_problem().synthesize(uuv.paper_candidates())
    assert np.all(np.asarray(syn.ok))
    return [syn.K2dof[k].to_control() for k in range(5)]


def stack(systems):
    return jm.SS(*(jnp.stack([getattr(jm.as_ss(s), f) for s in systems]) for f in "ABCD"))


def reference_loop(P, K, Bd, Dd):
    """[r; d] -> [x; y; u] with python-control's own loop algebra (states: plant, controller).

    ``append`` the plant (inputs [u; d], outputs [y; x]) and the controller (inputs [y; r]),
    then close ``u_in = u_out``, ``y_in = y`` with ``StateSpace.feedback`` (positive sign),
    which resolves the algebraic loop through the feedthroughs itself.
    """
    n, m, p = P.nstates, P.ninputs, P.noutputs
    n_r, n_d = K.ninputs - p, Bd.shape[1]
    Pd = control.ss(P.A, np.hstack([P.B, Bd]), np.vstack([P.C, np.eye(n)]),
                    np.block([[P.D, Dd], [np.zeros((n, m + n_d))]]))  # fmt: skip
    sys = control.append(Pd, control.ss(K.A, K.B, K.C, K.D))
    # inputs [u (m), d, y_in (p), r]; outputs [y (p), x (n), u_out (m)]
    F = np.zeros((m + n_d + p + n_r, p + n + m))
    F[:m, p + n :] = np.eye(m)  # u_in <- u_out
    F[m + n_d : m + n_d + p, :p] = np.eye(p)  # y_in <- y
    cl = control.feedback(sys, F, sign=+1)
    ins = list(range(m + n_d + p, m + n_d + p + n_r)) + list(range(m, m + n_d))
    outs = list(range(p, p + n)) + list(range(p)) + list(range(p + n, p + n + m))
    return control.ss(cl.A, cl.B[:, ins], cl.C[outs], cl.D[np.ix_(outs, ins)])


def assert_traj_close(res, ref_out, n, p, k=None):
    """Each signal group (x, y, u) agrees to RTOL relative to its own peak magnitude."""
    ref = np.asarray(ref_out).T  # [N, n + p + m]
    for mine, lo, hi in ((res.x, 0, n), (res.y, n, n + p), (res.u, n + p, ref.shape[1])):
        mine = np.asarray(mine if k is None else mine[k])
        scale = np.max(np.abs(ref[:, lo:hi]))
        np.testing.assert_allclose(mine, ref[:, lo:hi], rtol=0, atol=RTOL * scale)


@pytest.fixture(scope="module")
def uuv_loops():
    P = uuv.nominal_plant()
    return P, uuv_k2dof()


sim_batch = jax.jit(
    jax.vmap(
        lambda P, K, r, d, Bd, x0: jm.simulate(P, K, r, d, DT, x0, Bd=Bd),
        in_axes=(None, 0, None, None, None, None),
    )
)


def test_paper_candidates_match_forced_response(uuv_loops):
    P, Ks = uuv_loops
    Bd = np.asarray(jm.current_input_matrix(P.A))
    t = np.asarray(jm.time_grid(DT, N))
    x0 = np.array([0.1, -0.02, 0.05, 0.03])
    # constant inputs: continuous-time forced_response is exact for them
    r_c, d_c = np.full((N, 1), 0.2), np.full((N, 1), 0.3)
    # held signals of the paper: square pitch command and the eq. 37 wave current
    r_s = np.asarray(jm.square_pitch(t))
    d_s = np.asarray(jm.wave_disturbance(jax.random.key(3), t))
    G = jm.as_ss(P)
    for r, d, hold in ((r_c, d_c, False), (r_s, d_s, True)):
        res = sim_batch(G, stack(Ks), r, d, Bd, x0)
        assert np.all(np.asarray(res.status) == STATUS_OK)
        for k, K in enumerate(Ks):
            cl = reference_loop(P, K, Bd, np.zeros((3, 1)))
            X0 = np.concatenate([x0, np.zeros(K.nstates)])
            if hold:
                ref = control.forced_response(
                    control.c2d(cl, DT, "zoh"), t, np.hstack([r, d]).T, X0
                )
            else:
                ref = control.forced_response(cl, t, np.hstack([r, d]).T, X0)
            assert_traj_close(res, ref.outputs, 4, 3, k)


def _random_loop(rng, n=3, m=2, p=2, nk=2, n_r=1):
    """A random plant with feedthrough and a random 2-DOF controller closing a stable loop."""
    while True:
        P = random_stable_ss(rng, n, m, p)
        K = random_stable_ss(rng, nk, p + n_r, m)
        K = control.ss(K.A, K.B, K.C, 0.3 * K.D)  # keep I - Dk_y D well conditioned
        cl = reference_loop(P, K, np.zeros((n, 1)), np.zeros((p, 1)))
        if np.max(np.linalg.eigvals(cl.A).real) < -0.05:
            return P, K


def test_random_stable_loops_match_forced_response():
    rng = np.random.default_rng(5)
    loops = [_random_loop(rng) for _ in range(8)]
    Bd = rng.standard_normal((3, 1))
    Dd = rng.standard_normal((2, 1))
    n_t = 400
    t = np.arange(n_t) * 0.02
    r = np.repeat(rng.standard_normal((n_t // 20, 1)), 20, axis=0)  # held random levels
    d = rng.standard_normal((n_t, 1))
    x0 = rng.standard_normal(3)
    f = jax.jit(
        jax.vmap(
            lambda P, K, r, d, m: jm.simulate(P, K, r, d, 0.02, x0, Bd=Bd, Dd=Dd, method=m),
            in_axes=(0, 0, None, None, None),
        ),
        static_argnums=4,
    )
    Ps, Ks = stack([p for p, _ in loops]), stack([k for _, k in loops])
    res = f(Ps, Ks, r, d, "scan")
    res_assoc = f(Ps, Ks, r, d, "associative")
    assert np.all(np.asarray(res.status) == STATUS_OK)
    for k, (P, K) in enumerate(loops):
        cl = reference_loop(P, K, Bd, Dd)
        X0 = np.concatenate([x0, np.zeros(K.nstates)])
        ref = control.forced_response(control.c2d(cl, 0.02, "zoh"), t, np.hstack([r, d]).T, X0)
        assert_traj_close(res, ref.outputs, 3, 2, k)
        assert_traj_close(res_assoc, ref.outputs, 3, 2, k)
    # constant inputs against the continuous-time solution as well
    rc, dc = np.full((n_t, 1), 0.7), np.full((n_t, 1), -0.4)
    res = f(Ps, Ks, rc, dc, "scan")
    for k, (P, K) in enumerate(loops):
        cl = reference_loop(P, K, Bd, Dd)
        X0 = np.concatenate([x0, np.zeros(K.nstates)])
        ref = control.forced_response(cl, t, np.hstack([rc, dc]).T, X0)
        assert_traj_close(res, ref.outputs, 3, 2, k)


def test_spectral_abscissa_matches_eigvals():
    rng = np.random.default_rng(9)
    mats = []
    for _ in range(24):
        A = rng.standard_normal((6, 6)) * rng.uniform(0.1, 5.0)
        A = A - (np.max(np.linalg.eigvals(A).real) - rng.uniform(-2.0, 2.0)) * np.eye(6)
        mats.append(A)
    J = np.diag([-0.3] * 6) + np.diag([1.0] * 5, 1)  # a Jordan block (defective)
    mats.append(J)
    mats.append(np.diag([-1e-3, -2.0, -5.0, -1e3, -1e4, -3.0]))  # stiff, slow mode dominant
    A = jnp.asarray(np.stack(mats))
    h = 0.01
    est = jax.jit(jax.vmap(lambda A: spectral_abscissa_zoh(jax.scipy.linalg.expm(A * h), h)))(A)
    ref = np.array([np.max(np.linalg.eigvals(M).real) for M in mats])
    np.testing.assert_allclose(np.asarray(est), ref, rtol=1e-6, atol=1e-9)


def test_unstable_and_nan_are_flagged_without_nan_output(uuv_loops):
    P, Ks = uuv_loops
    K = stack(Ks)  # the batch shape of the test above: no new compilation
    # K2 in positive instead of negative feedback (output sign flipped), a NaN inside K3
    bad = K._replace(C=K.C.at[1].multiply(-1.0), D=K.D.at[1].multiply(-1.0))
    bad = bad._replace(A=bad.A.at[2, 0, 0].set(jnp.nan))
    cl_flip = reference_loop(P, Ks[1] * -1.0, np.zeros((4, 1)), np.zeros((3, 1)))
    assert np.max(np.linalg.eigvals(cl_flip.A).real) > 0  # the reference confirms instability
    t = jm.time_grid(DT, N)
    args = (jm.pitch_step(t), jnp.zeros((N, 1)), jnp.zeros((4, 1)), jnp.zeros(4))
    res = sim_batch(jm.as_ss(P), bad, *args)
    clean = sim_batch(jm.as_ss(P), K, *args)
    expected = [STATUS_OK, STATUS_UNSTABLE, STATUS_NONFINITE, STATUS_OK, STATUS_OK]
    np.testing.assert_array_equal(np.asarray(res.status), expected)
    for a in (res.x, res.y, res.u, res.xk, res.abscissa):
        assert not np.any(np.isnan(np.asarray(a)))
    for row in (0, 3, 4):  # the other rows are untouched by their neighbours
        np.testing.assert_array_equal(np.asarray(res.u[row]), np.asarray(clean.u[row]))


def test_signals():
    t = jm.time_grid(0.01, 4001)
    sq = np.asarray(jm.square_pitch(t))[:, 0]
    a = np.deg2rad(10.0)
    np.testing.assert_array_equal(sq[:1000], a)  # 0 <= t < 10 s high
    np.testing.assert_array_equal(sq[1000:2000], 0.0)  # 10 <= t < 20 s low
    np.testing.assert_array_equal(sq[2000:3000], a)
    assert np.asarray(jm.square_pitch(t, bipolar=True))[1500, 0] == -a
    st = np.asarray(jm.pitch_step(t, 0.2, t0=1.0))[:, 0]
    assert st[99] == 0.0 and st[100] == 0.2
    # eq. 37 with the noise off is the gust alone, converted to m/s (1 ft = 0.3048 m)
    vw = np.asarray(jm.wave_disturbance(jax.random.key(0), t, variance=0.0))[:, 0]
    np.testing.assert_allclose(vw, 0.3048 * 3.3 * np.sin(0.628 * np.asarray(t)), rtol=1e-15)
    # the same key gives the same bits; another key other noise
    k1 = jm.wave_disturbance(jax.random.key(7), t)
    np.testing.assert_array_equal(
        np.asarray(k1), np.asarray(jm.wave_disturbance(jax.random.key(7), t))
    )
    assert not np.allclose(np.asarray(k1), np.asarray(jm.wave_disturbance(jax.random.key(8), t)))
    # noise statistics: PSD convention, per-step variance 0.7 * 0.1 / h (ft/s)^2
    tl = jm.time_grid(0.02, 200_000)
    noise = np.asarray(jm.wave_disturbance(jax.random.key(1), tl, amplitude_ftps=0.0))[:, 0]
    var = 0.7 * 0.1 / 0.02 * 0.3048**2
    assert abs(np.mean(noise)) < 4 * np.sqrt(var / noise.size)
    assert abs(np.var(noise) / var - 1.0) < 4 * np.sqrt(2.0 / noise.size)  # ~4 sigma
    # current disturbance: d enters like a relative velocity, -A[:, 0]
    np.testing.assert_array_equal(np.asarray(jm.current_input_matrix(uuv.A_PAPER))[:, 0],
                                  -uuv.A_PAPER[:, 0])  # fmt: skip


def test_input_validation():
    P = jm.ss([[0.0]], [[1.0]], [[1.0]])
    K = jm.static_gain(jnp.array([[-2.0, 2.0]]))
    r = jnp.ones((10, 1))
    with pytest.raises(ValueError, match="r must have 1 columns"):
        jm.simulate(P, K, jnp.ones((10, 2)), None, 0.1)
    with pytest.raises(ValueError, match="pass Bd"):
        jm.simulate(P, K, r, jnp.ones((10, 1)), 0.1)
    with pytest.raises(ValueError, match="d must be"):
        jm.simulate(P, K, r, jnp.ones((9, 1)), 0.1, Bd=jnp.ones((1, 1)))
    with pytest.raises(ValueError, match="x0"):
        jm.simulate(P, K, r, None, 0.1, x0=jnp.ones(2))
    with pytest.raises(ValueError, match="method"):
        jm.simulate(P, K, r, None, 0.1, method="euler")
    with pytest.raises(ValueError, match="K2dof must have 1 outputs"):
        jm.simulate(P, jm.static_gain(jnp.ones((2, 2))), r, None, 0.1)
    with pytest.raises(ValueError, match="dt"):
        jm.time_grid(0.0, 10)
