"""The embedded UUV model (paper eqs. 19-20) and the paper's weight structure (eq. 35)."""

import control
import jax
import numpy as np

import jaxmode as jm
from jaxmode.plants import uuv

OMEGA = np.logspace(-3, 3, 61)


def test_nominal_plant_is_the_paper():
    P = uuv.nominal_plant()
    # eq. (19) and (20), typed here again from the paper's text as an independent check
    np.testing.assert_array_equal(P.A[3], [0, 0, 1, 0])
    assert P.A[0, 0] == -0.6122 and P.A[2, 1] == 2.4393 and P.A[1, 3] == 0.0066
    assert P.B[0, 0] == 1.669225e-03 and P.B[2, 0] == -2.73863e-04 and P.B[1, 1] == -1.92728e-06
    np.testing.assert_array_equal(P.B[:, 1], P.B[:, 2])  # thrusters 2 and 3 share geometry
    assert np.linalg.matrix_rank(P.B) == 2
    np.testing.assert_array_equal(P.C, np.eye(4)[[0, 2, 3]])  # y = (u, q, θ)
    assert P.input_labels == ["dT1", "dT2", "dT3"]
    assert P.output_labels == ["u", "q", "theta"]
    assert np.all(np.linalg.eigvals(P.A).real < 0)  # open loop is stable


def test_paper_candidates_table_iii():
    K = uuv.paper_candidates()
    assert K.shape == (5, 12)
    np.testing.assert_array_equal(K[1, :3], [104.47, 448.60, 54.58])
    np.testing.assert_array_equal(K[4, -1], 431.34)


def _hand_built_weights(th):
    """W1, W2 of eq. (35) built with control.tf by hand (the reference)."""
    s = control.tf("s")
    w11 = th[0] * (s + th[1]) / (s + th[2])
    w12 = th[3] * (s + th[4]) / (s + th[5])
    w13 = th[6] * (s + th[7]) / (s * (s + th[8]))
    return [w11, w12, w13], th[9:12]


def test_paper_weights_match_hand_built_tf():
    ws = jm.PaperWeights()
    for th in uuv.paper_candidates():
        W1, W2 = ws(th)
        H1 = np.asarray(jm.freqresp(W1, OMEGA))
        H2 = np.asarray(jm.freqresp(W2, OMEGA))
        w1d, w2d = ws.freqresp_diag(th, OMEGA)
        F1, F2 = ws.freqresp(th, OMEGA)
        ref, gains = _hand_built_weights(th)
        for k, tfk in enumerate(ref):
            r = control.frequency_response(tfk, OMEGA).complex.ravel()
            np.testing.assert_allclose(H1[:, k, k], r, rtol=1e-10)
            np.testing.assert_allclose(np.asarray(w1d[:, k]), r, rtol=1e-12)
            np.testing.assert_allclose(np.asarray(F1[:, k, k]), r, rtol=1e-12)
        off = H1 * (1 - np.eye(3))
        assert np.all(off == 0)
        np.testing.assert_allclose(H2[0], np.diag(gains), rtol=1e-15)
        np.testing.assert_allclose(np.asarray(w2d), gains)
        np.testing.assert_allclose(np.asarray(F2[5]), np.diag(gains))


def test_shaped_plant_k2_matches_control():
    th = uuv.paper_candidates()[1]
    W1, W2 = jm.PaperWeights()(th)
    P = uuv.nominal_plant()
    Gs = jm.series(jm.series(W1, jm.as_ss(P)), W2)
    ref_w1, gains = _hand_built_weights(th)
    W1c = control.append(*[control.tf2ss(w) for w in ref_w1])
    ref = control.series(W1c, P, control.ss([], [], [], np.diag(gains)))
    H = np.asarray(jm.freqresp(Gs, OMEGA))
    Href = np.moveaxis(control.frequency_response(ref, OMEGA).complex, -1, 0)
    np.testing.assert_allclose(H, Href, rtol=1e-9, atol=1e-9 * np.abs(Href).max())


def test_weights_jit_and_vmap():
    ws = jm.PaperWeights()
    K = uuv.paper_candidates()
    W1b, _ = jax.jit(jax.vmap(ws))(K)
    for i in range(5):
        np.testing.assert_array_equal(np.asarray(W1b.A[i]), np.asarray(ws(K[i])[0].A))


def test_custom_weights():
    import jax.numpy as jnp

    def fn(th):
        W1 = jm.SS(
            jnp.zeros((1, 1)), jnp.ones((1, 1)), (th[0] * th[1]).reshape(1, 1), th[0].reshape(1, 1)
        )
        return W1, jm.static_gain(jnp.eye(1))

    ws = jm.CustomWeights(fn, n_params=2, n_inputs=1, n_outputs=1)
    H1, H2 = ws.freqresp(jnp.array([2.0, 3.0]), OMEGA)
    np.testing.assert_allclose(np.asarray(H1[:, 0, 0]), 2.0 * (1j * OMEGA + 3.0) / (1j * OMEGA))
    np.testing.assert_allclose(np.asarray(H2[:, 0, 0]), 1.0)


def test_leadlag_weights_general_size():
    ws = jm.LeadLagWeights(n_inputs=2, n_outputs=1, integrators=(True, False))
    th = np.array([2.0, 0.5, 3.0, 4.0, 1.0, 10.0, 7.0])
    assert ws.n_params == 7
    W1, W2 = ws(th)
    assert W1.shape == (3, 2, 2) and W2.shape == (0, 1, 1)
    s = control.tf("s")
    refs = [2.0 * (s + 0.5) / (s * (s + 3.0)), 4.0 * (s + 1.0) / (s + 10.0)]
    H = np.asarray(jm.freqresp(W1, OMEGA))
    w1d, w2d = ws.freqresp_diag(th, OMEGA)
    for k, r in enumerate(refs):
        ref = control.frequency_response(r, OMEGA).complex.ravel()
        np.testing.assert_allclose(H[:, k, k], ref, rtol=1e-10)
        np.testing.assert_allclose(np.asarray(w1d[:, k]), ref, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(w2d), [7.0])


def test_leadlag_weights_bad_integrators():
    import pytest

    with pytest.raises(ValueError, match="integrators has 2 entries"):
        jm.LeadLagWeights(n_inputs=3, n_outputs=3, integrators=(True, False))
