"""Weight structures: a map from a parameter vector ``theta`` to the loop-shaping weights.

A weight structure turns ``theta`` (``[n_params]``) into ``(W1, W2)``, the pre-compensator at the
plant input and the post-compensator at the plant output, so the shaped plant is
``Ps = W2 · P · W1`` (paper eq. 32 writes it the other way round; see ../shared/DESIGN.md for why
this order reproduces Table IV's RRNC column).

Any object with ``n_params``, ``n_inputs``, ``n_outputs`` and a jittable
``__call__(theta) -> (W1: SS, W2: SS)`` is a weight structure; :class:`CustomWeights` wraps a
plain function. ``freqresp(theta, omega)`` returns the weights' frequency responses; the generic
version evaluates the state space, :class:`PaperWeights` has a closed form.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp

from ..lti._ss import SS, freqresp

Array = jax.Array


class WeightStructure(ABC):
    """Abstract base: ``theta -> (W1, W2)``; subclasses define ``__call__``."""

    n_params: int
    n_inputs: int  # plant inputs  (W1 is n_inputs x n_inputs)
    n_outputs: int  # plant outputs (W2 is n_outputs x n_outputs)
    names: tuple[str, ...] = ()

    @abstractmethod
    def __call__(self, theta: Array) -> tuple[SS, SS]:
        """``(W1, W2)`` for one parameter vector (jittable)."""

    def freqresp(self, theta: Array, omega: Array) -> tuple[Array, Array]:
        """``(W1(jω) [n_ω, m, m], W2(jω) [n_ω, p, p])`` from the state space."""
        W1, W2 = self(theta)
        return freqresp(W1, omega), freqresp(W2, omega)


@dataclass(frozen=True)
class CustomWeights(WeightStructure):
    """Wrap a user function ``theta -> (W1, W2)`` (it must be jittable and return :class:`SS`).

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from jaxmode import SS, CustomWeights
    >>> def fn(th):  # W1 = th0 (s + th1)/s, W2 = 1
    ...     W1 = SS(jnp.zeros((1, 1)), jnp.ones((1, 1)), th[:1, None] * th[1], th[:1, None])
    ...     W2 = SS(jnp.zeros((0, 0)), jnp.zeros((0, 1)), jnp.zeros((1, 0)), jnp.eye(1))
    ...     return W1, W2
    >>> ws = CustomWeights(fn, n_params=2, n_inputs=1, n_outputs=1)
    """

    fn: Callable[[Array], tuple[SS, SS]]
    n_params: int
    n_inputs: int
    n_outputs: int
    names: tuple[str, ...] = ()

    def __call__(self, theta: Array) -> tuple[SS, SS]:
        return self.fn(theta)


@dataclass(frozen=True)
class LeadLagWeights(WeightStructure):
    """Diagonal lead/lag pre-compensator and diagonal gain post-compensator, any size::

        W1 = diag[ k_i (s + z_i) / (s + p_i) ]           (channel i without integrator)
                   k_i (s + z_i) / (s (s + p_i))          (channel i with integrator)
        W2 = diag[ g_1, ..., g_p ]

    ``theta = [k_1, z_1, p_1, k_2, z_2, p_2, ..., k_m, z_m, p_m, g_1, ..., g_p]``, so
    ``n_params = 3 m + p``. The paper's structure (eq. 35) is the case m = p = 3 with an
    integrator on the third input only (:class:`PaperWeights`).

    States: one per lead/lag channel, two per integrating channel (the integrator first), in
    channel order.

    Examples
    --------
    >>> ws = LeadLagWeights(n_inputs=2, n_outputs=2, integrators=(True, True))
    >>> ws.n_params
    8
    """

    n_inputs: int = 3
    n_outputs: int = 3
    integrators: tuple[bool, ...] = (False, False, True)

    def __post_init__(self):
        if len(self.integrators) != self.n_inputs:
            raise ValueError(
                f"integrators has {len(self.integrators)} entries, expected one per input "
                f"({self.n_inputs})"
            )

    @property
    def n_params(self) -> int:  # type: ignore[override]
        return 3 * self.n_inputs + self.n_outputs

    @property
    def names(self) -> tuple[str, ...]:  # type: ignore[override]
        return tuple(f"theta{i}" for i in range(1, self.n_params + 1))

    def __call__(self, theta: Array) -> tuple[SS, SS]:
        th = jnp.asarray(theta)
        m, p = self.n_inputs, self.n_outputs
        n = m + sum(self.integrators)
        A = jnp.zeros((n, n))
        B = jnp.zeros((n, m))
        C = jnp.zeros((m, n))
        D = jnp.zeros((m, m))
        j = 0  # first state of channel i
        for i, integ in enumerate(self.integrators):
            k, z, pole = th[3 * i], th[3 * i + 1], th[3 * i + 2]
            if integ:
                # k (s + z)/(s (s + p)), controllable form with x = [x_int, x_p]:
                #   dx_int = x_p,  dx_p = -p x_p + u,  y = k z x_int + k x_p
                A = A.at[j, j + 1].set(1.0).at[j + 1, j + 1].set(-pole)
                B = B.at[j + 1, i].set(1.0)
                C = C.at[i, j].set(k * z).at[i, j + 1].set(k)
                j += 2
            else:
                # k (s + z)/(s + p) = k + k (z - p)/(s + p):  a = -p, b = 1, c = k (z - p), d = k
                A = A.at[j, j].set(-pole)
                B = B.at[j, i].set(1.0)
                C = C.at[i, j].set(k * (z - pole))
                D = D.at[i, i].set(k)
                j += 1
        W1 = SS(A, B, C, D)
        W2 = SS(jnp.zeros((0, 0)), jnp.zeros((0, p)), jnp.zeros((p, 0)), jnp.diag(th[3 * m :]))
        return W1, W2

    def freqresp_diag(self, theta: Array, omega: Array) -> tuple[Array, Array]:
        """Closed-form diagonals: ``(w1(jω) [n_ω, m] complex, w2 [p] real)``.

        Cheap elementwise algebra: the ν-gap kernel uses it to shape precomputed plant
        responses, ``Ps(jω) = w2[:, None] * P(jω) * w1(jω)[None, :]``.
        """
        th = jnp.asarray(theta)
        s = 1j * jnp.asarray(omega)
        cols = []
        for i, integ in enumerate(self.integrators):
            k, z, pole = th[3 * i], th[3 * i + 1], th[3 * i + 2]
            den = s * (s + pole) if integ else s + pole
            cols.append(k * (s + z) / den)
        return jnp.stack(cols, axis=-1), th[3 * self.n_inputs :]

    def freqresp(self, theta: Array, omega: Array) -> tuple[Array, Array]:
        w1, w2 = self.freqresp_diag(theta, omega)
        W1 = w1[:, :, None] * jnp.eye(self.n_inputs, dtype=w1.dtype)
        W2 = jnp.broadcast_to(
            jnp.diag(w2).astype(w1.dtype), (w1.shape[0], self.n_outputs, self.n_outputs)
        )
        return W1, W2


@dataclass(frozen=True)
class PaperWeights(LeadLagWeights):
    """The paper's weight structure (eq. 35) for a 3-input, 3-output plant::

        W1 = diag[ θ1 (s+θ2)/(s+θ3),  θ4 (s+θ5)/(s+θ6),  θ7 (s+θ8) / (s (s+θ9)) ]
        W2 = diag[ θ10, θ11, θ12 ]

    ``W1`` has four states: one per lead/lag channel and two (the integrator first) for the
    third channel. The integrator sits on the third plant input (thruster 3), as the paper
    writes it. Parameters are 0-based here: ``theta[0]`` is the paper's θ1 (Table III's Φ1).

    Examples
    --------
    >>> from jaxmode import uuv, PaperWeights
    >>> W1, W2 = PaperWeights()(uuv.paper_candidates()[1])
    >>> W1.shape, W2.shape
    ((4, 3, 3), (0, 3, 3))
    """

    n_inputs: int = 3
    n_outputs: int = 3
    integrators: tuple[bool, ...] = (False, False, True)
