"""Shared fixtures. Importing jaxmode turns on float64 before any test builds an array."""

import control
import numpy as np
import pytest

import jaxmode  # noqa: F401  (enables jax_enable_x64)


def random_stable_ss(rng: np.random.Generator, n: int, m: int, p: int, strictly_proper=False):
    """A random stable continuous system (python-control's rss with a seeded generator)."""
    # rss draws from numpy's global RNG; seed it from our generator for reproducibility
    np.random.seed(int(rng.integers(0, 2**31 - 1)))  # noqa: NPY002
    sys = control.rss(n, p, m, strictly_proper=strictly_proper)
    return sys


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)
