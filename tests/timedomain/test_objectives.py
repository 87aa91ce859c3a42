"""The eq. 34 objectives on loops with analytic answers, and their failure handling.

References: the second-order step response and its overshoot exp(-ζπ/√(1-ζ²)) (Ogata, *Modern
Control Engineering*, Sec. 5-3); its exact 2 % settling time is found here by root finding on
the analytic response (not the 4/(ζωn) rule of thumb). First-order loops: ts = -ln(0.02)/a.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize as so

import jaxmode as jm
from jaxmode.plants import uuv
from jaxmode.timedomain._objectives import _evaluate_one, refined_max, settling_time
from tests.timedomain.test_simulate import stack, uuv_k2dof

SETTINGS = jm.SimSettings(
    r_amplitude=1.0, segments=((2e-3, 5000),), tracked_state=0, offaxis_states=(1,)
)


def second_order(zeta, wn):
    """y'' + 2ζωn y' = u, u = ωn² (r - y): the loop ωn² / (s² + 2ζωn s + ωn²); x = (y, y')."""
    P = jm.ss([[0.0, 1.0], [0.0, -2 * zeta * wn]], [[0.0], [1.0]], [[1.0, 0.0]])
    K = jm.static_gain(jnp.array([[-(wn**2), wn**2]]))
    return P, K


def last_crossing(f, band, T=10.0):
    """Exact last time |f(t)| = band on [0, T] (dense bracketing, then Brent's method)."""
    t = np.linspace(0.0, T, 1_000_001)
    out = np.nonzero(np.abs(f(t)) > band)[0]
    k = out[-1]
    return so.brentq(lambda s: abs(f(s)) - band, t[k], t[k + 1], xtol=1e-14)


CASES_2 = [(0.2, 3.0), (0.45, 2.0), (0.7, 1.5), (0.9, 4.0)]
# ẋ = -p x + u, u = k (r - x): p = 0 is type 1 (no steady-state error), p > 0 is type 0. A
# second, untouched state keeps the shapes of the second-order loops (one compiled batch);
# it never moves, so its off-axis settling time is 0.
CASES_1 = [(0.0, 2.0), (0.0, 0.7), (1.0, 3.0), (2.0, 0.5)]


def first_order(p, k):
    P = jm.ss([[-p, 0.0], [0.0, -1.0]], [[1.0], [0.0]], [[1.0, 0.0]])
    return P, jm.static_gain(jnp.array([[-k, k]]))


@pytest.fixture(scope="module")
def batch():
    """4 second-order, 4 first-order loops, one unstable and one NaN candidate: one call."""
    systems = [second_order(z, w) for z, w in CASES_2] + [first_order(p, k) for p, k in CASES_1]
    Ps, Ks = [p for p, _ in systems], [k for _, k in systems]
    Ps += [Ps[0], Ps[1]]
    Ks.append(jm.static_gain(jnp.array([[4.0, -4.0]])))  # positive feedback: unstable
    Ks.append(jm.static_gain(jnp.array([[jnp.nan, 1.0]])))  # NaN candidate
    return Ps, Ks, jm.evaluate_objectives(stack(Ps), stack(Ks), SETTINGS)


def test_second_order_overshoot_and_settling(batch):
    obj = batch[2]
    for row, (zeta, wn) in enumerate(CASES_2):
        sig, wd = zeta * wn, wn * np.sqrt(1 - zeta**2)

        def e(t, sig=sig, wd=wd):  # y(t) - 1
            return np.exp(-sig * t) * (np.cos(wd * t) + sig / wd * np.sin(wd * t))

        def v(t, sig=sig, wd=wd, wn=wn):  # y'(t), final value 0
            return wn**2 / wd * np.exp(-sig * t) * np.sin(wd * t)

        tpk = np.arctan2(wd, sig) / wd  # first velocity peak: tan(ωd t) = ωd / σ
        ts, os_, ess, ts_off, du = np.asarray(obj.F[row])
        os_ref = 100 * np.exp(-zeta * np.pi / np.sqrt(1 - zeta**2))
        np.testing.assert_allclose(os_, os_ref, rtol=1e-6)
        np.testing.assert_allclose(ts, last_crossing(e, 0.02), rtol=0, atol=2e-5)
        np.testing.assert_allclose(ts_off, last_crossing(v, 0.02 * v(tpk)), rtol=0, atol=2e-5)
        assert ess < 1e-12 and bool(obj.settled[row].all())
        np.testing.assert_allclose(du, wn**2, rtol=1e-12)  # u(0) = ωn² r0 is the largest command


def test_first_order_and_type0_loops(batch):
    obj = batch[2]
    r0 = SETTINGS.r_amplitude
    for i, (p, k) in enumerate(CASES_1):
        row = len(CASES_2) + i
        ts, os_, ess, ts_off, du = np.asarray(obj.F[row])
        a = p + k  # closed-loop pole; θ∞ = k r0 / (p + k), band 2 % of θ∞
        np.testing.assert_allclose(ts, -np.log(0.02) / a, rtol=1e-6)
        assert os_ == 0.0 and ts_off == 0.0
        np.testing.assert_allclose(ess, r0 * p / (p + k), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(float(obj.theta_final[row]), k * r0 / (p + k), rtol=1e-12)
        np.testing.assert_allclose(du, k * r0, rtol=1e-12)


def test_batched_equals_loop_and_failures_are_isolated(batch):
    Ps, Ks, obj = batch
    n_good = len(CASES_2) + len(CASES_1)
    np.testing.assert_array_equal(np.asarray(obj.status), [0] * n_good + [1, 2])
    np.testing.assert_array_equal(np.asarray(obj.feasible), [True] * n_good + [False] * 2)
    F = np.asarray(obj.F)
    assert np.all(np.isposinf(F[n_good:])) and not np.any(np.isnan(F))
    # 3 chunks of 4, the last padded
    chunked = jm.evaluate_objectives(stack(Ps), stack(Ks), SETTINGS, batch_size=4)
    np.testing.assert_allclose(np.asarray(chunked.F), F, rtol=1e-12)
    for row in (0, 3, 5, n_good, n_good + 1):
        one = _evaluate_one(Ps[row], Ks[row], SETTINGS)  # the single-candidate kernel
        np.testing.assert_allclose(np.asarray(one.F), F[row], rtol=1e-12)
        assert int(one.status) == int(obj.status[row])


def test_paper_candidates_bad_rows_do_not_leak():
    P = uuv.nominal_plant()
    Ks = uuv_k2dof()
    good = stack(Ks + Ks[:2])
    bad = good._replace(C=good.C.at[5].multiply(-1.0), A=good.A.at[6, 3, 3].set(jnp.nan))
    both = jax.tree.map(lambda a, b: jnp.concatenate([a, b]), good, bad)
    obj = jm.evaluate_objectives(P, both)  # the default (UUV) settings
    F = np.asarray(obj.F)
    np.testing.assert_array_equal(F[7:12], F[:5])  # bit-identical despite the bad rows
    np.testing.assert_array_equal(np.asarray(obj.status), [0] * 12 + [1, 2])
    assert np.all(np.isinf(F[12:]))
    # the 2-DOF reference scaling makes θ∞ = r0 on the nominal plant
    np.testing.assert_allclose(np.asarray(obj.theta_final[:5]), 0.2, rtol=1e-9)
    assert np.all(F[:5, 2] < 1e-9) and np.all(np.isfinite(F[:7]))


def test_helpers():
    t = jnp.linspace(0.0, 1.0, 101)
    settling = jax.jit(settling_time)
    # never outside / outside at the end / an exact crossing interpolated between samples
    assert settling(t, jnp.zeros(101), 0.1)[0] == 0.0
    ts, ok = settling(t, jnp.ones(101), 0.5)
    assert float(ts) == 1.0 and not bool(ok)
    ts, ok = settling(t, 1.0 - t, 0.255)
    np.testing.assert_allclose(float(ts), 0.745, rtol=1e-12)
    # parabola vertex: exact for a quadratic on a non-uniform grid
    tg = jnp.array([0.0, 0.3, 0.35, 0.9, 1.0])
    np.testing.assert_allclose(float(refined_max(tg, 2.0 - (tg - 0.4) ** 2)), 2.0, rtol=1e-14)


def test_settings_validation():
    P, K = second_order(0.5, 1.0)
    with pytest.raises(ValueError, match="tracked_state"):
        jm.evaluate_objectives(P, K, jm.SimSettings())  # 2-state plant, θ is state 3
    with pytest.raises(ValueError, match="segments"):
        jm.evaluate_objectives(P, K, SETTINGS._replace(segments=((0.0, 10),)))
    with pytest.raises(ValueError, match="settle_frac"):
        jm.evaluate_objectives(P, K, SETTINGS._replace(settle_frac=2.0))
    with pytest.raises(TypeError, match="settings"):
        jm.evaluate_objectives(P, K, {"horizon": 10})
    with pytest.raises(TypeError, match="K2dof"):
        jm.evaluate_objectives(P, "K", SETTINGS)
    assert jm.SimSettings().horizon == 20.0 and jm.SimSettings().n_samples == 2181
