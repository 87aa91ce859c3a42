"""The LTI core against python-control (the independent reference) on seeded random systems."""

import control
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxmode as jm
from tests.conftest import random_stable_ss

N_SYSTEMS = 50
RTOL = 1e-9


def _stack(systems):
    return jm.SS(*(jnp.stack([getattr(jm.as_ss(s), f) for s in systems]) for f in "ABCD"))


# Systems come in a few shape groups, so each kernel compiles a handful of times and the
# whole group runs as one vmapped batch (compared element by element with python-control).
SHAPES = [(1, 1, 1), (3, 2, 3), (5, 3, 2)]  # (n, m, p)


def _systems(seed=0, count=N_SYSTEMS):
    rng = np.random.default_rng(seed)
    return [random_stable_ss(rng, *SHAPES[k % len(SHAPES)]) for k in range(count)]


def _pairs(seed, same_io=False, chain=False):
    """Pairs (g1, g2), grouped by shape; ``N_SYSTEMS`` pairs in all."""
    rng = np.random.default_rng(seed)
    groups = []
    per = -(-N_SYSTEMS // len(SHAPES))
    for n, m, p in SHAPES:
        n2, q = n % 4 + 1, (p % 3) + 1
        pairs = []
        for _ in range(per):
            g1 = random_stable_ss(rng, n, m, p)
            if same_io:
                g2 = random_stable_ss(rng, n2, m, p)
            elif chain:
                g2 = random_stable_ss(rng, n2, p, q)
            else:  # feedback path: p -> m
                g2 = random_stable_ss(rng, n2, p, m)
            pairs.append((g1, g2))
        groups.append(pairs)
    return groups


def _check_pairs(groups, jfun, cfun, rtol=RTOL):
    """vmapped ``jfun`` on each group equals python-control's ``cfun`` pair by pair."""
    for pairs in groups:
        G1 = _stack([a for a, _ in pairs])
        G2 = _stack([b for _, b in pairs])
        H = jax.jit(jax.vmap(lambda a, b: jm.freqresp(jfun(a, b), OMEGA)))(G1, G2)
        for k, (a, b) in enumerate(pairs):
            _close(H[k], _fr_ref(cfun(a, b)), rtol=rtol)


def _close(H, Href, rtol=RTOL):
    H, Href = np.asarray(H), np.asarray(Href)
    scale = max(np.max(np.abs(Href)), 1e-300)
    np.testing.assert_allclose(H, Href, rtol=0, atol=rtol * scale)


OMEGA = np.logspace(-2, 2, 37)


def _fr_ref(sys):
    # python-control: frequency_response -> [p, m, n_omega]
    return np.moveaxis(control.frequency_response(sys, OMEGA).complex, -1, 0).reshape(
        len(OMEGA), sys.noutputs, sys.ninputs
    )


def test_roundtrip_control():
    for sys in _systems(1, 10):
        G = jm.as_ss(sys)
        back = G.to_control()
        np.testing.assert_array_equal(back.A, sys.A)
        np.testing.assert_array_equal(back.D, sys.D)


def test_transfer_function_input():
    tf = control.tf([1.0, 5.0], [1.0, 3.0, 2.0])
    G = jm.as_ss(tf)
    _close(jm.freqresp(G, OMEGA), _fr_ref(control.tf2ss(tf)))
    assert control.tf2ss(G.to_tf()).nstates == 2


def test_freqresp_matches_control():
    systems = _systems(2)
    for shape in SHAPES:
        group = [g for g in systems if (g.nstates, g.ninputs, g.noutputs) == shape]
        H = jax.jit(jax.vmap(lambda g: jm.freqresp(g, OMEGA)))(_stack(group))
        for k, sys in enumerate(group):
            _close(H[k], _fr_ref(sys))


def test_series_matches_control():
    _check_pairs(_pairs(3, chain=True), jm.series, control.series)


def test_parallel_matches_control():
    _check_pairs(_pairs(4, same_io=True), jm.parallel, control.parallel)


def test_append_matches_control():
    _check_pairs(_pairs(5, same_io=True), jm.append, control.append)


@pytest.mark.parametrize("sign", [-1.0, 1.0])
def test_feedback_matches_control(sign):
    groups = _pairs(6 if sign < 0 else 7)
    _check_pairs(
        groups,
        lambda a, b: jm.feedback(a, b, sign=sign),
        lambda a, b: control.feedback(a, b, sign=sign),
        rtol=1e-8,
    )
    g1, g2 = groups[1][0]  # same state ordering [x_G; x_K] as python-control
    _close(
        jm.feedback(jm.as_ss(g1), jm.as_ss(g2), sign=sign).A, control.feedback(g1, g2, sign=sign).A
    )


def test_feedback_unity_default():
    sys = control.tf2ss(control.tf([2.0], [1.0, 1.0]))
    G = jm.feedback(jm.as_ss(sys))
    _close(jm.freqresp(G, OMEGA), _fr_ref(control.feedback(sys, 1)))


def test_c2d_zoh_matches_control():
    systems = _systems(8)
    zoh = jax.jit(jax.vmap(jm.c2d_zoh, in_axes=(0, 0)))
    for shape in SHAPES:
        group = [g for g in systems if (g.nstates, g.ninputs, g.noutputs) == shape]
        dts = 0.01 * (1 + np.arange(len(group)) % 5)
        Ad, Bd, Cd, _ = zoh(_stack(group), jnp.asarray(dts))
        for k, sys in enumerate(group):
            ref = control.c2d(sys, dts[k], method="zoh")
            _close(Ad[k], ref.A)
            _close(Bd[k], ref.B)
            np.testing.assert_array_equal(np.asarray(Cd[k]), ref.C)


def test_poles_and_stability():
    for sys in _systems(9, 20):
        ref = np.sort_complex(control.poles(sys))
        got = np.sort_complex(np.asarray(jm.poles(jm.as_ss(sys))))
        np.testing.assert_allclose(got, ref, atol=1e-9 * max(1.0, np.abs(ref).max()))
        assert bool(jm.is_stable(jm.as_ss(sys)))
    unstable = jm.ss([[0.5, 1.0], [0.0, -2.0]], [[0.0], [1.0]], [[1.0, 0.0]])
    assert not bool(jm.is_stable(unstable))
    assert bool(jm.is_stable(jm.as_ss(np.eye(2))))  # a static gain has no poles


def test_dcgain():
    sys = control.tf2ss(control.tf([3.0, 6.0], [1.0, 4.0, 3.0]))
    np.testing.assert_allclose(np.asarray(jm.dcgain(jm.as_ss(sys))), [[2.0]], rtol=1e-12)


def test_vmap_equals_loop_and_jit_equals_eager():
    rng = np.random.default_rng(10)
    g1s = [random_stable_ss(rng, 4, 2, 3) for _ in range(8)]
    g2s = [random_stable_ss(rng, 3, 3, 2) for _ in range(8)]
    G1, G2 = _stack(g1s), _stack(g2s)

    def kernel(a, b):
        cl = jm.feedback(jm.series(a, jm.static_gain(jnp.eye(3))), b)
        return jm.freqresp(cl, jnp.asarray(OMEGA)), jm.c2d_zoh(cl, 0.05)[0]

    batched = jax.vmap(kernel)(G1, G2)
    jitted = jax.jit(jax.vmap(kernel))(G1, G2)
    for i in (0, 3, 7):  # eager single calls are op-by-op (slow): three of the eight rows
        single = kernel(G1[i], G2[i])
        for b, j, s in zip(batched, jitted, single, strict=True):
            np.testing.assert_allclose(np.asarray(b[i]), np.asarray(s), rtol=1e-13, atol=1e-15)
            np.testing.assert_allclose(np.asarray(j[i]), np.asarray(s), rtol=1e-12, atol=1e-14)


def test_bad_input_messages():
    with pytest.raises(ValueError, match="A must be square"):
        jm.ss(np.ones((2, 3)), np.ones((2, 1)), np.ones((1, 3)))
    with pytest.raises(ValueError, match="B must have 2 rows"):
        jm.ss(np.eye(2), np.ones((3, 1)), np.ones((1, 2)))
    with pytest.raises(ValueError, match="non-finite"):
        jm.ss([[np.nan]], [[1.0]], [[1.0]])
    with pytest.raises(ValueError, match="continuous-time"):
        jm.as_ss(control.ss(0.5, 1, 1, 0, dt=0.1))
    with pytest.raises(TypeError, match="cannot interpret"):
        jm.as_ss("plant")
    with pytest.raises(ValueError, match="series: G1 has 2 outputs"):
        jm.series(jm.as_ss(np.ones((2, 1))), jm.as_ss(np.ones((1, 1))))


def _fr(sys, s=(0.3j, 1.0 + 2.0j, 7.0j)):
    """Frequency response at a few points, of an SS or a python-control system."""
    if isinstance(sys, jm.SS):
        sys = sys.to_control()
    return np.stack([np.atleast_2d(control.ss(sys)(z)) for z in s])


@pytest.mark.parametrize(
    "sys1, sys2",
    [
        (control.tf([1.0], [1.0, 0.0]), 1),  # issue 17: feedback(G, 1) raised AttributeError
        (control.tf([2.0, 1.0], [1.0, 3.0, 2.0]), 2.5),
        (3.0, control.tf([1.0], [1.0, 1.0])),  # scalar on the left
        (np.array([[2.0]]), control.tf([1.0, 0.0], [1.0, 4.0])),
        (control.tf([1.0], [1.0, 1.0]), control.ss([[-2.0]], [[1.0]], [[1.0]], [[0.5]])),
    ],
)
def test_feedback_follows_python_control(sys1, sys2):
    # reference: python-control's own feedback (bdalg.feedback), sign -1 and +1
    for sign in (-1, 1):
        ref = control.feedback(sys1, sys2, sign=sign)
        np.testing.assert_allclose(_fr(jm.feedback(sys1, sys2, sign)), _fr(ref), rtol=1e-10)
    # the same with jaxmode's own SS on either side
    S1 = jm.as_ss(sys1)
    np.testing.assert_allclose(
        _fr(jm.feedback(S1, sys2)), _fr(control.feedback(sys1, sys2)), rtol=1e-10
    )


def test_feedback_mimo_scalar_means_identity():
    G = control.ss(
        [[-1.0, 0.5], [0.0, -2.0]], np.eye(2), [[1.0, 0.0], [1.0, 1.0]], np.zeros((2, 2))
    )
    ref = control.feedback(G, np.eye(2))
    np.testing.assert_allclose(_fr(jm.feedback(G, 1)), _fr(ref), rtol=1e-10)
    np.testing.assert_allclose(_fr(jm.feedback(G)), _fr(ref), rtol=1e-10)
    G32 = control.ss(-np.eye(2), np.eye(2), np.ones((3, 2)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="sys2 is a scalar but the loop is not square"):
        jm.feedback(G32, 1)
    with pytest.raises(ValueError, match="sys2 must map the 3 outputs of sys1 to its 2 inputs"):
        jm.feedback(G32, np.ones((3, 3)))
    with pytest.raises(ValueError, match="sign must be -1"):
        jm.feedback(G, 1, sign=0.5)
    with pytest.raises(TypeError, match="sys2"):
        jm.feedback(G, "K")
    with pytest.raises(ValueError, match="sys2.*non-finite"):
        jm.feedback(G, np.nan)
