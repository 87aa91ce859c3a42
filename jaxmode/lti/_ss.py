"""Continuous-time LTI state-space systems as immutable JAX pytrees.

Every function here is written for ONE system (``A`` is ``[n, n]``); batch over systems with
``jax.vmap``. The type itself tolerates leading batch dimensions (``A`` of shape
``[..., n, n]``) so a vmapped result can be stored and indexed as one object.

Conventions follow python-control: ``series(G1, G2)`` is the signal flowing through ``G1`` then
``G2`` (``G2 * G1``), ``feedback(sys1, sys2=1, sign=-1)`` closes ``u = r + sign * sys2 y``
around ``sys1``.
"""

from __future__ import annotations

from typing import NamedTuple

import control
import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np

from . import _smallla
from ._eager import eager_jit

Array = jax.Array


class SS(NamedTuple):
    """A continuous-time state-space system ``dx = A x + B u, y = C x + D u``.

    A NamedTuple, hence an immutable pytree: it passes through ``jit``, ``vmap`` and
    ``lax.scan`` unchanged. Leading batch dimensions are allowed on all four matrices.

    Attributes
    ----------
    A : Array  # [..., n, n]
    B : Array  # [..., n, m]
    C : Array  # [..., p, n]
    D : Array  # [..., p, m]

    Examples
    --------
    >>> import jaxmode as jm
    >>> G = jm.SS.from_control(control.tf([1.0], [1.0, 1.0]))
    >>> G.shape
    (1, 1, 1)
    """

    A: Array
    B: Array
    C: Array
    D: Array

    # --- sizes (static, read from the trailing axes) -------------------------------------------
    @property
    def nstates(self) -> int:
        return self.A.shape[-1]

    @property
    def ninputs(self) -> int:
        return self.B.shape[-1]

    @property
    def noutputs(self) -> int:
        return self.C.shape[-2]

    @property
    def shape(self) -> tuple[int, int, int]:
        """``(n_states, n_outputs, n_inputs)``."""
        return (self.nstates, self.noutputs, self.ninputs)

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return self.A.shape[:-2]

    def __getitem__(self, idx) -> SS:  # type: ignore[override]
        """Index the batch dimensions (not the I/O channels)."""
        if isinstance(idx, str):  # pragma: no cover - NamedTuple field access is by attribute
            raise TypeError("index SS by batch position, use .A/.B/.C/.D for the matrices")
        return SS(self.A[idx], self.B[idx], self.C[idx], self.D[idx])

    # --- conversions ---------------------------------------------------------------------------
    @staticmethod
    def from_control(sys) -> SS:
        """Build from a ``control.StateSpace``/``TransferFunction`` or a static gain array."""
        return as_ss(sys)

    def to_control(self, **kwargs) -> control.StateSpace:
        """Convert one (unbatched) system to a ``control.StateSpace`` (keyword args pass on)."""
        if self.batch_shape:
            raise ValueError(
                f"to_control needs one system, this SS has batch shape {self.batch_shape}"
            )
        return control.ss(
            np.asarray(self.A), np.asarray(self.B), np.asarray(self.C), np.asarray(self.D), **kwargs
        )

    def to_tf(self) -> control.TransferFunction:
        """Convert one system to a ``control.TransferFunction``."""
        return control.ss2tf(self.to_control())


def _real_array(name: str, M) -> np.ndarray:
    """``M`` as a float64 array. A complex matrix is refused by name: cast to float it would
    silently lose its imaginary part (``nugap(1j, 0)`` gave 0 where the ν-gap is 0.7071)."""
    try:
        arr = np.asarray(M)
    except (TypeError, ValueError) as err:  # ragged nested lists
        raise ValueError(f"{name} is not a numeric matrix ({err})") from None
    if np.iscomplexobj(arr):
        raise TypeError(f"{name} is complex; only real systems are supported")
    try:
        return arr.astype(float)
    except (TypeError, ValueError) as err:
        raise TypeError(f"{name} has non-numeric entries ({err})") from None


def _check_matrix(name: str, M, rows: int | None = None, cols: int | None = None) -> np.ndarray:
    M = _real_array(name, M)
    if M.ndim != 2:
        raise ValueError(f"{name} must be a 2-D matrix, got shape {M.shape}")
    if rows is not None and M.shape[0] != rows:
        raise ValueError(f"{name} must have {rows} rows, got shape {M.shape}")
    if cols is not None and M.shape[1] != cols:
        raise ValueError(f"{name} must have {cols} columns, got shape {M.shape}")
    if not np.all(np.isfinite(M)):
        raise ValueError(f"{name} contains non-finite entries (NaN or inf)")
    return M


def ss(A, B, C, D=None) -> SS:
    """Build a validated :class:`SS` from matrices (host-side, raises on bad input).

    Parameters
    ----------
    A, B, C : array_like  # [n, n], [n, m], [p, n]
    D : array_like, optional  # [p, m]; zeros if omitted

    Raises
    ------
    ValueError
        If a matrix is not 2-D, the shapes do not agree, or an entry is not finite.

    Examples
    --------
    >>> G = ss([[-1.0]], [[1.0]], [[1.0]])
    >>> G.D.shape
    (1, 1)
    """
    A = _check_matrix("A", A)
    n = A.shape[0]
    if A.shape != (n, n):
        raise ValueError(f"A must be square, got shape {A.shape}")
    B = _check_matrix("B", B, rows=n)
    C = _check_matrix("C", C, cols=n)
    if D is None:
        D = np.zeros((C.shape[0], B.shape[1]))
    D = _check_matrix("D", D, rows=C.shape[0], cols=B.shape[1])
    return SS(jnp.asarray(A), jnp.asarray(B), jnp.asarray(C), jnp.asarray(D))


def as_ss(sys) -> SS:
    """Coerce a python-control system, an :class:`SS` or a static gain matrix into :class:`SS`.

    A static gain (scalar or 2-D array) becomes a zero-state system with ``D = K``.

    Raises
    ------
    TypeError
        For an object that is not an LTI system or an array.
    ValueError
        For a discrete-time system, or non-finite/ill-shaped matrices.
    """
    if isinstance(sys, SS):
        return sys
    if isinstance(sys, control.TransferFunction):
        sys = control.tf2ss(sys)
    if isinstance(sys, control.StateSpace):
        if sys.dt not in (0, None):
            raise ValueError(f"only continuous-time systems are supported, got dt={sys.dt}")
        return ss(sys.A, sys.B, sys.C, sys.D)
    if isinstance(sys, int | float | np.ndarray | list | tuple) or isinstance(sys, jax.Array):
        K = np.atleast_2d(_real_array("a static gain", sys))
        if K.ndim != 2:
            raise ValueError(f"a static gain must be a scalar or 2-D array, got shape {K.shape}")
        p, m = K.shape
        return ss(np.zeros((0, 0)), np.zeros((0, m)), np.zeros((p, 0)), K)
    raise TypeError(f"cannot interpret {type(sys).__name__} as an LTI system")


def as_checked_ss(sys) -> SS:
    """:func:`as_ss`, and for a concrete one-system :class:`SS` the checks of :func:`ss`
    (shapes, finite, real): what the single-system entry points (``ncfsyn``, ``nugap``,
    ``ncfmargin``) take from a user, who may build ``SS(A, B, C, D)`` directly. :func:`as_ss`
    itself passes an ``SS`` through, as batched code keeps failures in it as data (NaN)."""
    if (
        isinstance(sys, SS)
        and not any(isinstance(M, jax.core.Tracer) for M in sys)
        and all(np.ndim(M) == 2 for M in sys)
    ):
        return ss(*sys)
    return as_ss(sys)


def static_gain(K: Array) -> SS:
    """A traceable zero-state system ``y = K u`` (no validation; for use inside jit)."""
    K = jnp.asarray(K)
    p, m = K.shape
    return SS(jnp.zeros((0, 0), K.dtype), jnp.zeros((0, m), K.dtype), jnp.zeros((p, 0), K.dtype), K)


# --- interconnections (one system each; vmap for batches) ------------------------------------


def series(G1: SS, G2: SS) -> SS:
    """``G2 * G1``: the signal passes through ``G1`` first (python-control's ``series``).

    States are stacked ``[x1; x2]``.
    """
    if G1.noutputs != G2.ninputs:
        raise ValueError(f"series: G1 has {G1.noutputs} outputs but G2 has {G2.ninputs} inputs")
    n1, n2 = G1.nstates, G2.nstates
    A = jnp.block([[G1.A, jnp.zeros((n1, n2), G1.A.dtype)], [G2.B @ G1.C, G2.A]])
    B = jnp.concatenate([G1.B, G2.B @ G1.D], axis=0)
    C = jnp.concatenate([G2.D @ G1.C, G2.C], axis=1)
    D = G2.D @ G1.D
    return SS(A, B, C, D)


def parallel(G1: SS, G2: SS) -> SS:
    """``G1 + G2`` (same inputs, outputs summed). States ``[x1; x2]``."""
    if G1.ninputs != G2.ninputs or G1.noutputs != G2.noutputs:
        raise ValueError(f"parallel: I/O sizes differ, {G1.shape[1:]} vs {G2.shape[1:]}")
    A = jsl.block_diag(G1.A, G2.A)
    B = jnp.concatenate([G1.B, G2.B], axis=0)
    C = jnp.concatenate([G1.C, G2.C], axis=1)
    return SS(A, B, C, G1.D + G2.D)


def append(*systems: SS) -> SS:
    """Block-diagonal interconnection: inputs and outputs stacked, no coupling."""
    return SS(
        jsl.block_diag(*[g.A for g in systems]),
        jsl.block_diag(*[g.B for g in systems]),
        jsl.block_diag(*[g.C for g in systems]),
        jsl.block_diag(*[g.D for g in systems]),
    )


def _is_uncertain(x) -> bool:
    """An uncertain system (:class:`jaxmode.USS`), recognized by a marker attribute: the lti
    layer must not import the robust layer (tests/test_layers.py)."""
    return bool(getattr(type(x), "_JAXMODE_UNCERTAIN", False))


def _feedback_operand(name: str, x, shape: tuple[int, int] | None) -> SS:
    """Coerce one operand of :func:`feedback`; a scalar is ``x I`` of ``shape`` when square.

    An :class:`SS` or a JAX array passes unvalidated (it may be traced inside ``jit``); every
    host-side value is checked by :func:`as_ss`.
    """
    if isinstance(x, SS):
        return x
    scalar = np.ndim(x) == 0 and isinstance(x, int | float | np.number | np.ndarray | jax.Array)
    if scalar and not isinstance(x, bool) and shape is not None and shape != (1, 1):
        if shape[0] != shape[1]:
            raise ValueError(
                f"feedback: {name} is a scalar but the loop is not square ({shape[1]} outputs "
                f"feed {shape[0]} inputs); pass a {shape[0]}x{shape[1]} gain matrix"
            )
        x = x * (jnp.eye(shape[0]) if isinstance(x, jax.Array) else np.eye(shape[0]))
    if isinstance(x, bool):
        raise TypeError(f"feedback: {name} must be an LTI system or a gain, got a bool")
    if isinstance(x, jax.Array):
        return static_gain(jnp.atleast_2d(x).astype(jnp.float64))
    try:
        return as_ss(x)
    except (TypeError, ValueError) as err:
        raise type(err)(f"feedback: {name}: {err}") from None


def feedback(sys1, sys2=1, sign: float = -1):
    """Close the loop ``u = r + sign · sys2 · y`` around ``sys1`` (python-control's ``feedback``).

    Parameters
    ----------
    sys1 : SS, control.StateSpace, control.TransferFunction, array_like or USS
        Forward path, p outputs, m inputs. A scalar is a 1×1 gain.
    sys2 : same types, optional  # feedback path, m outputs, p inputs
        Default 1 (unity feedback, MATLAB's ``feedback(L, 1)``). A scalar ``k`` means ``k I``
        when the loop is square (python-control accepts only 1×1 there; this is a superset).
    sign : {-1, +1}
        -1 for negative feedback (the default), +1 for positive feedback.

    Returns
    -------
    SS or USS
        From ``r`` to ``y``, states ``[x_1; x_2]``; a :class:`jaxmode.USS` when either operand
        is uncertain, an :class:`SS` otherwise. An algebraic loop is resolved with a linear
        solve of ``I − sign · D_2 D_1`` (well posed when that matrix is nonsingular).

    Raises
    ------
    TypeError
        If an operand is not an LTI system or a gain.
    ValueError
        If the sizes do not connect, an entry is not finite, or ``sign`` is not ±1.

    Examples
    --------
    >>> import control, jaxmode as jm
    >>> T = jm.feedback(control.tf([1.0], [1.0, 0.0]), 1)  # 1/s with unity negative feedback
    >>> [round(float(p.real), 6) for p in jm.poles(T)]
    [-1.0]
    """
    if isinstance(sign, bool) or sign not in (-1, 1):
        raise ValueError(f"feedback: sign must be -1 (negative) or +1 (positive), got {sign!r}")
    if sys2 is None:
        sys2 = 1
    if _is_uncertain(sys1):
        return sys1.feedback(sys2, sign=sign)
    if _is_uncertain(sys2):
        return type(sys2).lift(sys1).feedback(sys2, sign=sign)
    G = _feedback_operand("sys1", sys1, None)
    K = _feedback_operand("sys2", sys2, (G.ninputs, G.noutputs))
    if K.ninputs != G.noutputs or K.noutputs != G.ninputs:
        raise ValueError(
            f"feedback: sys2 must map the {G.noutputs} outputs of sys1 to its {G.ninputs} "
            f"inputs, got {K.noutputs} outputs x {K.ninputs} inputs"
        )
    dt = jnp.result_type(G.A.dtype, K.A.dtype)
    G = SS(*(jnp.asarray(M, dt) for M in G))
    K = SS(*(jnp.asarray(M, dt) for M in K))
    sign = float(sign)
    m = G.ninputs
    # u = r + s K (Ck xk + Dk y), y = Cg xg + Dg u  =>  (I - s Dk Dg) u = r + s(Dk Cg xg + Ck xk)
    E = jnp.eye(m, dtype=dt) - sign * K.D @ G.D
    Cu = jnp.concatenate([sign * K.D @ G.C, sign * K.C], axis=1)  # u = E^-1 (r + Cu x)
    sol = _smallla.solve(E, jnp.concatenate([jnp.eye(m, dtype=dt), Cu], axis=1))
    Er, Ex = sol[:, :m], sol[:, m:]  # u = Er r + Ex x
    n_g = G.nstates
    # open-loop state matrix of the stacked states with u as the only coupling
    A0 = jsl.block_diag(G.A, K.A)
    A0 = A0.at[n_g:, :n_g].add(K.B @ G.C)
    Bu = jnp.concatenate([G.B, K.B @ G.D], axis=0)
    A = A0 + Bu @ Ex
    B = Bu @ Er
    Cy = jnp.concatenate([G.C, jnp.zeros((G.noutputs, K.nstates), dt)], axis=1)
    C = Cy + G.D @ Ex
    D = G.D @ Er
    return SS(A, B, C, D)


# --- analysis --------------------------------------------------------------------------------


@eager_jit()
def evalfr(G: SS, s: Array) -> Array:
    """``G(s) = C (sI - A)^{-1} B + D`` at one complex point, by a linear solve (no inverse).

    The solve is :func:`jaxmode.lti._smallla.solve` (elementwise Gaussian elimination, no LAPACK
    call; see that module for why), so batched frequency responses cannot deadlock XLA's CPU
    thread pool."""
    n = G.nstates
    A = G.A.astype(jnp.complex128)
    X = _smallla.solve(s * jnp.eye(n, dtype=A.dtype) - A, G.B.astype(A.dtype))
    return G.C @ X + G.D


@eager_jit()
def freqresp(G: SS, omega: Array) -> Array:
    """Frequency response on a grid: ``G(j omega)`` of shape ``[n_omega, p, m]`` (complex).

    One system, batched over frequencies by ``vmap`` of a linear solve (no matrix is inverted).
    vmap this function to batch over systems.

    Examples
    --------
    >>> G = ss([[-1.0]], [[1.0]], [[1.0]])
    >>> H = freqresp(G, jnp.array([0.0, 1.0]))
    >>> H.shape
    (2, 1, 1)
    """
    omega = jnp.asarray(omega)
    return jax.vmap(lambda w: evalfr(G, 1j * w))(omega)


@eager_jit()
def c2d_zoh(G: SS, dt: float) -> tuple[Array, Array, Array, Array]:
    """Exact zero-order-hold discretization via ``expm([[A, B], [0, 0]] dt)``.

    Returns ``(Ad, Bd, C, D)`` with ``x[k+1] = Ad x[k] + Bd u[k]``. Exact for piecewise-constant
    inputs, so stiff (fast) controller poles cost nothing in accuracy.
    """
    n, m = G.nstates, G.ninputs
    M = jnp.zeros((n + m, n + m), G.A.dtype)
    M = M.at[:n, :n].set(G.A).at[:n, n:].set(G.B)
    E = _smallla.expm(M * dt)
    return E[:n, :n], E[:n, n:], G.C, G.D


def poles(G: SS) -> Array:
    """Eigenvalues of ``A`` (complex). Uses ``jnp.linalg.eigvals`` (CPU backend)."""
    return jnp.linalg.eigvals(G.A)


def is_stable(G: SS, tol: float = 0.0) -> Array:
    """True when every pole has real part ``< -tol`` (a zero-state system is stable)."""
    if G.nstates == 0:
        return jnp.asarray(True)
    return jnp.max(jnp.real(poles(G))) < -tol


@eager_jit()
def dcgain(G: SS) -> Array:
    """``G(0) = D - C A^{-1} B`` (inf/NaN where A is singular, as with an integrator)."""
    return jnp.real(evalfr(G, jnp.asarray(0.0 + 0.0j)))
