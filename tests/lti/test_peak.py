"""Peak search over frequency against slycot's H∞ norm (ab13dd, via control.norm)."""

import control
import jax
import jax.numpy as jnp
import numpy as np

import jaxmode as jm
from jaxmode.lti._peak import hinfnorm_grid, sup_over_frequency
from tests.conftest import random_stable_ss


def test_resonant_peak_found_between_grid_points():
    # |1/(1 - ω² + 2jζω)| peaks at ω = sqrt(1 - 2ζ²) with value 1/(2ζ sqrt(1 - ζ²))
    zeta = 0.002
    f = lambda w: 1.0 / jnp.abs(1.0 - w**2 + 2j * zeta * w)  # noqa: E731
    v, w = sup_over_frequency(f, jnp.logspace(-2, 2, 30))
    np.testing.assert_allclose(float(v), 1 / (2 * zeta * np.sqrt(1 - zeta**2)), rtol=1e-7)
    np.testing.assert_allclose(float(w), np.sqrt(1 - 2 * zeta**2), rtol=1e-7)


def test_hinfnorm_matches_slycot_ab13dd():
    rng = np.random.default_rng(11)
    systems = [random_stable_ss(rng, 6, 2, 3) for _ in range(20)]
    G = jm.SS(*(jnp.stack([getattr(jm.as_ss(s), f) for s in systems]) for f in "ABCD"))
    omega = jnp.concatenate([jnp.zeros(1), jnp.logspace(-3, 4, 400)])
    norms, _ = jax.jit(jax.vmap(lambda g: hinfnorm_grid(g, omega)))(G)
    for k, sys in enumerate(systems):
        ref = control.norm(sys, p="inf")  # slycot ab13dd (Bruinsma-Steinbuch)
        np.testing.assert_allclose(float(norms[k]), ref, rtol=1e-6)
