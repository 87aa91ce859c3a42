"""robstab: margin bounds bracket a brute-force answer; destabilizing values are honest; UUV."""

import control
import numpy as np
import pytest
import scipy.linalg as sl

import jaxmode as jm
from jaxmode.plants import uuv

# Mass-spring-damper 1/(s² + c s + k) with uncertain k and c under a lead-lag controller
# K = (b1 s + b0)/(0.1 s + 1). Both loops have the same shapes, so they share compilations.
# Closed-loop characteristic polynomial (written out by hand, independent of the LFT code):
#   0.1 s³ + (1 + 0.1 c) s² + (c + 0.1 k + b1) s + (k + b0)
LOOPS = {"omega>0": (1.0, 5.0), "omega=0": (0.5, -1.2)}
K_NOM, K_PCT, C_NOM, C_PCT = 2.0, 20.0, 0.4, 60.0


def _loop(b1, b0):
    k = jm.ureal("k", K_NOM, percent=K_PCT)
    c = jm.ureal("c", C_NOM, percent=C_PCT)
    G = jm.uss([[0.0, 1.0], [-k, -c]], [[0.0], [1.0]], [[1.0, 0.0]])
    return G.feedback(control.tf([b1, b0], [0.1, 1.0]))


def _stable(kv, cv, b1, b0):
    return np.all(np.roots([0.1, 1 + 0.1 * cv, cv + 0.1 * kv + b1, kv + b0]).real < 0)


def _brute_margin(b1, b0, n_dir=240):
    """Dense search over the boundary of the normalized box, bisection on the scale."""
    t = np.linspace(0, 4, n_dir, endpoint=False)
    best = np.inf
    for ti in t:  # perimeter of [-1, 1]²
        side, f = int(ti), ti - int(ti)
        v = [(1, 2 * f - 1), (1 - 2 * f, 1), (-1, 1 - 2 * f), (2 * f - 1, -1)][side]
        kv = lambda s, v=v: K_NOM * (1 + s * v[0] * K_PCT / 100)  # noqa: E731
        cv = lambda s, v=v: C_NOM * (1 + s * v[1] * C_PCT / 100)  # noqa: E731
        ss = np.geomspace(1e-2, 50, 120)
        bad = [not _stable(kv(s), cv(s), b1, b0) for s in ss]
        if not any(bad):
            continue
        i = bad.index(True)
        lo, hi = (ss[i - 1] if i else 0.0), ss[i]
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if not _stable(kv(mid), cv(mid), b1, b0) else (mid, hi)
        best = min(best, hi)
    return best


@pytest.fixture(scope="module")
def small_results():
    return {name: (b, _loop(*b), jm.robstab(_loop(*b))) for name, b in LOOPS.items()}


def test_bounds_bracket_brute_force_with_small_gap(small_results):
    for name, (b, _, r) in small_results.items():
        brute = _brute_margin(*b)
        assert r.lower <= brute * (1 + 1e-9), name
        assert brute <= r.upper * (1 + 1e-2), name  # brute force samples the same boundary
        assert (r.upper - r.lower) / r.upper < 0.05, (name, r.lower, r.upper)
        assert r.nominally_stable and r.lower > 1.0


def test_destabilizing_values_are_honest(small_results):
    for name, (_, cl, r) in small_results.items():
        A = cl.subs(r.destabilizing).A  # physical values substituted into the uncertain loop
        lam = np.linalg.eigvals(A)
        i = np.argmin(np.abs(lam.real))
        assert abs(lam[i].real) < 1e-6, name
        assert abs(abs(lam[i].imag) - r.critical_frequency) < 1e-6 * max(1.0, r.critical_frequency)
        assert max(abs(v) for v in r.destabilizing_normalized.values()) == pytest.approx(r.upper)
    assert small_results["omega=0"][2].critical_frequency < 1e-6  # k + b0 → 0: a real pole
    assert small_results["omega>0"][2].critical_frequency > 1.0
    assert "can tolerate up to" in small_results["omega>0"][2].report


def _k2_positive_feedback():
    """The paper's K2 (Table III row 2) with scipy CAREs, independent of jaxmode's synthesis:
    S&P eq. (9.80) central controller of Gs = W2 P W1 at γ = 1.1 γ_min, positive feedback,
    so the plant sees u = W1 K∞ W2 y (DESIGN.md)."""
    W1, W2 = (w.to_control() for w in jm.PaperWeights()(uuv.paper_candidates()[1]))
    Gs = W2 * uuv.nominal_plant() * W1
    A, B, C = Gs.A, Gs.B, Gs.C
    X = sl.solve_continuous_are(A, B, C.T @ C, np.eye(B.shape[1]))
    Z = sl.solve_continuous_are(A.T, C.T, B @ B.T, np.eye(C.shape[0]))
    gmin = np.sqrt(1 + np.max(np.linalg.eigvals(X @ Z).real))
    g2 = (1.1 * gmin) ** 2
    Lt = ((1 - g2) * np.eye(A.shape[0]) + X @ Z).T
    BK = g2 * np.linalg.solve(Lt, Z @ C.T)
    Kinf = control.ss(A - B @ B.T @ X + BK @ C, BK, B.T @ X, np.zeros((B.shape[1], C.shape[0])))
    return W1 * Kinf * W2, gmin


def test_uuv_closed_loop_with_paper_k2(tmp_path):
    K, gmin = _k2_positive_feedback()
    assert gmin == pytest.approx(2.8948, abs=1e-4)  # Table IV RRNC of K2
    cl = uuv.uncertain_plant().feedback(K, sign=1)
    r = jm.robstab(
        cl, np.logspace(-3, 3, 48), complexify=0.0, n_directions=32, n_iter=100, lower_curve=False
    )
    assert r.nominally_stable
    assert 1.0 < r.lower <= r.upper < 10.0  # robustly stable to ±30 %, destabilized below ×10
    lam = np.linalg.eigvals(cl.subs(r.destabilizing).A)
    i = np.argmin(np.abs(lam.real))
    assert abs(lam[i].real) < 1e-6
    fig = jm.plot_mu(r)
    fig.savefig(tmp_path / "mu.png")
    assert (tmp_path / "mu.png").stat().st_size > 1000


def test_plot_mu_says_when_the_critical_frequency_is_left_of_the_axis(small_results):
    """ω = 0 has no place on a log axis: the marker was drawn at the grid's first frequency
    with a label that read as that frequency (the report's fig10 for a DC-critical loop)."""
    labels = {}
    for name, (_, _, r) in small_results.items():
        fig = jm.plot_mu(r)
        labels[name] = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert any("left of the axis" in t for t in labels["omega=0"])
    assert not any("left of the axis" in t for t in labels["omega>0"])


def test_polish_pass_keeps_the_smaller_valid_bound(small_results):
    # the second, longer D,G pass only ever lowers μ̄ (both passes are upper bounds), never
    # below the certified lower bound, and so never lowers the margin's lower bound
    _, cl, r0 = small_results["omega>0"]
    r1 = jm.robstab(cl, n_iter=40, polish_iter=400)
    r2 = jm.robstab(cl, n_iter=40)
    assert np.all(r1.mu_upper <= r2.mu_upper * (1 + 1e-12))
    assert np.all(r1.mu_lower <= r1.mu_upper * (1 + 1e-9))
    assert r1.lower >= r2.lower * (1 - 1e-12) and r1.lower <= r1.upper


def test_input_validation():
    with pytest.raises(TypeError, match="USS"):
        jm.robstab(control.tf([1], [1, 1]))
    cl = _loop(*LOOPS["omega>0"])
    with pytest.raises(ValueError, match="omega"):
        jm.robstab(cl, omega=[1.0, -1.0, 2.0])
    with pytest.raises(ValueError, match="complexify"):
        jm.robstab(cl, complexify=2.0)


def test_upper_curve_is_the_smaller_of_dg_and_ab13md(small_results):
    # every real parameter enters once (k and c): AB13MD applies to the complexified matrix
    # (real 1×1 and complex 1×1 blocks), and with ab13md=True the curve is
    # min(D,G iteration, AB13MD) pointwise
    import slycot

    from jaxmode.robust import _robstab as R
    from jaxmode.robust._mu import _CREP, _REAL, _Struct

    _, cl, r_default = small_results["omega>0"]
    r = jm.robstab(cl, ab13md=True, polish_iter=0)
    assert r.lower >= r_default.lower * (1 - 1e-9) or r.lower == pytest.approx(r_default.lower)
    A0, Bw, Cz, Dzw, blocks, _ = cl.stability_lft()
    L = tuple(np.asarray(x) for x in (A0, Bw, Cz, Dzw))
    K = len(blocks)
    st = _Struct((_REAL,) * K + (_CREP,) * K, (1,) * 2 * K, (1,) * 2 * K)
    w = r.omega[::8]
    dg = R._chunked(lambda x: R._mu_upper_chunk(L, x, st, r.complexify, 150), w)
    Ms = R._chunked(lambda x: R._m_chunk(L, x, r.complexify), w)
    nb, it = np.ones(2 * K, dtype=np.int64), np.array([1] * K + [2] * K, dtype=np.int64)
    ab = np.array([slycot.ab13md(M, nb, it)[0] for M in Ms])
    np.testing.assert_allclose(r.mu_upper[::8], np.minimum(dg, ab), rtol=1e-9)
    assert np.all(r.mu_lower <= r.mu_upper * (1 + 1e-9))
