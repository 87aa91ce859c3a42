"""Eager calls of the public kernels go through one cached jit; traced calls are unchanged."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxmode as jm
from jaxmode.lti._eager import eager_jit


def _stable(rng, n):
    return rng.standard_normal((n, n)) - (n + 1.0) * np.eye(n)


def test_repeated_eager_calls_compile_once_and_equal_the_kernel():
    rng = np.random.default_rng(3)
    f = jm.is_hurwitz
    before = f.jitted._cache_size()
    for _ in range(3):  # the same shapes and static arguments: one compiled copy
        assert bool(f(jnp.asarray(_stable(rng, 5)), rel_margin=1e-12))
    assert f.jitted._cache_size() == before + 1
    # a new static value is a new program; a new shape too
    f(jnp.asarray(_stable(rng, 5)), rel_margin=0.0)
    f(jnp.asarray(_stable(rng, 4)), rel_margin=0.0)
    assert f.jitted._cache_size() == before + 3
    # the jitted copy and the function run op by op give the same answer (here: bits)
    F, Q = jnp.asarray(_stable(rng, 4)), jnp.eye(4)
    X1, ok1 = jm.lyap_sign(F, Q)
    X2, ok2 = jm.lyap_sign.__wrapped__(F, Q)
    np.testing.assert_array_equal(np.asarray(X1), np.asarray(X2))
    assert bool(ok1) and bool(ok2)


def test_traced_calls_inline_the_kernel_itself():
    """Under jit the wrapper adds nothing: the caller's program is the one the undecorated
    function gives (same HLO, hence the same persistent-cache keys as before)."""
    rng = np.random.default_rng(4)
    G = jm.ss(_stable(rng, 3), rng.standard_normal((3, 2)), rng.standard_normal((2, 3)))
    w = jnp.logspace(-1, 1, 5)

    def text(fun):
        return jax.jit(fun).lower(G, w).as_text(debug_info=False)

    assert text(lambda G, w: jm.freqresp(G, w)) == text(lambda G, w: jm.freqresp.__wrapped__(G, w))
    # under vmap (a transformation, no jit) the kernel is traced too: same values as a loop
    Gs = jax.tree_util.tree_map(lambda a: jnp.stack([a, 2.0 * a]), G)
    batched = jax.vmap(lambda g: jm.dcgain(g))(Gs)
    for i in range(2):
        g = jax.tree_util.tree_map(lambda a, i=i: a[i], Gs)
        np.testing.assert_allclose(np.asarray(batched[i]), np.asarray(jm.dcgain(g)), rtol=1e-14)


def test_decorator_keeps_name_doc_and_shape_errors():
    @eager_jit(static_argnames=("k",))
    def scaled(x, k=2):
        """Docstring."""
        if x.ndim != 1:
            raise ValueError(f"x must be a vector, got shape {x.shape}")
        return x * k

    assert scaled.__name__ == "scaled" and scaled.__doc__ == "Docstring."
    np.testing.assert_array_equal(np.asarray(scaled(jnp.arange(3.0), k=3)), [0.0, 3.0, 6.0])
    with pytest.raises(ValueError, match=r"x must be a vector, got shape \(2, 2\)"):
        scaled(jnp.ones((2, 2)))


def test_static_objects_and_foreign_arguments():
    """A static argument may be any hashable object (the weight structure of ``synthesize``);
    a non-array argument elsewhere (a python-control system) keeps the op-by-op call."""
    import dataclasses

    import control

    @dataclasses.dataclass(frozen=True)
    class Gain:
        k: float

    @eager_jit(static_argnames=("g",))
    def apply(x, g):
        return x * g.k

    before = apply.jitted._cache_size()
    np.testing.assert_array_equal(np.asarray(apply(jnp.ones(2), Gain(3.0))), [3.0, 3.0])
    assert apply.jitted._cache_size() == before + 1  # the dataclass did not block the jit

    @dataclasses.dataclass  # mutable, so unhashable: op by op, as without the decorator
    class MutableGain:
        k: float

    np.testing.assert_array_equal(np.asarray(apply(jnp.ones(2), MutableGain(2.0))), [2.0, 2.0])
    assert apply.jitted._cache_size() == before + 1
    G = control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]])
    before = jm.freqresp.jitted._cache_size()
    H = jm.freqresp(G, jnp.array([0.0, 1.0]))  # works as before the decorator, op by op
    np.testing.assert_allclose(np.asarray(H)[:, 0, 0], [1.0, 1.0 / (1.0 + 1j)], rtol=1e-14)
    assert jm.freqresp.jitted._cache_size() == before
