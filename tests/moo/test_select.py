"""Decision rules for the final candidate."""

import numpy as np
import pytest

from jaxmode.moo._select import normalize_objectives, select


def test_knee_and_priorities():
    F = np.array([[0.0, 10.0], [4.0, 4.0], [10.0, 0.0], [np.inf, 0.0]])
    assert select(F) == 1
    assert select(F, "priorities", [1.0, 0.0]) == 0
    assert select(F, "priorities", [0.0, 1.0]) == 2  # the infinite row never wins
    Fn = normalize_objectives(F)
    np.testing.assert_allclose(Fn[:3], [[0, 1], [0.4, 0.4], [1, 0]])


def test_constant_objective_is_ignored():
    F = np.array([[1.0, 5.0, 0.0], [2.0, 5.0, 0.0], [3.0, 5.0, 0.0]])
    assert select(F) == 0


def test_bad_arguments():
    with pytest.raises(ValueError, match="rule must be one of"):
        select(np.zeros((2, 2)), "best")
    with pytest.raises(ValueError, match="priorities must have 2 entries"):
        select(np.eye(2), "priorities", [1.0])
    with pytest.raises(ValueError, match="non-negative"):
        select(np.eye(2), "priorities", [1.0, -1.0])
    with pytest.raises(ValueError, match="no candidate has finite"):
        select(np.full((2, 2), np.inf))
