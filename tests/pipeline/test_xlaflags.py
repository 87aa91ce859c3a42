"""enable_fast_compile: when it adds XLA's flag, when it leaves XLA_FLAGS alone, and that a
process it configured computes (XLA aborts on a flag it does not know, so this is the check
that the flag exists in the installed jaxlib)."""

import os
import subprocess
import sys

import jax
import numpy as np
import pytest

import jaxmode as jm
from jaxmode.pipeline import _xlaflags
from jaxmode.pipeline._xlaflags import ENV_OFF, FLAG


@pytest.fixture
def fresh(monkeypatch):
    """This process as if JAX had not started yet, with no XLA_FLAGS (both restored after)."""
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    monkeypatch.delenv(ENV_OFF, raising=False)
    monkeypatch.setattr(_xlaflags, "_backends_initialized", lambda: False)
    monkeypatch.setattr(_xlaflags, "_jaxlib_series", lambda: min(_xlaflags.CHECKED_JAXLIB))
    return monkeypatch


def test_adds_the_flag_once_before_the_first_computation(fresh):
    fresh.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
    assert jm.enable_fast_compile() is True
    assert jm.enable_fast_compile() is True  # idempotent
    assert os.environ["XLA_FLAGS"] == f"--xla_force_host_platform_device_count=2 {FLAG}"
    on, why = jm.fast_compile_reason()
    assert on and why == "XLA_FLAGS selects them"


def test_leaves_xla_flags_alone_when_it_cannot_or_must_not_act(fresh):
    fresh.setenv(ENV_OFF, "1")
    assert jm.enable_fast_compile() is False and "XLA_FLAGS" not in os.environ
    assert jm.fast_compile_reason() == (False, f"${ENV_OFF} is set")
    fresh.delenv(ENV_OFF)

    # the user's own setting wins, whichever value; the last occurrence counts, as in XLA
    fresh.setenv("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=true")
    assert jm.enable_fast_compile() is False
    assert os.environ["XLA_FLAGS"] == "--xla_cpu_use_fusion_emitters=true"
    fresh.setenv("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=true --xla_cpu_use_fusion_emitters=0")
    assert jm.enable_fast_compile() is True
    fresh.delenv("XLA_FLAGS")

    # too late: XLA read XLA_FLAGS when the backends started
    fresh.setattr(_xlaflags, "_backends_initialized", lambda: True)
    assert jm.enable_fast_compile() is False and "XLA_FLAGS" not in os.environ
    fresh.setattr(_xlaflags, "_backends_initialized", lambda: False)

    # a jaxlib series the flag was not checked in (an unknown flag would abort the process)
    fresh.setattr(_xlaflags, "_jaxlib_series", lambda: (9, 0))
    assert jm.enable_fast_compile() is False and "XLA_FLAGS" not in os.environ
    assert "jaxlib 9.0" in jm.fast_compile_reason()[1]


def test_a_configured_process_computes_with_the_flag():
    """In a jaxlib series of CHECKED_JAXLIB the flag is set and XLA accepts it; in another
    one (a newer jax installed by a fresh clone) nothing is set and the run is unchanged."""
    checked = _xlaflags._jaxlib_series() in _xlaflags.CHECKED_JAXLIB
    env = {k: v for k, v in os.environ.items() if k not in {"XLA_FLAGS", ENV_OFF}}
    code = (
        "import os, jax.numpy as jnp, jaxmode as jm\n"
        "first = jm.enable_fast_compile()\n"
        "x = float(jnp.sum(jnp.arange(4.0) ** 2))\n"
        "print(first, jm.enable_fast_compile(), x, os.environ.get('XLA_FLAGS', '-'))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    if checked:
        assert out.stdout.split() == ["True", "True", "14.0", FLAG]
    else:
        assert out.stdout.split()[:3] == ["False", "False", "14.0"]
    # and the real probe: this test process has computed, so its backends are up
    jax.numpy.ones(1).block_until_ready()
    assert _xlaflags._backends_initialized()


def test_fusion_emitter_override_only_where_the_elemental_ones_are_on(monkeypatch):
    """The dense ν-gap stage asks for XLA's fusion emitters back only in a process that
    selected the elemental ones (else there is nothing to override), and the Problem passes
    the option to that stage alone; the zoomed ν-gap (the default grid) keeps the elemental
    ones, which compile and run it faster."""
    monkeypatch.setattr(_xlaflags, "fast_compile_reason", lambda: (True, "XLA_FLAGS selects them"))
    # the suite's own XLA_FLAGS set LLVM's level (conftest.SUITE_OPT_LEVEL); a user's do not
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=false")
    monkeypatch.delenv(_xlaflags.ENV_OFF, raising=False)
    assert _xlaflags.fusion_emitter_options() == {"xla_cpu_use_fusion_emitters": True}
    from jaxmode.pipeline._problem import Problem

    def options(prob):
        return [(s.name, s.compiler_options) for s in prob._stored_stages]

    dense = Problem.from_config(omega=np.logspace(-3.0, 4.0, 64))
    assert dense.data.zoom is None
    low = _xlaflags.low_opt_options()
    assert low == {"xla_backend_optimization_level": 1}  # CPU, no override by the user
    assert options(dense) == [
        ("synthesis", low),
        ("margin", low),
        ("nugap", {"xla_cpu_use_fusion_emitters": True}),
        ("simulation", None),
        ("ess", low),
        ("merge", None),
    ]
    zoomed = Problem.from_config()
    assert zoomed.data.zoom is not None
    assert options(zoomed) == [(n, None if n == "nugap" else o) for n, o in options(dense)]
    monkeypatch.setattr(_xlaflags, "fast_compile_reason", lambda: (False, "$X is set"))
    assert _xlaflags.fusion_emitter_options() == {}


def test_low_opt_options_yield_to_the_user(monkeypatch):
    """LLVM level 1 for the synthesis stage unless the user keeps XLA's defaults or sets the
    level in XLA_FLAGS (read per call, so a Problem built afterwards follows)."""
    monkeypatch.delenv(_xlaflags.ENV_OFF, raising=False)
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=false")
    assert _xlaflags.low_opt_options() == {"xla_backend_optimization_level": 1}
    monkeypatch.setenv("XLA_FLAGS", "--xla_backend_optimization_level=3")
    assert _xlaflags.low_opt_options() == {}
    monkeypatch.delenv("XLA_FLAGS")
    monkeypatch.setenv(_xlaflags.ENV_OFF, "1")
    assert _xlaflags.low_opt_options() == {}
