"""Uncertain real parameters and uncertain state-space models as exact LFTs (host side).

An uncertain matrix is an upper linear fractional transformation (LFT)

    X(Δ) = F_u(M, Δ) = M22 + M21 Δ (I − M11 Δ)⁻¹ M12,    Δ = diag(δ_1 I_{r_1}, …, δ_K I_{r_K}),

of a constant real matrix ``M`` and normalized real parameters ``δ_i ∈ [−1, 1]`` (Zhou, Doyle
& Glover, *Robust and Optimal Control*, ch. 10; Skogestad & Postlethwaite §8.3). Sums,
products, inverses and concatenations of LFTs are LFTs (Redheffer star products), so rational
dependence such as ``k/m`` is represented exactly, with a parameter repeated ``r_i`` times as
needed. After each operation the realization is shrunk block by block with a Kalman-type
reduction (each block's uncontrollable and unobservable channels are dropped by an orthogonal
change of basis that commutes with ``δ_i I``), which keeps repeats small, e.g. a rank-one
dependence on a parameter costs one repeat however many entries it touches.

:func:`ureal` makes a parameter, :func:`uss` an uncertain state-space model ``USS`` whose
system matrix ``[[A, B], [C, D]]`` is such an LFT. Everything here is numpy; the analysis that
must be fast (μ, robust stability) takes the LFT's matrices to JAX.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import control
import jax
import numpy as np

from ..lti._ss import SS

__all__ = ["UMat", "USS", "UReal", "ureal", "uss"]


# ---------------------------------------------------------------------------------------------
# parameters


@dataclass(frozen=True)
class UReal:
    """Definition of one uncertain real parameter (see :func:`ureal`).

    The normalized ``δ ∈ [−1, 1]`` maps to the physical value by the Möbius map
    ``p(δ) = (nominal + β δ) / (1 + c δ)``: ``p(0) = nominal``, ``p(±1) = hi / lo``. A symmetric
    range has ``c = 0`` (affine). Growing the uncertainty by a factor ``k`` (robust stability
    margin) means ``δ ∈ [−k, k]``.
    """

    name: str
    nominal: float
    lo: float
    hi: float

    @property
    def c(self) -> float:
        return (2.0 * self.nominal - self.hi - self.lo) / (self.hi - self.lo)

    @property
    def beta(self) -> float:
        return self.hi * (1.0 + self.c) - self.nominal

    def value(self, delta):
        """Physical value at normalized ``delta`` (array-friendly)."""
        d = np.asarray(delta, dtype=float)
        return (self.nominal + self.beta * d) / (1.0 + self.c * d)

    def normalize(self, value):
        """Normalized δ of a physical value (inverse of :meth:`value`)."""
        p = np.asarray(value, dtype=float)
        return (p - self.nominal) / (self.beta - self.c * p)


def ureal(name: str, nominal, *, percent=None, plusminus=None, range=None) -> UMat:  # noqa: A002
    """An uncertain real parameter, as a 1×1 :class:`UMat` usable in arithmetic.

    Parameters
    ----------
    name : str
        Identifies the parameter: equal names are the same parameter everywhere.
    nominal : float
    percent : float or (float, float), optional
        ``±percent`` % of ``|nominal|`` (or ``(−a, +b)`` percent, asymmetric).
    plusminus : float or (float, float), optional
        ``nominal ± plusminus`` (or ``nominal + [−a, +b]``).
    range : (float, float), optional
        ``[lo, hi]`` containing ``nominal`` strictly inside.

    Exactly one of ``percent``, ``plusminus``, ``range`` must be given.

    Raises
    ------
    ValueError
        For a missing/duplicate range, a non-finite value, an empty range or a nominal outside.
    TypeError
        If ``name`` is not a non-empty string.

    Examples
    --------
    >>> import jaxmode as jm
    >>> k = jm.ureal("k", 2.0, percent=30)
    >>> m = jm.ureal("m", 1.0, range=(0.5, 2.0))
    >>> r = k / m
    >>> float(r.evaluate({"k": 0.0, "m": 0.0})[0, 0])
    2.0
    """
    if not isinstance(name, str) or not name:
        raise TypeError(f"name must be a non-empty string, got {name!r}")
    try:
        nom = float(nominal)
    except (TypeError, ValueError):
        raise TypeError(f"nominal must be a real number, got {nominal!r}") from None
    given = [x is not None for x in (percent, plusminus, range)]
    if sum(given) != 1:
        raise ValueError("give exactly one of percent=, plusminus=, range=")

    def pair(v, what):
        if isinstance(v, bool | str):
            raise TypeError(f"ureal {name!r}: {what} must be a number or a pair, got {v!r}")
        try:
            a = np.atleast_1d(np.asarray(v, dtype=float))
        except (TypeError, ValueError):
            raise TypeError(
                f"ureal {name!r}: {what} must be a number or a pair, got {v!r}"
            ) from None
        if not np.all(np.isfinite(a)):
            raise ValueError(f"ureal {name!r}: {what} must be finite, got {v!r}")
        if a.size == 1:
            # a single number is a symmetric ± width: a negative or zero one is a mistake, not
            # something to take the absolute value of silently
            if not a[0] > 0:
                raise ValueError(
                    f"ureal {name!r}: {what} must be positive (a ± width), got {float(a[0])}; "
                    f"give ({what}_minus, {what}_plus) as a pair for an asymmetric range"
                )
            return -a[0], a[0]
        if a.size == 2:
            return a[0], a[1]
        raise ValueError(f"{what} must be a number or a (minus, plus) pair, got {v!r}")

    if percent is not None:
        m, p = pair(percent, "percent")
        lo, hi = nom + m / 100.0 * abs(nom), nom + p / 100.0 * abs(nom)
    elif plusminus is not None:
        m, p = pair(plusminus, "plusminus")
        lo, hi = nom + m, nom + p
    else:
        r = np.asarray(range, dtype=float)
        if r.shape != (2,):
            raise ValueError(f"range must be (lo, hi), got {range!r}")
        lo, hi = float(r[0]), float(r[1])
    if not all(np.isfinite([nom, lo, hi])):
        raise ValueError(f"ureal {name!r}: nominal and range must be finite")
    if not lo < nom < hi:
        hint = " (a percent of a zero nominal is an empty range)" if nom == 0 else ""
        raise ValueError(
            f"ureal {name!r}: need lo < nominal < hi, got [{float(lo)}, {float(hi)}] around "
            f"{float(nom)}{hint}"
        )
    par = UReal(name, nom, float(lo), float(hi))
    return UMat(
        np.array([[-par.c]]),
        np.array([[1.0]]),
        np.array([[par.beta - nom * par.c]]),
        np.array([[nom]]),
        ((name, 1),),
        {name: par},
    )


# ---------------------------------------------------------------------------------------------
# uncertain matrices


def _is_number(x) -> bool:
    return isinstance(x, numbers.Number) and not isinstance(x, bool)


class UMat:
    """A real uncertain matrix ``F_u(M, Δ)`` (immutable; every operation returns a new one).

    Attributes
    ----------
    M11, M12, M21, M22 : np.ndarray  # [N, N], [N, m], [p, N], [p, m]
    blocks : tuple[(str, int), ...]
        ``(name, repeats)`` in channel order; ``N = Σ repeats``.
    params : dict[str, UReal]

    Supports ``+ - * / @ **`` with numbers, arrays and other ``UMat`` (``*`` is elementwise
    only with a scalar or a 1×1 operand, ``@`` is the matrix product), ``.T``, indexing,
    :meth:`inv`, :func:`hstack`/:func:`vstack`/:func:`block`.
    """

    __array_priority__ = 1000  # numpy defers to our reflected operators

    def __init__(self, M11, M12, M21, M22, blocks, params):
        self.M11 = np.asarray(M11, float).reshape(len(M11), -1) if len(M11) else np.zeros((0, 0))
        N = self.M11.shape[0]
        self.M22 = np.atleast_2d(np.asarray(M22, float))
        p, m = self.M22.shape
        self.M12 = np.asarray(M12, float).reshape(N, m)
        self.M21 = np.asarray(M21, float).reshape(p, N)
        self.blocks = tuple((str(n), int(r)) for n, r in blocks if int(r) > 0)
        self.params = {n: params[n] for n, _ in self.blocks}
        if sum(r for _, r in self.blocks) != N:
            raise ValueError("UMat: block repeats do not add up to the size of M11")

    # --- basic properties ----------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        return self.M22.shape

    @property
    def nominal(self) -> np.ndarray:
        """The value at Δ = 0."""
        return self.M22.copy()

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.blocks)

    def __repr__(self) -> str:
        bl = ", ".join(f"{n}×{r}" for n, r in self.blocks)
        return f"UMat(shape={self.shape}, blocks=[{bl}])"

    # --- construction helpers ------------------------------------------------------------------
    @staticmethod
    def const(X) -> UMat:
        X = np.atleast_2d(np.asarray(X, dtype=float))
        if X.ndim != 2:
            raise ValueError(f"a constant must be a scalar or a 2-D array, got shape {X.shape}")
        p, m = X.shape
        return UMat(np.zeros((0, 0)), np.zeros((0, m)), np.zeros((p, 0)), X, (), {})

    @staticmethod
    def lift(x) -> UMat:
        if isinstance(x, UMat):
            return x
        if _is_number(x) or isinstance(x, np.ndarray | list | tuple):
            return UMat.const(x)
        raise TypeError(f"cannot use {type(x).__name__} in an uncertain expression")

    def _delta_diag(self, values: dict) -> np.ndarray:
        return np.concatenate([np.full(r, float(values[n])) for n, r in self.blocks] or [[]])

    # --- evaluation ----------------------------------------------------------------------------
    def evaluate(self, deltas: dict) -> np.ndarray:
        """Value at NORMALIZED parameters ``{name: δ}`` (missing names count as 0)."""
        d = self._delta_diag({n: deltas.get(n, 0.0) for n in self.names})
        N = len(d)
        if N == 0:
            return self.M22.copy()
        DM = d[:, None] * self.M11
        X = np.linalg.solve(np.eye(N) - DM, d[:, None] * self.M12)
        return self.M22 + self.M21 @ X

    def subs_normalized(self, deltas: dict) -> UMat:
        """Close the named blocks at normalized values, keep the others uncertain."""
        sel = [n for n in self.names if n in deltas]
        if not sel:
            return self
        off = np.concatenate([[0], np.cumsum([r for _, r in self.blocks])]).astype(int)
        S = np.concatenate(
            [np.arange(off[i], off[i + 1]) for i, (n, _) in enumerate(self.blocks) if n in sel]
        )
        R = np.setdiff1d(np.arange(off[-1]), S)
        dS = np.concatenate([np.full(r, float(deltas[n])) for n, r in self.blocks if n in sel])
        Mss, Msr, Mrs, Mrr = (self.M11[np.ix_(a, b)] for a, b in ((S, S), (S, R), (R, S), (R, R)))
        # w_S = X (M_SR w_R + M_S2 u) with X = (I − Δ_S M_SS)⁻¹ Δ_S  (Redheffer star product)
        X = np.linalg.solve(np.eye(len(S)) - dS[:, None] * Mss, np.diag(dS))
        M11 = Mrr + Mrs @ X @ Msr
        M12 = self.M12[R] + Mrs @ X @ self.M12[S]
        M21 = self.M21[:, R] + self.M21[:, S] @ X @ Msr
        M22 = self.M22 + self.M21[:, S] @ X @ self.M12[S]
        blocks = tuple(b for b in self.blocks if b[0] not in sel)
        return UMat(M11, M12, M21, M22, blocks, self.params)._reduced()

    # --- structure bookkeeping -----------------------------------------------------------------
    @staticmethod
    def _merge_params(a: dict, b: dict) -> dict:
        out = dict(a)
        for n, p in b.items():
            if n in out and out[n] != p:
                raise ValueError(f"parameter {n!r} is defined twice with different ranges")
            out[n] = p
        return out

    def _grouped(self) -> UMat:
        """Permute channels so each name is one contiguous block (order of first appearance)."""
        order, seen = [], []
        for n, _ in self.blocks:
            if n not in seen:
                seen.append(n)
        off = np.concatenate([[0], np.cumsum([r for _, r in self.blocks])]).astype(int)
        blocks = []
        for n in seen:
            idx = [np.arange(off[i], off[i + 1]) for i, (m, _) in enumerate(self.blocks) if m == n]
            idx = np.concatenate(idx)
            order.append(idx)
            blocks.append((n, len(idx)))
        perm = np.concatenate(order) if order else np.zeros(0, int)
        return UMat(
            self.M11[np.ix_(perm, perm)],
            self.M12[perm],
            self.M21[:, perm],
            self.M22,
            tuple(blocks),
            self.params,
        )

    def _reduced(self, tol: float = 1e-11) -> UMat:
        """Block-wise Kalman reduction of the Δ channels (exact; see the module docstring)."""
        U = self._grouped()
        changed = True
        while changed:
            changed = False
            for i in range(len(U.blocks)):
                for dual in (False, True):
                    V = U._krylov_basis(i, dual, tol)
                    if V is not None:
                        U = U._project(i, V)
                        changed = True
                        break
                if changed:
                    break
        return U

    def _krylov_basis(self, i: int, dual: bool, tol: float):
        off = np.concatenate([[0], np.cumsum([r for _, r in self.blocks])]).astype(int)
        I = np.arange(off[i], off[i + 1])
        O = np.setdiff1d(np.arange(off[-1]), I)
        A = self.M11[np.ix_(I, I)]
        if not dual:
            B = np.hstack([self.M11[np.ix_(I, O)], self.M12[I]])
        else:
            A = A.T
            B = np.hstack([self.M11[np.ix_(O, I)].T, self.M21[:, I].T])
        r = len(I)
        scale = max(1.0, np.linalg.norm(A), np.linalg.norm(B))
        V = np.zeros((r, 0))
        K = B
        for _ in range(r):
            W = np.hstack([V, K])
            if W.shape[1] == 0:
                break
            u, s, _ = np.linalg.svd(W, full_matrices=False)
            q = int(np.sum(s > tol * scale))
            newV = u[:, :q]
            if q == V.shape[1]:
                break
            V = newV
            K = A @ V
        if V.shape[1] == r:
            return None
        return V  # orthonormal basis of the controllable (or observable) subspace

    def _project(self, i: int, V: np.ndarray) -> UMat:
        off = np.concatenate([[0], np.cumsum([r for _, r in self.blocks])]).astype(int)
        N = off[-1]
        I = np.arange(off[i], off[i + 1])
        keep_before = np.arange(0, off[i])
        keep_after = np.arange(off[i + 1], N)
        # T maps new channels to old: old = T new, with T = blkdiag(I, V, I); V orthonormal
        q = V.shape[1]
        T = np.zeros((N, off[i] + q + (N - off[i + 1])))
        T[keep_before, np.arange(off[i])] = 1.0
        T[np.ix_(I, np.arange(off[i], off[i] + q))] = V
        T[keep_after, np.arange(off[i] + q, T.shape[1])] = 1.0
        blocks = list(self.blocks)
        blocks[i] = (blocks[i][0], q)
        return UMat(
            T.T @ self.M11 @ T, T.T @ self.M12, self.M21 @ T, self.M22, tuple(blocks), self.params
        )

    # --- algebra -------------------------------------------------------------------------------
    @staticmethod
    def _diag_join(a: UMat, b: UMat):
        Na, Nb = a.M11.shape[0], b.M11.shape[0]
        M11 = np.block([[a.M11, np.zeros((Na, Nb))], [np.zeros((Nb, Na)), b.M11]])
        return M11, a.blocks + b.blocks, UMat._merge_params(a.params, b.params)

    def __add__(self, other) -> UMat:
        o = UMat.lift(other)
        a, b = self, o
        if a.shape != b.shape:
            if a.shape == (1, 1):
                a = a * np.ones(b.shape)
            elif b.shape == (1, 1):
                b = b * np.ones(a.shape)
            else:
                raise ValueError(f"cannot add shapes {a.shape} and {b.shape}")
        M11, blocks, params = UMat._diag_join(a, b)
        M12 = np.vstack([a.M12, b.M12])
        M21 = np.hstack([a.M21, b.M21])
        return UMat(M11, M12, M21, a.M22 + b.M22, blocks, params)._reduced()

    __radd__ = __add__

    def __neg__(self) -> UMat:
        return UMat(self.M11, self.M12, -self.M21, -self.M22, self.blocks, self.params)

    def __sub__(self, other) -> UMat:
        return self + (-UMat.lift(other))

    def __rsub__(self, other) -> UMat:
        return UMat.lift(other) + (-self)

    def __matmul__(self, other) -> UMat:
        a, b = self, UMat.lift(other)
        if a.shape[1] != b.shape[0]:
            raise ValueError(f"matmul: shapes {a.shape} and {b.shape} do not agree")
        # y = A(B u): channels [w_A; w_B]
        Na, Nb = a.M11.shape[0], b.M11.shape[0]
        M11 = np.block([[a.M11, a.M12 @ b.M21], [np.zeros((Nb, Na)), b.M11]])
        M12 = np.vstack([a.M12 @ b.M22, b.M12])
        M21 = np.hstack([a.M21, a.M22 @ b.M21])
        params = UMat._merge_params(a.params, b.params)
        return UMat(M11, M12, M21, a.M22 @ b.M22, a.blocks + b.blocks, params)._reduced()

    def __rmatmul__(self, other) -> UMat:
        return UMat.lift(other) @ self

    def __mul__(self, other) -> UMat:
        o = UMat.lift(other)
        if self.shape == (1, 1):
            return self._kron_eye(o.shape[0]) @ o  # s X = (s I_p) X
        if o.shape == (1, 1):
            return self @ o._kron_eye(self.shape[1])  # X s = X (s I_m)
        raise ValueError(
            "'*' needs a scalar (or 1×1) operand; use '@' for the matrix product "
            f"(shapes {self.shape}, {o.shape})"
        )

    def _kron_eye(self, p: int) -> UMat:
        """``s I_p`` for a 1×1 ``s`` (its Δ channels repeated p times, then reduced)."""
        E = np.eye(p)
        return UMat(
            np.kron(E, self.M11),
            np.kron(E, self.M12),
            np.kron(E, self.M21),
            np.kron(E, self.M22),
            self.blocks * p,
            self.params,
        )._reduced()

    def __rmul__(self, other) -> UMat:
        return UMat.lift(other) * self

    def inv(self) -> UMat:
        """Matrix inverse (the nominal value must be invertible)."""
        p, m = self.shape
        if p != m:
            raise ValueError(f"inv needs a square matrix, got {self.shape}")
        try:
            Di = np.linalg.inv(self.M22)
        except np.linalg.LinAlgError:
            raise ValueError("inv: the nominal value is singular") from None
        if np.linalg.cond(self.M22) > 1e12:
            raise ValueError("inv: the nominal value is singular to working precision")
        M11 = self.M11 - self.M12 @ Di @ self.M21
        return UMat(M11, self.M12 @ Di, -Di @ self.M21, Di, self.blocks, self.params)._reduced()

    def __truediv__(self, other) -> UMat:
        o = UMat.lift(other)
        if o.shape != (1, 1):
            raise ValueError("division is by a scalar (1×1) only; use .inv() for matrices")
        return self * o.inv()

    def __rtruediv__(self, other) -> UMat:
        return UMat.lift(other) * self.inv()

    def __pow__(self, k) -> UMat:
        if not (isinstance(k, int | np.integer)):
            raise TypeError(f"power must be an integer, got {k!r}")
        if self.shape[0] != self.shape[1]:
            raise ValueError("power of a non-square uncertain matrix")
        if k < 0:
            return self.inv() ** (-k)
        out = UMat.const(np.eye(self.shape[0]))
        base = self
        while k:
            if k & 1:
                out = out @ base
            base = base @ base
            k >>= 1
        return out

    @property
    def T(self) -> UMat:
        return UMat(self.M11.T, self.M21.T, self.M12.T, self.M22.T, self.blocks, self.params)

    def __getitem__(self, idx) -> UMat:
        if not isinstance(idx, tuple) or len(idx) != 2:
            raise TypeError("index an uncertain matrix with [rows, cols]")
        r, c = idx
        rows = np.arange(self.shape[0])[r]
        cols = np.arange(self.shape[1])[c]
        rows, cols = np.atleast_1d(rows), np.atleast_1d(cols)
        return UMat(
            self.M11,
            self.M12[:, cols],
            self.M21[rows],
            self.M22[np.ix_(rows, cols)],
            self.blocks,
            self.params,
        )._reduced()


def _vstack2(a: UMat, b: UMat) -> UMat:
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"vstack: column counts differ ({a.shape[1]} vs {b.shape[1]})")
    M11, blocks, params = UMat._diag_join(a, b)
    Na, Nb = a.M11.shape[0], b.M11.shape[0]
    M21 = np.block([[a.M21, np.zeros((a.shape[0], Nb))], [np.zeros((b.shape[0], Na)), b.M21]])
    return UMat(
        M11, np.vstack([a.M12, b.M12]), M21, np.vstack([a.M22, b.M22]), blocks, params
    )._reduced()


def vstack(items) -> UMat:
    """Stack uncertain/constant matrices vertically."""
    items = [UMat.lift(x) for x in items]
    out = items[0]
    for x in items[1:]:
        out = _vstack2(out, x)
    return out


def hstack(items) -> UMat:
    """Stack uncertain/constant matrices horizontally."""
    return vstack([UMat.lift(x).T for x in items]).T


def block(rows) -> UMat:
    """Assemble ``[[X11, X12, …], …]`` from uncertain/constant blocks (numbers are 1×1)."""
    return vstack([hstack(r) for r in rows])


def _from_entries(X, name: str) -> UMat:
    """A matrix whose entries are numbers or 1×1 UMat expressions."""
    if isinstance(X, UMat):
        return X
    arr = np.asarray(X, dtype=object)
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    if arr.ndim != 2:
        raise ValueError(f"{name} must be a 2-D matrix, got {arr.ndim} dimensions")
    if not any(isinstance(x, UMat) for x in arr.flat):
        try:
            vals = arr.astype(float)
        except (TypeError, ValueError):
            raise TypeError(f"{name} has entries that are neither numbers nor ureal") from None
        if not np.all(np.isfinite(vals)):
            raise ValueError(f"{name} contains non-finite entries (NaN or inf)")
        return UMat.const(vals)
    for x in arr.flat:
        if isinstance(x, UMat):
            if x.shape != (1, 1):
                raise ValueError(f"{name}: every entry must be a scalar expression")
        elif not _is_number(x):
            raise TypeError(f"{name}: entry {x!r} is neither a number nor an uncertain scalar")
        elif not np.isfinite(float(x)):
            raise ValueError(f"{name} contains non-finite entries (NaN or inf)")
    p, m = arr.shape
    # each row: Σ_j x_ij e_j'  (sparse in the parameters, reduced as it grows)
    rows = []
    for i in range(p):
        const = np.array([[float(x) if not isinstance(x, UMat) else 0.0 for x in arr[i]]])
        row = UMat.const(const)
        for j in range(m):
            if isinstance(arr[i, j], UMat):
                row = row + arr[i, j] @ np.eye(m)[j : j + 1]
        rows.append(row)
    return vstack(rows)


# ---------------------------------------------------------------------------------------------
# uncertain state space


def _as_control(sys) -> control.StateSpace:
    if isinstance(sys, SS):
        if sys.batch_shape:
            raise ValueError(f"cannot interconnect a batch of systems {sys.batch_shape}")
        sys = sys.to_control()
    if isinstance(sys, bool):
        raise TypeError("cannot interconnect an uncertain system with a bool")
    if isinstance(sys, control.StateSpace):
        G = sys
    elif isinstance(sys, control.TransferFunction):
        G = control.tf2ss(sys)
    elif _is_number(sys) or isinstance(sys, np.ndarray | list | tuple | jax.Array):
        K = np.atleast_2d(np.asarray(sys, dtype=float))
        if K.ndim != 2:
            raise ValueError(f"a gain must be a scalar or a 2-D array, got shape {K.shape}")
        if not np.all(np.isfinite(K)):
            raise ValueError("a gain contains non-finite entries (NaN or inf)")
        G = control.ss([], [], [], K)
    else:
        raise TypeError(f"cannot interconnect an uncertain system with {type(sys).__name__}")
    if G.dt not in (0, None):
        raise ValueError("only continuous-time systems are supported")
    return G


class USS:
    """An uncertain continuous-time state-space model ``ẋ = A(δ)x + B(δ)u, y = C(δ)x + D(δ)u``.

    The system matrix ``S(δ) = [[A, B], [C, D]]`` is an exact LFT (:class:`UMat`) in the
    normalized parameters; ``nstates`` says where ``A`` ends. Build with :func:`uss`.

    Interconnections follow python-control: ``G * H`` is ``H`` first, then ``G``; ``+`` is the
    parallel connection; :meth:`feedback` closes ``u = r + sign K y``. The other operand may be
    a ``control.StateSpace``/``TransferFunction``, a gain or another ``USS``.

    Examples
    --------
    >>> import control, jaxmode as jm
    >>> a = jm.ureal("a", -1.0, percent=50)
    >>> G = jm.uss([[a]], [[1.0]], [[1.0]], [[0.0]])
    >>> T = G.feedback(2.0)
    >>> [round(float(p.real), 3) for p in T.nominal.poles()]
    [-3.0]
    """

    # recognized by jaxmode.feedback (the lti layer cannot import this class)
    _JAXMODE_UNCERTAIN = True

    def __init__(self, S: UMat, nstates: int):
        self.S = S
        self.n = int(nstates)
        if S.shape[0] < self.n or S.shape[1] < self.n:
            raise ValueError("USS: the system matrix is smaller than the state dimension")

    # --- sizes and parts -----------------------------------------------------------------------
    @property
    def nstates(self) -> int:
        return self.n

    @property
    def ninputs(self) -> int:
        return self.S.shape[1] - self.n

    @property
    def noutputs(self) -> int:
        return self.S.shape[0] - self.n

    def _parts(self):
        n = self.n
        S = self.S
        return S[:n, :n], S[:n, n:], S[n:, :n], S[n:, n:]

    @property
    def params(self) -> dict:
        """``{name: UReal}`` of the parameters the model depends on."""
        return dict(self.S.params)

    @property
    def blocks(self) -> tuple:
        """Block structure: ``((name, repeats, nominal, (lo, hi)), …)`` in channel order."""
        return tuple(
            (n, r, self.S.params[n].nominal, (self.S.params[n].lo, self.S.params[n].hi))
            for n, r in self.S.blocks
        )

    @property
    def blk(self) -> np.ndarray:
        """MATLAB-style block structure of Δ (``[-r, 0]`` per repeated real parameter)."""
        return np.array([[-r, 0] for _, r in self.S.blocks], dtype=int).reshape(-1, 2)

    def describe(self) -> str:
        """A short text report of the parameters and their repeats."""
        lines = [
            f"uncertain state space: {self.nstates} states, {self.ninputs} inputs, "
            f"{self.noutputs} outputs, {len(self.S.blocks)} parameters, "
            f"{sum(r for _, r in self.S.blocks)} Δ channels"
        ]
        for n, r, nom, (lo, hi) in self.blocks:
            lines.append(f"  {n}: real, nominal {nom:.6g}, range [{lo:.6g}, {hi:.6g}], {r}x")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return self.describe()

    # --- values --------------------------------------------------------------------------------
    def _to_control(self, S: np.ndarray) -> control.StateSpace:
        n = self.n
        return control.ss(S[:n, :n], S[:n, n:], S[n:, :n], S[n:, n:])

    @property
    def nominal(self) -> control.StateSpace:
        """The model at the nominal parameters (δ = 0), a ``control.StateSpace``."""
        return self._to_control(self.S.nominal)

    def evaluate_normalized(self, deltas: dict) -> control.StateSpace:
        """The model at normalized parameters ``{name: δ}`` (missing names: 0)."""
        return self._to_control(self.S.evaluate(deltas))

    def _normalize(self, values: dict) -> dict:
        out = {}
        for k, v in values.items():
            if k not in self.S.params:
                raise ValueError(f"subs: unknown parameter {k!r} (have {list(self.S.params)})")
            out[k] = float(self.S.params[k].normalize(v))
        return out

    def subs(self, values: dict):
        """Substitute PHYSICAL values ``{name: value}``; a ``control.StateSpace`` when no
        parameter is left, otherwise a ``USS`` in the remaining ones."""
        if not isinstance(values, dict):
            raise TypeError("subs takes a dict {name: value}")
        d = self._normalize(values)
        S = self.S.subs_normalized(d)
        if not S.blocks:
            return self._to_control(S.nominal)
        return USS(S, self.n)

    def sample(self, n: int, seed: int = 0, return_values: bool = False):
        """``n`` models with every normalized δ uniform on [−1, 1] (seeded numpy generator).

        Returns a list of ``control.StateSpace`` (and, with ``return_values``, the physical
        values as ``{name: array[n]}``).
        """
        if not isinstance(n, int | np.integer) or n < 1:
            raise ValueError(f"n must be a positive int, got {n!r}")
        rng = np.random.default_rng(seed)
        names = list(self.S.names)
        D = rng.uniform(-1.0, 1.0, size=(int(n), len(names)))
        systems = [self.evaluate_normalized(dict(zip(names, row, strict=True))) for row in D]
        if return_values:
            vals = {k: self.S.params[k].value(D[:, j]) for j, k in enumerate(names)}
            return systems, vals
        return systems

    # --- interconnections ----------------------------------------------------------------------
    @staticmethod
    def lift(sys) -> USS:
        if isinstance(sys, USS):
            return sys
        G = _as_control(sys)
        S = np.block([[G.A, G.B], [G.C, G.D]]) if G.nstates else np.asarray(G.D, float)
        return USS(UMat.const(np.atleast_2d(S)), G.nstates)

    @staticmethod
    def _assemble(A, B, C, D, n: int) -> USS:
        return USS(block([[A, B], [C, D]]), n)

    def series_(self, G2) -> USS:
        """``G2 * self`` (self first)."""
        G1, G2 = self, USS.lift(G2)
        if G1.noutputs != G2.ninputs:
            raise ValueError(f"series: {G1.noutputs} outputs feed {G2.ninputs} inputs")
        A1, B1, C1, D1 = G1._parts()
        A2, B2, C2, D2 = G2._parts()
        n1, n2 = G1.n, G2.n
        A = block([[A1, np.zeros((n1, n2))], [B2 @ C1, A2]])
        B = vstack([B1, B2 @ D1])
        C = hstack([D2 @ C1, C2])
        return USS._assemble(A, B, C, D2 @ D1, n1 + n2)

    def __mul__(self, other) -> USS:
        return USS.lift(other).series_(self)

    def __rmul__(self, other) -> USS:
        return self.series_(other)

    def __add__(self, other) -> USS:
        G1, G2 = self, USS.lift(other)
        if (G1.ninputs, G1.noutputs) != (G2.ninputs, G2.noutputs):
            raise ValueError("parallel: input/output sizes differ")
        A1, B1, C1, D1 = G1._parts()
        A2, B2, C2, D2 = G2._parts()
        z = np.zeros
        A = block([[A1, z((G1.n, G2.n))], [z((G2.n, G1.n)), A2]])
        return USS._assemble(A, vstack([B1, B2]), hstack([C1, C2]), D1 + D2, G1.n + G2.n)

    __radd__ = __add__

    def __neg__(self) -> USS:
        A, B, C, D = self._parts()
        return USS._assemble(A, B, -C, -D, self.n)

    def __sub__(self, other) -> USS:
        return self + (-USS.lift(other))

    def feedback(self, K=1, sign: float = -1) -> USS:
        """Close ``u = r + sign · K y`` around this system (python-control's ``feedback``).

        ``K`` (default 1, unity feedback) may be a ``USS``, an :class:`jaxmode.SS`, a
        ``control.StateSpace``/``TransferFunction`` or a gain; a scalar ``k`` means ``k I``
        for a square loop. The closed loop maps ``r → y``, states ``[x; x_K]``.
        """
        if isinstance(sign, bool) or sign not in (-1, 1):
            raise ValueError(f"feedback: sign must be -1 or +1, got {sign!r}")
        G = self
        if K is None:
            K = 1
        if _is_number(K) or (isinstance(K, np.ndarray | jax.Array) and np.ndim(K) == 0):
            if (G.noutputs, G.ninputs) != (1, 1) and G.noutputs != G.ninputs:
                raise ValueError(
                    f"feedback: K is a scalar but the loop is not square ({G.noutputs} outputs "
                    f"feed {G.ninputs} inputs); pass a {G.ninputs}x{G.noutputs} gain matrix"
                )
            K = float(K) * np.eye(G.noutputs)
        K = USS.lift(K)
        if (K.ninputs, K.noutputs) != (G.noutputs, G.ninputs):
            raise ValueError(
                f"feedback: K must map {G.noutputs} outputs to {G.ninputs} inputs, "
                f"got {K.noutputs}x{K.ninputs}"
            )
        Ag, Bg, Cg, Dg = G._parts()
        Ak, Bk, Ck, Dk = K._parts()
        m, ng, nk = G.ninputs, G.n, K.n
        s = float(sign)
        # (I − s Dk Dg) u = r + s (Dk Cg xg + Ck xk)   (same algebra as jaxmode.feedback)
        E = UMat.const(np.eye(m)) - s * (Dk @ Dg)
        Ei = E.inv()
        Cu = hstack([s * (Dk @ Cg), s * Ck])
        Ex = Ei @ Cu
        A0 = block([[Ag, np.zeros((ng, nk))], [Bk @ Cg, Ak]])
        Bu = vstack([Bg, Bk @ Dg])
        A = A0 + Bu @ Ex
        Bc = Bu @ Ei
        Cy = hstack([Cg, np.zeros((G.noutputs, nk))])
        C = Cy + Dg @ Ex
        return USS._assemble(A, Bc, C, Dg @ Ei, ng + nk)

    # --- analysis form -------------------------------------------------------------------------
    def stability_lft(self):
        """``(A0, Bw, Cz, Dzw, blocks, params)``: ``A(Δ) = A0 + Bw Δ (I − Dzw Δ)⁻¹ Cz``.

        Only the channels that reach the state matrix are kept (reduced LFT of ``A(δ)``), so
        ``M(s) = Dzw + Cz (sI − A0)⁻¹ Bw`` is the matrix whose μ decides robust stability.
        """
        n = self.n
        U = self.S[:n, :n]
        return U.M22, U.M21, U.M12, U.M11, U.blocks, U.params


def uss(A, B, C, D=None) -> USS:
    """An uncertain state-space model from matrices of numbers and ``ureal`` expressions.

    Parameters
    ----------
    A, B, C : array_like or UMat  # [n, n], [n, m], [p, n]; entries numbers or 1×1 UMat
    D : array_like or UMat, optional  # [p, m]; zeros if omitted

    Raises
    ------
    ValueError
        If the shapes do not agree.
    TypeError
        If an entry is neither a number nor an uncertain scalar.

    Examples
    --------
    >>> import jaxmode as jm
    >>> k = jm.ureal("k", 2.0, percent=20); m = jm.ureal("m", 1.0, percent=10)
    >>> G = jm.uss([[0.0, 1.0], [-k / m, -0.5]], [[0.0], [1.0 / m]], [[1.0, 0.0]])
    >>> [b[:2] for b in G.blocks]
    [('k', 1), ('m', 2)]
    """
    A = _from_entries(A, "A")
    n = A.shape[0]
    if A.shape != (n, n):
        raise ValueError(f"A must be square, got {A.shape}")
    B = _from_entries(B, "B")
    C = _from_entries(C, "C")
    if B.shape[0] != n:
        raise ValueError(f"B must have {n} rows, got {B.shape}")
    if C.shape[1] != n:
        raise ValueError(f"C must have {n} columns, got {C.shape}")
    if B.shape[1] == 0 or C.shape[0] == 0:
        raise ValueError(f"uss needs at least one input and output, got B {B.shape}, C {C.shape}")
    if D is None:
        D = np.zeros((C.shape[0], B.shape[1]))
    D = _from_entries(D, "D")
    if D.shape != (C.shape[0], B.shape[1]):
        raise ValueError(f"D must be {(C.shape[0], B.shape[1])}, got {D.shape}")
    return USS(block([[A, B], [C, D]]), n)
