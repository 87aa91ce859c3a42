"""Loop carries that start out batched like the data they will hold (tracing once under vmap).

Every kernel of the population stages is written for one sample and vmapped at the edge. Under
``vmap``, ``lax.scan`` (and ``lax.fori_loop`` with static bounds, which is a scan) finds out
which loop carries are batched by a fixpoint: it batches the body with the carries batched as
their initial values are, and when a carry that started unbatched (a constant ``0`` or
``-inf``, ``jnp.zeros(n)``) comes out batched it batches the whole body again with that carry
batched (jax 0.10.2, ``_scan_batching_rule``). Nested loops multiply the passes, each a full
re-trace of the body: the UUV's margin b(Ps, K∞) traced its frequency loop's body (2 325
equations) twice and the Hessenberg solves inside it eight times, 1.1 s of its 1.4 s trace,
while the same kernel traces in 0.25 s for one sample (2026-12-23).

An initial carry made with :func:`batched_like` of a value the body's result depends on is
batched from the start wherever that value is, so the fixpoint holds at its first pass. Its
value is unchanged, and so is the compiled program: the predicate is ``(r != r) & False``,
which JAX does not fold (so the result depends on ``r`` and is batched with it) and XLA does
(``p & false`` is false, ``select(false, x, x)`` is ``x``), and the batched loop broadcast
the initial value to the batch before as well. With ``r != r`` alone XLA kept a small
``select`` fusion per carry in the margin's program; with the ``& False`` the optimized
programs of the UUV's five stages hold the same instructions as without ``batched_like``
(2026-12-23).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

Array = jax.Array


def batched_like(x, *refs) -> Array:
    """``x`` unchanged, batched under ``vmap`` wherever any of ``refs`` is (module notes).

    Parameters
    ----------
    x : array_like
        An initial loop carry (any shape and dtype).
    *refs : array_like
        Values of the kernel whose batching ``x`` should follow (any shapes).

    Returns
    -------
    Array
        ``x`` itself (``select((r != r) & False, x, x)`` for each ref ``r``).

    Examples
    --------
    >>> import jax, jax.numpy as jnp
    >>> f = lambda a: jax.lax.fori_loop(0, 3, lambda i, c: c + a, batched_like(0.0, a))
    >>> jax.vmap(f)(jnp.arange(3.0))
    Array([0., 3., 6.], dtype=float64)
    """
    x = jnp.asarray(x)
    for r in refs:
        r = jnp.ravel(jnp.asarray(r))
        if r.size:
            # always x, NaN or not: only the dependence on r matters (module notes)
            x = jnp.where((r[0] != r[0]) & False, x, x)
    return x


__all__ = ["batched_like"]
