"""The zoomed ν-gap (jaxmode/robust/_nugapzoom.py) against the dense kernel on the same grid.

The reference is :func:`shaped_nugap_max_planar` evaluated at every point of the zoom's fine
grid, itself tested against the exact :func:`jaxmode.nugap` in test_nugap.py. The zoom
evaluates the same pointwise arithmetic at a subset of those points, so where it finds the
same peaks and resolves the same phase steps its value is the dense one to rounding.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmode.pipeline._config import default_config
from jaxmode.pipeline._problem import Problem, nugap_stage
from jaxmode.plants import uuv
from jaxmode.robust._nugap import PoleCounts, planar, shaped_nugap_max_planar
from jaxmode.robust._nugapzoom import (
    ZOOM_OMEGA,
    ZoomGrid,
    input_columns,
    kept_columns,
    shaped_nugap_max_zoom,
    zoom_stride,
)
from jaxmode.robust._weights import LeadLagWeights

# UUV candidates of a 2 000-candidate study (2026-12-20) where the coarse grid alone decides
# the winding test wrongly (ν-gap 0.9987 on the dense grid, 1 without the phase windows), and
# where the dense 256-point kernel's parabola overshot to 1.0071
THETA_PHASE = [86.4552324146087, 0.0977108995075874, 0.39211146326059804,
               0.0034701739293393112, 0.29103210548551117, 0.6982516429100157,
               0.03114981497000167, 12.337388820083952, 0.03982118489094872,
               312.24304061115976, 0.022918681764328406, 50.90699976842081]  # fmt: skip
THETA_OVER = [5.9796479709539, 395.4587654898985, 0.5508325154258029, 0.17123348278864395,
              174.10634195038637, 0.030342150389205156, 13.12298610694296, 0.9309986568315415,
              0.0071719378477212775, 0.2118383372439975, 0.011038125282145952,
              0.007500162236144923]  # fmt: skip

# UUV candidates where refining each plant around its coarse maximum only, on coarse steps of
# 64 fine points, missed the maximum (2026-12-22): the true peak 0.1807 at 5.9 rad/s where
# that plant's coarse maximum, 0.1765, sat at its other peak at 107 rad/s (3.5e-3 off), and
# the maximizing plant 13th by its coarse samples (7.4e-4 off)
THETA_TWO_PEAKS = [435.9637494300413, 388.0974212405438, 7.3650478386209635, 253.84350842066073,
                   31.20142720293523, 279.8782102012829, 292.7634022350968, 183.74128193662216,
                   59.718972270269845, 41.25252127832319, 150.01256398116047,
                   461.4167089037715]  # fmt: skip
# UUV candidate (2026-12-24, `benchmarks/nugap_zoom.py --seed 1`, row 1550) where the 3 × 3
# determinant det(I + Ps_i* Ps) of the full shaped plants, which have rank 2, lost its digits
# to cancellation below 0.05 rad/s (1.64e13 against the exact 5.26e12 at 1e-3 rad/s, 50-digit
# mpmath): the phase walk failed the winding test (ν-gap 1). On the two kept columns the
# determinant is exact to 1e-14 and the value 0.849360274, inside the grid-free bracket.
THETA_RANK2 = [0.5197211100870941, 48.05989824752169, 0.04698974488355057, 14.769056468149506,
               177.81938849118472, 0.003147315331067481, 34.58911298070917, 31.843189724118503,
               0.32158404206755636, 205.38296113604068, 29.292700541872723,
               0.05509439695516198]  # fmt: skip
THETA_RANK13 = [334.0013715758982, 242.83112329783918, 26.4817159833417, 271.8223288819313,
                495.21992697555186, 64.42860630806251, 254.77250524188304, 316.334687124246,
                84.23330461479011, 10.06581302043108, 115.42348988272083,
                164.23923588299255]  # fmt: skip


@functools.cache
def _uuv():
    return Problem.from_config(default_config())  # 64 plants, zoom grid of stride 64


@functools.cache
def _stage():
    prob = _uuv()
    return jax.jit(jax.vmap(lambda t: nugap_stage(t, prob.data, prob.weights)))


def _thetas(rng, n):
    lo, hi = (np.asarray(b, float) for b in uuv.BOUNDS)
    lin = lo + (hi - lo) * rng.random((n // 2, lo.size))
    s = 0.005  # log-uniform half: corner frequencies down to 0.005 rad/s, as the search reaches
    log = np.exp(np.log(lo + s) + np.log((hi + s) / (lo + s)) * rng.random((n - n // 2, lo.size)))
    return np.concatenate(
        [np.asarray(uuv.paper_candidates()), [THETA_PHASE, THETA_TWO_PEAKS, THETA_RANK13], lin,
         log - s]
    )  # fmt: skip


def _dense(grid: ZoomGrid, cn, cp, at):
    """The dense kernel at every fine point (the reference), on the grid's columns: with
    proportional inputs (``grid.T``) the kept ones, shaped as the zoom shapes them."""
    w1, w2 = at(grid.omega_f)
    w1, P_f, Pi_f = kept_columns(w1, w2, grid.T, grid.P_f, grid.Pi_f)
    return shaped_nugap_max_planar(P_f, Pi_f, grid.omega_f, cn, cp, w1, w2)


def _both(grid, cn, cp, weights, thetas, **kw):
    def pair(th):
        at = functools.partial(weights.freqresp_diag, th)
        return shaped_nugap_max_zoom(grid, cn, cp, at, **kw), _dense(grid, cn, cp, at)

    (vz, iz), (vd, idd) = jax.jit(jax.vmap(pair))(jnp.asarray(thetas))
    return np.asarray(vz), np.asarray(iz), np.asarray(vd), np.asarray(idd)


def test_uuv_zoom_equals_dense_fine_grid(rng):
    """64 perturbed UUV plants, 29 candidates (the paper's five, a phase-window case, two
    peak-selection cases, half log-uniform): the value of every one and the maximizing plant
    wherever it matters."""
    prob = _uuv()
    d = prob.data
    assert d.zoom is not None and d.zoom.stride == 64 and d.zoom.omega_f.shape == (4097,)
    th = _thetas(rng, 21)
    # the pipeline's ν-gap stage (this kernel, shaped_nugap_max_zoom) against the dense kernel
    # at every fine point (compiled apart: one zoom program serves this and the next test)
    vz, iz = (np.asarray(a) for a in _stage()(jnp.asarray(th)))

    def dense(t):
        return _dense(
            d.zoom, d.counts_nom, d.counts_pert, functools.partial(prob.weights.freqresp_diag, t)
        )

    vd, idd = (np.asarray(a) for a in jax.jit(jax.vmap(dense))(jnp.asarray(th)))
    assert np.all(np.isfinite(vz)) and np.all((vz >= 0.0) & (vz <= 1.0))
    np.testing.assert_allclose(vz, vd, rtol=0, atol=1e-12)
    below = vd < 1.0  # at 1 (winding failed) any failing plant is a right answer
    np.testing.assert_array_equal(iz[below], idd[below])
    assert vd[5] < 0.999 and 0.0 < vd[5]  # the phase-window case is not 1
    # without the phase windows, the coarse grid decides that case wrongly
    # (the zoom alone: compiling the dense reference a second time costs more than the check)
    at = functools.partial(prob.weights.freqresp_diag, jnp.asarray(th[5]))
    vz0, _ = jax.jit(
        lambda: shaped_nugap_max_zoom(d.zoom, d.counts_nom, d.counts_pert, at, n_phase=0)
    )()
    assert float(vz0) == 1.0


def test_dense_kernel_never_exceeds_one(rng):
    """κ ≤ 1: the dense 256-point kernel's parabola through a peak at ≈ 1 gave 1.0071; the
    pipeline's stage (the zoom) stays in [0, 1] and gives 1, never NaN, for degenerate weights.
    A grid the caller gives also takes the kept columns: THETA_RANK2's winding holds there
    (0.849360 from the grid-free bracket; 1 on all three columns)."""
    dense = Problem.from_config(default_config(), omega=np.logspace(-3.0, 4.0, 256))
    assert dense.data.zoom is None and dense.data.P_pl.shape[:3] == (2, 3, 2)
    v, _ = jax.jit(jax.vmap(lambda t: nugap_stage(t, dense.data, dense.weights)))(
        jnp.asarray([THETA_OVER, THETA_RANK2])
    )
    assert 0.99 < float(v[0]) <= 1.0
    assert abs(float(v[1]) - 0.849360) < 1e-4
    th = _thetas(rng, 21)  # the shape the other test compiled
    th[0], th[1], th[2] = THETA_OVER, 0.0, np.nan  # all-zero weights: 0/0 at s = 0
    v = np.asarray(_stage()(jnp.asarray(th))[0])
    assert np.all(np.isfinite(v)) and np.all((v >= 0.0) & (v <= 1.0))
    assert 0.99 < v[0] and v[1] == 1.0 and v[2] == 1.0


def _resonant_family(zeta: float, n_pert: int, rng):
    """2×2 plant with two resonances of damping ``zeta`` (0.5 and 3 rad/s, coupled), and
    ``n_pert`` plants with the stiffness and damping entries off by up to ±30 %."""
    w1, w2 = 0.5, 3.0
    A = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-(w1**2), -2 * zeta * w1, 0.1, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [0.05, 0.0, -(w2**2), -2 * zeta * w2],
        ]
    )
    B = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0], [0.2, 1.0]])
    C = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    D = np.zeros((2, 2))
    Ai = np.repeat(A[None], n_pert, axis=0)
    rows = [1, 3]
    Ai[:, rows, :] *= rng.uniform(0.7, 1.3, size=(n_pert, 2, 4))
    return A, B, C, D, Ai


@pytest.mark.parametrize(("zeta", "stride"), [(0.05, 16), (0.02, 8)])
def test_lightly_damped_plants(zeta, stride, rng):
    """Resonances of ζ = 0.05 and 0.02: the coarse step comes down to 16 and 8 fine points
    (6 % and 3 %), and the zoom still equals the dense fine grid on 24 random lead-lag weight
    sets (at ζ = 0.02, twice that step was off by up to 0.06 on 600 sets, 2026-12-22)."""
    A, B, C, D, Ai = _resonant_family(zeta, 24, rng)
    assert zoom_stride(A, B, C, D) == stride
    Pi = np.stack([_resp(a, B, C, D, ZOOM_OMEGA) for a in Ai])
    P = planar(_resp(A, B, C, D, ZOOM_OMEGA))
    grid = ZoomGrid.from_fine(ZOOM_OMEGA, P, planar(Pi), stride)
    cn = PoleCounts(jnp.asarray(0), jnp.asarray(0))
    n_rhp = [int(np.sum(np.linalg.eigvals(a).real > 0)) for a in Ai]
    cp = PoleCounts(jnp.asarray(n_rhp), jnp.zeros(len(Ai), int))
    weights = LeadLagWeights(n_inputs=2, n_outputs=2, integrators=(False, True))
    lo = np.array([0.5, 0.01, 0.01, 0.5, 0.01, 0.01, 0.1, 0.1])
    hi = np.array([50.0, 20.0, 20.0, 50.0, 20.0, 20.0, 10.0, 10.0])
    th = np.exp(np.log(lo) + np.log(hi / lo) * rng.random((24, lo.size)))
    vz, iz, vd, idd = _both(grid, cn, cp, weights, th)
    assert np.any(vd < 0.5) and np.any(vd > 0.5)  # both sides of a typical margin
    np.testing.assert_allclose(vz, vd, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(iz[vd < 1], idd[vd < 1])


def _resp(A, B, C, D, w):
    """``G(jω)`` by NumPy (a vmapped LAPACK solve can deadlock XLA's CPU pool)."""
    X = np.linalg.solve(
        1j * w[:, None, None] * np.eye(A.shape[0]) - A, np.broadcast_to(B, (w.size, *B.shape))
    )
    return jnp.asarray(C @ X + D)


def test_stride_rule():
    P = uuv.nominal_plant()
    assert zoom_stride(*(np.asarray(x) for x in (P.A, P.B, P.C, P.D))) == 64  # ζ = 0.161
    real = (np.diag([-1.0, -10.0]), np.ones((2, 1)), np.ones((1, 2)), np.zeros((1, 1)))
    assert zoom_stride(*real) == 64
    # a pole of ζ = 0.05: 32 fine points (ln-step 0.126) are too many for its peak's width
    # 2ζ, 16 (0.063) fit
    osc = (np.array([[0.0, 1.0], [-1.0, -0.1]]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]),
           np.zeros((1, 1)))  # fmt: skip
    assert zoom_stride(*osc) == 16
    osc2 = (osc[0] * np.array([[1.0, 1.0], [1.0, 0.25]]), *osc[1:])  # ζ = 0.0125
    assert zoom_stride(*osc2) == 8


def test_grid_sizes_are_checked():
    def grid(n, stride):
        w = np.logspace(-3, 4, n)
        return ZoomGrid.from_fine(w, np.zeros((2, 1, 1, n)), np.zeros((2, 1, 1, 3, n)), stride)

    assert grid(4097, 64).omega_c.shape == (65,)
    with pytest.raises(ValueError, match="multiple of stride 32 with at least 3 coarse"):
        grid(4096, 32)
    with pytest.raises(ValueError, match="multiple of stride 32 with at least 3 coarse"):
        grid(33, 32)  # two coarse points: no interval on either side of a maximum
    with pytest.raises(ValueError, match="stride 4 must be a multiple of 8 between 8 and 64"):
        grid(13, 4)
    with pytest.raises(ValueError, match="stride 128 must be a multiple of 8 between 8 and 64"):
        grid(4097, 128)


def _siso_grid(plants, stride=32):
    """Zoom grid of SISO transfer functions ``(num, den)``: the first nominal, the rest
    perturbed (responses by NumPy polynomials)."""
    s = 1j * ZOOM_OMEGA
    with np.errstate(divide="ignore", invalid="ignore"):  # a pole on a grid point: inf
        r = [np.polyval(n, s) / np.polyval(d, s) for n, d in plants]
    P, Pi = jnp.asarray(r[0])[:, None, None], jnp.asarray(np.stack(r[1:]))[..., None, None]
    return ZoomGrid.from_fine(ZOOM_OMEGA, planar(P), planar(Pi), stride)


def _flat(theta_unused, om):
    """Unit weights (a lead-lag with k = 1 and its zero on its pole), for hand-made plants."""
    return jnp.ones((om.shape[0], 1), complex), jnp.ones(1)


@pytest.mark.parametrize("where", ["low", "high"])
def test_peak_at_either_end_of_the_grid(where):
    """κ largest at the first coarse point (DC gains apart) or at the last (a feedthrough
    apart): the zoom windows are clipped to the grid and still give the dense value."""
    den = [1.0, 1.0]
    if where == "low":
        plants = [([1.0], den), ([1.3], den), ([0.8], den)]
    else:
        plants = [([0.2, 1.0], den), ([0.3, 1.0], den), ([0.1, 1.0], den)]
    g = _siso_grid(plants)
    c0 = PoleCounts(jnp.asarray(0), jnp.asarray(0))
    cp = PoleCounts(jnp.zeros(2, int), jnp.zeros(2, int))
    vz, iz = shaped_nugap_max_zoom(g, c0, cp, functools.partial(_flat, None))
    w1, w2 = _flat(None, g.omega_f)
    vd, idd = shaped_nugap_max_planar(g.P_f, g.Pi_f, g.omega_f, c0, cp, w1, w2)
    assert 0.05 < float(vd) < 0.5
    assert abs(float(vz) - float(vd)) <= 1e-14 and int(iz) == int(idd)


def test_a_non_finite_fine_sample_fails_the_winding_test():
    """A perturbed plant with an undamped pole exactly on a fine point that the coarse grid
    skips: the dense kernel counts the non-finite sample (ν-gap 1), and so must the phase
    window that resamples that step (with the κ zoom off, so it alone decides)."""
    k = 64 * 32 + 4  # a multiple of the phase windows' step (4), not of the stride (32)
    w0 = ZOOM_OMEGA[k]
    g = _siso_grid(
        [([1.0], [1.0, 0.7, 1.0]), ([1.0], [1.0, 0.6, 1.1]), ([w0**2], [1.0, 0.0, w0**2])]
    )
    assert not np.all(np.isfinite(np.asarray(g.Pi_f)))
    c0 = PoleCounts(jnp.asarray(0), jnp.asarray(0))
    cp = PoleCounts(jnp.zeros(2, int), jnp.zeros(2, int))
    w1, w2 = _flat(None, g.omega_f)
    vd, _ = shaped_nugap_max_planar(g.P_f, g.Pi_f, g.omega_f, c0, cp, w1, w2)
    assert float(vd) == 1.0
    vz, iz = shaped_nugap_max_zoom(g, c0, cp, functools.partial(_flat, None), n_peaks=0)
    assert float(vz) == 1.0 and int(iz) == 1


def test_a_dense_grid_also_gets_the_limits_beyond_its_ends():
    """A grid the caller gives (evaluated at every point) also gets κ at ZOOM_ENDS for every
    plant. Here a slow plant (pole at 0.01 rad/s) on a grid from 0.1 rad/s: the supremum is at
    ω = 0, and without the ends the stage read a tenth of it (0.030 against 0.287), the unsafe
    direction for the robustness constraint. Reference: the grid-free brackets over
    0 ≤ ω ≤ ∞ (robust._nugapproof, Hamiltonian level sets)."""
    from jaxmode import nugap_certify
    from jaxmode.pipeline._report import shaped_plants
    from tests.conftest import SLOW_THETA, slow_plant_problem

    prob = slow_plant_problem()
    assert prob.data.zoom is None and prob.data.omega_e is not None
    th = SLOW_THETA
    stage = jax.jit(jax.vmap(lambda t, d: nugap_stage(t, d, prob.weights), (0, None)))
    v, _ = stage(jnp.asarray(th), prob.data)
    v_grid, _ = stage(jnp.asarray(th), prob.data._replace(omega_e=None))
    for k in range(len(th)):
        cert = nugap_certify(*shaped_plants(prob, th[k]))
        assert cert.proven
        # never below the proven supremum (the grid's parabola may read a little above it)
        assert cert.value - 1e-9 <= float(v[k]) <= cert.bound + 1e-4
    assert float(v_grid[0]) < 0.2 < 0.28 < float(v[0])  # the ends decide the first two rows
    assert float(v_grid[1]) < 0.5 * float(v[1])


def test_input_columns_finds_proportional_inputs():
    """The UUV's thrusters 2 and 3 have identical columns in all 65 plants; a column that is
    −2.5 times another in every plant joins it, a zero column joins none, and a column
    proportional in one plant only does not join."""
    d = _uuv().data
    np.testing.assert_array_equal(np.asarray(d.zoom.T), [[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]])
    assert d.zoom.P_f.shape[:3] == (2, 3, 2) and d.zoom.Pi_f.shape[:4] == (2, 3, 2, 64)
    rng = np.random.default_rng(3)
    b = rng.normal(size=(5, 4, 2))  # 5 plants, 4 states
    Bs = np.stack([b[..., 0], b[..., 1], -2.5 * b[..., 0], 0.0 * b[..., 0]], axis=-1)
    Ds = np.zeros((5, 2, 4))
    np.testing.assert_allclose(
        input_columns(Bs, Ds), [[1.0, 0.0, -2.5, 0.0], [0.0, 1.0, 0.0, 0.0]], rtol=1e-15
    )
    Bs2 = Bs.copy()
    Bs2[3, 0, 2] += 1e-9  # not proportional in plant 3
    np.testing.assert_array_equal(input_columns(Bs2, Ds)[:, 2], [0.0, 0.0, 1.0])
    Ds2 = Ds.copy()
    Ds2[:, 0, 1] = 1.0  # a feedthrough on input 1 only keeps it apart from nothing else
    assert input_columns(Bs[..., :2], Ds2[..., :2]) is None  # distinct columns: no reduction
    # entries compared each to its own size: 1e-9 against 2e-9 beside 1e8 is not proportional
    assert input_columns(np.array([[[1e8, 1e8], [1e-9, 2e-9]]]), np.zeros((1, 1, 2))) is None


def test_proportional_inputs_give_the_full_plants_values(rng):
    """A 3 × 3 plant whose third input is −2.5 times its second in every plant (12 perturbed):
    the zoom on the two kept columns against the dense kernel on all three (the full shaped
    plants, independent arithmetic), on 16 lead-lag weight sets, on a fine grid of 1 025
    points (the reduction is pointwise: the grid's size does not matter to it)."""
    w = np.logspace(-3.0, 4.0, 1025)
    A = np.array([[-0.5, 1.0, 0.0, 0.0], [-1.0, -0.6, 0.3, 0.0], [0.0, 0.0, -2.0, 1.0],
                  [0.2, 0.0, -4.0, -1.5]])  # fmt: skip
    b = np.array([[0.0, 0.0], [1.0, 0.2], [0.0, 0.0], [0.3, 1.0]])
    B = np.concatenate([b, -2.5 * b[:, 1:]], axis=1)
    C = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 1.0]])
    D = np.zeros((3, 3))
    Ai = np.repeat(A[None], 12, axis=0) * rng.uniform(0.7, 1.3, size=(12, 4, 4))
    T = input_columns(np.repeat(B[None], 13, axis=0), np.zeros((13, 3, 3)))
    np.testing.assert_array_equal(T, [[1.0, 0.0, 0.0], [0.0, 1.0, -2.5]])
    Pi = np.stack([_resp(a, B, C, D, w) for a in Ai])
    P = _resp(A, B, C, D, w)
    full = ZoomGrid.from_fine(w, planar(P), planar(Pi), 64)
    kept = ZoomGrid.from_fine(w, planar(P[..., :2]), planar(Pi[..., :2]), 64, None, T)
    # the third column back as −2.5 times the second (the solve gave it to rounding)
    np.testing.assert_allclose(kept.expanded().P_c, full.P_c, rtol=1e-13, atol=1e-15)
    cn = PoleCounts(jnp.asarray(0), jnp.asarray(0))
    n_rhp = [int(np.sum(np.linalg.eigvals(a).real > 0)) for a in Ai]
    cp = PoleCounts(jnp.asarray(n_rhp), jnp.zeros(len(Ai), int))
    weights = LeadLagWeights(n_inputs=3, n_outputs=3, integrators=(False, False, True))
    lo = np.array([0.5, 0.05, 0.05] * 3 + [0.2] * 3)
    hi = np.array([20.0, 10.0, 10.0] * 3 + [5.0] * 3)
    th = np.exp(np.log(lo) + np.log(hi / lo) * rng.random((16, lo.size)))
    # two programs, not four: the zoom on the kept columns, the dense kernel on all three
    vk, ik = jax.jit(
        jax.vmap(
            lambda t: shaped_nugap_max_zoom(
                kept, cn, cp, functools.partial(weights.freqresp_diag, t)
            )
        )
    )(jnp.asarray(th))
    vd, idd = jax.jit(
        jax.vmap(lambda t: _dense(full, cn, cp, functools.partial(weights.freqresp_diag, t)))
    )(jnp.asarray(th))
    vk, ik, vd, idd = (np.asarray(a) for a in (vk, ik, vd, idd))
    assert np.any(vd < 0.5) and np.all(vd < 1.0)
    np.testing.assert_allclose(vk, vd, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(ik, idd)


def test_kept_columns_keep_the_winding_of_a_rank_two_plant(rng):
    """THETA_RANK2: the pipeline's stage (two kept columns) gives the ν-gap inside the
    grid-free bracket (robust._nugapproof); on the full 3 × 3 shaped plants the same zoom
    failed the winding test from a cancelled determinant (ν-gap 1, 2026-12-24)."""
    from jaxmode import nugap_certify
    from jaxmode.pipeline._report import shaped_plants

    prob = _uuv()
    th = _thetas(rng, 21)  # the shape the first test compiled
    th[0] = THETA_RANK2
    v = float(_stage()(jnp.asarray(th))[0][0])
    cert = nugap_certify(*shaped_plants(prob, THETA_RANK2))
    assert cert.proven and bool(cert.winding_ok.all())
    assert cert.value - 1e-8 <= v <= cert.bound  # 0.849360274 in [0.84936028, 0.8493620]


def test_four_inputs_in_two_proportional_pairs_take_the_zoom(rng):
    """A 2 × 4 plant whose inputs 3 and 4 are 2 × input 1 and −1.5 × input 2 in every plant
    (the perturbation groups keep the pairs): two kept columns, so the ν-gap stage runs on
    the fine zoom grid (before 2026-12-24 the gate looked at the 4 inputs and took the
    256-point grid). Reference: the grid-free bracket of nugap_certify on the full 2 × 4
    shaped plants."""
    from jaxmode import nugap_certify
    from jaxmode.pipeline._config import config_from_dict
    from jaxmode.pipeline._report import shaped_plants

    A = [[-0.5, 1.0, 0.0, 0.0], [-1.0, -0.6, 0.3, 0.0], [0.0, 0.0, -2.0, 1.0],
         [0.2, 0.0, -4.0, -1.5]]  # fmt: skip
    b = np.array([[0.0, 0.0], [1.0, 0.2], [0.0, 0.0], [0.3, 1.0]])
    B = np.concatenate([b, 2.0 * b[:, :1], -1.5 * b[:, 1:]], axis=1)
    cfg = config_from_dict(
        {
            "name": "four",
            "plant": {"A": A, "B": B.tolist(), "C": [[1.0, 0, 0, 0], [0, 0, 1.0, 0]]},
            "uncertainty": {"percent": 20.0, "B_column_groups": [[0, 2], [1, 3]], "n_plants": 8},
            "weights": {"integrators": [True, True, False, False]},
            "simulation": {"track": 0},
        }
    )
    prob = Problem.from_config(cfg)
    assert prob.data.zoom is not None
    np.testing.assert_array_equal(prob.data.cols, [[1.0, 0, 2.0, 0], [0, 1.0, 0, -1.5]])
    lo, hi = (np.asarray(x) for x in prob.bounds)
    th = lo + (hi - lo) * rng.random((2, lo.size))
    stage = jax.jit(jax.vmap(lambda t: nugap_stage(t, prob.data, prob.weights)))
    v = np.asarray(stage(jnp.asarray(th))[0])
    for k in range(2):
        cert = nugap_certify(*shaped_plants(prob, th[k]))
        assert cert.proven
        assert cert.value - 1e-8 <= v[k] <= cert.bound
