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

__all__ = ["Problem", "bnh", "dtlz2", "srn", "zdt1"]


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
