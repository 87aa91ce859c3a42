"""The robust steady-state error by Woodbury on the DC equations (``robust_ess``) against the
closed-loop solve it replaced (``robust_ess_closed_loop``, itself checked against numpy in
test_pipeline), and the fallback for plants whose A is singular."""

import jax
import numpy as np

from jaxmode.pipeline._config import config_from_dict
from jaxmode.pipeline._problem import Problem, robust_ess, robust_ess_closed_loop
from jaxmode.plants import uuv
from tests.conftest import uuv_problem


def _both(prob, theta):
    K = prob.synthesize(theta).K2dof
    f = jax.jit(
        jax.vmap(
            lambda k: (
                robust_ess(k, prob.data, prob.sim),
                robust_ess_closed_loop(k, prob.data, prob.sim),
            )
        )
    )
    return (np.asarray(v) for v in f(K))


def test_woodbury_equals_the_closed_loop_solve():
    prob = uuv_problem()  # 8 perturbed plants; its synthesis program is shared (conftest)
    assert prob.data.dc_ok
    rng = np.random.default_rng(7)
    theta = np.vstack([uuv.paper_candidates(), rng.uniform(1.0, 500.0, (3, 12))])
    fast, ref = _both(prob, theta)
    finite = np.isfinite(ref)
    assert finite[:5].all()  # the paper's designs have finite robust e_ss
    np.testing.assert_array_equal(np.isfinite(fast), finite)
    np.testing.assert_allclose(fast[finite], ref[finite], rtol=1e-9, atol=1e-12)


def test_a_plant_with_an_integrator_has_no_dc_gain():
    """A type-1 plant: A is singular, P(0) does not exist, so the DC data are NaN and
    ``dc_ok`` is False: :class:`Problem` then builds its e_ss stage on the closed-loop solve."""
    raw = {
        "plant": {
            "A": [[0.0, 1.0], [0.0, -2.0]],
            "B": [[0.0, 0.0], [1.0, 0.5]],
            "C": [[1.0, 0.0], [0.0, 1.0]],
        },
        "uncertainty": {"n_plants": 4},
    }
    data = Problem.from_config(config_from_dict(raw)).data
    assert not data.dc_ok
    assert np.all(np.isnan(np.asarray(data.nom_dc)))
    assert np.all(np.isnan(np.asarray(data.pert_xdc)))
