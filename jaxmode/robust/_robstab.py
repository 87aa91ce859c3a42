"""Robust stability of an uncertain closed loop under real parametric uncertainty (paper §V).

The closed-loop state matrix of a :class:`~jaxmode.robust._uncertain.USS` is an LFT
``A(Δ) = A0 + Bw Δ (I − Dzw Δ)⁻¹ Cz`` in the normalized parameters. The robust stability
margin ``k_m`` is the largest factor by which the modelled box ``|δ_i| ≤ 1`` can grow with
``A(Δ)`` stable for every ``|δ_i| < k``; by the μ theorem (S&P §8.5, paper eq. 38)
``k_m = 1 / sup_ω μ_Δ(M(jω))`` with ``M(s) = Dzw + Cz (sI − A0)⁻¹ Bw`` (nominal stability
assumed; ω = ∞ is the well-posedness condition on ``Dzw``).

Bounds, as MATLAB's ``robstab`` reports them:

* **lower bound on the margin** ``1 / sup_ω μ̄(ω)``, ``μ̄`` the D,G upper bound of
  :func:`jaxmode.mussv` on a frequency grid (ω = 0, the grid, ω = ∞ and the critical frequency
  found below), the grid's local maxima refined by golden-section search
  (:func:`jaxmode.lti._peak.sup_over_frequency`) so narrow peaks are not missed. Real μ is
  discontinuous in ω (a single real parameter has μ > 0 at isolated frequencies only), so the
  real blocks are *complexified*: ``δ → δ + ε δ_c`` with a small complex ``δ_c`` (Packard &
  Pandey, IEEE TAC 38(3), 1993). The complexified μ is an upper bound on the real one and is
  continuous, so a grid plus refinement finds its supremum; the price is a conservatism of
  order ε.
* **upper bound on the margin** from an explicit destabilizing parameter combination, found in
  parameter space: for a direction ``v`` (``‖v‖∞ = 1``) the smallest ``k`` with an eigenvalue of
  ``A(k v)`` on the imaginary axis (scan + bisection on ``max Re λ``), minimized over the box's
  vertices (where a multi-affine dependence puts the worst case at ω = 0) and refined by
  coordinate search over the faces. The returned values are honest: substituted into the
  model they put a closed-loop pole on the axis at the reported frequency.

The heavy parts run in JAX, batched over frequencies and over directions.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from ._mu import (
    _CREP,
    _REAL,
    _lower_complexified_kernel,
    _lower_kernel,
    _Struct,
    _upper_kernel,
    ab13md_structure,
    upper_ab13md,
)

Array = jax.Array


@dataclass(frozen=True)
class RobStabResult:
    """Result of :func:`robstab`.

    Attributes
    ----------
    lower, upper : float
        Bounds on the robust stability margin (factor on the modelled uncertainty).
    critical_frequency : float
        Frequency [rad/s] of the destabilizing combination (where the pole crosses).
    peak_frequency : float
        Frequency of the peak of the μ upper bound.
    destabilizing : dict
        Physical parameter values of the destabilizing combination ``{name: value}``.
    destabilizing_normalized : dict
        The same in normalized units (``max |δ| = upper``).
    omega, mu_upper, mu_lower : np.ndarray  # [n_ω]
        The μ curves: ``mu_upper`` the D,G bound and ``mu_lower`` a certified lower bound, both
        of the complexified μ when ``complexify > 0`` (the real-μ iteration otherwise; 0 where
        none was found).
    nominally_stable : bool
    complexify : float
    report : str
        Table-V-style summary.
    """

    lower: float
    upper: float
    critical_frequency: float
    peak_frequency: float
    destabilizing: dict
    destabilizing_normalized: dict
    omega: np.ndarray = field(repr=False)
    mu_upper: np.ndarray = field(repr=False)
    mu_lower: np.ndarray = field(repr=False)
    nominally_stable: bool = True
    complexify: float = 0.0
    report: str = ""


# ---------------------------------------------------------------------------------------------
# kernels (one direction / one frequency; vmapped at the edge)


def _closed_a(L, dv: Array) -> Array:
    """``A(Δ) = A0 + Bw Δ (I − Dzw Δ)⁻¹ Cz`` for the channel values ``dv`` [N]."""
    A0, Bw, Cz, Dzw = L
    N = dv.shape[0]
    X = jnp.linalg.solve(jnp.eye(N) - Dzw * dv[None, :], Cz)
    return A0 + (Bw * dv[None, :]) @ X


def _max_re(L, dv: Array) -> tuple[Array, Array]:
    """``(max Re λ, λ)`` of ``A(Δ)``; ill-posed or non-finite counts as unstable (+inf)."""
    lam = jnp.linalg.eigvals(_closed_a(L, dv))
    re = jnp.real(lam)
    k = jnp.argmax(jnp.where(jnp.isfinite(re), re, jnp.inf))
    top = jnp.where(jnp.all(jnp.isfinite(lam)), re[k], jnp.inf)
    return top, lam[k]


@partial(jax.jit, static_argnames=("n_scan", "n_bisect"))
def _crossings(L, dirs: Array, k_max: float, n_scan: int = 40, n_bisect: int = 48):
    """Smallest destabilizing scale along each channel direction ``dirs`` [B, N].

    Returns ``(k [B], λ [B])``: ``A(k v)`` has its eigenvalue ``λ`` on the imaginary axis
    (``inf`` where no crossing lies below ``k_max``).
    """
    ks = jnp.geomspace(1e-4, k_max, n_scan)

    def one(dv):
        vals = jax.vmap(lambda k: _max_re(L, k * dv)[0])(ks)
        bad = vals >= 0.0
        i = jnp.argmax(bad)
        found = jnp.any(bad)
        lo = jnp.where(i > 0, ks[jnp.maximum(i - 1, 0)], 0.0)
        hi = ks[i]

        def body(_, c):
            lo, hi = c
            mid = 0.5 * (lo + hi)
            unstable = _max_re(L, mid * dv)[0] >= 0.0
            return jnp.where(unstable, lo, mid), jnp.where(unstable, mid, hi)

        lo, hi = jax.lax.fori_loop(0, n_bisect, body, (lo, hi))
        lam = _max_re(L, hi * dv)[1]
        return jnp.where(found, hi, jnp.inf), lam

    return jax.vmap(one)(dirs)


def _m_of_w(L, w: Array) -> Array:
    """``M(jω) = Dzw + Cz (jωI − A0)⁻¹ Bw`` (``w = inf`` gives ``Dzw``)."""
    A0, Bw, Cz, Dzw = L
    n = A0.shape[0]
    fin = jnp.isfinite(w)
    s = 1j * jnp.where(fin, w, 0.0)
    X = jnp.linalg.solve(s * jnp.eye(n) - A0.astype(jnp.complex128), Bw.astype(jnp.complex128))
    return jnp.where(fin, Dzw + Cz @ X, Dzw.astype(jnp.complex128))


def _augment(M: Array, eps: float) -> Array:
    """Complexified matrix: ``det(I − M(Δr + εΔc)) = det(I − [[M, M], [εM, εM]] diag(Δr, Δc))``."""
    top = jnp.concatenate([M, M], axis=1)
    return jnp.concatenate([top, eps * top], axis=0)


_CHUNK = 48  # frequencies per batched μ call: ONE compiled shape for grid, extras and zooms


@partial(jax.jit, static_argnames=("st", "eps", "n_iter"))
def _mu_upper_chunk(L, omega: Array, st: _Struct, eps: float, n_iter: int) -> Array:
    """μ̄(ω) [_CHUNK] of the (complexified, if ``eps > 0``) real structure."""

    def one(w):
        M = _m_of_w(L, w)
        return _upper_kernel(_augment(M, eps) if eps > 0 else M, st, n_iter)

    return jax.vmap(one)(omega)


@partial(jax.jit, static_argnames=("st", "eps"))
def _mu_lower_chunk(L, omega: Array, st: _Struct, eps: float = 0.0) -> Array:
    """μ lower bound [len(omega)] of the real structure ``st``, complexified by ``eps`` like the
    upper bound (so both curves bound the same μ); ``eps = 0``: the real-μ power iteration."""
    if eps > 0:
        # 8 restarts × 60 power steps, then 100 Adam steps each (UUV K2 loop: a bound at every
        # frequency where μ̄ > 0.05, see tests/robust/test_robstab.py)
        lower = lambda M: _lower_complexified_kernel(M, st, eps, 60, 8, 100)  # noqa: E731
    else:
        lower = lambda M: _lower_kernel(M, st, 40)[0]  # noqa: E731
    return jax.vmap(lambda w: lower(_m_of_w(L, w)))(omega)


@partial(jax.jit, static_argnames=("eps",))
def _m_chunk(L, omega: Array, eps: float) -> Array:
    """The matrices ``M(jω)`` [_CHUNK, ·, ·] whose μ the bounds take (complexified if ε > 0)."""
    return jax.vmap(lambda w: _augment(_m_of_w(L, w), eps) if eps > 0 else _m_of_w(L, w))(omega)


def _polished_upper(L, st: _Struct, eps: float, n_iter: int, use_slicot: bool = True):
    """μ̄(ω) of a chunk: the D,G bound, and with ``use_slicot`` (the structure must have an
    AB13MD form: every real parameter entering once, as for the UUV) the smaller of it and
    SLICOT's AB13MD bound: both are upper bounds, AB13MD's is often tighter (up to 1.8× on
    the UUV K2 loop) and much slower (seconds per frequency there)."""

    def fn(w):
        up = np.asarray(_mu_upper_chunk(L, w, st, eps, n_iter))
        if use_slicot:
            up = np.minimum(up, upper_ab13md(np.asarray(_m_chunk(L, w, eps)), st))
        return up

    return fn


def _chunked(fn, omega: np.ndarray, size: int = _CHUNK) -> np.ndarray:
    out = []
    for s in range(0, len(omega), size):
        w = omega[s : s + size]
        pad = np.concatenate([w, np.full(size - len(w), w[0])])
        out.append(np.asarray(fn(jnp.asarray(pad)))[: len(w)])
    return np.concatenate(out) if out else np.zeros(0)


def _zoom(fn, grid: np.ndarray, vals: np.ndarray, peaks: list[int], rounds: int = 4):
    """Refine local maxima of a grid function: per round, a 16-point linear-in-log grid on the
    bracket of each peak's neighbours, all peaks in one batched call; the bracket shrinks by
    8 each round (8⁴ = 4096 × finer than the grid). Unlike golden section it needs no
    unimodality inside the bracket, and every round is one batched evaluation."""
    best_v, best_w = [], []
    lo = np.array([grid[i - 1] for i in peaks])
    hi = np.array([grid[i + 1] for i in peaks])
    centre = np.array([grid[i] for i in peaks])
    cval = np.array([vals[i] for i in peaks])
    for _ in range(rounds):
        pts = np.exp(np.linspace(np.log(lo), np.log(hi), 16).T)  # [n_peaks, 16]
        v = _chunked(fn, pts.ravel()).reshape(pts.shape)
        j = np.argmax(v, axis=1)
        better = v[np.arange(len(peaks)), j] > cval
        centre = np.where(better, pts[np.arange(len(peaks)), j], centre)
        cval = np.where(better, v[np.arange(len(peaks)), j], cval)
        width = (np.log(hi) - np.log(lo)) / 8.0
        lo, hi = np.exp(np.log(centre) - width / 2), np.exp(np.log(centre) + width / 2)
        best_v.append(cval.copy())
        best_w.append(centre.copy())
    return list(cval), list(centre)


# ---------------------------------------------------------------------------------------------
# host-side driver


def _default_grid(A0: np.ndarray, n: int = 96) -> np.ndarray:
    mags = np.abs(np.linalg.eigvals(A0))
    mags = mags[mags > 1e-9]
    lo = 1e-3 if mags.size == 0 else max(1e-5, 0.01 * mags.min())
    hi = 1e3 if mags.size == 0 else 100.0 * mags.max()
    return np.logspace(np.log10(lo), np.log10(hi), n)


def _local_maxima(v: np.ndarray, n_best: int) -> list[int]:
    idx = [
        i
        for i in range(1, len(v) - 1)
        if np.isfinite(v[i]) and v[i] >= v[i - 1] and v[i] >= v[i + 1]
    ]
    idx.sort(key=lambda i: -v[i])
    return idx[:n_best]


def robstab(
    sys,
    omega=None,
    *,
    complexify: float = 0.01,
    n_directions: int = 256,
    k_max: float = 1e4,
    n_iter: int = 150,
    seed: int = 0,
    lower_curve: bool = True,
    polish_iter: int = 0,
    ab13md: bool = False,
) -> RobStabResult:
    """Robust stability margin of an uncertain closed loop (bounds, critical frequency, values).

    Parameters
    ----------
    sys : USS
        The uncertain CLOSED loop (e.g. ``plant.feedback(K)``), real parameters only.
    omega : array_like, optional  # [n_ω] rad/s, positive
        Frequency grid for the μ upper bound; ω = 0 and ω = ∞ are always added. Default: 96
        log-spaced points spanning the nominal closed-loop poles (×0.01 … ×100).
    complexify : float
        ε of the complexification of the real blocks in the upper bound (0 disables it; then
        narrow real-μ spikes between grid points can be missed).
    n_directions : int
        Box vertices tried by the destabilizing search (all of them when there are at most
        this many, a seeded random subset otherwise).
    k_max : float
        Largest uncertainty scale searched for a destabilizing combination.
    n_iter : int
        Optimizer steps of each D,G upper bound.
    seed : int
    lower_curve : bool
        Also compute the μ lower bound on the grid (for the plot only), complexified like the
        upper bound (:func:`jaxmode.robust._mu._lower_complexified_kernel`).
    polish_iter : int
        D,G steps of a second, longer pass at the grid frequencies where the lower bound is
        below 0.8 μ̄ and at the 8 candidates for the peak (one batched call); off when
        ``≤ n_iter`` (the default). The smaller value is kept: both passes are valid upper
        bounds. The report uses 1000: on the UUV K2 loop it lifts the share of frequencies
        with lower ≥ 0.8 μ̄ from 67 % to 97 % for 4 s more (``python -m benchmarks.mu_lower``).
    ab13md : bool
        Also compute SLICOT's AB13MD mixed-μ upper bound (Fan, Tits & Doyle 1991) at every
        evaluated frequency and keep the smaller of it and the D,G bound (both are upper
        bounds). Needs every real parameter to enter once (1×1 blocks; ``ValueError``
        otherwise). Slow: AB13MD takes seconds per frequency for the UUV's 12 real + 12
        complex blocks, so the report does not use it; on the UUV K2 loop it is up to 1.8×
        tighter than 80 D,G iterations (``python -m benchmarks.mu_lower``).

    Returns
    -------
    RobStabResult
        ``lower ≤ margin ≤ upper``; ``upper = inf`` if nothing destabilizes below ``k_max``.

    Raises
    ------
    TypeError
        If ``sys`` is not an uncertain state-space model.
    ValueError
        For a bad ``omega``, ``complexify``, ``n_directions``, ``k_max``, ``n_iter``, ``seed``
        or ``polish_iter``.

    Examples
    --------
    >>> import jaxmode as jm
    >>> a = jm.ureal("a", -1.0, percent=50)
    >>> cl = jm.uss([[a]], [[1.0]], [[1.0]]).feedback(1.0)  # pole −2 + 0.5·δ: stable to δ = 4
    >>> r = jm.robstab(cl)
    >>> round(r.lower, 2), round(r.upper, 2)  # the exact margin 4 lies between
    (3.96, 4.0)
    """
    from ._uncertain import USS

    if not isinstance(sys, USS):
        raise TypeError(f"sys must be an uncertain state-space model (USS), got {type(sys)}")
    if not (isinstance(complexify, int | float) and 0.0 <= complexify < 1.0):
        raise ValueError(f"complexify must be in [0, 1), got {complexify!r}")
    if not isinstance(n_directions, int) or n_directions < 1:
        raise ValueError(f"n_directions must be a positive int, got {n_directions!r}")
    if not (np.isfinite(k_max) and k_max > 1e-3):
        raise ValueError(f"k_max must be a finite number > 1e-3, got {k_max!r}")
    # checked here, not by optax's schedule or numpy's SeedSequence deep below
    for name, v, low in (("n_iter", n_iter, 1), ("seed", seed, 0), ("polish_iter", polish_iter, 0)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < low:
            kind = "a positive int" if low else "a non-negative int"
            raise ValueError(f"{name} must be {kind}, got {v!r}")

    A0, Bw, Cz, Dzw, blocks, params = sys.stability_lft()
    names = [n for n, _ in blocks]
    reps = [r for _, r in blocks]
    rep_index = np.repeat(np.arange(len(names)), reps)
    L = tuple(jnp.asarray(x) for x in (A0, Bw, Cz, Dzw))
    if omega is None:
        grid = _default_grid(A0)
    else:
        grid = np.asarray(omega, dtype=float).ravel()
        if grid.size < 3 or not np.all(np.isfinite(grid)) or np.any(grid <= 0):
            raise ValueError("omega must hold at least 3 finite positive frequencies")
        grid = np.sort(grid)

    nom_stable = bool(np.all(np.linalg.eigvals(A0).real < 0)) if A0.size else True
    if not nom_stable or not names:
        k = 0.0 if not nom_stable else np.inf
        text = (
            "Uncertain system is not nominally stable: robust stability margin 0."
            if not nom_stable
            else "The closed loop does not depend on any uncertain parameter."
        )
        return RobStabResult(
            k,
            k,
            np.nan,
            np.nan,
            {},
            {},
            grid,
            np.zeros_like(grid),
            np.zeros_like(grid),
            nom_stable,
            complexify,
            text,
        )

    # --- upper bound on the margin: destabilizing search in parameter space -----------------
    K = len(names)
    rng = np.random.default_rng(seed)
    batch = 64
    if 2**K <= n_directions:
        V = np.array(np.meshgrid(*[[-1.0, 1.0]] * K, indexing="ij")).reshape(K, -1).T
    else:
        V = rng.choice([-1.0, 1.0], size=(n_directions, K))

    def crossing(Vp: np.ndarray):
        out_k, out_l = [], []
        for s in range(0, len(Vp), batch):
            chunk = Vp[s : s + batch]
            pad = np.concatenate([chunk, np.repeat(chunk[:1], batch - len(chunk), 0)])
            k, lam = _crossings(L, jnp.asarray(pad[:, rep_index]), float(k_max))
            out_k.append(np.asarray(k)[: len(chunk)])
            out_l.append(np.asarray(lam)[: len(chunk)])
        return np.concatenate(out_k), np.concatenate(out_l)

    ks, lams = crossing(V)
    best = int(np.argmin(ks))
    v_best, k_best, lam_best = V[best], ks[best], lams[best]
    # coordinate search over the faces: the worst case of a non-vertex (ω > 0) crossing may
    # lie inside a face; try new values of one coordinate at a time, halving the step
    h = 1.0
    for _ in range(8):
        cands = []
        for i in range(K):
            for t in (-h, -h / 2, h / 2, h):
                v = v_best.copy()
                v[i] = np.clip(v[i] + t, -1.0, 1.0)
                if np.max(np.abs(v)) > 0:
                    cands.append(v / np.max(np.abs(v)))
        C = np.array(cands)
        kc, lc = crossing(C)
        j = int(np.argmin(kc))
        if kc[j] < k_best * (1 - 1e-12):
            v_best, k_best, lam_best = C[j], kc[j], lc[j]
        else:
            h /= 2
    w_crit = float(abs(lam_best.imag)) if np.isfinite(k_best) else np.nan

    # --- lower bound on the margin: sup over ω of the (complexified) μ upper bound ----------
    if complexify > 0:
        st = _Struct(tuple([_REAL] * K + [_CREP] * K), tuple(reps) * 2, tuple(reps) * 2)
    else:
        st = _Struct(tuple([_REAL] * K), tuple(reps), tuple(reps))
    eps = float(complexify)
    if ab13md and ab13md_structure(st) is None:
        raise ValueError("ab13md=True needs every real parameter to enter once (1x1 blocks)")
    ub_fn = _polished_upper(L, st, eps, n_iter, ab13md)
    extra = np.array([0.0, np.inf] + ([w_crit] if np.isfinite(w_crit) else []))
    mu_grid = _chunked(ub_fn, grid)
    st_real = _Struct(st.kinds[:K], st.rows[:K], st.cols[:K])
    # the lower curve is the costliest kernel (restarts and Adam steps at every frequency)
    # and runs on the grid only: chunks of the grid's own size (a multiple of 8, at most
    # _CHUNK) instead of _CHUNK padded, e.g. 32 frequencies evaluated for a grid of 32, not 48
    n_low = -(-len(grid) // _CHUNK)
    low_size = 8 * -(-len(grid) // (8 * n_low))
    mu_low = (
        _chunked(lambda w: _mu_lower_chunk(L, w, st_real, eps), grid, low_size)
        if lower_curve
        else np.zeros_like(grid)
    )
    mu_extra = _chunked(ub_fn, extra)
    cand_mu, cand_w = list(mu_grid) + list(mu_extra), list(grid) + list(extra)
    peaks = _local_maxima(mu_grid, 3)
    if peaks:
        zv, zw = _zoom(ub_fn, grid, mu_grid, peaks)
        cand_mu += zv
        cand_w += zw
    cand_mu, cand_w = np.asarray(cand_mu, float), np.asarray(cand_w, float)
    if polish_iter > n_iter:
        # the D,G iteration converges slowly on badly scaled matrices (UUV: 80 steps up to 4×
        # above AB13MD): ONE longer pass at the 8 candidates for the peak (a tighter k_lower)
        # and at the grid points where the certified lower bound is below 0.8 μ̄; the smaller
        # value is kept (every iterate is a valid upper bound)
        ok = np.isfinite(cand_w) & np.isfinite(cand_mu)
        top = [i for i in np.argsort(-cand_mu) if ok[i]][:8]
        loose = (
            [i for i in range(len(grid)) if ok[i] and mu_low[i] < 0.8 * cand_mu[i]]
            if lower_curve
            else []
        )
        idx = np.array(sorted(set(top) | set(loose)), dtype=int)
        if idx.size:
            fine = _chunked(lambda w: _mu_upper_chunk(L, w, st, eps, polish_iter), cand_w[idx])
            cand_mu[idx] = np.minimum(cand_mu[idx], fine)
        mu_grid = cand_mu[: len(grid)].copy()
    j = int(np.argmax(cand_mu))
    mu_peak, w_peak = float(cand_mu[j]), float(cand_w[j])
    k_lower = 1.0 / mu_peak if mu_peak > 0 else np.inf
    k_lower = min(k_lower, float(k_best))  # rounding only: μ̄(ω_crit) ≥ 1/k_best

    dn = {n: float(k_best * v) for n, v in zip(names, v_best, strict=True)}
    dp = {n: float(params[n].value(dn[n])) for n in names} if np.isfinite(k_best) else {}
    report = _report(k_lower, float(k_best), w_crit)
    return RobStabResult(
        float(k_lower),
        float(k_best),
        w_crit,
        w_peak,
        dp,
        dn if dp else {},
        grid,
        mu_grid,
        mu_low,
        True,
        float(complexify),
        report,
    )


def _report(lo: float, hi: float, w: float) -> str:
    if lo > 1:
        head = "Uncertain system is robustly stable to modeled uncertainty."
    elif hi < 1:
        head = "Uncertain system is NOT robustly stable to modeled uncertainty."
    else:
        head = "Robust stability to the modeled uncertainty is not decided (bounds straddle 1)."
    lines = [head, f"-- It can tolerate up to {100 * lo:.5g}% of the modeled uncertainty."]
    if np.isfinite(hi):
        lines.append(
            f"-- A destabilizing combination of {100 * hi:.5g}% of the modeled uncertainty "
            f"exists, causing an instability at {w:.3g} rad/s."
        )
    else:
        lines.append("-- No destabilizing combination was found within the searched range.")
    return "\n".join(lines)


def plot_mu(result: RobStabResult, ax=None, title: str | None = None):
    """μ-versus-frequency figure of a :func:`robstab` result (paper Figure 10 style).

    Draws the μ upper bound, the lower bound where one was certified, the level 1/upper
    reached by the destabilizing combination at the critical frequency, and returns the
    matplotlib ``Figure``. Save it with ``fig.savefig(path)``.

    Examples
    --------
    >>> fig = plot_mu(result)  # doctest: +SKIP
    >>> fig.savefig("mu.png", dpi=150)  # doctest: +SKIP
    """
    import matplotlib

    if ax is None:
        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6.4, 4.0))
    else:
        fig = ax.figure
    w = result.omega
    ax.semilogx(
        w,
        result.mu_upper,
        label="μ upper bound"
        + (f" (real blocks complexified, ε = {result.complexify:g})" if result.complexify else ""),
    )
    ml = np.where(result.mu_lower > 0, result.mu_lower, np.nan)
    ax.semilogx(w, ml, ".", ms=3, label="μ lower bound (power iteration)")
    if np.isfinite(result.upper) and result.upper > 0:
        wc = result.critical_frequency
        if wc > w[0]:
            ax.semilogx(
                [wc],
                [1.0 / result.upper],
                "rv",
                label=f"destabilizing combination, ω = {wc:.3g} rad/s",
            )
        else:
            # ω = 0 (or below the grid) has no place on a log axis: a marker pointing left at
            # the axis's end, and a label that says so, not one read as ω = w[0]
            ax.semilogx(
                [w[0]],
                [1.0 / result.upper],
                "r<",
                label=(
                    f"destabilizing combination, ω = {wc:.3g} rad/s "
                    f"(left of the axis; drawn at {w[0]:.3g})"
                ),
            )
    ax.set_xlabel("frequency ω [rad/s]")
    ax.set_ylabel("μ")
    ax.set_title(title or f"robust stability: margin in [{result.lower:.4g}, {result.upper:.4g}]")
    ax.grid(True, which="both", alpha=0.3)
    # below the axes: inside, matplotlib's "best" place covered the μ peak of the UUV's loop
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.18), frameon=False)
    fig.tight_layout()
    return fig
