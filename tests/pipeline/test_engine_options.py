"""[mode] engine / search and [selection] limits: validation, defaults, and what they do."""

import numpy as np
import pytest

from jaxmode.moo._mode import MODEConfig
from jaxmode.pipeline._config import (
    UUV_LIMITS,
    ConfigError,
    config_from_dict,
    default_config,
    with_overrides,
)
from jaxmode.pipeline._design import SearchSpace, apply_limits, mode_config, search_space
from jaxmode.pipeline._problem import Problem


def test_defaults_and_overrides():
    cfg = default_config()
    assert cfg.mode.engine == "default" and cfg.mode.search == "auto"
    assert cfg.selection.limits == UUV_LIMITS == (("ts_theta", 10.0), ("overshoot", 30.0))
    sp = with_overrides(cfg, mode={"engine": "spmode"})
    assert sp.mode.engine == "spmode" and sp.selection.limits == UUV_LIMITS
    # each engine's budget where none is set: spMODE the paper's 6 runs × 10 generations
    assert (sp.mode.runs, sp.mode.generations, sp.mode.archive_size) == (6, 10, 50)
    assert (cfg.mode.runs, cfg.mode.generations, cfg.mode.archive_size) == (1, 65, 80)
    back = with_overrides(sp, mode={"engine": "default"})
    assert (back.mode.runs, back.mode.generations, back.mode.archive_size) == (1, 65, 80)
    # a budget the user sets stays, whichever engine runs it
    sp20 = with_overrides(cfg, mode={"engine": "spmode", "generations": 20})
    assert (sp20.mode.runs, sp20.mode.generations) == (6, 20)
    three = with_overrides(with_overrides(cfg, mode={"runs": 3}), mode={"engine": "spmode"})
    assert (three.mode.runs, three.mode.generations) == (3, 10)
    from_file = config_from_dict({"mode": {"engine": "spmode"}})
    assert (from_file.mode.runs, from_file.mode.generations) == (6, 10)
    from_file = config_from_dict({"mode": {"engine": "spmode", "runs": 2}})
    assert (from_file.mode.runs, from_file.mode.generations) == (2, 10)
    # an archive the engine chose, too small for the reduction, is named as the engine's
    wide = config_from_dict({"mode": {"reduce_to": 60}})
    with pytest.raises(ConfigError, match=r"\(50, the 'spmode' engine's default: set mode"):
        with_overrides(wide, mode={"engine": "spmode"})
    off = config_from_dict({"selection": {"limits": {}}})
    assert off.selection.limits == ()
    one = config_from_dict({"selection": {"limits": {"max_du": 5000}}})
    assert one.selection.limits == (("max_du", 5000.0),)
    # a custom plant gets no UUV limits unless it asks for them
    custom = config_from_dict({"plant": {"A": [[-1.0]], "B": [[1.0]], "C": [[1.0]]}})
    assert custom.selection.limits == ()


@pytest.mark.parametrize(
    "raw,message",
    [
        ({"mode": {"engine": "nsga2"}}, "mode.engine: expected one of"),
        ({"mode": {"search": "sqrt"}}, "mode.search: expected one of"),
        ({"selection": {"limits": {"settling": 3}}}, "selection.limits: unknown objective"),
        ({"selection": {"limits": {"ts_theta": "ten"}}}, "selection.limits.ts_theta"),
        ({"selection": {"limits": 3}}, "selection.limits: expected a table"),
    ],
)
def test_bad_values_name_the_key(raw, message):
    with pytest.raises(ConfigError, match=message):
        config_from_dict(raw)


def test_mode_config_per_engine():
    cfg = default_config()
    prob = Problem.from_config(cfg)
    d = mode_config(cfg, prob)
    assert (d.selection, d.adapt, d.bound_rule, d.pop_size) == ("survival", "jde", "midpoint", 80)
    s = mode_config(with_overrides(cfg, mode={"engine": "spmode"}), prob)
    assert s == MODEConfig.paper()  # the paper's algorithm, unchanged


def test_apply_limits_removes_and_names():
    F = np.array(
        [
            [2.5, 0.0, 1e-4, 10.0, 3000.0],
            [25.0, 0.0, 1e-4, 10.0, 3000.0],  # θ too slow
            [2.0, 90.0, 1e-4, 10.0, 3000.0],  # 90 % overshoot
            [12.0, 120.0, 1e-4, 10.0, 3000.0],  # both: the first limit is named
            [10.0, 30.0, 1e-4, 10.0, 3000.0],  # on the limits: kept
        ]
    )
    removed, within = apply_limits(F, UUV_LIMITS)
    assert removed == ((1, "ts_theta"), (2, "overshoot"), (3, "ts_theta"))
    assert within.tolist() == [True, False, False, False, True]
    assert apply_limits(F, ())[1].all()


def test_log_search_space_round_trip_keeps_user_bounds():
    lo, hi = np.zeros(3), np.array([500.0, 10.0, 1.0])
    sp = SearchSpace(True, lo, hi)
    zl, zh = sp.bounds()
    np.testing.assert_allclose(sp.to_user(zl), lo, atol=1e-12)
    np.testing.assert_allclose(sp.to_user(zh), hi, rtol=1e-12)
    theta = np.array([0.7, 3.0, 0.5])
    np.testing.assert_allclose(sp.to_user(np.log(theta + sp.shift)), theta, rtol=1e-12)
    lin = SearchSpace(False, lo, hi)
    assert lin.to_user(theta) is theta and lin.bounds() == (lo, hi)
    # the initial population: a draw uniform in the engine's box becomes the same draw
    # uniform in the user's box (log search starts where a linear search starts)
    u = np.random.default_rng(0).uniform(size=(200, 3))
    z = sp.initial(zl + u * (zh - zl))
    np.testing.assert_allclose(sp.to_user(np.asarray(z)), lo + u * (hi - lo), rtol=1e-9, atol=1e-12)
    assert lin.initial(u) is u
    # "auto": log where the lower bound is >= 0, linear elsewhere (a negative lower bound)
    lo2, hi2 = np.array([0.0, -2.0, 1.0]), np.array([500.0, 2.0, 10.0])
    cfg = default_config()
    prob = type("P", (), {"bounds": (lo2, hi2)})()
    auto = search_space(with_overrides(cfg, mode={"search": "auto"}), prob)
    assert auto.mask.tolist() == [True, False, True]
    zl2, zh2 = auto.bounds()
    assert zl2[1] == -2.0 and zh2[1] == 2.0 and np.isclose(zl2[2], np.log(1.0 + 9e-5))
    th2 = np.array([[3.0, -1.5, 7.0]])
    z2 = np.where(auto.mask, np.log(np.where(auto.mask, th2 + auto.shift, 1.0)), th2)
    np.testing.assert_allclose(auto.to_user(z2), th2, rtol=1e-12)
    z2u = np.asarray(auto.initial(zl2 + u * (zh2 - zl2)))
    np.testing.assert_allclose(auto.to_user(z2u), lo2 + u * (hi2 - lo2), rtol=1e-9, atol=1e-12)
    with pytest.raises(ValueError, match="needs weights.lower >= 0"):
        search_space(with_overrides(cfg, mode={"search": "log"}), prob)


def test_reuse_chunk_of_a_design_serves_other_sizes():
    """`jaxmode refine` registers the design's chunk (6 × 80 trials: 30 chunks of 16 rows)
    so that a single target, a front of 547 and the search's batches of 80 all run that one
    program (from the persistent cache) instead of compiling a size of 8 for the target."""
    import jax.numpy as jnp

    prob = Problem.from_config(default_config())
    assert prob.reuse_chunk_of(6 * 80) == 16
    for pop, n_chunks in ((1, 1), (80, 5), (547, 35)):
        chunks, n = prob._chunks(jnp.zeros((pop, 12)))
        assert n == pop and len(chunks) == n_chunks
        assert {c.shape[0] for c in chunks} == {16}
    assert prob._compiled_sizes == {16}


def test_the_kept_tells_are_bounded_least_recently_used_first(monkeypatch):
    # a process that sweeps many engine settings must not keep every compiled tell
    from collections import OrderedDict

    from jaxmode.pipeline import _design

    monkeypatch.setattr(_design, "_COMPILED_TELLS", OrderedDict())
    cap = _design._COMPILED_TELLS_MAX
    for i in range(cap):
        _design._keep_tell(("k", i), f"program {i}")
    assert _design._kept_tell(("k", 0)) == "program 0"  # used: now the most recent
    _design._keep_tell(("k", cap), f"program {cap}")
    assert len(_design._COMPILED_TELLS) == cap
    assert _design._kept_tell(("k", 1)) is None  # the least recently used went
    assert _design._kept_tell(("k", 0)) == "program 0"
    assert _design._kept_tell(("k", cap)) == f"program {cap}"
