"""Eager calls of the public kernels through one cached ``jax.jit`` per shape.

The kernels are written for one sample and traced into the callers' programs (the pipeline's
stages, a user's ``vmap``/``jit``). Called eagerly, from a notebook or a Python loop, JAX would
run them op by op, and every ``lax`` loop inside (the sign iterations of :func:`care`, the
frequency sweeps of ``margin_b``) is compiled again on EVERY call: its body is a new function
object each time, so JAX's per-primitive cache never hits. Measured on one core, the second
of two eager calls with the same shapes took 2.9 s for ``care`` of order 4, 4.7 s for
``margin_b`` and 11.2 s for ``lsdp`` of order 3. :func:`eager_jit` sends a call made outside
every JAX transformation to a jitted copy instead (compiled once per shapes and static
arguments, then milliseconds), and leaves a call made under ``jit``/``vmap``/``grad`` exactly
as it was: the function itself is traced into the caller's program, which therefore stays
bit-identical (same HLO, same persistent-cache keys).
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable

import jax
import numpy as np

try:  # JAX's own test for "no transformation is active"; private, so guarded
    from jax._src.core import trace_state_clean as _no_trace
except ImportError:  # pragma: no cover - a JAX without it: never dispatch to the jitted copy
    _no_trace = None


#: Leaf types a jitted call takes; anything else (a python-control system passed where an
#: :class:`SS` is expected, say) keeps the op-by-op call and its own behaviour.
_ARRAY_LIKE = (jax.Array, np.ndarray, np.generic, bool, int, float, complex)


def _array_like(values) -> bool:
    return all(isinstance(x, _ARRAY_LIKE) for x in jax.tree_util.tree_leaves(values))


def _hashable(values) -> bool:
    """Static arguments must hash (a user's weight structure may be a mutable dataclass)."""
    try:
        hash(tuple(values))
    except TypeError:
        return False
    return True


def eager_jit(*, static_argnames: tuple[str, ...] = ()) -> Callable[[Callable], Callable]:
    """Decorator: eager calls of ``fun`` run ``jax.jit(fun, static_argnames=...)``.

    The arguments named in ``static_argnames`` must be hashable (ints, floats, bools, as the
    kernels' iteration counts and tolerances are); every other argument is an array, a number
    or a pytree of them (a call with any other leaf, or with an unhashable static argument,
    runs op by op, as without the decorator).
    Shape errors are raised at trace time with the function's own message.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> @eager_jit(static_argnames=("n",))
    ... def power(x, n=2):
    ...     return jax.lax.fori_loop(0, n - 1, lambda _, y: y * x, x)
    >>> float(power(jnp.asarray(3.0), n=3))  # compiled once, reused by the next eager call
    27.0
    """

    def decorate(fun: Callable) -> Callable:
        jitted = jax.jit(fun, static_argnames=static_argnames)
        signature = inspect.signature(fun)

        @functools.wraps(fun)
        def wrapper(*args, **kwargs):
            if _no_trace is not None and _no_trace():  # cheap test first: traced calls skip
                try:
                    bound = signature.bind(*args, **kwargs).arguments
                except TypeError:  # wrong arguments: the function's own error message
                    return fun(*args, **kwargs)
                static = [v for k, v in bound.items() if k in static_argnames]
                dynamic = [v for k, v in bound.items() if k not in static_argnames]
                if _hashable(static) and _array_like(dynamic):
                    return jitted(*args, **kwargs)
            return fun(*args, **kwargs)

        wrapper.jitted = jitted  # the compiled copy (e.g. for its cache statistics)
        return wrapper

    return decorate
