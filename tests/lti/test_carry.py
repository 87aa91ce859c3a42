"""batched_like: the value unchanged, a loop body batched once under vmap (lti/_carry.py)."""

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax._src.interpreters import batching

from jaxmode.lti._carry import batched_like


def test_the_value_is_unchanged_whatever_the_refs_hold():
    x = jnp.arange(6.0).reshape(2, 3)
    for refs in [(), (jnp.nan,), (jnp.inf, jnp.zeros(0)), (jnp.array([[1.0, jnp.nan]]), 3)]:
        got = batched_like(x, *refs)
        assert got.dtype == x.dtype and np.array_equal(got, x)
    assert batched_like(True, jnp.nan).dtype == jnp.bool_
    assert int(batched_like(0, 1.0)) == 0
    # under vmap: batched like the ref, the same value in every row
    rows = jax.vmap(lambda r: batched_like(x, r))(jnp.array([1.0, jnp.nan, -jnp.inf]))
    assert rows.shape == (3, 2, 3) and np.array_equal(rows, np.broadcast_to(x, (3, 2, 3)))


@pytest.fixture
def batch_passes(monkeypatch):
    """How often vmap batched each loop body (by the body's equation count): every pass is a
    full re-trace of the body (jax's scan and while batching rules, jax 0.10.2)."""
    seen: dict[int, int] = {}
    keys: set = set()
    inner = batching._batch_jaxpr_axes  # cached: count the calls it does not serve from it

    def counted(closed, axis_data, in_axes, out_axes):
        key = (id(closed), axis_data, tuple(in_axes), tuple(out_axes))
        if key not in keys:
            keys.add(key)
            seen[len(closed.jaxpr.eqns)] = seen.get(len(closed.jaxpr.eqns), 0) + 1
        return inner(closed, axis_data, in_axes, out_axes)

    monkeypatch.setattr(batching, "_batch_jaxpr_axes", counted)
    return seen


@pytest.mark.parametrize("loop", ["fori", "while"])
def test_a_batched_start_batches_the_loop_body_once(batch_passes, loop):
    """A loop whose carries start as constants and come out batched is batched two or three
    times (the fixpoint's passes; a while loop with a batched stop once more for the counter);
    started with batched_like of the data, once — with the same answers. If a jax release
    changes its batching rules, this says so."""

    def kernel(a, start):
        c0 = (start(jnp.zeros(3), a), start(-jnp.inf, a), start(0, a))

        def body(c):
            s, best, k = c
            s = jnp.sin(s + a) * jnp.cos(a) + jnp.exp(-jnp.abs(s)) * a
            return s, jnp.maximum(best, jnp.max(s)), k + 1

        if loop == "fori":
            return jax.lax.fori_loop(0, 4, lambda _, c: body(c), c0)
        # a stop that depends on the sample (batched), as the Riccati sign iterations have
        return jax.lax.while_loop(lambda c: c[2] < 3 + (a > 0.5), body, c0)

    a = jnp.linspace(0.1, 0.9, 5)
    plain = lambda x, _: x  # noqa: E731
    passes = {}
    outs = {}
    for name, start in (("plain", plain), ("batched", batched_like)):
        f = jax.jit(jax.vmap(lambda v, s=start: kernel(v, s)))
        batch_passes.clear()
        traced = f.trace(a)
        passes[name] = batch_passes[max(batch_passes)]  # the body (the cond is smaller)
        outs[name] = traced.lower().compile()(a)
    assert passes["batched"] == 1 and passes["plain"] >= 2, passes
    want = [kernel(v, plain) for v in a]
    for name, got in outs.items():
        for i in range(len(a)):
            assert jax.tree_util.tree_all(
                jax.tree.map(lambda g, w, i=i: bool(jnp.array_equal(g[i], w)), got, want[i])
            ), name


def test_the_compiled_program_is_the_one_without_it():
    """XLA folds the predicate away: the vmapped loop compiles to the same instructions with
    batched_like starts as with constant ones (only the trace is shorter)."""

    def kernel(a, start):
        def body(_, c):
            s, best = c
            s = jnp.tanh(s * a + 1.0)
            return s, jnp.maximum(best, jnp.sum(s))

        return jax.lax.fori_loop(0, 5, body, (start(jnp.zeros(4), a), start(-jnp.inf, a)))

    def instructions(start):
        f = jax.jit(jax.vmap(lambda v: kernel(v, start)))
        text = f.lower(jnp.linspace(0.0, 1.0, 6)).compile().as_text()
        lines = [ln for ln in text.splitlines() if " = " in ln]
        # names, metadata and stack frames differ between any two compiles: drop them
        norm = [re.sub(r"%[\w.\-]+", "%v", re.sub(r", metadata=\{[^}]*\}", "", ln)) for ln in lines]
        return sorted(norm)

    assert instructions(batched_like) == instructions(lambda x, _: x)
