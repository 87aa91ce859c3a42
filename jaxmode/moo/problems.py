"""Standard multiobjective test problems with known fronts, as jittable functions.

Each problem is a :class:`Problem`: ``fn(x) -> (f, g)`` for one decision vector (objectives
minimized, constraints feasible when ``g <= 0``), and ``evaluate(X) -> (F, G)`` for a batch,
the form :func:`jaxmode.run` takes. Definitions follow the original papers and agree with
pymoo's implementations (tested against them):

- ZDT1: Zitzler, Deb & Thiele, "Comparison of multiobjective evolutionary algorithms",
  Evolutionary Computation 8(2), 2000. Front f2 = 1 - sqrt(f1), f1 in [0, 1].
- DTLZ2: Deb, Thiele, Laumanns & Zitzler, "Scalable test problems for evolutionary
  multiobjective optimization", 2005. Front: the unit sphere in the positive orthant.
- BNH: Binh & Korn (1997), two variables, two constraints.
- SRN: Srinivas & Deb (1994), two variables, two constraints.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

Array = jax.Array

__all__ = ["Problem", "bnh", "c_dtlz", "dtlz", "dtlz2", "srn", "zdt", "zdt1"]


@dataclass(frozen=True, eq=False)
class Problem:
    """A test problem: sizes, box bounds and a single-sample kernel ``fn(x) -> (f, g)``.

    Hashable by identity, so ``problem.evaluate`` can be a static argument of ``jax.jit``.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> p = zdt1(n_var=3)
    >>> F, G = p.evaluate(jnp.zeros((2, 3)))
    >>> F.shape, G.shape
    ((2, 2), (2, 0))
    """

    name: str
    n_var: int
    n_obj: int
    n_con: int
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    fn: Callable[[Array], tuple[Array, Array]]

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lower [n_var], upper [n_var])`` as float64 arrays."""
        return np.asarray(self.lower, np.float64), np.asarray(self.upper, np.float64)

    def evaluate(self, X: Array) -> tuple[Array, Array]:
        """Batched: ``X [pop, n_var] -> (F [pop, n_obj], G [pop, n_con])``."""
        return jax.vmap(self.fn)(X)


def _zdt1(x: Array) -> tuple[Array, Array]:
    n = x.shape[0]
    f1 = x[0]
    g = 1.0 + 9.0 / (n - 1) * jnp.sum(x[1:])
    f2 = g * (1.0 - jnp.sqrt(f1 / g))
    return jnp.stack([f1, f2]), jnp.zeros(0)


def zdt1(n_var: int = 30) -> Problem:
    """ZDT1 on [0, 1]^n_var; optimum x_2..n = 0, front f2 = 1 - sqrt(f1).

    With reference (1.1, 1.1) the front's hypervolume is 1.21 - 1/3 = 0.876667.
    """
    if n_var < 2:
        raise ValueError(f"n_var must be >= 2, got {n_var}")
    return Problem("zdt1", n_var, 2, 0, (0.0,) * n_var, (1.0,) * n_var, _zdt1)


def dtlz2(n_obj: int = 3, n_var: int | None = None) -> Problem:
    """DTLZ2 on [0, 1]^n_var (default n_var = n_obj + 9); front: ‖f‖₂ = 1, f >= 0.

    The distance variables are x_{M..n}; g = Σ (x_i − 0.5)² and ‖f‖₂ = 1 + g. With reference
    1.1 in every objective the front's hypervolume is 1.1^M − V_M / 2^M (V_M the unit-ball
    volume): 1.44602 for M = 5.
    """
    m = int(n_obj)
    n = m + 9 if n_var is None else int(n_var)
    if m < 2 or n < m:
        raise ValueError(f"need n_obj >= 2 and n_var >= n_obj, got n_obj={m}, n_var={n}")

    def fn(x: Array) -> tuple[Array, Array]:
        g = jnp.sum((x[m - 1 :] - 0.5) ** 2)
        ang = x[: m - 1] * (jnp.pi / 2)
        c, s = jnp.cos(ang), jnp.sin(ang)
        # f_i = (1+g) cos(a_1)…cos(a_{M-1-i}) · sin(a_{M-i}) (no sine for i = 0)
        cp = jnp.concatenate([jnp.ones(1), jnp.cumprod(c)])  # cp[j] = Π_{l<j} c_l
        f = [cp[m - 1 - i] * (s[m - 1 - i] if i > 0 else 1.0) for i in range(m)]
        return (1.0 + g) * jnp.stack(f), jnp.zeros(0)

    return Problem(f"dtlz2_{m}", n, m, 0, (0.0,) * n, (1.0,) * n, fn)


def _bnh(x: Array) -> tuple[Array, Array]:
    x1, x2 = x[0], x[1]
    f = jnp.stack([4.0 * x1**2 + 4.0 * x2**2, (x1 - 5.0) ** 2 + (x2 - 5.0) ** 2])
    g = jnp.stack([(x1 - 5.0) ** 2 + x2**2 - 25.0, 7.7 - (x1 - 8.0) ** 2 - (x2 + 3.0) ** 2])
    return f, g


def bnh() -> Problem:
    """Binh–Korn: x1 in [0, 5], x2 in [0, 3]; two constraints, convex front f1 in [0, 136]."""
    return Problem("bnh", 2, 2, 2, (0.0, 0.0), (5.0, 3.0), _bnh)


def _srn(x: Array) -> tuple[Array, Array]:
    x1, x2 = x[0], x[1]
    f = jnp.stack([2.0 + (x1 - 2.0) ** 2 + (x2 - 1.0) ** 2, 9.0 * x1 - (x2 - 1.0) ** 2])
    g = jnp.stack([x1**2 + x2**2 - 225.0, x1 - 3.0 * x2 + 10.0])
    return f, g


def srn() -> Problem:
    """Srinivas–Deb: x in [-20, 20]^2; two constraints, front at x1 = -2.5."""
    return Problem("srn", 2, 2, 2, (-20.0, -20.0), (20.0, 20.0), _srn)


# --------------------------------------------------------------------------- pymoo's suite
# Jittable copies of pymoo 0.6.1's definitions (pymoo/problems/multi/zdt.py,
# pymoo/problems/many/dtlz.py, cdtlz.py), which follow Zitzler, Deb & Thiele (2000), Deb,
# Thiele, Laumanns & Zitzler (2005) and Jain & Deb (IEEE TEC 18(4), 2014) for C-DTLZ; the
# tests compare them with pymoo on random points. Sizes default to pymoo's get_problem ones.


def _zdt_g(x: Array) -> Array:
    return 1.0 + 9.0 / (x.shape[0] - 1) * jnp.sum(x[1:])


def _zdt2(x):
    f1, g = x[0], _zdt_g(x)
    return jnp.stack([f1, g * (1.0 - (f1 / g) ** 2)]), jnp.zeros(0)


def _zdt3(x):
    f1, g = x[0], _zdt_g(x)
    f2 = g * (1.0 - jnp.sqrt(f1 / g) - f1 / g * jnp.sin(10.0 * jnp.pi * f1))
    return jnp.stack([f1, f2]), jnp.zeros(0)


def _zdt4(x):
    f1 = x[0]
    g = 1.0 + 10.0 * (x.shape[0] - 1) + jnp.sum(x[1:] ** 2 - 10.0 * jnp.cos(4.0 * jnp.pi * x[1:]))
    return jnp.stack([f1, g * (1.0 - jnp.sqrt(f1 / g))]), jnp.zeros(0)


def _zdt6(x):
    f1 = 1.0 - jnp.exp(-4.0 * x[0]) * jnp.sin(6.0 * jnp.pi * x[0]) ** 6
    g = 1.0 + 9.0 * (jnp.sum(x[1:]) / (x.shape[0] - 1.0)) ** 0.25
    return jnp.stack([f1, g * (1.0 - (f1 / g) ** 2)]), jnp.zeros(0)


def zdt(k: int, n_var: int | None = None) -> Problem:
    """ZDT k (1, 2, 3, 4 or 6) as in pymoo: 30 variables (10 for ZDT4 and ZDT6) in [0, 1]
    (ZDT4: x_2..n in [-5, 5]).

    Examples
    --------
    >>> zdt(4).n_var, zdt(4).lower[1]
    (10, -5.0)
    """
    fns = {1: _zdt1, 2: _zdt2, 3: _zdt3, 4: _zdt4, 6: _zdt6}
    if k not in fns:
        raise ValueError(f"ZDT k must be one of {sorted(fns)}, got {k!r}")
    n = (10 if k in (4, 6) else 30) if n_var is None else int(n_var)
    if n < 2:
        raise ValueError(f"n_var must be >= 2, got {n}")
    lo = (0.0,) + ((-5.0,) if k == 4 else (0.0,)) * (n - 1)
    hi = (1.0,) + ((5.0,) if k == 4 else (1.0,)) * (n - 1)
    return Problem(f"zdt{k}", n, 2, 0, lo, hi, fns[k])


def _g_rastrigin(xm: Array) -> Array:
    # DTLZ1/3's multimodal distance function, 11^k − 1 local fronts
    return 100.0 * (xm.shape[0] + jnp.sum((xm - 0.5) ** 2 - jnp.cos(20.0 * jnp.pi * (xm - 0.5))))


def _sphere(xp: Array, g: Array, m: int) -> Array:
    """f_i = (1+g) Π_{j < m-1-i} cos(π/2 x_j) · sin(π/2 x_{m-1-i}) (no sine for i = 0)."""
    c, s = jnp.cos(xp * (jnp.pi / 2)), jnp.sin(xp * (jnp.pi / 2))
    cp = jnp.concatenate([jnp.ones(1), jnp.cumprod(c)])
    return (1.0 + g) * jnp.stack(
        [cp[m - 1 - i] * (s[m - 1 - i] if i > 0 else 1.0) for i in range(m)]
    )


def _dtlz_fn(k: int, m: int) -> Callable:
    def fn(x: Array) -> tuple[Array, Array]:
        xp, xm = x[: m - 1], x[m - 1 :]
        if k == 1:
            g = _g_rastrigin(xm)
            cp = jnp.concatenate([jnp.ones(1), jnp.cumprod(xp)])
            f = [
                0.5 * (1.0 + g) * cp[m - 1 - i] * ((1.0 - xp[m - 1 - i]) if i > 0 else 1.0)
                for i in range(m)
            ]
            return jnp.stack(f), jnp.zeros(0)
        if k in (2, 3, 4):
            g = _g_rastrigin(xm) if k == 3 else jnp.sum((xm - 0.5) ** 2)
            return _sphere(xp**100 if k == 4 else xp, g, m), jnp.zeros(0)
        if k in (5, 6):
            g = jnp.sum((xm - 0.5) ** 2) if k == 5 else jnp.sum(xm**0.1)
            th = (1.0 + 2.0 * g * xp) / (2.0 * (1.0 + g))
            return _sphere(th.at[0].set(xp[0]), g, m), jnp.zeros(0)
        g = 1.0 + 9.0 / xm.shape[0] * jnp.sum(xm)  # DTLZ7: k = n_var − m + 1 tail variables
        h = m - jnp.sum(xp / (1.0 + g) * (1.0 + jnp.sin(3.0 * jnp.pi * xp)))
        return jnp.concatenate([xp, ((1.0 + g) * h)[None]]), jnp.zeros(0)

    return fn


def dtlz(k: int, n_obj: int = 3, n_var: int | None = None) -> Problem:
    """DTLZ k (1–7) as in pymoo, on [0, 1]^n_var; default n_var = n_obj − 1 + (5, 10, …, 20)
    (5 distance variables for DTLZ1, 20 for DTLZ7, 10 otherwise).

    Examples
    --------
    >>> dtlz(1, 3).n_var, dtlz(7, 5).n_var
    (7, 24)
    """
    if k not in range(1, 8):
        raise ValueError(f"DTLZ k must be 1..7, got {k!r}")
    m = int(n_obj)
    n = m - 1 + {1: 5, 7: 20}.get(k, 10) if n_var is None else int(n_var)
    if m < 2 or n < m:
        raise ValueError(f"need n_obj >= 2 and n_var >= n_obj, got n_obj={m}, n_var={n}")
    return Problem(f"dtlz{k}_{m}", n, m, 0, (0.0,) * n, (1.0,) * n, _dtlz_fn(k, m))


def _c_dtlz_fn(which: str, m: int) -> Callable:
    base = _dtlz_fn({"c1dtlz1": 1, "c2dtlz2": 2, "c3dtlz4": 4}[which], m)
    r = 0.2 if m == 2 else (0.4 if m == 3 else 0.5)  # C2-DTLZ2's radius (pymoo)

    def fn(x):
        f, _ = base(x)
        sq = jnp.sum(f**2)
        if which == "c1dtlz1":  # feasible below the plane f_m/0.6 + Σ f_i/0.5 = 1
            g = -(1.0 - f[-1] / 0.6 - jnp.sum(f[:-1] / 0.5))[None]
        elif which == "c2dtlz2":  # feasible near the corners or the centre of the sphere
            v1 = jnp.min((f - 1.0) ** 2 + (sq - f**2) - r**2)
            v2 = jnp.sum((f - 1.0 / jnp.sqrt(m)) ** 2) - r**2
            g = jnp.minimum(v1, v2)[None]
        else:  # C3-DTLZ4: outside m ellipsoids
            g = 1.0 - f**2 / 4.0 - (sq - f**2)
        return f, g

    return fn


def c_dtlz(which: str, n_obj: int = 3, n_var: int | None = None) -> Problem:
    """Constrained DTLZ (Jain & Deb 2014) as in pymoo: ``'c1dtlz1'`` (12 variables by default),
    ``'c2dtlz2'`` (12), ``'c3dtlz4'`` (7; one constraint per objective).

    Examples
    --------
    >>> c_dtlz("c3dtlz4").n_con
    3
    """
    sizes = {"c1dtlz1": 12, "c2dtlz2": 12, "c3dtlz4": 7}
    if which not in sizes:
        raise ValueError(f"which must be one of {sorted(sizes)}, got {which!r}")
    m = int(n_obj)
    n = sizes[which] if n_var is None else int(n_var)
    n_con = m if which == "c3dtlz4" else 1
    return Problem(f"{which}_{m}", n, m, n_con, (0.0,) * n, (1.0,) * n, _c_dtlz_fn(which, m))
