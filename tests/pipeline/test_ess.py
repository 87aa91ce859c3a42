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


def _lightly_damped(c: float) -> Problem:
    """x1'' + 0.6 x1' + 2 x1 = u, the output y = c·x1 tracked, no integrator (a steady-state
    error on the perturbed plants), on a dense 64-point ν-gap grid."""
    cfg = config_from_dict({
        "name": "oscillator",
        "plant": {"A": [[0.0, 1.0], [-2.0, -0.6]], "B": [[0.0], [1.0]], "C": [[c, 0.0]]},
        "uncertainty": {"percent": 20.0, "n_plants": 6, "seed": 0},
        "weights": {"integrators": [False], "lower": [0.0] * 4, "upper": [20.0, 10.0, 10.0, 10.0]},
        "simulation": {"track": 0, "step": 0.5, "horizon": 20.0, "n_steps": 400},
    })  # fmt: skip
    return Problem.from_config(cfg, omega=np.logspace(-2.0, 2.0, 64))


def test_a_scaled_tracked_output_has_the_objectives_of_the_state():
    """A tracked output that is a state in other units (``C = [[57.3]]``: degrees of a state in
    radians) was refused when the problem was built (2026-12-24). The loop and the ν-gap see
    inputs and outputs only: with the output weight divided by the same 57.3 the shaped plant
    is the unscaled one, and for the same reference step the output follows the unscaled
    state's response, the input 57.3 times smaller. So the settling times, the overshoot,
    γ_min and the ν-gap constraint are the same, and so is the steady-state error, in the
    output's (the reference's) units: read on the state in radians it would be 98 % of the
    step."""
    c = 57.3
    base, prob = _lightly_damped(1.0), _lightly_damped(c)
    # the problem measures the tracked state in the output's units
    np.testing.assert_array_equal(np.asarray(prob.data.plant.C), [[1.0, 0.0]])
    np.testing.assert_allclose(np.asarray(prob.data.plant.A), [[0.0, c], [-2.0 / c, -0.6]])
    theta = np.array([[5.0, 0.5, 1.0, 1.0], [10.0, 1.0, 2.0, 2.0], [3.0, 2.0, 5.0, 4.0]])
    theta_c = theta.copy()
    theta_c[:, 3] /= c  # W2 = g
    ev0 = jax.tree_util.tree_map(np.asarray, base.evaluate(theta))
    ev = jax.tree_util.tree_map(np.asarray, prob.evaluate(theta_c))
    assert ev0.ok.all() and ev.ok.all()
    assert np.all(ev0.F[:, 1] > 1.0) and np.all(ev0.F[:, 2] > 0.05)  # overshoot, e_ss to see
    np.testing.assert_allclose(ev.F[:, :4], ev0.F[:, :4], rtol=1e-8)
    np.testing.assert_allclose(ev.F[:, 4], ev0.F[:, 4] / c, rtol=1e-8)  # the input peak
    np.testing.assert_allclose(ev.G, ev0.G, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(ev.gamma_min, ev0.gamma_min, rtol=1e-10)
