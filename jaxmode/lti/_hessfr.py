"""Frequency responses of one system at many ``s = jω`` through its Hessenberg form.

A frequency response ``G(jω) = C (jωI − A)⁻¹ B + D`` evaluated by a dense LU costs
``O(n³)`` per frequency. Reducing ``A`` once to upper Hessenberg form ``H = QᵀAQ`` by an
orthogonal similarity (``B ← QᵀB``, ``C ← CQ``, the transfer function is unchanged) leaves a
shifted Hessenberg system per frequency, which Gaussian elimination with adjacent-row
pivoting solves in ``O(n²)`` (A. J. Laub, "Efficient multivariable frequency response
computations", IEEE Trans. Automat. Control 26(2):407–408, 1981; the method of SLICOT TB05AD
and of MATLAB's ``freqresp``). The margin ``b(Gs, K∞)`` of every candidate needs ~280
frequencies of two order-8 systems, so this is where the synthesis stage spends its time.

The per-frequency solve is a ``fori_loop`` over rows (code size independent of ``n``) on
(real, imaginary) pairs: ``jωI − H`` has the frequency-independent real part ``−H`` and the
imaginary part ``ωI``, and pairs keep XLA's CPU loops vectorized (see :mod:`jaxmode.lti._pairs`).
No LAPACK call is made (:mod:`jaxmode.lti._smallla` says why). Everything is written for one
system; vmap over systems at the edge. A frequency response takes one frequency or a vector
of them, kept as the last axis of every intermediate (:func:`solve_jw` says why).

Examples
--------
>>> import jax.numpy as jnp
>>> from jaxmode.lti._ss import ss, evalfr
>>> G = ss([[-1.0, 2.0, 0.0], [0.5, -3.0, 1.0], [1.0, 0.0, -2.0]], [[1.0], [0.0], [1.0]],
...        [[1.0, 1.0, 0.0]])
>>> Gh = hessenberg(G)
>>> H = evalfr_jw(Gh, 0.7)
>>> bool(abs(H[0][0].to_complex() - evalfr(G, 0.7j)[0, 0]) < 1e-14)
True
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._carry import batched_like
from ._pairs import Cx, CxMat
from ._ss import SS

Array = jax.Array


def hessenberg(G: SS) -> SS:
    """The same system with ``A`` in upper Hessenberg form (Householder similarity).

    ``n − 2`` reflections ``P = I − β v vᵀ`` applied as ``A ← P A P``, ``B ← P B``,
    ``C ← C P`` (Golub & Van Loan, *Matrix Computations*, 4th ed., Alg. 7.4.2). Entries
    below the subdiagonal end at rounding level; :func:`evalfr_jw` treats them as zero.
    """
    A, B, C, D = (jnp.asarray(M, jnp.float64) for M in G)
    n = A.shape[-1]
    if n <= 2:
        return SS(A, B, C, D)
    idx = jnp.arange(n)

    def step(k, carry):
        A, B, C = carry
        x = jnp.where(idx > k, jax.lax.dynamic_index_in_dim(A, k, axis=1, keepdims=False), 0.0)
        x1 = jnp.sum(jnp.where(idx == k + 1, x, 0.0))
        nrm = jnp.sqrt(jnp.sum(x * x))
        alpha = jnp.where(x1 >= 0.0, -nrm, nrm)  # v = x − α e_{k+1} without cancellation
        v = jnp.where(idx == k + 1, x - alpha, x)
        vv = jnp.sum(v * v)
        beta = jnp.where(vv > 0.0, 2.0 / jnp.where(vv > 0.0, vv, 1.0), 0.0)
        # matrix-vector products as broadcast sums (fused loops, no batched dot)
        A = A - beta * v[:, None] * jnp.sum(v[:, None] * A, axis=0)[None, :]
        A = A - beta * jnp.sum(A * v[None, :], axis=1)[:, None] * v[None, :]
        B = B - beta * v[:, None] * jnp.sum(v[:, None] * B, axis=0)[None, :]
        C = C - beta * jnp.sum(C * v[None, :], axis=1)[:, None] * v[None, :]
        return A, B, C

    A, B, C = jax.lax.fori_loop(0, n - 2, step, (A, B, C))
    A = jnp.where(idx[:, None] <= idx[None, :] + 1, A, 0.0)
    return SS(A, B, C, D)


def _cdiv(a: Cx, b: Cx) -> Cx:
    """``a / b`` for pairs (``b ≠ 0``; a zero ``b`` gives non-finite values, masked upstream)."""
    return a * b.conj() / b.abs2()


def solve_jw(H: Array, B: Array, w: Array) -> tuple[Array, Array]:
    """``(jωI − H)⁻¹ B`` for upper Hessenberg ``H [n, n]``, as a (real, imaginary) pair.

    Gaussian elimination with partial pivoting, which on a Hessenberg matrix only ever
    compares row ``k`` with row ``k + 1`` (Golub & Van Loan §3.4.7; as backward stable as a
    dense LU). Each step touches two rows: ``O(n (n + m))`` work, then back substitution.

    ``w`` is one frequency (result ``[n, m]``) or a vector of ``k`` (result ``[n, m, k]``):
    the frequencies are the LAST axis of every intermediate, so each row operation is one loop
    over them. Vmapping the one-frequency solve instead puts the short ``n + m`` axis last,
    which XLA's CPU backend vectorizes poorly: 16 systems of order 8 at 16 frequencies,
    0.77 → 0.40 ms; at 160 frequencies 5.03 → 1.62 ms, with bit-identical results (one core,
    2026-12-22).
    """
    scalar = jnp.ndim(w) == 0
    w = jnp.atleast_1d(w)
    n, m = B.shape
    k = w.shape[0]
    Mre = jnp.concatenate([-H, B], axis=1)  # real part of [jωI − H | B], the same for all ω
    cols = jnp.arange(n + m)
    dt = jnp.result_type(Mre, w)

    def at(v, i):
        return jax.lax.dynamic_index_in_dim(v, i, axis=0, keepdims=False)

    def re_row(i):  # [n + m, k]
        return jnp.broadcast_to(at(Mre, i)[:, None], (n + m, k)).astype(dt)

    def im_row(i):  # imaginary part of row i: ω e_i
        return jnp.where((cols == i)[:, None], w[None, :], 0.0).astype(dt)

    def step(i, carry):
        r_re, r_im, U_re, U_im = carry
        s_re, s_im = re_row(i + 1), im_row(i + 1)
        a, c = Cx(at(r_re, i), at(r_im, i)), Cx(at(s_re, i), at(s_im, i))  # [k] each
        swap = c.abs2() > a.abs2()
        t_re, t_im = jnp.where(swap, s_re, r_re), jnp.where(swap, s_im, r_im)
        b_re, b_im = jnp.where(swap, r_re, s_re), jnp.where(swap, r_im, s_im)
        piv = Cx(jnp.where(swap, c.re, a.re), jnp.where(swap, c.im, a.im))
        sub = Cx(jnp.where(swap, a.re, c.re), jnp.where(swap, a.im, c.im))
        lam = _cdiv(sub, piv)
        nb = Cx(b_re, b_im) - lam * Cx(t_re, t_im)
        U_re = jax.lax.dynamic_update_index_in_dim(U_re, t_re, i, axis=0)
        U_im = jax.lax.dynamic_update_index_in_dim(U_im, t_im, i, axis=0)
        return nb.re, nb.im, U_re, U_im

    # carries batched from the start like the system and the frequencies (_carry)
    zeros = batched_like(jnp.zeros((n, n + m, k), dt), Mre, w)
    init = (batched_like(re_row(0), Mre, w), batched_like(im_row(0), Mre, w), zeros, zeros)
    r_re, r_im, U_re, U_im = jax.lax.fori_loop(0, n - 1, step, init)
    U_re = U_re.at[n - 1].set(r_re)
    U_im = U_im.at[n - 1].set(r_im)

    # back substitution on the upper-triangular U[:, :n], right-hand sides U[:, n:]
    idx = jnp.arange(n)

    def back(t, X):
        X_re, X_im = X  # [n, m, k]
        i = n - 1 - t
        u_re, u_im = at(U_re, i), at(U_im, i)  # [n + m, k]
        later = (idx > i)[:, None, None]
        ur, ui = u_re[:n, None, :], u_im[:n, None, :]
        acc_re = jnp.sum(jnp.where(later, ur * X_re - ui * X_im, 0.0), axis=0)
        acc_im = jnp.sum(jnp.where(later, ur * X_im + ui * X_re, 0.0), axis=0)
        rhs = Cx(u_re[n:] - acc_re, u_im[n:] - acc_im)
        x = _cdiv(rhs, Cx(at(u_re, i), at(u_im, i)))
        X_re = jax.lax.dynamic_update_index_in_dim(X_re, x.re, i, axis=0)
        X_im = jax.lax.dynamic_update_index_in_dim(X_im, x.im, i, axis=0)
        return X_re, X_im

    z = batched_like(jnp.zeros((n, m, k), dt), U_re, U_im)
    X_re, X_im = jax.lax.fori_loop(0, n, back, (z, z))
    if scalar:
        return X_re[..., 0], X_im[..., 0]
    return X_re, X_im


def evalfr_jw(Gh: SS, w: Array) -> CxMat:
    """``G(jω)`` as a nested ``p × m`` list of :class:`~jaxmode.lti._pairs.Cx` pairs.

    ``w`` is one frequency (scalar entries) or a vector of them (entries of ``w``'s shape,
    computed with the frequencies as the last axis: :func:`solve_jw`).

    ``Gh`` must come from :func:`hessenberg` (for one system, computed once and shared by all
    frequencies). A pole on the axis at ω gives non-finite entries (callers mask them).
    """
    A, B, C, D = Gh
    n, p, m = A.shape[-1], C.shape[0], B.shape[1]
    if n == 0:
        shape = jnp.shape(w)
        return [
            [Cx(jnp.broadcast_to(D[i, j], shape), jnp.zeros(shape, D.dtype)) for j in range(m)]
            for i in range(p)
        ]
    X_re, X_im = solve_jw(A, B, w)  # [n, m] or [n, m, k]
    # C X + D as broadcast sums over the states (fused loops, no batched dot)
    Cb = C.reshape(C.shape + (1,) * (X_re.ndim - 1))  # [p, n, 1(, 1)]
    Db = D.reshape(D.shape + (1,) * (X_re.ndim - 2))
    G_re = jnp.sum(Cb * X_re[None], axis=1) + Db
    G_im = jnp.sum(Cb * X_im[None], axis=1)
    return [[Cx(G_re[i, j], G_im[i, j]) for j in range(m)] for i in range(p)]


__all__ = ["evalfr_jw", "hessenberg", "solve_jw"]
