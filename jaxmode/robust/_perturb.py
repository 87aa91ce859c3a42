"""Finite sets of perturbed plants for the ν-gap constraint (paper eqs. 28-29), and the same
uncertainty as an uncertain system for μ.

The paper measures the chordal radius "from the frequency response of a finite number of
perturbed plants". The set used here is multiplicative real perturbation of the physical
coefficients: every nonzero entry of A that is not declared exact (the UUV's kinematic
``θ' = q`` is exact) gets its own factor ``1 + δ_ij·p``, and B is perturbed either by groups
of columns sharing one factor (the UUV's thrusters 2 and 3 share geometry, so B keeps rank 2;
see ../shared/DESIGN.md for the measured effect of the alternatives) or entry by entry.
δ ∈ [−1, 1], p = percent / 100.

The set mixes vertices of the box (where the worst case of a multilinear dependence tends to
lie) with uniform interior samples, seeded and deterministic. :class:`ParametricSet` is the one
description of the uncertainty: the design's ν-gap plants (:meth:`ParametricSet.sample`), the
Monte Carlo of the validation and the uncertain model of the μ analysis
(:meth:`ParametricSet.uncertain`) all come from it.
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
    b_entries : tuple[tuple[int, int], ...]  # uncertain (row, col) of B, each independent

    The parameters are ordered ``a_entries``, then ``b_groups``, then ``b_entries``
    (:attr:`names`).

    Examples
    --------
    >>> import numpy as np
    >>> ps = ParametricSet.from_exact([[-1.0, 1.0], [0.0, -2.0]], [[0.0], [1.0]], 30.0)
    >>> ps.names
    ('a_11', 'a_12', 'a_22', 'b_T1')
    >>> A, B = ps.apply(np.array([1.0, 0.0, -1.0, 1.0]))
    >>> A.tolist(), B.ravel().tolist()
    ([[-1.3, 1.0], [0.0, -1.4]], [0.0, 1.3])
    """

    A: np.ndarray
    B: np.ndarray
    percent: float
    a_entries: tuple[tuple[int, int], ...]
    b_groups: tuple[tuple[int, ...], ...]
    b_entries: tuple[tuple[int, int], ...] = ()

    @staticmethod
    def from_exact(A, B, percent, exact_A=(), b_groups=None) -> ParametricSet:
        """Every nonzero entry of A except ``exact_A`` is uncertain; B by column groups.

        ``b_groups``: a tuple of column groups, each sharing one factor (default: one factor
        per column), or ``"entries"``: every nonzero entry of B on its own.
        """
        A = np.asarray(A, float)
        B = np.asarray(B, float)
        exact = {tuple(e) for e in exact_A}
        entries = tuple(
            (i, j)
            for i in range(A.shape[0])
            for j in range(A.shape[1])
            if A[i, j] != 0 and (i, j) not in exact
        )
        b_entries: tuple[tuple[int, int], ...] = ()
        if isinstance(b_groups, str):
            if b_groups != "entries":
                raise ValueError(f"b_groups must be column groups or 'entries', got {b_groups!r}")
            b_groups = ()
            b_entries = tuple(
                (i, j) for i in range(B.shape[0]) for j in range(B.shape[1]) if B[i, j] != 0
            )
        elif b_groups is None:
            b_groups = tuple((j,) for j in range(B.shape[1]))
        groups = tuple(tuple(g) for g in b_groups)
        return ParametricSet(A, B, float(percent), entries, groups, b_entries)

    @property
    def n_params(self) -> int:
        return len(self.a_entries) + len(self.b_groups) + len(self.b_entries)

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names, 1-based: ``a_ij``, ``b_T<columns>`` (a column group), ``b_ij``."""
        return (
            tuple(f"a_{i + 1}{j + 1}" for i, j in self.a_entries)
            + tuple("b_T" + "".join(str(j + 1) for j in g) for g in self.b_groups)
            + tuple(f"b_{i + 1}{j + 1}" for i, j in self.b_entries)
        )

    def apply(self, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Perturbed ``(A, B)`` for normalized ``delta`` in [−1, 1] (``[n_params]``)."""
        delta = np.asarray(delta, float)
        p = self.percent / 100.0
        A = self.A.copy()
        B = self.B.copy()
        na, ng = len(self.a_entries), len(self.b_groups)
        for k, (i, j) in enumerate(self.a_entries):
            A[i, j] *= 1.0 + p * delta[k]
        for k, cols in enumerate(self.b_groups):
            B[:, list(cols)] *= 1.0 + p * delta[na + k]
        for k, (i, j) in enumerate(self.b_entries):
            B[i, j] *= 1.0 + p * delta[na + ng + k]
        return A, B

    def deltas(self, n: int, seed: int = 0, corners: float = 0.5) -> np.ndarray:
        """``n`` normalized perturbations ``[n, n_params]``: ``⌊corners·n⌋`` box vertices
        first, the rest uniform inside the box."""
        rng = np.random.default_rng(seed)
        n_corner = int(float(corners) * n)  # = n // 2 for the default half
        corner = rng.choice([-1.0, 1.0], size=(n_corner, self.n_params))
        interior = rng.uniform(-1.0, 1.0, size=(n - n_corner, self.n_params))
        return np.concatenate([corner, interior], axis=0)

    def sample(self, n: int, seed: int = 0, corners: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
        """``n`` perturbed plants as stacked ``(A [n, nx, nx], B [n, nx, nu])``.

        One plant at a time on the host: ``n`` is what the caller asks for (a design's
        ``uncertainty.n_plants`` is bounded by the config, ``MAX_PLANTS``)."""
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ValueError(f"n must be a positive integer (plants to draw), got {n!r}")
        pairs = [self.apply(d) for d in self.deltas(n, seed, corners)]
        return np.stack([a for a, _ in pairs]), np.stack([b for _, b in pairs])

    def uncertain(self, C, D=None):
        """The same uncertainty as a :class:`~jaxmode.robust._uncertain.USS` (for μ, robstab).

        Each parameter is a :func:`~jaxmode.robust._uncertain.ureal` named as in
        :attr:`names`: ``a_ij`` with nominal ``A[i, j]`` and ``±percent`` %, a B factor with
        nominal 1 and range ``1 ± percent/100``. The box is the one :meth:`apply` spans;
        only the orientation differs for a negative nominal (``ureal``'s δ = +1 is the upper
        end of the range, :meth:`apply` scales by ``1 + pδ``), so
        ``apply(δ)`` equals the USS at ``δ · sign(nominal)``.

        Parameters
        ----------
        C : array_like  # [p, n], exact
        D : array_like, optional  # [p, m], exact; zeros if omitted
        """
        from ._uncertain import ureal, uss

        pct = self.percent
        n, m = self.B.shape
        A = self.A.astype(object)
        for (i, j), name in zip(self.a_entries, self.names, strict=False):
            A[i, j] = ureal(name, float(self.A[i, j]), percent=pct)
        B = self.B.astype(object)
        na, ng = len(self.a_entries), len(self.b_groups)
        for g, name in zip(self.b_groups, self.names[na : na + ng], strict=True):
            f = ureal(name, 1.0, percent=pct)
            for j in g:
                for i in range(n):
                    B[i, j] = 0.0 if self.B[i, j] == 0.0 else float(self.B[i, j]) * f
        for (i, j), name in zip(self.b_entries, self.names[na + ng :], strict=True):
            B[i, j] = ureal(name, float(self.B[i, j]), percent=pct)
        C = np.asarray(C, float)
        D = np.zeros((C.shape[0], m)) if D is None else np.asarray(D, float)
        return uss(A, B, C, D)
