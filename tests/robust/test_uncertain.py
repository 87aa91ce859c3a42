"""ureal / UMat / uss: exact LFT arithmetic, interconnections, substitution; the UUV model."""

import control
import numpy as np
import pytest

import jaxmode as jm
from jaxmode.plants import uuv


def test_ureal_ranges_and_normalization():
    p = jm.ureal("p", 2.0, percent=30)
    q = jm.ureal("q", -1.0, plusminus=(-0.2, 0.5))
    r = jm.ureal("r", 1.0, range=(0.5, 4.0))  # asymmetric: Möbius map, exact endpoints
    for u, lo, nom, hi in ((p, 1.4, 2.0, 2.6), (q, -1.2, -1.0, -0.5), (r, 0.5, 1.0, 4.0)):
        (name,) = u.names
        vals = [u.evaluate({name: d})[0, 0] for d in (-1.0, 0.0, 1.0)]
        np.testing.assert_allclose(vals, [lo, nom, hi], rtol=1e-14)
        par = u.params[name]
        for d in (-0.7, 0.3, 0.95):
            assert par.normalize(par.value(d)) == pytest.approx(d, abs=1e-14)
            assert u.evaluate({name: d})[0, 0] == pytest.approx(par.value(d), rel=1e-14)


def test_rational_expressions_are_exact():
    k = jm.ureal("k", 2.0, percent=30)
    m = jm.ureal("m", 1.0, range=(0.5, 2.0))
    c = jm.ureal("c", 0.3, plusminus=0.1)
    e = k**2 / m - 3 * k * c + 1 / (m + k) - (c - 2) ** -2 + 0.5
    rng = np.random.default_rng(3)
    for d in rng.uniform(-1, 1, size=(20, 3)):
        K, M, C = (u.params[n].value(x) for u, n, x in zip((k, m, c), "kmc", d, strict=True))
        ref = K**2 / M - 3 * K * C + 1 / (M + K) - (C - 2) ** -2 + 0.5
        got = e.evaluate(dict(zip("kmc", d, strict=True)))[0, 0]
        assert got == pytest.approx(ref, rel=1e-12)
    # a rank-one dependence costs one repeat whatever the number of entries it touches
    f = jm.ureal("f", 1.0, percent=10)
    Bf = f * np.array([[1.0, 2.0], [3.0, 6.0], [-1.0, -2.0]])
    assert Bf.blocks == (("f", 1),)


def test_conflicting_definitions_and_bad_input():
    a1 = jm.ureal("a", 1.0, percent=10)
    a2 = jm.ureal("a", 1.0, percent=20)
    with pytest.raises(ValueError, match="defined twice"):
        _ = a1 + a2
    with pytest.raises(ValueError, match="exactly one"):
        jm.ureal("x", 1.0)
    with pytest.raises(ValueError, match="lo < nominal < hi"):
        jm.ureal("x", 0.0, percent=10)
    with pytest.raises(TypeError, match="name"):
        jm.ureal("", 1.0, percent=10)
    with pytest.raises(ValueError, match="A must be square"):
        jm.uss([[a1, 1.0]], [[1.0]], [[1.0]])
    with pytest.raises(TypeError, match="neither"):
        jm.uss([["x"]], [[1.0]], [[1.0]])


def _msd():
    k = jm.ureal("k", 2.0, percent=20)
    m = jm.ureal("m", 1.0, percent=10)
    return jm.uss([[0.0, 1.0], [-k / m, -0.5]], [[0.0], [1.0 / m]], [[1.0, 0.0]])


def _msd_control(kv, mv):
    return control.ss([[0.0, 1.0], [-kv / mv, -0.5]], [[0.0], [1.0 / mv]], [[1.0, 0.0]], [[0]])


_OMEGA = np.logspace(-2, 2, 7)


def _same(G1, G2, omega=_OMEGA):
    H1 = np.array([G1(1j * w) for w in omega])
    H2 = np.array([G2(1j * w) for w in omega])
    np.testing.assert_allclose(H1, H2, rtol=1e-10, atol=1e-14)


def test_uss_nominal_subs_series_feedback_against_python_control():
    G = _msd()
    _same(G.nominal, _msd_control(2.0, 1.0))
    vals = {"k": 2.3, "m": 0.95}
    _same(G.subs(vals), _msd_control(2.3, 0.95))
    half = G.subs({"k": 2.3})  # partial substitution keeps the rest uncertain
    assert isinstance(half, jm.USS) and [b[0] for b in half.blocks] == ["m"]
    _same(half.subs({"m": 0.95}), _msd_control(2.3, 0.95))
    F = control.tf([1.0], [0.2, 1.0])
    K = control.tf([2.0, 1.0], [0.1, 1.0])
    Gp = _msd_control(2.3, 0.95)
    _same((F * G).subs(vals), F * Gp)  # python-control '*': G first, then F
    _same((G * F).subs(vals), Gp * F)
    _same(G.feedback(K).subs(vals), control.feedback(Gp, K))
    _same(G.feedback(K, sign=1).subs(vals), control.feedback(Gp, K, sign=1))
    _same((G + F).subs(vals), Gp + F)
    with pytest.raises(ValueError, match="unknown parameter"):
        G.subs({"zz": 1.0})
    with pytest.raises(ValueError, match="sign"):
        G.feedback(K, sign=2)


def test_sample_is_seeded_and_inside_the_box():
    G = _msd()
    s1, v1 = G.sample(5, seed=4, return_values=True)
    s2 = G.sample(5, seed=4)
    for a, b in zip(s1, s2, strict=True):
        np.testing.assert_array_equal(a.A, b.A)
    assert np.all((v1["k"] >= 1.6) & (v1["k"] <= 2.4))
    for i, sysi in enumerate(s1):
        _same(sysi, _msd_control(v1["k"][i], v1["m"][i]))


def test_uuv_uncertain_plant_models():
    P = uuv.uncertain_plant()
    assert len(P.blocks) == 12 and all(r == 1 for _, r, *_ in P.blocks)
    np.testing.assert_array_equal(P.nominal.A, uuv.A_PAPER)
    np.testing.assert_array_equal(P.nominal.B, uuv.B_PAPER)
    # every physical coefficient reaches exactly ±30 %; the kinematic 1 never moves
    A_hi = P.S.evaluate({n: 1.0 for n in P.S.names})[:4, :4]
    np.testing.assert_allclose(A_hi, uuv.A_PAPER + 0.3 * np.abs(uuv.A_PAPER) * (A_hi != 1.0))
    assert A_hi[3, 2] == 1.0
    Ps = uuv.perturbed_plants(40, seed=2)
    assert Ps[0].shape == (40, 4, 4) and Ps[1].shape == (40, 4, 3)
    assert all(np.linalg.matrix_rank(b, tol=1e-12) == 2 for b in Ps[1])  # thrusters 2, 3 shared
    np.testing.assert_array_equal(Ps[1][:, :, 1], Ps[1][:, :, 2])
    Pe = uuv.uncertain_plant(b_model="entries")
    assert len(Pe.blocks) == 19
    n_rank3 = sum(
        np.linalg.matrix_rank(b) == 3 for b in uuv.perturbed_plants(20, 1, b_model="entries")[1]
    )
    assert n_rank3 >= 15
    corners = uuv.perturbed_plants(10, seed=0, corners=1.0)[0]
    ratio = corners[:, 0, 0] / uuv.A_PAPER[0, 0]
    np.testing.assert_allclose(np.abs(ratio - 1.0), 0.3, rtol=1e-12)
    sys_list = uuv.perturbed_plants(3, seed=0, as_control=True)
    assert isinstance(sys_list[0], control.StateSpace)
    with pytest.raises(ValueError, match="b_model"):
        uuv.uncertain_plant(b_model="nope")


def test_feedback_with_uncertain_systems_follows_python_control():
    # issue 17: jm.feedback(G, 1) raised AttributeError for a USS. Reference: python-control's
    # feedback of the substituted model, operands of every kind on either side
    G = _msd()
    vals = {"k": 2.3, "m": 0.95}
    Gp = _msd_control(2.3, 0.95)
    K = control.tf([2.0, 1.0], [0.1, 1.0])
    for sign in (-1, 1):
        _same(jm.feedback(G, 1, sign).subs(vals), control.feedback(Gp, 1, sign=sign))
        _same(jm.feedback(G, K, sign).subs(vals), control.feedback(Gp, K, sign=sign))
        _same(jm.feedback(G, jm.as_ss(K), sign).subs(vals), control.feedback(Gp, K, sign=sign))
        _same(jm.feedback(K, G, sign).subs(vals), control.feedback(K, Gp, sign=sign))
        _same(jm.feedback(2.0, G, sign).subs(vals), control.feedback(2.0, Gp, sign=sign))
        _same(jm.feedback(G, G, sign).subs(vals), control.feedback(Gp, Gp, sign=sign))
    _same(G.feedback().subs(vals), control.feedback(Gp, 1))
    _same(G.feedback(np.array(0.5)).subs(vals), control.feedback(Gp, 0.5))
    with pytest.raises(ValueError, match="sign"):
        jm.feedback(G, 1, sign=0)
    with pytest.raises(ValueError, match="K must map 1 outputs to 1 inputs"):
        G.feedback(np.ones((2, 2)))
    with pytest.raises(TypeError, match="cannot interconnect"):
        G.feedback("K")
    with pytest.raises(ValueError, match="non-finite"):
        G.feedback(np.nan)


@pytest.mark.parametrize(
    "kwargs, exc, msg",
    [
        ({"percent": -5}, ValueError, "percent must be positive"),  # issue 17: was accepted
        ({"percent": 0}, ValueError, "percent must be positive"),
        ({"plusminus": -0.1}, ValueError, "plusminus must be positive"),
        ({"percent": np.nan}, ValueError, "percent must be finite"),
        ({"percent": "5"}, TypeError, "percent must be a number"),
        ({"percent": (1, 2, 3)}, ValueError, "percent must be a number or a"),
        ({"percent": (10, 20)}, ValueError, "lo < nominal < hi"),
        ({"range": (2.0, 0.5)}, ValueError, "lo < nominal < hi"),
        ({"range": (0.5, np.inf)}, ValueError, "must be finite"),
    ],
)
def test_ureal_rejects_bad_ranges(kwargs, exc, msg):
    with pytest.raises(exc, match=msg):
        jm.ureal("x", 1.0, **kwargs)
