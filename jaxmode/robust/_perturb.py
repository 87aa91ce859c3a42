"""Finite sets of perturbed plants for the ν-gap constraint (paper eqs. 28-29).

The paper measures the chordal radius "from the frequency response of a finite number of
perturbed plants". The set used here is multiplicative real perturbation of the physical
coefficients: every nonzero entry of A that is not declared exact (the UUV's kinematic
``θ' = q`` is exact) gets its own factor ``1 + δ_ij·p``, and each group of B columns shares one
factor (the UUV's thrusters 2 and 3 share geometry, so B keeps rank 2; see ../shared/DESIGN.md for
the measured effect of the alternatives). δ ∈ [−1, 1], p = percent / 100.

The set mixes vertices of the box (where the worst case of a multilinear dependence tends to
lie) with uniform interior samples; half of each, seeded, deterministic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ParametricSet:
    """Which coefficients vary, and by how much.

    Attributes
    ----------
    A, B : np.ndarray  # nominal [n, n], [n, m]
    percent : float
    a_entries : tuple[tuple[int, int], ...]  # uncertain (row, col) of A, each independent
    b_groups : tuple[tuple[int, ...], ...]   # B columns sharing one factor
    """

    A: np.ndarray
    B: np.ndarray
    percent: float
    a_entries: tuple[tuple[int, int], ...]
    b_groups: tuple[tuple[int, ...], ...]

    @staticmethod
    def from_exact(A, B, percent, exact_A=(), b_groups=None) -> ParametricSet:
        """Every nonzero entry of A except ``exact_A`` is uncertain; B by column groups."""
        A = np.asarray(A, float)
        B = np.asarray(B, float)
        exact = {tuple(e) for e in exact_A}
        entries = tuple(
            (i, j)
            for i in range(A.shape[0])
            for j in range(A.shape[1])
            if A[i, j] != 0 and (i, j) not in exact
        )
        if b_groups is None:
            b_groups = tuple((j,) for j in range(B.shape[1]))
        return ParametricSet(A, B, float(percent), entries, tuple(tuple(g) for g in b_groups))

    @property
    def n_params(self) -> int:
        return len(self.a_entries) + len(self.b_groups)

    def apply(self, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Perturbed ``(A, B)`` for normalized ``delta`` in [−1, 1] (``[n_params]``)."""
        delta = np.asarray(delta, float)
        p = self.percent / 100.0
        A = self.A.copy()
        B = self.B.copy()
        na = len(self.a_entries)
        for k, (i, j) in enumerate(self.a_entries):
            A[i, j] *= 1.0 + p * delta[k]
        for k, cols in enumerate(self.b_groups):
            B[:, list(cols)] *= 1.0 + p * delta[na + k]
        return A, B

    def deltas(self, n: int, seed: int = 0) -> np.ndarray:
        """``n`` normalized perturbations ``[n, n_params]``: half box vertices, half uniform."""
        rng = np.random.default_rng(seed)
        n_corner = n // 2
        corners = rng.choice([-1.0, 1.0], size=(n_corner, self.n_params))
        interior = rng.uniform(-1.0, 1.0, size=(n - n_corner, self.n_params))
        return np.concatenate([corners, interior], axis=0)

    def sample(self, n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """``n`` perturbed plants as stacked ``(A [n, nx, nx], B [n, nx, nu])``."""
        pairs = [self.apply(d) for d in self.deltas(n, seed)]
        return np.stack([a for a, _ in pairs]), np.stack([b for _, b in pairs])
