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

from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl

from ._lti import SS, freqresp

Array = jax.Array


class WeightStructure:
    """Base class: ``theta -> (W1, W2)``; subclasses define ``__call__``."""

    n_params: int
    n_inputs: int  # plant inputs  (W1 is n_inputs x n_inputs)
    n_outputs: int  # plant outputs (W2 is n_outputs x n_outputs)
    names: tuple[str, ...] = ()

    def __call__(self, theta: Array) -> tuple[SS, SS]:  # pragma: no cover - abstract
        raise NotImplementedError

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
class PaperWeights(WeightStructure):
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

    n_params: int = 12
    n_inputs: int = 3
    n_outputs: int = 3
    names: tuple[str, ...] = tuple(f"theta{i}" for i in range(1, 13))

    def __call__(self, theta: Array) -> tuple[SS, SS]:
        th = jnp.asarray(theta)
        t1, t2, t3, t4, t5, t6, t7, t8, t9, t10, t11, t12 = (th[i] for i in range(12))
        # k (s + z)/(s + p) = k + k (z - p)/(s + p):  a = -p, b = 1, c = k (z - p), d = k
        A1 = jnp.array([[-t3]])
        A2 = jnp.array([[-t6]])
        # k (s + z)/(s (s + p)), controllable form with x = [x_int, x_p]:
        #   dx_int = x_p,  dx_p = -p x_p + u,  y = k z x_int + k x_p
        A3 = jnp.array([[0.0, 1.0], [0.0, -t9]])
        A = jsl.block_diag(A1, A2, A3)
        B = jnp.zeros((4, 3)).at[0, 0].set(1.0).at[1, 1].set(1.0).at[3, 2].set(1.0)
        C = (
            jnp.zeros((3, 4))
            .at[0, 0]
            .set(t1 * (t2 - t3))
            .at[1, 1]
            .set(t4 * (t5 - t6))
            .at[2, 2]
            .set(t7 * t8)
            .at[2, 3]
            .set(t7)
        )
        D = jnp.zeros((3, 3)).at[0, 0].set(t1).at[1, 1].set(t4)
        W1 = SS(A, B, C, D)
        W2 = SS(jnp.zeros((0, 0)), jnp.zeros((0, 3)), jnp.zeros((3, 0)), jnp.diag(th[9:12]))
        return W1, W2

    def freqresp_diag(self, theta: Array, omega: Array) -> tuple[Array, Array]:
        """Closed-form diagonals: ``(w1(jω) [n_ω, 3] complex, w2 [3] real)``.

        Cheap elementwise algebra: the ν-gap kernel uses it to shape precomputed plant
        responses, ``Ps(jω) = w2[:, None] * P(jω) * w1(jω)[None, :]``.
        """
        th = jnp.asarray(theta)
        s = 1j * jnp.asarray(omega)
        w11 = th[0] * (s + th[1]) / (s + th[2])
        w12 = th[3] * (s + th[4]) / (s + th[5])
        w13 = th[6] * (s + th[7]) / (s * (s + th[8]))
        return jnp.stack([w11, w12, w13], axis=-1), th[9:12]

    def freqresp(self, theta: Array, omega: Array) -> tuple[Array, Array]:
        w1, w2 = self.freqresp_diag(theta, omega)
        eye1 = jnp.eye(3, dtype=w1.dtype)
        W1 = w1[:, :, None] * eye1
        W2 = jnp.broadcast_to(jnp.diag(w2).astype(w1.dtype), (w1.shape[0], 3, 3))
        return W1, W2
