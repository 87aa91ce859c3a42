"""Decision rules: pick one controller from a set of Pareto candidates (paper Section IV).

The paper leaves the final choice to "the designer priority on the performance objectives"
(and cites a decision matrix, ref. [22]). Two documented, deterministic rules are offered:

``knee``
    Normalize every objective over the candidates to [0, 1] (0 = best candidate, 1 = worst;
    an objective that does not vary is ignored), then take the candidate closest in the
    Euclidean norm to the ideal point (all zeros): the compromise solution of multi-criteria
    decision making. It needs no user input.
``priorities``
    The same normalization, then the candidate with the smallest priority-weighted sum
    ``Σ_k w_k f̂_k``; a larger ``w_k`` means objective ``k`` matters more. Ties go to the lower
    index.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

RULES = ("knee", "priorities")


def normalize_objectives(F: np.ndarray) -> np.ndarray:
    """Map each column of ``F [n, k]`` linearly to [0, 1] over the finite rows (0 = best)."""
    F = np.asarray(F, float)
    finite = np.all(np.isfinite(F), axis=1)
    if not finite.any():
        raise ValueError("no candidate has finite objectives")
    lo = F[finite].min(axis=0)
    hi = F[finite].max(axis=0)
    span = np.where(hi > lo, hi - lo, np.inf)  # a constant objective contributes 0
    out = (F - lo) / span
    out[~finite] = np.inf
    return out


def select(F: np.ndarray, rule: str = "knee", priorities: Sequence[float] | None = None) -> int:
    """Index of the chosen candidate among the rows of ``F [n, k]`` (minimized objectives).

    Parameters
    ----------
    F : array  # [n_candidates, n_objectives]
    rule : {"knee", "priorities"}
    priorities : sequence of k non-negative floats, only for ``rule="priorities"``

    Raises
    ------
    ValueError
        For an unknown rule, priorities of the wrong length or sign, or no finite candidate.

    Examples
    --------
    >>> import numpy as np
    >>> import jaxmode as jm
    >>> F = np.array([[0.0, 1.0], [0.4, 0.4], [1.0, 0.0]])
    >>> jm.select(F)
    1
    >>> jm.select(F, "priorities", [1.0, 0.1])
    0
    """
    if rule not in RULES:
        raise ValueError(f"rule must be one of {RULES}, got {rule!r}")
    Fn = normalize_objectives(F)
    finite = np.all(np.isfinite(Fn), axis=1)
    Fz = np.where(finite[:, None], Fn, 0.0)
    if rule == "knee":
        score = np.sqrt(np.sum(Fz**2, axis=1))
    else:
        w = np.asarray(priorities if priorities is not None else np.ones(Fn.shape[1]), float)
        if w.shape != (Fn.shape[1],):
            raise ValueError(f"priorities must have {Fn.shape[1]} entries, got {w.shape}")
        if np.any(w < 0) or not np.all(np.isfinite(w)) or w.sum() <= 0:
            raise ValueError("priorities must be finite, non-negative, with a positive sum")
        score = Fz @ w
    return int(np.argmin(np.where(finite, score, np.inf)))
