"""The perturbed-plant set (jaxmode.robust._perturb.ParametricSet): one description of the
uncertainty for the ν-gap plants, the Monte Carlo and the μ model."""

import numpy as np
import pytest

from jaxmode import uuv
from jaxmode.pipeline._config import default_config
from jaxmode.pipeline._problem import Problem
from jaxmode.robust._perturb import ParametricSet


@pytest.mark.parametrize("b_model", uuv.B_MODELS)
def test_uss_spans_the_same_box_as_apply(b_model):
    """apply(δ) equals the uncertain model evaluated at δ·sign(nominal) (ureal's δ = +1 is the
    top of the range; apply scales by 1 + pδ), parameter by parameter and name by name."""
    ps = uuv.parametric_set(30.0, b_model)
    P = ps.uncertain(uuv.C_PAPER)
    assert tuple(b[0] for b in P.blocks) == ps.names
    nominal = np.r_[
        [ps.A[i, j] for i, j in ps.a_entries],
        np.ones(len(ps.b_groups)),
        [ps.B[i, j] for i, j in ps.b_entries],
    ]
    for d in ps.deltas(6, seed=3):
        A, B = ps.apply(d)
        S = P.S.evaluate(dict(zip(ps.names, d * np.sign(nominal), strict=True)))
        np.testing.assert_allclose(S[:4, :4], A, rtol=1e-13, atol=0)
        np.testing.assert_allclose(S[:4, 4:], B, rtol=1e-13, atol=1e-300)
        np.testing.assert_array_equal(S[4:, :4], uuv.C_PAPER)


def test_entries_model_and_names():
    ps = ParametricSet.from_exact(
        [[-1.0, 2.0], [0.0, -3.0]], [[0.5, 0.0], [0.0, 4.0]], 10.0, b_groups="entries"
    )
    assert ps.names == ("a_11", "a_12", "a_22", "b_11", "b_22") and ps.n_params == 5
    A, B = ps.apply(np.array([1.0, -1.0, 0.5, -1.0, 1.0]))
    np.testing.assert_allclose(A, [[-1.1, 1.8], [0.0, -3.15]], rtol=1e-15)
    np.testing.assert_allclose(B, [[0.45, 0.0], [0.0, 4.4]], rtol=1e-15)
    with pytest.raises(ValueError, match="b_groups"):
        ParametricSet.from_exact([[1.0]], [[1.0]], 10.0, b_groups="cols")


def test_corner_fraction_and_seed():
    ps = uuv.parametric_set()
    d = ps.deltas(10, seed=4, corners=0.3)
    assert np.all(np.abs(d[:3]) == 1.0) and np.all(np.abs(d[3:]) < 1.0)
    np.testing.assert_array_equal(ps.deltas(64, seed=1), ps.deltas(64, seed=1, corners=0.5))
    A, _ = uuv.perturbed_plants(12, seed=4, corners=0.3)
    np.testing.assert_array_equal(A, ps.sample(12, seed=4, corners=0.3)[0])


def test_the_default_design_uses_the_uuv_set():
    """The default configuration, the UUV module and the report's μ model are one set."""
    ref = uuv.parametric_set()
    got = Problem.from_config(default_config()).parametric
    for f in ("percent", "a_entries", "b_groups", "b_entries"):
        assert getattr(got, f) == getattr(ref, f), f
    np.testing.assert_array_equal(got.A, ref.A)
    np.testing.assert_array_equal(got.B, ref.B)
    cfg = default_config()
    A, B = got.sample(cfg.uncertainty.n_plants, cfg.uncertainty.seed)
    np.testing.assert_array_equal(
        A, uuv.perturbed_plants(cfg.uncertainty.n_plants, cfg.uncertainty.seed)[0]
    )


def test_sample_names_a_bad_count():
    ps = uuv.parametric_set()
    for n in (0, 2.5, "4", True):
        with pytest.raises(ValueError, match="n must be a positive integer"):
            ps.sample(n)
