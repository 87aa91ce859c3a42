"""Small dense linear algebra written in plain ``jax.numpy`` arithmetic: no LAPACK calls.

Why not ``jnp.linalg``: on the CPU backend every ``solve``, ``inv``, ``qr``, ``eigh``,
``svd`` and triangular solve is a LAPACK custom call that splits its batch over XLA's
intra-op thread pool (``jax::ParallelBatchMap``) and blocks until the pieces finish. When two
such calls run at once on a 2-core machine, each holds one of the pool's two threads waiting
for work that needs the other: the program deadlocks with every thread idle (jaxlib 0.10.2;
gdb shows both pool threads in ``ParallelBatchMap`` → ``BlockingCounter::Wait``). The
synthesis, margin and simulation kernels of a population are exactly that workload
(thousands of 3×3 to 26×26 systems per batch). Written here as unrolled elementwise
operations over the matrix entries, they vectorize across the batch instead, which is also
faster for such small matrices than one LAPACK call per matrix.

Everything is written for ONE matrix (leading axes broadcast where noted); vmap at the edge.
Sizes are static and loops over them are unrolled in Python (n ≤ ~40 is the intended range).
Real and complex inputs are accepted unless noted.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from . import _pairs
from ._carry import batched_like

Array = jax.Array


def _mag(x: Array) -> Array:
    """Pivot magnitude: |x| for real, |re| + |im| for complex (cheaper, same ordering role)."""
    if jnp.iscomplexobj(x):
        return jnp.abs(jnp.real(x)) + jnp.abs(jnp.imag(x))
    return jnp.abs(x)


def _pivot(col: Array, k, idx: Array) -> tuple[Array, Array, Array]:
    """Partial pivoting at column ``k``: the row ``p ≥ k`` of the largest ``|col[p]|``, and the
    row masks ``[n, 1]`` of rows ``k`` and ``p``."""
    p = jnp.argmax(jnp.where(idx >= k, _mag(col), -1.0))
    return p, (idx == k)[:, None], (idx == p)[:, None]


def _swap_rows(X: Array, k, is_k: Array, is_p: Array) -> tuple[Array, Array]:
    """``X`` with rows ``k`` and ``p`` exchanged (masks from :func:`_pivot`), and its new row
    ``k`` (the old row ``p``)."""
    row_p = jnp.sum(jnp.where(is_p, X, 0.0), axis=0)
    row_k = jax.lax.dynamic_index_in_dim(X, k, axis=0, keepdims=False)
    return jnp.where(is_k, row_p[None, :], jnp.where(is_p, row_k[None, :], X)), row_p


def _eliminate(A: Array, B: Array) -> tuple[Array, Array, Array, Array]:
    """Gaussian elimination with partial pivoting of ``[A | B]``.

    Returns ``(U, B', log|det A|, phase)``: ``U`` upper triangular (entries below the
    diagonal are left over and ignored), ``B'`` the transformed right-hand sides and
    ``det A = phase · exp(log|det A|)`` (``phase`` real ±1 or complex of modulus 1).
    """
    dtype = jnp.result_type(A, B)
    A, B = A.astype(dtype), B.astype(dtype)
    n = A.shape[-1]
    rdt = jnp.real(A).dtype
    idx = jnp.arange(n)

    # A loop over the columns (not unrolled: code size and compile time independent of n);
    # the column index is a loop counter, so under vmap only the pivot row is batched.
    def step(k, carry):
        A, B, logdet, phase = carry
        colk = jax.lax.dynamic_index_in_dim(A, k, axis=1, keepdims=False)
        p, is_k, is_p = _pivot(colk, k, idx)
        A, row_p_a = _swap_rows(A, k, is_k, is_p)
        B, row_p_b = _swap_rows(B, k, is_k, is_p)
        piv = jnp.sum(jnp.where(idx == k, row_p_a, 0.0))
        safe = jnp.where(piv == 0, 1.0, piv)
        colk = jax.lax.dynamic_index_in_dim(A, k, axis=1, keepdims=False)  # after the swap
        lcol = jnp.where(idx > k, colk / safe, 0.0)
        A = A - lcol[:, None] * row_p_a[None, :]
        B = B - lcol[:, None] * row_p_b[None, :]
        apiv = jnp.abs(piv)
        unit = jnp.where(apiv > 0, piv / jnp.where(apiv > 0, apiv, 1.0), 0.0)
        phase = phase * unit * jnp.where(p == k, 1.0, -1.0)
        return A, B, logdet + jnp.log(apiv).astype(rdt), phase

    # the determinant's carries batched from the start like A and B (_carry)
    init = (A, B, batched_like(jnp.zeros((), rdt), A, B), batched_like(jnp.ones((), dtype), A, B))
    return jax.lax.fori_loop(0, n, step, init)


def lu_solve(A: Array, B: Array) -> tuple[Array, Array]:
    """Solve ``A X = B`` by Gaussian elimination with partial pivoting.

    Parameters
    ----------
    A : Array  # [n, n]
    B : Array  # [n, k]

    Returns
    -------
    (X, logabsdet) : (Array [n, k], Array)
        ``logabsdet = log|det A|`` (``-inf`` for an exactly singular ``A``, whose ``X`` is
        then non-finite — callers mask it). Backward stable like LAPACK's ``getrf``/``getrs``.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> X, ld = lu_solve(jnp.array([[0.0, 2.0], [1.0, 1.0]]), jnp.array([[2.0], [2.0]]))
    >>> X.ravel().tolist(), round(float(ld), 12)
    ([1.0, 1.0], 0.69314718056)
    """
    A = jnp.asarray(A)
    B = jnp.asarray(B)
    if A.shape[-1] == 0:  # a static gain's empty state matrix
        dtype = jnp.result_type(A, B)
        return B.astype(dtype), jnp.zeros((), jnp.real(jnp.zeros((), dtype)).dtype)
    U, B, logdet, _ = _eliminate(A, B)
    return back_substitute(U, B), logdet


def det(A: Array) -> Array:
    """``det A`` (real or complex) by pivoted elimination, without LAPACK.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> round(float(det(jnp.array([[0.0, 2.0], [1.0, 1.0]]))), 12)
    -2.0
    """
    A = jnp.asarray(A)
    n = A.shape[-1]
    if n == 0:
        return jnp.ones((), A.dtype)
    _, _, logdet, phase = _eliminate(A, jnp.zeros((n, 0), A.dtype))
    return phase * jnp.exp(logdet)


def back_substitute(U: Array, B: Array) -> Array:
    """``U⁻¹ B`` for upper-triangular ``U [n, n]`` (entries below the diagonal ignored)."""
    n = U.shape[-1]
    if n == 0:
        return B
    idx = jnp.arange(n)
    U = jnp.where(idx[:, None] <= idx[None, :], U, 0.0)

    def step(t, X):
        i = n - 1 - t
        ui = jax.lax.dynamic_index_in_dim(U, i, axis=0, keepdims=False)
        bi = jax.lax.dynamic_index_in_dim(B, i, axis=0, keepdims=False)
        uii = jnp.sum(jnp.where(idx == i, ui, 0.0))
        # X rows > i are final, rows ≤ i are still zero: ui · X uses only the solved ones
        xi = (bi - jnp.sum(jnp.where((idx > i)[:, None], ui[:, None] * X, 0.0), axis=0)) / uii
        return jax.lax.dynamic_update_index_in_dim(X, xi, i, axis=0)

    return jax.lax.fori_loop(0, n, step, batched_like(jnp.zeros_like(B), U, B))


def solve(A: Array, B: Array) -> Array:
    """``A⁻¹ B`` (``B`` may be a vector ``[n]`` or a matrix ``[n, k]``)."""
    vec = jnp.ndim(B) == 1
    X, _ = lu_solve(A, B[:, None] if vec else B)
    return X[:, 0] if vec else X


def inv(A: Array) -> Array:
    """``A⁻¹`` by Gauss–Jordan elimination with partial pivoting (:func:`inv_logabsdet`)."""
    return inv_logabsdet(A)[0]


def inv_logabsdet(A: Array) -> tuple[Array, Array]:
    """``(A⁻¹, log|det A|)`` by Gauss–Jordan elimination with partial pivoting.

    The matrix-sign iterations need both, every step. Gauss–Jordan reduces ``[A | I]`` to
    ``[I | A⁻¹]`` in ONE loop over the columns; LU plus a back substitution against the
    identity takes two loops and about 3n³ instead of 2n³ operations. Measured on a jitted
    vmap over 160 random 16×16 matrices (one core, 2026-12-17): compile 0.89 → 0.49 s, run
    4.3 → 2.5 ms, same accuracy (max error 2.8e-13 against ``numpy.linalg.inv`` relative to
    the largest entry, both; ``tests/lti/test_riccati.py`` checks it). The pivots are those
    of LU with partial pivoting (rows below the pivot get the same updates), so ``log|det A|``
    is too; for inversion Gauss–Jordan with partial pivoting has forward error bounds like the
    LU-based inverse's (Higham, *Accuracy and Stability of Numerical Algorithms*, 2nd ed., §14.4).
    An exactly singular ``A`` gives ``log|det A| = −inf`` and a non-finite inverse.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> X, ld = inv_logabsdet(jnp.array([[0.0, 2.0], [1.0, 1.0]]))
    >>> X.tolist(), round(float(ld), 12)
    ([[-0.5, 1.0], [0.5, 0.0]], 0.69314718056)
    """
    A = jnp.asarray(A)
    n = A.shape[-1]
    rdt = jnp.real(A).dtype
    if n == 0:
        return A, jnp.zeros((), rdt)
    idx = jnp.arange(n)
    M = jnp.concatenate([A, jnp.eye(n, dtype=A.dtype)], axis=1)  # [A | I]

    def step(k, carry):
        M, logdet = carry
        colk = jax.lax.dynamic_index_in_dim(M, k, axis=1, keepdims=False)
        _, is_k, is_p = _pivot(colk, k, idx)
        M, row_p = _swap_rows(M, k, is_k, is_p)
        piv = jnp.sum(jnp.where(idx == k, row_p[:n], 0.0))
        pivot_row = row_p / piv
        # eliminate column k from every other row, above the pivot as well as below
        colk = jnp.where(idx == k, 0.0, jax.lax.dynamic_index_in_dim(M, k, axis=1, keepdims=False))
        M = jnp.where(is_k, pivot_row[None, :], M - colk[:, None] * pivot_row[None, :])
        return M, logdet + jnp.log(jnp.abs(piv)).astype(rdt)

    M, logdet = jax.lax.fori_loop(0, n, step, (M, batched_like(jnp.zeros((), rdt), M)))
    return M[:, n:], logdet


def qr_solve(A: Array, B: Array) -> tuple[Array, Array]:
    """Least-squares ``argmin ‖A X − B‖`` for a tall ``A [m, n]`` (m ≥ n) by Householder QR.

    Returns
    -------
    (X, rdiag) : (Array [n, k], Array [n])
        ``rdiag = |diag(R)|``; its smallest entry relative to the largest tells whether ``A``
        has full column rank (a zero pivot is replaced by 1 so ``X`` stays finite).
    """
    A = jnp.asarray(A)
    B = jnp.asarray(B)
    m, n = A.shape
    idx = jnp.arange(m)

    # a loop over the columns, not unrolled: the same arithmetic, compiled once (160 batched
    # 16×8 problems: 1.39 s of compile unrolled, 0.65 s as a loop; a whole CARE takes ~5 s)
    def step(k, carry):
        A, B = carry
        col = jax.lax.dynamic_index_in_dim(A, k, axis=1, keepdims=False)
        x = jnp.where(idx >= k, col, 0.0)
        nrm = jnp.sqrt(jnp.sum(x * x))
        x0 = jax.lax.dynamic_index_in_dim(col, k, keepdims=False)
        alpha = -jnp.where(x0 >= 0, 1.0, -1.0) * nrm  # R[k, k]; sign avoids cancellation
        v = x - alpha * (idx == k)
        vv = jnp.sum(v * v)
        beta = jnp.where(vv > 0, 2.0 / jnp.where(vv > 0, vv, 1.0), 0.0)
        A = A - beta * v[:, None] * jnp.sum(v[:, None] * A, axis=0)[None, :]
        B = B - beta * v[:, None] * jnp.sum(v[:, None] * B, axis=0)[None, :]
        return A, B

    A, B = jax.lax.fori_loop(0, n, step, (A, B))
    R = A[:n]
    rdiag = jnp.abs(jnp.diagonal(R))
    R = R + jnp.diag(jnp.where(rdiag > 0, 0.0, 1.0))
    return back_substitute(R, B[:n]), rdiag


def expm(A: Array) -> Array:
    """Matrix exponential by scaling and squaring with the [13/13] Padé approximant.

    Higham, "The scaling and squaring method for the matrix exponential revisited", SIAM J.
    Matrix Anal. Appl. 26(4), 2005 (Algorithm 2.3, the θ13 branch only: one code path, so
    it traces once; the number of squarings is data-dependent and done by a bounded loop).
    Real ``A [n, n]``.
    """
    A = jnp.asarray(A, jnp.float64)
    n = A.shape[-1]
    eye = jnp.eye(n, dtype=A.dtype)
    b = (
        64764752532480000.0,
        32382376266240000.0,
        7771770303897600.0,
        1187353796428800.0,
        129060195264000.0,
        10559470521600.0,
        670442572800.0,
        33522128640.0,
        1323241920.0,
        40840800.0,
        960960.0,
        16380.0,
        182.0,
        1.0,
    )
    theta13 = 5.371920351148152
    norm1 = jnp.max(jnp.sum(jnp.abs(A), axis=0))
    finite = jnp.isfinite(norm1)
    s = jnp.where(
        finite & (norm1 > theta13),
        jnp.ceil(jnp.log2(jnp.where(finite & (norm1 > 0), norm1, 1.0) / theta13)),
        0.0,
    )
    s = jnp.clip(s, 0.0, 64.0)
    As = A / jnp.exp2(s)
    A2 = As @ As
    A4 = A2 @ A2
    A6 = A4 @ A2
    U = As @ (
        A6 @ (b[13] * A6 + b[11] * A4 + b[9] * A2) + b[7] * A6 + b[5] * A4 + b[3] * A2 + b[1] * eye
    )
    V = A6 @ (b[12] * A6 + b[10] * A4 + b[8] * A2) + b[6] * A6 + b[4] * A4 + b[2] * A2 + b[0] * eye
    R = solve(V - U, V + U)

    # at most 64 squarings (s is clipped); under vmap the loop runs to the batch's largest s
    _, R = jax.lax.while_loop(
        lambda c: c[0] < s, lambda c: (c[0] + 1.0, jnp.where(c[0] < s, c[1] @ c[1], c[1])), (0.0, R)
    )
    return R


def lam_max_sym_product(X: Array, Z: Array, n_squarings: int = 20) -> Array:
    """Largest eigenvalue of ``X Z`` for symmetric positive semidefinite ``X``, ``Z``.

    ``XZ`` is similar to ``Z^½ X Z^½`` (real, non-negative spectrum). With ``N = 2^k`` and
    ``P = (XZ)^N`` formed by ``k`` normalized squarings, ``tr(XZ P) / tr(P) = Σλᵢ^(N+1) / Σλᵢ^N``
    — a ratio of power sums that lies in ``[λ_min, λ_max]`` and errs from ``λ_max`` by at
    most ``λ_max / (e N)`` whatever the eigenvalue gap (``max_x (1 − x) x^N``): 3.5e-7 relative
    for the default ``k = 20``, far smaller when the top eigenvalue is separated (the error
    then falls like ``(λ₂/λ₁)^N``). Matrix products only — no eigensolver.
    """
    M = X @ Z
    P = M

    def sq(_, P):
        P2 = P @ P
        nrm = jnp.max(jnp.abs(P2))
        return P2 / jnp.where(nrm > 0, nrm, 1.0)

    P = P / jnp.where(jnp.max(jnp.abs(P)) > 0, jnp.max(jnp.abs(P)), 1.0)
    P = jax.lax.fori_loop(0, n_squarings, sq, P)
    tp = jnp.trace(P)
    lam = jnp.real(jnp.trace(M @ P) / jnp.where(tp != 0, tp, 1.0))
    return jnp.where(tp != 0, lam, 0.0)


def sigma_max_tall(M: Array) -> Array:
    """Largest singular value of a (complex) ``M [..., r, c]`` with ``min(r, c) ≤ 3``.

    ``σ̄² = λ_max`` of the smaller Gram matrix, in closed form (:func:`_pairs.lam_max_herm`);
    leading axes broadcast. The Gram matrix squares the condition number, which costs
    nothing here: only the LARGEST singular value is wanted, and it is well conditioned.
    """
    r, c = M.shape[-2:]
    E = _pairs.split(M)
    if c <= r:
        H = _pairs.matmul_h(_pairs.ctranspose(E))  # M* M, c × c
    else:
        H = _pairs.matmul_h(E)  # M M*, r × r
    return jnp.sqrt(jnp.maximum(_pairs.lam_max_herm(H), 0.0))


def lam_max_herm(H: Array, n_squarings: int = 30) -> Array:
    """Largest eigenvalue of a Hermitian (or real symmetric) ``H [k, k]`` of any size.

    Shifted by ``s = max row sum of |H|`` (≥ the spectral radius, Gershgorin) to the positive
    semidefinite ``H + sI``, whose top eigenvalue :func:`lam_max_sym_product` finds by
    normalized squarings: the absolute error is at most ``2s / (e 2^n_squarings)``
    (3.4e-10·2s for the default), whatever the eigenvalue gap. Matrix products only — the
    LAPACK-free replacement of ``eigvalsh(H)[-1]`` for sizes without a closed form.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> round(float(lam_max_herm(jnp.diag(jnp.array([-3.0, 1.0, 2.0, 0.5])))), 8)
    2.0
    """
    H = jnp.asarray(H)
    k = H.shape[-1]
    s = jnp.max(jnp.sum(jnp.abs(H), axis=-1))
    lam = lam_max_sym_product(
        H + s * jnp.eye(k, dtype=H.dtype), jnp.eye(k, dtype=H.dtype), n_squarings
    )
    return jnp.real(lam) - s


def sigma_max(M: Array) -> Array:
    """Largest singular value of a (complex) ``M [r, c]`` of any size, without LAPACK."""
    r, c = M.shape[-2:]
    if min(r, c) <= 3:
        return sigma_max_tall(M)
    Mh = jnp.conj(M.T)
    H = Mh @ M if c <= r else M @ Mh
    return jnp.sqrt(jnp.maximum(lam_max_herm(H), 0.0))


__all__ = [
    "back_substitute",
    "det",
    "expm",
    "inv",
    "inv_logabsdet",
    "lam_max_herm",
    "lam_max_sym_product",
    "lu_solve",
    "qr_solve",
    "sigma_max",
    "sigma_max_tall",
    "solve",
]
