"""Closed-loop time simulation of a plant under a two-degree-of-freedom controller.

The loop (paper Figure 3 / Figure 5) is formed here from its two parts::

    plant   dx  = A x + B u + Bd d,        y = C x + D u + Dd d
    K2dof   dxk = Ak xk + Bk [y; r],       u = Ck xk + Dk [y; r]

``K2dof`` holds every sign and the feedforward (the synthesis returns it ready to use), so the
plant input is exactly ``u = K2dof [y; r]``. The closed loop has states ``z = [x; xk]`` and
inputs ``w = [r; d]``. An algebraic loop through ``Dk_y D`` is solved exactly.

The reference and disturbance are held constant over each step (zero-order hold), so the
discretization ``expm([[Acl, Bcl], [0, 0]] h)`` is EXACT for any step ``h``: stiff controller
poles (1e3-1e4 rad/s) cost no accuracy and no stability. The samples are then one linear
recurrence ``z[k+1] = Ad z[k] + Bd w[k]`` run by ``lax.scan`` (``method="associative"`` runs it
as ``lax.associative_scan`` instead; it costs ``n^3`` per step instead of ``n^2`` and is slower
on CPU, see ``benchmarks/simulate.py``).

Stability is decided without an eigenvalue routine (``eigvals`` has no GPU kernel): the
spectral radius of ``Ad`` comes from Gelfand's formula ``rho = lim ||Ad^N||^(1/N)`` evaluated by
repeated normalized squaring (``N = 2^n_squarings``), giving the spectral abscissa
``max Re(poles) = log(rho) / h``. Everything is written for ONE loop; vmap over controllers.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from ..lti import _smallla
from ..lti._ss import SS, c2d_zoh

Array = jax.Array

#: Status codes (integers, usable inside jit/vmap).
STATUS_OK = 0
STATUS_UNSTABLE = 1
STATUS_NONFINITE = 2


class ClosedLoop(NamedTuple):
    """The continuous closed loop of a plant and a 2-DOF controller.

    ``z = [x; xk]`` (plant states first), ``w = [r; d]``. Every output map gives a sample from
    ``(z, w)``: ``x = Cx z``, ``y = Cy z + Dy w``, ``u = Cu z + Du w``.
    """

    sys: SS  # A [nz, nz], B [nz, n_r + n_d]; C, D map to [x; y; u]
    n_x: int  # plant states (static)
    n_y: int  # plant outputs (static)
    n_u: int  # plant inputs (static)
    n_r: int  # reference channels (static)


class SimResult(NamedTuple):
    """Sampled closed-loop response; sample ``k`` is at ``t[k]``.

    Attributes
    ----------
    t : Array  # [N]
    x : Array  # [N, n_x]  plant states (UUV: u, w, q, θ)
    y : Array  # [N, n_y]  measured outputs (UUV: u, q, θ)
    u : Array  # [N, n_u]  plant inputs = controller outputs (UUV: δT1..δT3)
    xk : Array  # [N, n_k] controller states
    status : Array  # int: STATUS_OK, STATUS_UNSTABLE or STATUS_NONFINITE
    abscissa : Array  # estimated max Re(closed-loop poles) [1/s]

    Non-finite samples (a NaN in the data, an overflow) are replaced by ``+inf`` and flagged
    with ``STATUS_NONFINITE``: no NaN leaves the kernel.
    """

    t: Array
    x: Array
    y: Array
    u: Array
    xk: Array
    status: Array
    abscissa: Array


def closed_loop(
    plant: SS, K2dof: SS, Bd: Array | None = None, Dd: Array | None = None
) -> ClosedLoop:
    """Form the closed loop ``u = K2dof [y; r]`` around ``plant`` (one system, traceable).

    Parameters
    ----------
    plant : SS  # n_x states, n_u inputs, n_y outputs
    K2dof : SS  # inputs [y (n_y); r (n_r)], outputs u (n_u)
    Bd : Array, optional  # [n_x, n_d] disturbance input matrix; no disturbance if omitted
    Dd : Array, optional  # [n_y, n_d] disturbance feedthrough to y; zero if omitted

    Returns
    -------
    ClosedLoop
        Inputs ``[r; d]``, outputs ``[x; y; u]``, states ``[x; xk]``.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> import jaxmode as jm
    >>> P = jm.ss([[0.0]], [[1.0]], [[1.0]])          # integrator
    >>> K = jm.static_gain(jnp.array([[-2.0, 2.0]]))  # u = 2 (r - y)
    >>> cl = jm.closed_loop(P, K)
    >>> float(cl.sys.A[0, 0])
    -2.0
    """
    n_x, n_u, n_y = plant.nstates, plant.ninputs, plant.noutputs
    if K2dof.noutputs != n_u:
        raise ValueError(f"K2dof must have {n_u} outputs (plant inputs), got {K2dof.noutputs}")
    n_r = K2dof.ninputs - n_y
    if n_r < 0:
        raise ValueError(
            f"K2dof must take [y ({n_y}); r] as inputs, it has only {K2dof.ninputs} inputs"
        )
    dt = plant.A.dtype
    if Bd is None:
        Bd = jnp.zeros((n_x, 0), dt)
    Bd = jnp.asarray(Bd, dt)
    if Bd.ndim != 2 or Bd.shape[0] != n_x:
        raise ValueError(f"Bd must be [{n_x}, n_d], got shape {Bd.shape}")
    n_d = Bd.shape[1]
    Dd = jnp.zeros((n_y, n_d), dt) if Dd is None else jnp.asarray(Dd, dt)
    if Dd.shape != (n_y, n_d):
        raise ValueError(f"Dd must be [{n_y}, {n_d}], got shape {Dd.shape}")

    A, B, C, D = plant
    Ak, Bk, Ck, Dk = K2dof
    Bky, Bkr = Bk[:, :n_y], Bk[:, n_y:]
    Dky, Dkr = Dk[:, :n_y], Dk[:, n_y:]
    n_k = Ak.shape[0]
    # u = Ck xk + Dky (C x + D u + Dd d) + Dkr r  =>  E u = Dky C x + Ck xk + Dkr r + Dky Dd d
    E = jnp.eye(n_u, dtype=dt) - Dky @ D
    G = _smallla.solve(E, jnp.concatenate([Dky @ C, Ck, Dkr, Dky @ Dd], axis=1))
    Gz, Gw = G[:, : n_x + n_k], G[:, n_x + n_k :]  # u = Gz z + Gw w
    Cy_z = jnp.concatenate([C, jnp.zeros((n_y, n_k), dt)], axis=1) + D @ Gz
    Dy_w = jnp.concatenate([jnp.zeros((n_y, n_r), dt), Dd], axis=1) + D @ Gw
    # dx = A x + B u + Bd d ;  dxk = Ak xk + Bky y + Bkr r
    Az = jnp.block([[A, jnp.zeros((n_x, n_k), dt)], [jnp.zeros((n_k, n_x), dt), Ak]])
    Bz_u = jnp.concatenate([B, jnp.zeros((n_k, n_u), dt)], axis=0)
    Bz_y = jnp.concatenate([jnp.zeros((n_x, n_y), dt), Bky], axis=0)
    Bz_w = jnp.block([[jnp.zeros((n_x, n_r), dt), Bd], [Bkr, jnp.zeros((n_k, n_d), dt)]])
    Acl = Az + Bz_u @ Gz + Bz_y @ Cy_z
    Bcl = Bz_w + Bz_u @ Gw + Bz_y @ Dy_w
    Ccl = jnp.concatenate([jnp.eye(n_x, n_x + n_k, dtype=dt), Cy_z, Gz], axis=0)
    Dcl = jnp.concatenate([jnp.zeros((n_x, n_r + n_d), dt), Dy_w, Gw], axis=0)
    return ClosedLoop(SS(Acl, Bcl, Ccl, Dcl), n_x, n_y, n_u, n_r)


def spectral_abscissa_zoh(Ad: Array, h: Array, n_squarings: int = 50) -> Array:
    """``max Re(λ(A))`` from ``Ad = expm(A h)`` by Gelfand's formula (no eigenvalue routine).

    ``log rho(Ad) = lim_N log||Ad^N|| / N``. With ``M_0 = Ad / ||Ad||`` and
    ``M_{j+1} = M_j^2 / ||M_j^2||``, the growth rate is
    ``log||Ad^(2^j)|| / 2^j = log||Ad|| + sum_i log||M_i^2|| / 2^(i+1)``, without overflow.
    The error is ``log(cond) / 2^n_squarings`` (Jordan blocks add ``log(N) / N``),
    negligible at the default 50. Returns ``-inf`` when ``Ad`` underflows to
    zero (all modes decay faster than float64 can hold over one step) and ``NaN`` propagates
    (the caller flags it).
    """
    nrm = lambda M: jnp.max(jnp.sum(jnp.abs(M), axis=1))  # noqa: E731  (inf-norm; any norm works)
    n0 = nrm(Ad)
    safe0 = jnp.where(n0 > 0, n0, 1.0)
    M0 = Ad / safe0

    def body(carry, j):
        M, acc = carry
        M2 = M @ M
        n2 = nrm(M2)
        safe = jnp.where(n2 > 0, n2, 1.0)
        acc = acc + jnp.where(n2 > 0, jnp.log(safe), -jnp.inf) * 0.5 ** (j + 1)
        return (M2 / safe, acc), None

    (_, acc), _ = lax.scan(body, (M0, jnp.zeros((), Ad.dtype)), jnp.arange(n_squarings))
    log_rho = jnp.where(n0 > 0, jnp.log(safe0) + acc, -jnp.inf)
    return jnp.where(jnp.isnan(n0), jnp.nan, log_rho) / h


def _discretize(cl: ClosedLoop, h: Array) -> tuple[Array, Array]:
    Ad, Bd, _, _ = c2d_zoh(cl.sys, h)
    return Ad, Bd


def _recur_scan(Ad: Array, Bd: Array, z0: Array, w: Array) -> Array:
    """States ``z[0..N-1]`` of ``z[k+1] = Ad z[k] + Bd w[k]`` (``w`` is ``[N, n_w]``)."""
    bw = w[:-1] @ Bd.T  # the inputs' contribution is batched outside the sequential loop

    def step(z, b):
        z = Ad @ z + b
        return z, z

    _, zs = lax.scan(step, z0, bw)
    return jnp.concatenate([z0[None], zs], axis=0)


def _recur_associative(Ad: Array, Bd: Array, z0: Array, w: Array) -> Array:
    """Same recurrence as :func:`_recur_scan` by a parallel prefix over affine maps."""
    N = w.shape[0]
    b = w[:-1] @ Bd.T
    b = jnp.concatenate([z0[None], b], axis=0)  # element 0 maps anything to z0
    Ms = jnp.broadcast_to(Ad, (N,) + Ad.shape).at[0].set(jnp.zeros_like(Ad))

    def compose(e1, e2):  # apply e1 then e2: z -> M2 (M1 z + b1) + b2
        M1, b1 = e1
        M2, b2 = e2
        return M2 @ M1, jnp.einsum("...ij,...j->...i", M2, b1) + b2

    _, zs = lax.associative_scan(compose, (Ms, b))
    return zs


def _finish(cl: ClosedLoop, t: Array, z: Array, w: Array, abscissa: Array, stab_tol) -> SimResult:
    C, D = cl.sys.C, cl.sys.D
    out = z @ C.T + w @ D.T
    n_x, n_y = cl.n_x, cl.n_y
    finite = jnp.all(jnp.isfinite(out)) & jnp.all(jnp.isfinite(z))
    # an unstable loop may overflow over the horizon: it is reported as unstable, not as
    # non-finite, as long as the stability estimate itself is a number (-inf: Ad underflowed)
    status = jnp.where(
        jnp.isnan(abscissa),
        STATUS_NONFINITE,
        jnp.where(
            abscissa >= -stab_tol, STATUS_UNSTABLE, jnp.where(finite, STATUS_OK, STATUS_NONFINITE)
        ),
    ).astype(jnp.int32)
    clean = lambda a: jnp.where(jnp.isnan(a), jnp.inf, a)  # noqa: E731  (never NaN out)
    return SimResult(
        t=t,
        x=clean(out[:, :n_x]),
        y=clean(out[:, n_x : n_x + n_y]),
        u=clean(out[:, n_x + n_y :]),
        xk=clean(z[:, n_x:]),
        status=status,
        abscissa=jnp.where(jnp.isnan(abscissa), jnp.inf, abscissa),
    )


def simulate(
    plant: SS,
    K2dof: SS,
    r: Array,
    d: Array | None,
    dt: float,
    x0: Array | None = None,
    *,
    Bd: Array | None = None,
    Dd: Array | None = None,
    xk0: Array | None = None,
    method: str = "scan",
    stab_tol: float = 1e-6,
    n_squarings: int = 50,
) -> SimResult:
    """Simulate the closed loop ``u = K2dof [y; r]`` exactly under zero-order-held inputs.

    One controller and one plant; jittable (``method``, ``n_squarings`` static); vmap over
    controllers or plants for a batch. Sample ``k`` is at ``t_k = k dt``; ``r[k]`` and ``d[k]``
    are held over ``[t_k, t_{k+1})``.

    Parameters
    ----------
    plant : SS  # n_x states, n_u inputs, n_y outputs (the UUV: states u, w, q, θ)
    K2dof : SS  # inputs [y; r], outputs u; all signs and the feedforward inside
    r : Array  # [N, n_r] reference samples (N >= 2)
    d : Array or None  # [N, n_d] disturbance samples entering through ``Bd``
    dt : float  # step [s], may be traced
    x0 : Array, optional  # [n_x] initial plant state (zero if omitted)
    Bd, Dd : Array, optional  # [n_x, n_d], [n_y, n_d]: how ``d`` enters (see
        :func:`jaxmode.current_input_matrix` for the UUV's wave current)
    xk0 : Array, optional  # [n_k] initial controller state (zero if omitted)
    method : {"scan", "associative"}
    stab_tol : float
        The loop counts as stable when every pole has ``Re < -stab_tol`` [1/s].
    n_squarings : int
        Squarings of the Gelfand spectral-radius estimate (see :func:`spectral_abscissa_zoh`).

    Returns
    -------
    SimResult
        ``status`` is ``STATUS_UNSTABLE`` for an unstable loop (its samples are still the exact
        growing response) and ``STATUS_NONFINITE`` when any number is NaN or overflows. Never
        raises inside jit; shapes are checked at trace time.

    Raises
    ------
    ValueError
        If shapes disagree or ``method`` is unknown.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> import jaxmode as jm
    >>> P = jm.ss([[0.0]], [[1.0]], [[1.0]])          # integrator
    >>> K = jm.static_gain(jnp.array([[-2.0, 2.0]]))  # u = 2 (r - y)
    >>> res = jm.simulate(P, K, jnp.ones((101, 1)), None, 0.01)  # unit step, 1 s
    >>> round(float(res.y[-1, 0]), 4)  # 1 - exp(-2)
    0.8647
    """
    if method not in ("scan", "associative"):
        raise ValueError(f"method must be 'scan' or 'associative', got {method!r}")
    for name, sys_ in (("plant", plant), ("K2dof", K2dof)):
        if not isinstance(sys_, SS):
            raise TypeError(
                f"{name} must be a jaxmode.SS (convert with jaxmode.as_ss), got "
                f"{type(sys_).__name__}"
            )
    # concrete (host) inputs are checked here; under jit a NaN is data (STATUS_NONFINITE)
    for name, v in (("r", r), ("d", d), ("dt", dt), ("x0", x0)):
        if v is not None and not isinstance(v, jax.core.Tracer):
            if not np.all(np.isfinite(np.asarray(v, dtype=float))):
                raise ValueError(f"{name} contains non-finite values (NaN or inf)")
    if not isinstance(dt, jax.core.Tracer) and not float(dt) > 0:
        raise ValueError(f"dt must be a positive step in seconds, got {dt!r}")
    r = jnp.asarray(r, plant.A.dtype)
    if r.ndim != 2 or r.shape[0] < 2:
        raise ValueError(f"r must be [N >= 2, n_r], got shape {r.shape}")
    N = r.shape[0]
    if d is None:
        if Bd is not None:
            raise ValueError("Bd is given but d is None")
        d = jnp.zeros((N, 0), r.dtype)
    d = jnp.asarray(d, r.dtype)
    if d.ndim != 2 or d.shape[0] != N:
        raise ValueError(f"d must be [N={N}, n_d], got shape {d.shape}")
    if Bd is None and d.shape[1] > 0:
        raise ValueError(f"d has {d.shape[1]} channels: pass Bd [n_x, {d.shape[1]}]")
    cl = closed_loop(plant, K2dof, Bd, Dd)
    if r.shape[1] != cl.n_r:
        raise ValueError(f"r must have {cl.n_r} columns (K2dof's reference inputs), got {r.shape}")
    if cl.sys.ninputs != cl.n_r + d.shape[1]:
        raise ValueError(f"d must have {cl.sys.ninputs - cl.n_r} columns, got {d.shape[1]}")
    z0 = _initial_state(cl, K2dof.nstates, x0, xk0)
    w = jnp.concatenate([r, d], axis=1)
    h = jnp.asarray(dt, r.dtype)
    Ad, Bdd = _discretize(cl, h)
    recur = _recur_scan if method == "scan" else _recur_associative
    z = recur(Ad, Bdd, z0, w)
    t = jnp.arange(N, dtype=r.dtype) * h
    return _finish(cl, t, z, w, spectral_abscissa_zoh(Ad, h, n_squarings), stab_tol)


def _initial_state(cl: ClosedLoop, n_k: int, x0, xk0) -> Array:
    dt = cl.sys.A.dtype
    x0 = jnp.zeros(cl.n_x, dt) if x0 is None else jnp.asarray(x0, dt)
    xk0 = jnp.zeros(n_k, dt) if xk0 is None else jnp.asarray(xk0, dt)
    if x0.shape != (cl.n_x,):
        raise ValueError(f"x0 must have shape ({cl.n_x},), got {x0.shape}")
    if xk0.shape != (n_k,):
        raise ValueError(f"xk0 must have shape ({n_k},), got {xk0.shape}")
    return jnp.concatenate([x0, xk0])


def simulate_segments(
    cl: ClosedLoop,
    segments: tuple[tuple[float, int], ...],
    w_const: Array,
    z0: Array,
    stab_tol: float = 1e-6,
    n_squarings: int = 50,
) -> SimResult:
    """Response to a CONSTANT input ``w`` on a graded grid of uniform segments (traceable).

    ``segments = ((h_1, n_1), (h_2, n_2), ...)`` (static): ``n_1`` steps of ``h_1``, then ``n_2``
    of ``h_2``...; the grid has ``1 + sum n_i`` samples from ``t = 0``. Fine steps first resolve
    the fast controller modes right after a step; one exact ZOH matrix per segment keeps the
    cost of a uniform grid. Stability is judged on the last (longest) step.
    """
    z = z0
    zs, ts = [z0[None]], [jnp.zeros(1, z0.dtype)]
    t_start = 0.0
    # every segment's ZOH matrices from one vmapped expm: one copy of its code in the program
    # instead of one per segment (UUV simulation stage for 16 candidates: compile 2.5–3.6 →
    # 1.7–1.9 s, run time the same; with the steps now data, not constants XLA folds into the
    # expm, the objectives move at rounding level: 4e-15 relative, 2026-12-23)
    steps = jnp.asarray([h for h, _ in segments], z0.dtype)
    Ads, Bds = jax.vmap(lambda h: _discretize(cl, h))(steps)
    for j, (h, n) in enumerate(segments):
        Ad, Bdd = Ads[j], Bds[j]
        b = Bdd @ w_const

        def step(zc, _, Ad=Ad, b=b):
            zc = Ad @ zc + b
            return zc, zc

        z, seg = lax.scan(step, z, None, length=n)
        zs.append(seg)
        ts.append(t_start + h * jnp.arange(1, n + 1, dtype=z0.dtype))
        t_start += h * n
    # stability is judged on the last (longest) step
    abscissa = spectral_abscissa_zoh(Ads[-1], jnp.asarray(segments[-1][0], z0.dtype), n_squarings)
    z = jnp.concatenate(zs, axis=0)
    t = jnp.concatenate(ts)
    w = jnp.broadcast_to(w_const, (z.shape[0], w_const.shape[0]))
    return _finish(cl, t, z, w, abscissa, stab_tol)
