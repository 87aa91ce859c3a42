"""The structured singular value μ of a constant complex matrix: upper and lower bounds.

``mussv(M, blk)`` follows MATLAB's block convention. Each row of ``blk`` is one block of
``Δ = diag(Δ_1, …, Δ_K)``:

* ``[-k, 0]`` a repeated real scalar ``δ I_k`` (δ real),
* ``[k, 0]`` a repeated complex scalar ``δ I_k``,
* ``[r, c]`` (``c > 0``) a full complex ``r × c`` block.

``M`` is ``Σc × Σr`` (scalar blocks count ``k`` for both), so ``M Δ`` is square, and
``μ(M) = 1 / min{ σ̄(Δ) : det(I − M Δ) = 0 }`` (paper eq. 38; Skogestad & Postlethwaite,
*Multivariable Feedback Control*, 2nd ed., §8.8).

Upper bound — the D,G bound of Fan, Tits & Doyle (IEEE TAC 36(1), 1991): ``μ(M) ≤ β`` when
structured ``D ≻ 0`` (commuting with Δ) and ``G = G*`` (nonzero on real blocks only) give
``M* D M + j(G M − M* G) − β² D ⪯ 0``. With ``D = Θ* Θ`` and ``M̂ = Θ M Θ⁻¹`` this reads
``β² ≥ λ_max(M̂* M̂ + j(Ĝ M̂ − M̂* Ĝ))`` (``Ĝ = Θ⁻* G Θ⁻¹`` is again structured), so the bound is a
minimum over the unconstrained parameters of ``Θ`` and ``Ĝ``. It is quasi-convex but not
smooth; we minimize a log-sum-exp smoothing of λ_max with Adam under a decreasing temperature
and report the EXACT ``λ_max`` of the best iterate, so the returned number is a valid upper
bound whatever the optimizer does. Balanced D-scaling alone (``G = 0``) is the complex-μ bound
and is far from tight for real blocks; the G term is what makes real uncertainty cheaper.

Lower bound — a power iteration in the spirit of Young & Doyle (IEEE TAC 42(1), 1997): it
alternates ``a ← M b``, ``w ← M* z`` with the block-wise alignment ``b = Q a``, ``z = Q* w``
that maximizes ``Re w* Q a`` over the unit ball of the structure (a rank-one ``Q_i`` for full
blocks, a phase for complex scalars, a sign for real scalars). It is only a heuristic; the
bound it returns is made honest afterwards: ``λ`` an eigenvalue of ``M Q`` (real for real
blocks), ``Δ = Q e^{−j arg λ} / |λ|`` satisfies ``det(I − M Δ) = 0`` to rounding, so
``μ ≥ |λ| / max_i ‖Q_i‖`` exactly. Several seeded restarts run in parallel (vmap).

Everything is written for one matrix and vmapped over any leading axes (frequencies), jitted,
without host callbacks.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

Array = jax.Array

# block kinds
_REAL, _CREP, _FULL = 0, 1, 2


class MuBounds(NamedTuple):
    """Result of :func:`mussv` (leading axes are those of ``M``).

    Attributes
    ----------
    upper : Array  # [...], valid upper bound on μ (D,G scalings)
    lower : Array  # [...], honest lower bound on μ (0 when no destabilizing Δ was found)
    delta : Array  # [..., Σr, Σc] complex, block-diagonal Δ with det(I − M Δ) = 0 and
        σ̄(Δ) = 1 / lower (all zeros when lower = 0)
    """

    upper: Array
    lower: Array
    delta: Array


class _Struct(NamedTuple):
    """Static (hashable) description of a block structure."""

    kinds: tuple[int, ...]
    rows: tuple[int, ...]  # r_i: rows of Δ_i (columns of M)
    cols: tuple[int, ...]  # c_i: columns of Δ_i (rows of M)

    @property
    def nr(self) -> int:
        return sum(self.rows)

    @property
    def nc(self) -> int:
        return sum(self.cols)


def _parse_blk(blk) -> _Struct:
    """Validate MATLAB-style ``blk`` and return the static structure."""
    b = np.asarray(blk)
    if b.ndim == 1 and b.size == 2:
        b = b[None, :]
    if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] == 0:
        raise ValueError(f"blk must be a (K, 2) integer array, got shape {b.shape}")
    if not np.all(np.equal(np.mod(b, 1), 0)):
        raise ValueError("blk entries must be integers")
    b = b.astype(int)
    kinds, rows, cols = [], [], []
    for k, l in b:
        if k == 0:
            raise ValueError("blk: a block size of 0 is not allowed")
        if l == 0:
            kinds.append(_REAL if k < 0 else _CREP)
            rows.append(abs(k))
            cols.append(abs(k))
        elif k > 0 and l > 0:
            kinds.append(_FULL)
            rows.append(int(k))
            cols.append(int(l))
        else:
            raise ValueError(f"blk: invalid block [{k}, {l}] (full blocks need k > 0 and l > 0)")
    return _Struct(tuple(kinds), tuple(rows), tuple(cols))


def _offsets(sizes: tuple[int, ...]) -> list[int]:
    return list(np.concatenate([[0], np.cumsum(sizes)]).astype(int))


# ---------------------------------------------------------------------------------------------
# upper bound


class _Entries(NamedTuple):
    """Where flat parameters go in one scaling matrix: ``X[rows, cols] = value``, with value
    ``exp(p[re])`` (a positive diagonal), ``p[re] + j p[im]``, its conjugate, or ``p[re]``."""

    rows: np.ndarray
    cols: np.ndarray
    re: np.ndarray
    im: np.ndarray  # -1: no imaginary part
    log: np.ndarray  # bool: exp(p[re])
    conj: np.ndarray  # bool: conjugate


def _entries(items) -> _Entries:
    cols = list(zip(*items, strict=True)) if items else [[]] * 6
    return _Entries(
        *(np.asarray(c, dtype=int) for c in cols[:4]),
        *(np.asarray(c, dtype=bool) for c in cols[4:]),
    )


def _layout(st: _Struct) -> tuple[int, _Entries, _Entries, _Entries]:
    """Static placement of the parameters into ``Θ_c [Σc, Σc]``, ``Θ_r [Σr, Σr]``, ``Ĝ``.

    One scatter per matrix whatever the number of blocks keeps the traced graph, hence the
    compile time, small. Full blocks: ``Θ = d I`` (one log-parameter shared by both sides).
    Scalar blocks: lower-triangular complex ``Θ_i`` with positive diagonal, the same on both
    sides (it must commute with ``δ I``); real blocks add a Hermitian ``Ĝ_i``.
    """
    oc, orr = _offsets(st.cols), _offsets(st.rows)
    tc, tr, g = [], [], []
    i = 0
    for b, (kind, r, c) in enumerate(zip(st.kinds, st.rows, st.cols, strict=True)):
        if kind == _FULL:
            tc += [(oc[b] + j, oc[b] + j, i, -1, True, False) for j in range(c)]
            tr += [(orr[b] + j, orr[b] + j, i, -1, True, False) for j in range(r)]
            i += 1
            continue
        for j in range(r):
            for k in range(j + 1):
                if j == k:
                    e = (i, -1, True, False)
                    i += 1
                else:
                    e = (i, i + 1, False, False)
                    i += 2
                tc.append((oc[b] + j, oc[b] + k, *e))
                tr.append((orr[b] + j, orr[b] + k, *e))
        if kind == _REAL:
            for j in range(r):
                for k in range(j + 1):
                    if j == k:
                        g.append((orr[b] + j, oc[b] + j, i, -1, False, False))
                        i += 1
                    else:
                        g.append((orr[b] + j, oc[b] + k, i, i + 1, False, False))
                        g.append((orr[b] + k, oc[b] + j, i, i + 1, False, True))
                        i += 2
    return i, _entries(tc), _entries(tr), _entries(g)


def _place(p: Array, e: _Entries, shape: tuple[int, int]) -> Array:
    if e.rows.size == 0:
        return jnp.zeros(shape, jnp.complex128)
    re = p[e.re]
    im = jnp.where(e.im >= 0, p[np.maximum(e.im, 0)], 0.0)
    v = jnp.where(e.log, jnp.exp(re), re) + 1j * jnp.where(e.conj, -im, im)
    return jnp.zeros(shape, jnp.complex128).at[e.rows, e.cols].set(v)


def _n_params(st: _Struct) -> int:
    return _layout(st)[0]


def _scalings(p: Array, st: _Struct) -> tuple[Array, Array, Array]:
    """Unpack the flat parameters into ``Θ_c [Σc, Σc]``, ``Θ_r [Σr, Σr]`` and ``Ĝ [Σr, Σc]``."""
    _, tc, tr, g = _layout(st)
    return (
        _place(p, tc, (st.nc, st.nc)),
        _place(p, tr, (st.nr, st.nr)),
        _G_SCALE * _place(p, g, (st.nr, st.nc)),
    )


# The optimal Ĝ of a normalized problem is often O(10) while Θ's log-entries are O(1); Adam's
# steps are about the learning rate in every coordinate, so G gets a 10× gain to reach its
# optimum within the budget (measured: 3.8 % → 0.3 % from AB13MD on a hard mixed case).
_G_SCALE = 10.0


def _dg_matrix(p: Array, M: Array, st: _Struct) -> Array:
    """``H = M̂* M̂ + j(Ĝ M̂ − (Ĝ M̂)*)`` with ``M̂ = Θ_c M Θ_r⁻¹``; ``μ ≤ sqrt(λ_max(H))``."""
    Tc, Tr, G = _scalings(p, st)
    Mh = jnp.linalg.solve(Tr.T, (Tc @ M).T).T
    GM = G @ Mh
    H = Mh.conj().T @ Mh + 1j * (GM - GM.conj().T)
    return 0.5 * (H + H.conj().T)


def _balanced_start(M: Array, st: _Struct, n_p: int, n_sweeps: int = 30) -> Array:
    """Initial log-D from Osborne balancing at block level (equal row and column norms of
    ``D M D⁻¹`` per block, Osborne, J. ACM 7, 1960). Plants mixing 1e-6 and 1e2 gains need
    D spanning many decades; Adam from D = I would spend its whole budget getting there."""
    K = len(st.kinds)
    cid = np.repeat(np.arange(K), st.cols)  # row index of M -> block
    rid = np.repeat(np.arange(K), st.rows)  # column index of M -> block
    A2 = jnp.abs(M) ** 2

    def sweep(_, d):
        S = A2 * jnp.exp(2 * (d[cid][:, None] - d[rid][None, :]))
        R = jax.ops.segment_sum(jnp.sum(S, axis=1), cid, K)
        C = jax.ops.segment_sum(jnp.sum(S, axis=0), rid, K)
        ok = (R > 1e-300) & (C > 1e-300)
        step = 0.25 * (jnp.log(jnp.maximum(C, 1e-300)) - jnp.log(jnp.maximum(R, 1e-300)))
        return jnp.clip(d + jnp.where(ok, step, 0.0), -300.0, 300.0)

    d = jax.lax.fori_loop(0, n_sweeps, sweep, jnp.zeros(K))
    _, tc, _, _ = _layout(st)
    idx = tc.re[tc.log]
    return jnp.zeros(n_p).at[idx].set(d[cid[tc.rows[tc.log]]])


def _upper_one(M: Array, st: _Struct, n_iter: int) -> Array:
    """D,G upper bound for one matrix, already normalized so that σ̄(M) ≤ 1."""
    n_p = _n_params(st)
    # step 0.3 → 1e-3: large moves in log D early, fine convergence of the nonsmooth λ_max late
    opt = optax.adam(optax.cosine_decay_schedule(0.3, n_iter, alpha=0.003))

    def step(carry, t):
        p, state, best = carry
        H, pullback = jax.vjp(lambda q: _dg_matrix(q, M, st), p)
        lam, U = jnp.linalg.eigh(H)
        # every iterate certifies μ ≤ sqrt(λ_max): keep the best one seen
        best = jnp.minimum(best, lam[-1])
        # temperature RELATIVE to the current spread, 3e-2 → 1e-5: scale-free, so a badly
        # scaled M (μ ≪ σ̄, as for the UUV) is smoothed as much as a well scaled one
        rel = 3e-2 * (1e-5 / 3e-2) ** (t / (n_iter - 1))
        tau = rel * jnp.maximum(jnp.max(jnp.abs(lam)), 1e-300)
        wts = jax.nn.softmax(lam / tau)
        (g,) = pullback(((U * wts[None, :]) @ U.conj().T).conj())
        g = jnp.where(jnp.isfinite(g), g, 0.0)
        upd, state = opt.update(g, state, p)
        return (p + upd, state, best), None

    p0 = _balanced_start(M, st, n_p)
    # rescale by the BALANCED σ̄ (≥ μ, usually close): the G parameters then live at O(1)
    # even when μ ≪ σ̄(M) (UUV: σ̄ ≈ 5e3, μ ≈ 0.4)
    sb = jnp.sqrt(jnp.maximum(jnp.linalg.eigvalsh(_dg_matrix(p0, M, st))[-1], 0.0))
    sb = jnp.where(sb > 0, sb, 1.0)
    M = M / sb
    (p, _, best), _ = jax.lax.scan(
        step, (p0, opt.init(p0), jnp.inf), jnp.arange(n_iter, dtype=jnp.float64)
    )
    best = jnp.minimum(best, jnp.linalg.eigvalsh(_dg_matrix(p, M, st))[-1])
    return jnp.sqrt(jnp.maximum(best, 0.0)) * sb


def _upper_kernel(M: Array, st: _Struct, n_iter: int) -> Array:
    """Upper bound of one raw matrix: normalization, M = 0 and non-finite M (→ inf)."""
    M = M.astype(jnp.complex128)
    ok = jnp.all(jnp.isfinite(M))
    M = jnp.where(ok, M, 0.0)
    s = jnp.linalg.norm(M, 2)
    sc = jnp.where(s > 0, s, 1.0)
    ub = _upper_one(M / sc, st, n_iter) * sc
    return jnp.where(ok, jnp.where(s > 0, ub, 0.0), jnp.inf)


# ---------------------------------------------------------------------------------------------
# lower bound


class _Groups(NamedTuple):
    """Static index maps of a structure for the vectorized power iteration."""

    cid: np.ndarray  # [Σc] block of each column-side index
    rid: np.ndarray  # [Σr] block of each row-side index
    full_mask: np.ndarray  # [Σr, Σc] bool, the full blocks' positions
    pr: np.ndarray  # scalar blocks: paired (row, col) diagonal positions and their block
    pc: np.ndarray
    pb: np.ndarray
    is_real: np.ndarray  # [K] bool
    is_crep: np.ndarray  # [K] bool


def _groups(st: _Struct) -> _Groups:
    oc, orr = _offsets(st.cols), _offsets(st.rows)
    K = len(st.kinds)
    cid = np.repeat(np.arange(K), st.cols)
    rid = np.repeat(np.arange(K), st.rows)
    mask = np.zeros((st.nr, st.nc), bool)
    pr, pc, pb = [], [], []
    for b, (kind, r, c) in enumerate(zip(st.kinds, st.rows, st.cols, strict=True)):
        if kind == _FULL:
            mask[orr[b] : orr[b] + r, oc[b] : oc[b] + c] = True
        else:
            pr += range(orr[b], orr[b] + r)
            pc += range(oc[b], oc[b] + r)
            pb += [b] * r
    kinds = np.asarray(st.kinds)
    a = lambda x: np.asarray(x, dtype=int)  # noqa: E731
    return _Groups(cid, rid, mask, a(pr), a(pc), a(pb), kinds == _REAL, kinds == _CREP)


def _power_step(M: Array, b: Array, w: Array, st: _Struct) -> tuple[Array, Array, Array]:
    """One step of the Young–Doyle power iteration for the μ lower bound: ``a = M b`` and
    ``w = M* z`` (both normalized), each followed by the block alignment of :func:`_align`.
    Returns ``(Q, b, w)``: the aligned Δ-direction ``Q`` and the next iterates."""
    a = M @ b
    a = a / jnp.maximum(jnp.linalg.norm(a), 1e-300)
    _, _, z = _align(a, w, st)
    w = M.conj().T @ z
    w = w / jnp.maximum(jnp.linalg.norm(w), 1e-300)
    Q, b, _ = _align(a, w, st)
    return Q, b, w


def _align(a: Array, w: Array, st: _Struct) -> tuple[Array, Array, Array]:
    """Block-wise ``Q`` maximizing ``Re w* Q a``; returns ``(Q [Σr, Σc], b = Q a, z = Q* w)``.

    Full block: the rank-one ``w_i a_i* / (‖w_i‖ ‖a_i‖)``; complex scalar: the phase of
    ``(w_i* a_i)*``; real scalar: the sign of ``Re w_i* a_i``. Every block has norm ≤ 1.
    """
    gr = _groups(st)
    K = len(st.kinds)
    tiny = 1e-300
    na = jnp.sqrt(jax.ops.segment_sum(jnp.abs(a) ** 2, gr.cid, K))
    nw = jnp.sqrt(jax.ops.segment_sum(jnp.abs(w) ** 2, gr.rid, K))
    scale = 1.0 / jnp.maximum(nw[gr.rid][:, None] * na[gr.cid][None, :], tiny)
    Q = jnp.where(gr.full_mask, jnp.outer(w, a.conj()) * scale, 0.0)
    if gr.pb.size:
        s = jax.ops.segment_sum(w[gr.pr].conj() * a[gr.pc], gr.pb, K)  # w_i* a_i
        q_c = jnp.where(jnp.abs(s) > tiny, s.conj() / jnp.maximum(jnp.abs(s), tiny), 1.0)
        q_r = jnp.where(jnp.real(s) >= 0, 1.0, -1.0)
        q = jnp.where(gr.is_real, q_r, jnp.where(gr.is_crep, q_c, 0.0))
        Q = Q.at[gr.pr, gr.pc].set(q[gr.pb].astype(jnp.complex128))
    return Q, Q @ a, Q.conj().T @ w


def _honest(M: Array, Q: Array, st: _Struct) -> tuple[Array, Array]:
    """The exact lower bound certified by ``Q``: ``(lb, Δ)`` with ``det(I − M Δ) = 0``."""
    lam = jnp.linalg.eigvals(M @ Q)
    has_real = _REAL in st.kinds
    mag = jnp.abs(lam)
    if has_real:
        # a real block cannot absorb a phase: only (numerically) real eigenvalues certify μ
        ok = jnp.abs(jnp.imag(lam)) <= 1e-9 * jnp.maximum(mag, 1e-300)
        mag = jnp.where(ok, mag, 0.0)
        k = jnp.argmax(mag)
        rot = jnp.where(jnp.real(lam[k]) >= 0, 1.0, -1.0)
    else:
        k = jnp.argmax(mag)
        rot = jnp.exp(-1j * jnp.angle(lam[k]))
    # every block of Q has norm ≤ 1, so σ̄(Δ) ≤ 1/|λ|: μ ≥ |λ| is certified
    lb = mag[k]
    delta = jnp.where(mag[k] > 0, rot * Q / jnp.where(mag[k] > 0, mag[k], 1.0), 0.0)
    return lb, delta


def _lower_one(M: Array, st: _Struct, n_iter: int, key: Array) -> tuple[Array, Array]:
    def run(k):
        k1, k2 = jax.random.split(k)
        b = jax.random.normal(k1, (st.nr, 2)) @ jnp.array([1.0, 1j])
        w = jax.random.normal(k2, (st.nr, 2)) @ jnp.array([1.0, 1j])

        def body(_, carry):
            b, w, best_lb, best_d = carry
            Q, b, w = _power_step(M, b, w, st)
            lb, d = _honest(M, Q, st)
            better = lb > best_lb
            return b, w, jnp.where(better, lb, best_lb), jnp.where(better, d, best_d)

        d0 = jnp.zeros((st.nr, st.nc), jnp.complex128)
        _, _, lb, d = jax.lax.fori_loop(0, n_iter, body, (b, w, jnp.asarray(0.0), d0))
        return lb, d

    lbs, ds = jax.vmap(run)(jax.random.split(key, 4))
    k = jnp.argmax(lbs)
    return lbs[k], ds[k]


def _lower_kernel(M: Array, st: _Struct, n_iter: int) -> tuple[Array, Array]:
    """Lower bound and Δ of one raw matrix (non-finite M → inf, Δ = 0)."""
    M = M.astype(jnp.complex128)
    ok = jnp.all(jnp.isfinite(M))
    M = jnp.where(ok, M, 0.0)
    s = jnp.linalg.norm(M, 2)
    sc = jnp.where(s > 0, s, 1.0)
    lb, d = _lower_one(M / sc, st, n_iter, jax.random.PRNGKey(0))
    return jnp.where(ok, lb * sc, jnp.inf), jnp.where(ok, d / sc, 0.0)


@partial(jax.jit, static_argnames=("st", "n_iter_ub", "n_iter_lb"))
def _mussv_batch(M: Array, st: _Struct, n_iter_ub: int, n_iter_lb: int) -> MuBounds:
    def one(Mi):
        ub = _upper_kernel(Mi, st, n_iter_ub)
        lb, d = _lower_kernel(Mi, st, n_iter_lb)
        # rounding can put the certified lower bound a hair above a tight upper bound
        return MuBounds(jnp.maximum(ub, lb), lb, d)

    lead = M.shape[:-2]
    flat = M.reshape((-1,) + M.shape[-2:])
    res = jax.vmap(one)(flat)
    return MuBounds(
        res.upper.reshape(lead), res.lower.reshape(lead), res.delta.reshape(lead + (st.nr, st.nc))
    )


def mussv(M, blk, *, n_iter_ub: int = 200, n_iter_lb: int = 60) -> MuBounds:
    """Upper and lower bounds on the structured singular value of a constant matrix.

    Parameters
    ----------
    M : array_like  # [..., Σc, Σr], complex or real; leading axes (e.g. frequencies) batch
    blk : array_like  # [K, 2] int, MATLAB convention (static)
        ``[-k, 0]`` repeated real scalar, ``[k, 0]`` repeated complex scalar, ``[r, c]`` full
        complex ``r × c`` block.
    n_iter_ub, n_iter_lb : int
        Optimizer steps of the D,G upper bound and power-iteration steps of the lower bound.

    Returns
    -------
    MuBounds
        ``upper``, ``lower`` and the destabilizing ``delta`` (``det(I − M Δ) = 0``,
        ``σ̄(Δ) = 1/lower``). Under ``jit`` a non-finite ``M`` gives ``upper = lower = inf``.

    Raises
    ------
    ValueError
        If ``blk`` is malformed, ``M``'s trailing shape does not match it, or ``M`` holds NaN
        or inf (checked when ``M`` is a concrete array, not under ``jit``).
    TypeError
        If ``M`` is not numeric.

    Notes
    -----
    Jittable in ``M`` (``blk`` and the iteration counts are static). Skogestad & Postlethwaite
    Example 8.5 (§8.8): ``M = [[2, 2], [-1, -1]]`` has μ = σ̄(M) = 3.162 for one full 2×2 block
    and μ = 3.000 for two complex scalars (M is rank one: μ = Σ|a_i b_i|).

    Examples
    --------
    >>> import numpy as np, jaxmode as jm
    >>> M = np.array([[2.0, 2.0], [-1.0, -1.0]])
    >>> r = jm.mussv(M, [[1, 0], [1, 0]])
    >>> round(float(r.upper), 3), round(float(r.lower), 3)
    (3.0, 3.0)
    """
    st = _parse_blk(blk)
    if not isinstance(M, jax.core.Tracer):
        # host-side input: check it here, so that a NaN is an error naming M, not an
        # infinite bound returned in silence (inside jit the kernels give inf, never raise)
        try:
            Mh = np.asarray(M, dtype=np.complex128)
        except (TypeError, ValueError):
            raise TypeError(f"M must be a numeric array, got {type(M).__name__}") from None
        if Mh.size == 0:
            raise ValueError(f"M is empty (shape {Mh.shape})")
        bad = ~np.isfinite(Mh)
        if bad.any():
            idx = tuple(int(i) for i in np.argwhere(bad)[0])
            raise ValueError(
                f"M contains {int(bad.sum())} non-finite entries (NaN or inf), the first at "
                f"index {idx}"
            )
    M = jnp.asarray(M)
    if M.ndim < 2 or M.shape[-2:] != (st.nc, st.nr):
        raise ValueError(
            f"M must have trailing shape {(int(st.nc), int(st.nr))} for this blk (Σc × Σr), "
            f"got {M.shape}"
        )
    if not isinstance(n_iter_ub, int) or n_iter_ub < 2:
        raise ValueError(f"n_iter_ub must be an int ≥ 2, got {n_iter_ub!r}")
    if not isinstance(n_iter_lb, int) or n_iter_lb < 1:
        raise ValueError(f"n_iter_lb must be an int ≥ 1, got {n_iter_lb!r}")
    return _mussv_batch(M, st, n_iter_ub, n_iter_lb)


# ---------------------------------------------------------------------------------------------
# lower bound of the complexified real structure (robstab's μ curve)


def _stadium_gauge(z: Array, eps: float) -> Array:
    """Smallest ``k ≥ 0`` with ``z ∈ k S``, ``S = [−1, 1] + ε·{|y| ≤ 1}`` (a "stadium").

    ``S`` is the set a complexified real parameter ``x + ε y`` (x real, y complex, both of
    modulus ≤ 1) can reach, so ``k`` is the size of the complexified Δ that realizes ``z``.
    With ``a = |Re z|``, ``b = |Im z|``: ``k = b/ε`` when ``b/ε ≥ a`` (z above the segment),
    else the root in ``(0, a)`` of ``(a − k)² + b² = ε² k²`` (z beside the segment's end).
    """
    a, b = jnp.abs(jnp.real(z)), jnp.abs(jnp.imag(z))
    k_in = b / eps
    disc = jnp.maximum(eps**2 * a**2 - (1.0 - eps**2) * b**2, 1e-300)  # ≥ 0 there; safe grad
    k_out = (a - jnp.sqrt(disc)) / (1.0 - eps**2)
    return jnp.where(k_in >= a, k_in, k_out)


def _certify_complexified(M: Array, w: Array, rep: np.ndarray, eps: float) -> Array:
    """Exact lower bound certified by per-parameter complex values ``w [K]``.

    For each eigenvalue ``λ`` of ``M W`` (``W = diag(w_i I_{r_i})``), ``Z = W/λ`` gives
    ``det(I − M Z) = 0``; each ``z_i = w_i/λ`` is ``k_i (x_i + ε y_i)`` with ``k_i`` its stadium
    gauge, so the complexified Δ of size ``max_i k_i`` is singular and ``μ ≥ 1/max_i k_i``.
    """
    return _certify_from_eigs(jnp.linalg.eigvals(M * w[rep][None, :]), w, eps)


def _certify_from_eigs(lam: Array, w: Array, eps: float) -> Array:
    """:func:`_certify_complexified` from the eigenvalues ``lam`` of ``M W``, already known."""
    mag = jnp.abs(lam)
    z = w[None, :] / jnp.where(mag > 0, lam, 1.0)[:, None]
    k = jnp.max(_stadium_gauge(z, eps), axis=1)
    ok = (mag > 0) & jnp.isfinite(k) & (k > 0)
    return jnp.max(jnp.where(ok, 1.0 / jnp.where(ok, k, 1.0), 0.0))


def _lower_complexified_kernel(
    M: Array, st_real: _Struct, eps: float, n_iter: int, n_restarts: int, n_refine: int
) -> Array:
    """μ lower bound of ``M`` for the real structure complexified by ``ε`` (robstab's upper).

    The quantity is ``μ`` of ``[[M, M], [εM, εM]]`` for ``diag(Δ_real, Δ_complex)`` — what the
    complexified D,G upper bound bounds — so both curves of the μ plot bound the same number.
    Young & Doyle's mixed power iteration (IEEE TAC 42(1), 1997; :func:`_align`) runs on the
    augmented matrix from ``n_restarts`` seeded starts; each iterate's per-parameter values
    ``q_real + ε q_complex`` are certified exactly (:func:`_certify_complexified`), then the
    best start of each restart is polished by Adam on a smoothed ``min_λ max_i`` gauge, every
    iterate again certified exactly, so the number returned is honest whatever the optimizer
    does. Non-finite ``M`` gives inf (as the upper bound does).
    """
    K = len(st_real.kinds)
    rep = np.repeat(np.arange(K), st_real.rows)
    st = _Struct(tuple([_REAL] * K + [_CREP] * K), tuple(st_real.rows) * 2, tuple(st_real.rows) * 2)
    n = st_real.nr
    M = M.astype(jnp.complex128)
    ok = jnp.all(jnp.isfinite(M))
    M = jnp.where(ok, M, 0.0)
    s = jnp.linalg.norm(M, 2)
    sc = jnp.where(s > 0, s, 1.0)
    M = M / sc
    top = jnp.concatenate([M, M], axis=1)
    Ma = jnp.concatenate([top, eps * top], axis=0)
    first = np.asarray(_offsets(st_real.rows)[:-1])  # one diagonal index per parameter

    def power(key):
        k1, k2 = jax.random.split(key)
        b = jax.random.normal(k1, (2 * n, 2)) @ jnp.array([1.0, 1j])
        w = jax.random.normal(k2, (2 * n, 2)) @ jnp.array([1.0, 1j])

        def body(_, c):
            b, w, best, best_w = c
            Q, b, w = _power_step(Ma, b, w, st)
            q = jnp.diag(Q)
            wk = q[:n][first] + eps * q[n:][first]
            lb = _certify_complexified(M, wk, rep, eps)
            better = lb > best
            return b, w, jnp.where(better, lb, best), jnp.where(better, wk, best_w)

        init = (b, w, jnp.asarray(0.0), jnp.ones(K, jnp.complex128))
        _, _, lb, wk = jax.lax.fori_loop(0, n_iter, body, init)
        return lb, wk

    def smoothed(p):
        # soft-min over eigenvalues of the soft-max over parameters of log gauge (sharpness 30)
        w = p[:K] + 1j * p[K:]
        lam = jnp.linalg.eigvals(M * w[rep][None, :])
        lg = jnp.log(jnp.maximum(_stadium_gauge(w[None, :] / lam[:, None], eps), 1e-300))
        return -jax.nn.logsumexp(-jax.nn.logsumexp(30.0 * lg, axis=1)) / 30.0, lam

    opt = optax.adam(0.02)

    def polish(wk, lb):
        # every iterate p_0 … p_n is certified; p_t from the eigenvalues the gradient at p_t
        # computed anyway (one eigendecomposition per step instead of two), p_n after the loop
        def step(c, _):
            p, state, best = c
            (_, lam), g = jax.value_and_grad(smoothed, has_aux=True)(p)
            best = jnp.maximum(best, _certify_from_eigs(lam, p[:K] + 1j * p[K:], eps))
            upd, state = opt.update(jnp.where(jnp.isfinite(g), g, 0.0), state, p)
            return (p + upd, state, best), None

        p0 = jnp.concatenate([jnp.real(wk), jnp.imag(wk)])
        (p, _, best), _ = jax.lax.scan(step, (p0, opt.init(p0), lb), None, length=n_refine)
        return jnp.maximum(best, _certify_complexified(M, p[:K] + 1j * p[K:], rep, eps))

    lbs, wks = jax.vmap(power)(jax.random.split(jax.random.PRNGKey(0), n_restarts))
    if n_refine:
        lbs = jax.vmap(polish)(wks, lbs)
    return jnp.where(ok, jnp.max(lbs) * sc, jnp.inf)


# ---------------------------------------------------------------------------------------------
# host-side polish: SLICOT's mixed-μ upper bound where the structure allows it


def ab13md_structure(st: _Struct) -> tuple[np.ndarray, np.ndarray] | None:
    """``(nblock, itype)`` of a structure for slycot's AB13MD, or None when it has none.

    AB13MD (Fan, Tits & Doyle, IEEE TAC 36(1), 1991) takes real SCALAR blocks (1×1, not
    repeated) and square full complex blocks; a complex scalar that is not repeated is a 1×1
    full block. Repeated scalars and non-square blocks have no AB13MD form.
    """
    nblock, itype = [], []
    for kind, r, c in zip(st.kinds, st.rows, st.cols, strict=True):
        if r != c or (kind != _FULL and r != 1):
            return None
        nblock.append(r)
        itype.append(1 if kind == _REAL else 2)
    return np.asarray(nblock, dtype=np.int64), np.asarray(itype, dtype=np.int64)


def upper_ab13md(Ms: np.ndarray, st: _Struct) -> np.ndarray:
    """AB13MD's upper bound of each matrix of ``Ms [k, n, n]`` (``inf`` where it fails).

    A valid upper bound like the D,G iteration of :func:`mussv`; where both exist the smaller
    is the better bound. Raises ``ValueError`` if the structure has no AB13MD form.
    """
    import slycot

    form = ab13md_structure(st)
    if form is None:
        raise ValueError("upper_ab13md: the structure has repeated or non-square blocks")
    nblock, itype = form
    out = np.full(len(Ms), np.inf)
    for i, M in enumerate(np.asarray(Ms, dtype=np.complex128)):
        if not np.all(np.isfinite(M)):
            continue
        try:
            out[i] = float(slycot.ab13md(M, nblock, itype)[0])
        except (ArithmeticError, ValueError):  # slycot's SlycotArithmeticError: no bound here
            continue
    return out
