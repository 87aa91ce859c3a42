"""The optimizer's ν-gap on a fine frequency grid, evaluated where it matters.

:func:`jaxmode.robust._nugap.shaped_nugap_max_planar` evaluates the chordal distance and the
winding determinant at every point of its grid for every perturbed plant. On the default
256-point grid that is 2.2e-4 off the same computation on a 4 096-point grid for the UUV
candidates whose ν-gap is below 0.5 (2 000 candidates, 2026-12-20: half the candidates off by
more than 1e-6; the parabola through the grid maximum does not follow the peaks of the
lightly damped pitch mode). Evaluating the fine grid at every point costs 1 030 ms per 16
candidates on one core, 38 × the 256-point grid's 26.8 ms; this kernel took 17.3 ms with
coarse steps of 32 fine points (2026-12-20) and a little over half that with steps of 64
(2026-12-22, the pipeline's ν-gap stage for 16 candidates on one core with the elemental
emitters it compiles with: 45.2 → 25.2 ms, same values).

Here the fine grid ``omega_f`` (``n_f = stride·(n_c − 1) + 1`` points) is evaluated on its
every ``stride``-th point (the coarse grid, ``n_c`` points) for all plants, and finely only

* around the peaks of κ: of each plant's two highest coarse local maxima (ranked by the
  parabola through each and its neighbours) the ``n_peaks`` highest, each in two zoom levels
  over the two coarse intervals beside it (every ``stride/8``-th fine point, then every fine
  point around the best of those), and the peak refined by the same parabola in ``log ω`` as
  the dense kernel;
* in the coarse steps where the phase of ``f = det(I + Ps_i* Ps)`` turns fastest: per plant its
  two largest steps (by the cosine of the step), of those the ``n_phase`` largest, each
  resampled at every ``stride/8``-th fine point; the sum of the finer principal steps replaces
  the coarse one in the winding test;
* at :data:`ZOOM_ENDS` for every plant (the limits at ω → 0 and ∞, where the supremum can lie).

No bound inside the kernel proves that a skipped point cannot exceed the result (issue 18 asks
for one: the direction-free bounds tried inflate by 5e3–3e6 on the UUV, README "The ν-gap
proved"); :mod:`jaxmode.robust._nugapproof` proves the selected design's value over the whole
axis instead, with no grid. Agreement with the dense grid is measured
(tests/robust/test_nugapzoom.py, ``benchmarks/nugap_zoom.py``: equal to the dense fine grid to
6.4e-15 and 2.0e-11 on two sets of 2 000 UUV candidates (4.4e-16 before the kept input
columns of :func:`input_columns`, whose ends at ω = 1e-9 differ from the dense stage's
full-column ones by that much), and on 600 weight sets of resonant 2 × 2 plants at
each of ζ = 0.1, 0.05, 0.02 with the step of :func:`zoom_stride`; twice that step still agreed
at ζ = 0.1 and 0.05 and did not at 0.02).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..lti import _pairs
from ..lti._carry import batched_like
from ._nugap import PoleCounts, _parabolic_peak, _shape_planar, _winding_ok_from_phase

Array = jax.Array

#: The default fine grid: 4 097 points over 1e-3 … 1e4 rad/s (steps of 0.39 %).
ZOOM_OMEGA = np.logspace(-3.0, 4.0, 4097)
#: Largest fine-points-per-coarse-step of the default grid (coarse steps of 29 %: 65 points).
ZOOM_STRIDE = 64
#: Sub-steps of a zoom level (level 1 samples every ``stride / ZOOM_SUB``-th fine point).
ZOOM_SUB = 8
#: Frequencies beyond the grid's ends where κ is also evaluated for every plant: its limits at
#: ω → 0 and ω → ∞ to O(ω/ω_slowest) and O(ω_fastest/ω). The supremum of the chordal distance
#: can sit there: at ω = 0 for 2 of 150 UUV candidates, 5.2e-4 above the grid's maximum
#: (the grid-free brackets of ``robust._nugapproof``, ``benchmarks/nugap_zoom.py --proof``,
#: 2026-12-23).
ZOOM_ENDS = np.array([1e-9, 1e12])


class ZoomGrid(NamedTuple):
    """Plant responses on a fine grid and, contiguous, on its every ``stride``-th point.

    The coarse arrays are copies, not strided views: read with a stride of 32 numbers, every
    fused loop of the coarse evaluation loads a new cache line per element (coarse stage for
    16 UUV candidates, one core: 23.9 ms strided, 12.8 ms contiguous, 2026-12-20).

    Attributes
    ----------
    omega_f : Array  # [n_f] fine grid, ``n_f − 1 = stride·(n_c − 1)``
    P_f : Array  # [2, p, m, n_f] nominal response, planar (:func:`jaxmode.robust._nugap.planar`)
    Pi_f : Array  # [2, p, m, n_pert, n_f] perturbed responses, planar
    omega_c, P_c, Pi_c : Array  # the same on every stride-th point (n_c points)
    omega_e, P_e, Pi_e : Array or None  # the same at :data:`ZOOM_ENDS` (beyond the grid)
    T : Array or None  # [r, m]: the responses hold r < m columns, ``P = P_r T`` for every
        # plant (:func:`input_columns`); None: all m columns
    """

    omega_f: Array
    P_f: Array
    Pi_f: Array
    omega_c: Array
    P_c: Array
    Pi_c: Array
    omega_e: Array | None = None
    P_e: Array | None = None
    Pi_e: Array | None = None
    T: Array | None = None

    @property
    def stride(self) -> int:
        return (self.omega_f.shape[0] - 1) // (self.omega_c.shape[0] - 1)

    @staticmethod
    def from_fine(omega_f, P_f, Pi_f, stride: int = ZOOM_STRIDE, ends=None, T=None) -> ZoomGrid:
        """Host: the grid of fine responses (numpy or jax arrays) and their coarse copies;
        ``ends = (omega_e, P_e, Pi_e)``: responses beyond the grid, evaluated for every plant;
        ``T [r, m]`` (:func:`input_columns`): the responses given are the r columns of
        ``P = P_r T`` (all plants), not all m."""
        n_f = np.shape(omega_f)[0]
        if T is not None and np.shape(T)[0] != np.shape(P_f)[2]:
            raise ValueError(
                f"zoom grid: T has {np.shape(T)[0]} rows for responses of {np.shape(P_f)[2]} "
                "columns"
            )
        if stride % ZOOM_SUB or not ZOOM_SUB <= stride <= ZOOM_SUB**2:
            # above ZOOM_SUB², the second zoom level (± ZOOM_SUB fine points) would no longer
            # reach the first level's neighbouring samples
            raise ValueError(
                f"zoom grid: stride {stride} must be a multiple of {ZOOM_SUB} between "
                f"{ZOOM_SUB} and {ZOOM_SUB**2}"
            )
        if (n_f - 1) % stride or (n_f - 1) // stride < 2:
            raise ValueError(
                f"zoom grid: {n_f} points, n_f - 1 must be a multiple of stride {stride} "
                "with at least 3 coarse points"
            )
        om, Pf, Pif = (np.asarray(x, float) for x in (omega_f, P_f, Pi_f))
        c = slice(None, None, stride)
        return ZoomGrid(
            *(jnp.asarray(x) for x in (om, Pf, Pif)),
            *(jnp.asarray(np.ascontiguousarray(x[..., c])) for x in (om, Pf, Pif)),
            *((None,) * 3 if ends is None else (jnp.asarray(np.asarray(x, float)) for x in ends)),
            None if T is None else jnp.asarray(np.asarray(T, float)),
        )

    def expanded(self) -> ZoomGrid:
        """The same grid with all ``m`` input columns (``P = P_r T``; itself when ``T`` is
        None): the dense reference kernels take it."""
        if self.T is None:
            return self

        def full(X):
            return None if X is None else _all_columns(X, self.T)

        return self._replace(
            P_f=full(self.P_f), Pi_f=full(self.Pi_f), P_c=full(self.P_c), Pi_c=full(self.Pi_c),
            P_e=full(self.P_e), Pi_e=full(self.Pi_e), T=None,
        )  # fmt: skip


def input_columns(Bs, Ds, rtol: float = 4 * np.finfo(float).eps) -> np.ndarray | None:
    """Host: ``T [r, m]`` with ``P_k = P_r,k T`` for every plant ``k``, or None (``r = m``).

    Column ``j`` of ``[B_k; D_k]`` that is ``c_j`` times an earlier column ``i`` in every plant
    (each entry to ``rtol`` of itself: a tolerance relative to the column's largest entry
    merged columns whose small entries differ, 1e-9 against 2e-9 beside 1e8) is dropped from
    the responses, and ``T[g(i), j] = c_j``;
    a column that is zero in every plant gets ``T[:, j] = 0``. The UUV's thrusters 2 and 3
    have identical columns in all 65 plants (``uuv.parametric_set``: one factor for both), so
    its responses have 2 columns, not 3.

    Why it is exact: with diagonal weights ``W1 = diag(w1)``, ``R = T W1`` has rows of
    disjoint supports, hence orthogonal, ``R = L U`` with ``L = diag(‖R_g‖)`` real and
    ``U U* = I``; for ``G_k = W2 P_r,k L U`` the chordal distance is that of
    ``H_k = W2 P_r,k L`` (``(I + U*MU)^(-1/2)`` acts as ``(I + M)^(-1/2)`` on ``U``'s row space
    and as I beside it, and σ̄ ignores the orthonormal rows of U), and
    ``det(I + G_2* G_1) = det(I + H_2* H_1)`` (Sylvester), so every κ and winding number is
    that of the smaller plants. :func:`shaped_nugap_max_zoom` shapes the ``r`` columns with
    ``‖R_g‖``; full weight matrices get the columns back (:meth:`ZoomGrid.expanded`).

    Examples
    --------
    >>> import numpy as np
    >>> B = np.array([[1.0, 2.0, 2.0], [0.0, 1.0, 1.0]])
    >>> input_columns(B[None], np.zeros((1, 1, 3)))
    array([[1., 0., 0.],
           [0., 1., 1.]])
    """
    M = np.concatenate([np.asarray(Bs, float), np.asarray(Ds, float)], axis=1)  # [k, n+p, m]
    m = M.shape[2]
    if not np.all(np.isfinite(M)):
        return None
    reps: list[int] = []
    T = np.zeros((m, m))
    for j in range(m):
        col = M[:, :, j]
        if not np.any(col):
            continue  # an input that reaches nothing in any plant: T[:, j] = 0
        for g, i in enumerate(reps):
            ref = M[:, :, i]
            at = np.unravel_index(np.argmax(np.abs(ref)), ref.shape)
            c = col[at] / ref[at]
            if np.all(np.abs(col - c * ref) <= rtol * np.maximum(np.abs(col), np.abs(c * ref))):
                T[g, j] = c
                break
        else:
            T[len(reps), j] = 1.0
            reps.append(j)
    if len(reps) in (0, m):
        return None
    return T[: len(reps)]


def zoom_stride(A, B, C, D, omega_f=ZOOM_OMEGA, max_stride: int = ZOOM_STRIDE) -> int:
    """Host: the coarse step of the zoom grid for a nominal plant, from its damping.

    The coarse grid must sample every resonance of the nominal plant at least once per
    width of its κ peak (a mode's κ peak between two plants is ``≈ 2ζ`` wide in ``ln ω``), so
    that a coarse local maximum sits beside each peak for :func:`_peak_candidates` to refine:
    the largest power of two ``s ≤ max_stride``, at least :data:`ZOOM_SUB`, with
    ``s · Δln ω_f ≤ 2 ζ_min``, ``ζ_min`` the smallest damping ratio ``|Re λ| / |λ|`` of the
    plant's complex poles and transmission zeros inside the grid. The UUV's pitch mode
    (ζ = 0.161) gives 64. Below ζ ≈ 0.016 the rule cannot hold: the step stays at
    :data:`ZOOM_SUB` (3.2 % in ω), so a resonance narrower than that may fall between coarse
    points (tested down to ζ = 0.02, where twice the rule's step was off by up to 0.06; pass
    a dense grid, ``Problem.from_config(cfg, omega=…)``, for lighter modes). Until 2026-12-22
    the rule was ``s · Δln ω_f ≤ ζ_min`` (stride 32 for the UUV), with each plant refined
    around its coarse maximum only.

    Perturbed plants are not taken into account: sampled within ±30 %, some of the UUV's
    cross the imaginary axis (ζ down to 0.002), and their narrow κ spikes are not the
    maximum of any of 4 000 tested candidates (``benchmarks/nugap_zoom.py``).
    """
    import control  # host-only dependency of this rule

    A, B, C, D = (np.atleast_2d(np.asarray(x, float)) for x in (A, B, C, D))
    lam = np.linalg.eigvals(A) if A.size else np.zeros(0, complex)
    try:
        zer = np.asarray(control.ss(A, B, C, D).zeros(), complex)
    except Exception:  # noqa: BLE001 - zeros are advisory here; poles alone still bound ζ
        zer = np.zeros(0, complex)
    r = np.concatenate([lam, zer])
    r = r[np.isfinite(r) & (np.abs(r.imag) > 0)]
    r = r[(np.abs(r) >= omega_f[0]) & (np.abs(r) <= omega_f[-1])]
    zeta = float(np.min(np.abs(r.real) / np.abs(r))) if r.size else 1.0
    dln = float(np.log(omega_f[1] / omega_f[0]))
    s = max_stride
    while s > ZOOM_SUB and s * dln > 2.0 * zeta:
        s //= 2
    return s


def _all_columns(X: Array, T: Array) -> Array:
    """``[2, p, r, ...]`` responses of ``P_r`` → ``[2, p, m, ...]`` of ``P = P_r T``; each
    column of ``T`` has at most one non-zero entry (:func:`input_columns`), so a column is a
    copy times ``c_j`` (exact for ``c_j = 1``) and a zero column stays 0 beside a non-finite
    response."""
    g = jnp.argmax(jnp.abs(T), axis=0)
    c = T[g, jnp.arange(T.shape[1])]
    Y = jnp.moveaxis(jnp.take(X, g, axis=2), 2, -1)
    return jnp.moveaxis(jnp.where(c == 0.0, 0.0, Y * c), -1, 2)


def column_weights(w1: Array, T: Array) -> Array:
    """``‖R_g‖`` for ``R = T diag(w1)`` (:func:`input_columns`): ``w1 [k, m]`` complex →
    ``[k, r]`` real, the weights of the ``r`` kept columns (scaled: no overflow of ``|w1|²``).

    Shaping the kept columns by these, ``(P_r ∘ l) ∘ w2``, is what the zoom kernel does, so
    the dense kernel given ``(P_r, l)`` is its reference point by point.
    """
    a = jnp.abs(T)[None, :, :] * jnp.abs(w1)[:, None, :]  # [k, r, m]: |T_gj w1_j|
    top = jnp.max(a, axis=-1)
    return top * jnp.sqrt(jnp.sum((a / jnp.where(top > 0, top, 1.0)[..., None]) ** 2, axis=-1))


def kept_columns(W1_jw: Array, W2_jw: Array, T: Array | None, *X: Array) -> tuple[Array, ...]:
    """``(W1', *X')`` for :func:`jaxmode.robust._nugap._shape_planar` of responses ``X`` that
    hold the kept columns of ``P = P_r T`` (:func:`input_columns`). Diagonal weights: the
    real :func:`column_weights` ``[k, r]`` of ``W1_jw [k, m]``, which give every κ and winding
    number of the full shaped plant (the proof is in :func:`input_columns`); full weight
    matrices: all ``m`` columns back. ``T`` None: unchanged."""
    if T is None:
        return (W1_jw, *X)
    if W1_jw.ndim == 2 and W2_jw.ndim <= 2:
        return (column_weights(W1_jw, T), *X)
    return (W1_jw, *(_all_columns(x, T) for x in X))


def _shape_columns(w1: Array, w2: Array, T: Array | None, *X: Array) -> list[_pairs.CxMat]:
    """:func:`jaxmode.robust._nugap._shape_planar` of each of a grid's responses ``X``
    (:func:`kept_columns`; the column weights computed once for all of them)."""
    w, *Y = kept_columns(w1, w2, T, *X)
    return [_shape_planar(y, w, w2) for y in Y]


def _kappa(E1: _pairs.CxMat, E2: _pairs.CxMat, L1=None) -> Array:
    k = jnp.sqrt(jnp.clip(_pairs.chordal_sq(E1, E2, L1), 0.0, 1.0))
    return jnp.where(jnp.isfinite(k), k, 1.0)


def _det_f(E1: _pairs.CxMat, E2: _pairs.CxMat) -> _pairs.Cx:
    m, p = len(E1[0]), len(E1)
    return _pairs.det(_pairs.eye_plus_ah_b(E2, E1) if m <= p else _pairs.eye_plus_a_bh(E1, E2))


def _first_max(x: Array, xmax: Array) -> Array:
    """``argmax(x, axis=-1)`` given ``xmax = max(x, axis=-1)``.

    ``jnp.argmax`` of an array that a long element-wise chain produces is a variadic
    (value, index) reduction into which XLA's CPU compiler fuses the whole chain, as scalar
    code: κ's argmax over the coarse grid took 29 ms for 16 UUV candidates where κ alone takes
    8 ms; the max (vectorized) and then the first index of a comparison take 8.4 ms
    (2026-12-20, jaxlib 0.10.2, one core).
    """
    return jnp.argmax(x >= xmax[..., None], axis=-1)


def _peak_candidates(kap: Array, n_peaks: int) -> tuple[Array, Array]:
    """The ``n_peaks`` (plant, coarse index) pairs to refine, from κ ``[n_pert, n_c]``.

    Each plant offers its two coarse local maxima with the largest parabolic estimates (the
    vertex of the parabola through a maximum and its neighbours, in ``log ω``: the coarse
    steps are equal there), and the ``n_peaks`` best of those ``2·n_pert`` are refined. Ranking
    plants by their coarse maximum alone, and refining each around that one point, missed the
    true maximum on 5 of 2 000 UUV candidates with coarse steps of 64 fine points (up to
    3.5e-3 off): a plant ranked 13th by its coarse samples, or a plant whose other peak, a
    decade away and a sample lower, was the higher one (2026-12-22,
    ``benchmarks/nugap_zoom.py``).
    """
    lo = jnp.full((kap.shape[0], 1), -1.0)  # no neighbour beyond the grid's ends
    yl = jnp.concatenate([lo, kap[:, :-1]], axis=1)
    yr = jnp.concatenate([kap[:, 1:], lo], axis=1)
    curv = 2.0 * kap - yl - yr  # ≥ |yr − yl| at a local maximum, so the shift is ≤ curv / 8
    inner = (curv > 0) & (yl >= 0) & (yr >= 0)
    est = kap + jnp.where(inner, (yr - yl) ** 2 / (8.0 * jnp.where(inner, curv, 1.0)), 0.0)
    return _two_best(jnp.where((kap >= yl) & (kap >= yr), est, -1.0), n_peaks)


def _two_best(score: Array, n: int) -> tuple[Array, Array]:
    """``(row, column)`` of the ``n`` highest among each row's two highest entries of
    ``score [rows, cols ≥ 2]`` (finite; ties to the first column, then the first row)."""
    rows = jnp.arange(score.shape[0])
    s1 = jnp.max(score, axis=1)
    k1 = _first_max(score, s1)
    score2 = jnp.where(jnp.arange(score.shape[1])[None, :] == k1[:, None], -jnp.inf, score)
    s2 = jnp.max(score2, axis=1)
    k2 = _first_max(score2, s2)
    _, sel = jax.lax.top_k(jnp.concatenate([s1, s2]), min(n, 2 * score.shape[0]))  # small
    return jnp.concatenate([rows, rows])[sel], jnp.concatenate([k1, k2])[sel]


def _steps(re: Array, im: Array) -> tuple[Array, Array]:
    """``(Re, Im)`` of ``f[k+1] conj f[k]`` along the last axis (its angle is the step)."""
    dot = re[..., :-1] * re[..., 1:] + im[..., :-1] * im[..., 1:]
    crs = re[..., :-1] * im[..., 1:] - im[..., :-1] * re[..., 1:]
    return dot, crs


def _window(X: Array, plant, start, length: int, step: int) -> Array:
    """``X[..., plant, start:start+length:step]`` of a ``[2, p, m, n_pert, n_f]`` array (or
    ``X[..., start:...]`` of ``[2, p, m, n_f]`` when ``plant`` is None)."""
    i32 = jnp.int32
    if plant is None:
        idx = (i32(0),) * (X.ndim - 1) + (start.astype(i32),)
        W = jax.lax.dynamic_slice(X, idx, (*X.shape[:-1], length))
    else:
        idx = (i32(0),) * (X.ndim - 2) + (plant.astype(i32), start.astype(i32))
        W = jax.lax.dynamic_slice(X, idx, (*X.shape[:-2], 1, length))[..., 0, :]
    return W[..., ::step]


def shaped_nugap_max_zoom(
    grid: ZoomGrid,
    counts_nom: PoleCounts,
    counts_pert: PoleCounts,
    weights_at: Callable[[Array], tuple[Array, Array]],
    n_peaks: int = 16,
    n_phase: int = 32,
) -> tuple[Array, Array]:
    """``max_i δν(W2 P W1, W2 P_i W1)`` for ONE weight candidate on the fine grid ``omega_f``,
    evaluated on its coarse subgrid and refined in windows (module notes; jittable).

    Parameters
    ----------
    grid : ZoomGrid
        The plants' responses (:meth:`ZoomGrid.from_fine`).
    counts_nom, counts_pert : PoleCounts  # scalars / [n_pert]
    weights_at : callable
        ``ω [k] → (w1 [k, m] complex, w2 [p] real or [k, p] complex)``: the candidate's diagonal
        weights (``LeadLagWeights.freqresp_diag`` with θ bound).
    n_peaks, n_phase : int
        κ peaks refined (:func:`_peak_candidates`); coarse steps resampled for the winding
        test.

    Returns
    -------
    (value, index) : (Array, Array)
        The largest ν-gap (1 where a winding test fails or κ reaches 1) and the plant.

    Examples
    --------
    >>> import numpy as np, jax.numpy as jnp
    >>> from jaxmode import PaperWeights, freqresp, as_ss, uuv
    >>> from jaxmode.robust._nugap import planar, pole_counts, PoleCounts
    >>> w = jnp.logspace(-3, 4, 4097)
    >>> P = as_ss(uuv.nominal_plant())
    >>> Pi = jnp.stack([freqresp(P._replace(A=P.A * s), w) for s in (0.9, 1.1)])
    >>> th = uuv.paper_candidates()[1]
    >>> grid = ZoomGrid.from_fine(w, planar(freqresp(P, w)), planar(Pi))
    >>> value, index = shaped_nugap_max_zoom(
    ...     grid, pole_counts(P),
    ...     PoleCounts(jnp.zeros(2, int), jnp.zeros(2, int)),
    ...     lambda om: PaperWeights().freqresp_diag(th, om), n_peaks=2, n_phase=4)
    """
    omega_f, P_f, Pi_f = grid.omega_f, grid.P_f, grid.Pi_f
    S = grid.stride
    sub = S // ZOOM_SUB
    n_f, n_pert = omega_f.shape[0], Pi_f.shape[3]  # _two_best caps n_peaks, n_phase at 2·n_pert

    # --- coarse grid: every plant, every S-th point ---------------------------------------------
    w1, w2 = weights_at(grid.omega_c)
    T = grid.T
    E1, E2 = _shape_columns(w1, w2, T, grid.P_c, grid.Pi_c)
    kap = _kappa(E1, E2, _pairs.graph_factor(E1))  # [n_pert, n_c]
    f = _det_f(E1, E2)
    dot, crs = _steps(f.re, f.im)  # [n_pert, n_c − 1]

    # --- winding: resample the steps that turn fastest ------------------------------------------
    # −cos(step); a non-finite step first (its plant fails the test anyway)
    big = jnp.maximum(jnp.abs(dot), jnp.abs(crs))  # scaled: |f|² may overflow or underflow
    dn, cn = dot / big, crs / big
    score = -dn * jax.lax.rsqrt(dn * dn + cn * cn)
    wp, wk = _two_best(jnp.where(jnp.isfinite(score), score, 2.0), n_phase)

    def phase_fix(i, k):
        st = k * S
        om = _window(omega_f, None, st, S + 1, sub)
        a, b = weights_at(om)
        g = _det_f(
            *_shape_columns(
                a, b, T, _window(P_f, None, st, S + 1, sub), _window(Pi_f, i, st, S + 1, sub)
            )
        )
        d, c = _steps(g.re, g.im)
        fix = jnp.sum(jnp.arctan2(c, d)) - jnp.arctan2(crs[i, k], dot[i, k])
        # a non-finite or zero determinant at a finer point fails the plant's test, as the
        # dense kernel's would (κ = 1 there)
        bad = ~jnp.all(jnp.isfinite(g.re) & jnp.isfinite(g.im) & ((g.re != 0) | (g.im != 0)))
        return jnp.where(jnp.isfinite(fix), fix, 0.0), bad

    fixes, bad = jax.vmap(phase_fix)(wp, wk)
    extra = jnp.zeros(n_pert).at[wp].add(fixes)
    failed = jnp.zeros(n_pert, bool).at[wp].max(bad)
    ok = (
        jax.vmap(
            lambda re, im, c2, e: _winding_ok_from_phase(_pairs.Cx(re, im), counts_nom, c2, e)
        )(f.re, f.im, counts_pert, extra)
        & ~failed
    )

    # --- κ: two zoom levels around the highest coarse peaks ------------------------------------
    kmax = jnp.max(kap, axis=1)
    top, k_top = _peak_candidates(kap, n_peaks)

    n_lv = 2 * ZOOM_SUB + 1  # points of a zoom level
    lanes = jnp.arange(n_lv)

    def level(i, carry):
        """κ of plant ``i`` at ``n_lv`` fine points from ``start`` by ``step``, and where the
        next level starts (every fine point around the best)."""
        start, step, _, _ = carry
        start = jnp.clip(start, 0, n_f - 1 - step * (n_lv - 1))
        idx = start + step * lanes
        om = omega_f[idx]
        a, b = weights_at(om)
        k = _kappa(*_shape_columns(a, b, T, P_f[..., idx], Pi_f[:, :, :, i, idx]))
        best = idx[_first_max(k, jnp.max(k))]
        return best - ZOOM_SUB, jnp.ones_like(step), idx, k

    def peak(i, kc):
        # level 1: every sub-th point over the two coarse steps beside the coarse peak kc;
        # level 2: every fine point within ±ZOOM_SUB of level 1's best. One loop body: the
        # κ arithmetic is compiled once for both levels (a second copy cost 3 s of compile).
        # the window's carries batched from the start like the peak (_carry): traced once
        init = (
            (kc - 1) * S,
            jnp.asarray(sub),
            batched_like(lanes, i, kc),
            batched_like(jnp.zeros(n_lv), i, kc),
        )
        _, _, idx, k = jax.lax.fori_loop(0, 2, lambda _, c: level(i, c), init)
        v, _ = _parabolic_peak(jnp.log(omega_f[idx]), k)
        return v

    refined = jax.vmap(peak)(top, k_top)
    per = kmax.at[top].max(refined)  # each plant's best estimate of its own peak
    if grid.omega_e is not None:  # the limits beyond the grid's ends (ZOOM_ENDS)
        a, b = weights_at(grid.omega_e)
        E1e, E2e = _shape_columns(a, b, T, grid.P_e, grid.Pi_e)
        per = jnp.maximum(per, jnp.max(_kappa(E1e, E2e, _pairs.graph_factor(E1e)), 1))
    per = jnp.where(ok, jnp.minimum(per, 1.0), 1.0)
    idx = jnp.argmax(per)
    return per[idx], idx
