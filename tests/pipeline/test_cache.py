"""The persistent compilation cache (jaxmode.pipeline._cache) and its command-line switch."""

import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxmode as jm
from jaxmode import cli
from jaxmode.pipeline import _cache
from jaxmode.pipeline._report import _cache_line


@pytest.fixture
def restore_cache():
    """Tests here move the process-wide cache; put the session's back afterwards."""
    before = jax.config.jax_compilation_cache_dir
    yield
    if before:
        jm.enable_cache(before)
    else:
        jm.disable_cache()


def test_default_folder_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.delenv(_cache.ENV_DIR, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert _cache.default_cache_dir() == tmp_path / "xdg" / "jaxmode"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert str(_cache.default_cache_dir()) == os.path.expanduser("~/.cache/jaxmode")
    monkeypatch.setenv(_cache.ENV_DIR, str(tmp_path / "mine"))
    assert _cache.default_cache_dir() == tmp_path / "mine"
    for on in ("1", "true", "YES"):
        monkeypatch.setenv(_cache.ENV_OFF, on)
        assert _cache.disabled_by_env()
    monkeypatch.setenv(_cache.ENV_OFF, "0")
    assert not _cache.disabled_by_env()


def test_enable_use_and_disable(tmp_path, restore_cache):
    info = jm.enable_cache(tmp_path / "c", min_compile_seconds=0.0)
    assert info.enabled and info.path == str(tmp_path / "c") and (info.hits, info.misses) == (0, 0)
    x = jnp.arange(5.0)
    jax.jit(lambda v: jnp.cumsum(jnp.sin(v)) * 3.0)(x).block_until_ready()
    jax.jit(lambda v: jnp.cumsum(jnp.sin(v)) * 3.0)(x).block_until_ready()  # same program
    info = jm.cache_info()
    assert info.misses >= 1 and info.hits >= 1  # a new jit of the same program: from disk
    assert any(p.name.endswith("-cache") for p in (tmp_path / "c").iterdir())
    off = jm.disable_cache()
    assert not off.enabled and off.path is None
    assert "every program was compiled" in _cache_line(off.to_dict())
    assert "loaded from disk" in _cache_line(info.to_dict())


def test_bad_folders_and_limits_are_named(tmp_path, restore_cache):
    f = tmp_path / "file"
    f.write_text("")
    with pytest.raises(ValueError, match="exists and is not a folder"):
        jm.enable_cache(f)
    with pytest.raises(ValueError, match="cannot create the cache folder"):
        jm.enable_cache(f / "below")
    with pytest.raises(ValueError, match="max_bytes"):
        jm.enable_cache(tmp_path, max_bytes=0)
    with pytest.raises(ValueError, match="min_compile_seconds"):
        jm.enable_cache(tmp_path, min_compile_seconds=float("nan"))


def test_cli_switch_and_environment(tmp_path, monkeypatch, restore_cache):
    jm.disable_cache()
    monkeypatch.setenv(_cache.ENV_DIR, str(tmp_path / "cli"))
    monkeypatch.setenv(_cache.ENV_OFF, "1")
    cli._setup_cache(True)
    assert not jm.cache_info().enabled  # the environment wins
    monkeypatch.delenv(_cache.ENV_OFF)
    cli._setup_cache(False)  # --no-cache
    assert not jm.cache_info().enabled
    cli._setup_cache(True)
    assert jm.cache_info().path == str(tmp_path / "cli") and jm.cache_info().store_stages


def test_a_second_process_loads_instead_of_compiling(tmp_path):
    """Two processes, one program: the second one finds it on disk (JAX keys it by the
    program, so nothing stale can be loaded)."""
    prog = textwrap.dedent(
        """
        import jax, jax.numpy as jnp
        import jaxmode as jm
        jm.enable_cache(min_compile_seconds=0.0)
        f = jax.jit(lambda x: jnp.linalg.norm(jnp.cumprod(x + 1.0)))
        f(jnp.arange(7.0)).block_until_ready()
        i = jm.cache_info()
        print(i.hits, i.misses)
        """
    )
    env = {**os.environ, _cache.ENV_DIR: str(tmp_path / "shared")}
    env.pop(_cache.ENV_OFF, None)
    runs = [
        subprocess.run([sys.executable, "-c", prog], env=env, capture_output=True, text=True)
        for _ in range(2)
    ]
    for r in runs:
        assert r.returncode == 0, r.stderr
    (h1, m1), (h2, m2) = (map(int, r.stdout.split()) for r in runs)
    assert m1 >= 1 and h2 >= 1 and m2 == 0


def test_stored_stage_writes_loads_and_survives_a_damaged_file(tmp_path, restore_cache):
    """A stage is exported once, loaded by the next instance, re-exported when its file is
    damaged (unreadable, or readable with a broken program inside), and never stored without
    a fingerprint or with the cache off; the answers are the jitted stage's, bit for bit."""
    from jaxmode.pipeline import _exported

    jm.enable_cache(tmp_path / "c", min_compile_seconds=0.0, store_stages=True)

    def kernel(x, y):
        return {"s": jnp.cumsum(jnp.sin(x) * y["a"]), "n": jnp.sum(x**2)}

    jitted = jax.jit(kernel)
    args = (jnp.linspace(0.0, 2.0, 9), {"a": jnp.asarray(3.0)})
    want = jitted(*args)

    def same(out):
        return jax.tree_util.tree_all(
            jax.tree.map(lambda a, b: bool(jnp.array_equal(a, b)), out, want)
        )

    def run(name="k", fp="fp"):
        _exported._LOADED.clear()  # a new process, as far as the store can tell
        c0 = _exported.stored_counts()
        out = _exported.StoredStage(name, jitted, fp)(*args)
        c1 = _exported.stored_counts()
        return out, c1["written"] - c0["written"], c1["loaded"] - c0["loaded"]

    folder = tmp_path / "c" / _exported.SUBDIR
    out, written, loaded = run()
    files = sorted(folder.glob("k-*.bin"))
    assert same(out) and (written, loaded) == (1, 0) and len(files) == 1
    assert not list(folder.glob("*.tmp"))
    out, written, loaded = run()
    assert same(out) and (written, loaded) == (0, 1)
    files[0].write_bytes(b"not a program")
    out, written, loaded = run()
    assert same(out) and (written, loaded) == (1, 0)
    # a valid container whose program bytes are damaged: found when lowering, then replaced
    blob = bytearray(files[0].read_bytes())
    mid = len(blob) // 2
    blob[mid : mid + 64] = bytes(64)
    files[0].write_bytes(bytes(blob))
    out, written, loaded = run()
    assert same(out) and written + loaded == 1
    out, written, loaded = run()
    assert same(out) and (written, loaded) == (0, 1)
    # another fingerprint (other static settings) is another key; None stores nothing
    assert run(fp="other")[1] == 1 and len(list(folder.glob("k-*.bin"))) == 2
    out, written, loaded = run("k2", None)
    assert same(out) and (written, loaded) == (0, 0) and not list(folder.glob("k2-*.bin"))
    jm.enable_cache(tmp_path / "c", min_compile_seconds=0.0)  # store_stages off (default)
    assert run()[1:] == (0, 0)
    jm.disable_cache()
    out, written, loaded = run()
    assert same(out) and (written, loaded) == (0, 0)


@pytest.fixture
def compiles():
    """A counter of the XLA compiles (and compilation-cache hits) JAX does from now on."""
    from jax._src import dispatch

    seen = []

    def on_duration(event, _secs, **_kw):
        if event == dispatch.BACKEND_COMPILE_EVENT:
            seen.append(event)

    def on_event(event, **_kw):
        if event == "/jax/compilation_cache/cache_hits":
            seen.append(event)

    jax.monitoring.register_event_duration_secs_listener(on_duration)
    jax.monitoring.register_event_listener(on_event)
    yield seen
    jax.monitoring.unregister_event_duration_listener(on_duration)
    jax.monitoring.unregister_event_listener(on_event)


def test_a_prepared_stage_is_compiled_before_its_first_call(tmp_path, restore_cache, compiles):
    """``StoredStage.prepare`` traces and lowers here and returns the compile; once that has
    run (in another thread, as a first generation runs it), the first call compiles nothing
    and gives the jitted stage's answer, with the store off and on (written once, loaded by
    a new process); a damaged stored file makes the compile a no-op and the first call
    replaces the file, as it would have without ``prepare``."""
    from concurrent.futures import ThreadPoolExecutor

    from jaxmode.pipeline import _exported

    def make_kernel():  # a new function each time: JAX keeps its traces and programs per one
        def kernel(x, y):
            return {"s": jnp.cumsum(jnp.cos(x) * y["a"]), "n": jnp.sum(x**3)}

        return jax.jit(kernel)

    args = (jnp.linspace(0.0, 3.0, 11), {"a": jnp.asarray(2.0)})
    want = jax.tree.map(np.asarray, make_kernel()(*args))

    def run(stage):
        """(answer equal to want, compiles by prepare's function, compiles by the call)"""
        finish = stage.prepare(*args)
        n0 = len(compiles)
        with ThreadPoolExecutor(1) as pool:
            assert pool.submit(finish).result() is None
        n1 = len(compiles)
        out = jax.block_until_ready(stage(*args))
        n2 = len(compiles)
        same = all(np.array_equal(out[k], want[k]) for k in want)
        return same, n1 - n0, n2 - n1

    jm.disable_cache()
    assert run(_exported.StoredStage("p", make_kernel(), "fp")) == (True, 1, 0)
    jm.enable_cache(tmp_path / "c", min_compile_seconds=0.0, store_stages=True)

    def counted(name="p"):
        _exported._LOADED.clear()  # a new process, as far as the store can tell
        c0 = _exported.stored_counts()
        got = run(_exported.StoredStage(name, make_kernel(), "fp"))
        c1 = _exported.stored_counts()
        return (*got, c1["written"] - c0["written"], c1["loaded"] - c0["loaded"])

    same, by_prepare, by_call, written, loaded = counted()
    assert same and by_prepare >= 1 and by_call == 0 and (written, loaded) == (1, 0)
    same, by_prepare, by_call, written, loaded = counted()  # a second process: loaded
    assert same and by_prepare >= 1 and by_call == 0 and (written, loaded) == (0, 1)
    for f in (tmp_path / "c" / _exported.SUBDIR).glob("p-*.bin"):
        f.write_bytes(b"damaged")
    same, by_prepare, by_call, written, loaded = counted()
    assert same and by_prepare == 0 and by_call >= 1 and (written, loaded) == (1, 0)


def test_stored_stage_shapes_come_from_the_stored_program(tmp_path, restore_cache):
    """``StoredStage.eval_shape`` gives :func:`jax.eval_shape`'s answer; once the stage is
    stored, a new process gets it from the file without tracing the kernel (the synthesis's
    output shapes cost 3–4 s of a second design's first generation when traced)."""
    from jaxmode.pipeline import _exported

    traces = []

    def make_kernel():  # a new function each time: JAX keeps traces per function object
        def kernel(x, y):
            traces.append(1)  # runs once per trace
            return {"s": jnp.outer(x, y["a"]), "n": jnp.sum(x**2).astype(jnp.float32)}

        return kernel

    args = (jnp.linspace(0.0, 2.0, 5), {"a": jnp.arange(3.0)})

    def shapes(tree):
        return jax.tree.map(lambda a: (a.shape, str(a.dtype)), tree)

    want = shapes(jax.eval_shape(make_kernel(), *args))
    traces.clear()

    def stage():  # a new process: nothing loaded, no jit cache of the kernel
        _exported._LOADED.clear()
        return _exported.StoredStage("shapes", jax.jit(make_kernel()), "fp")

    jm.enable_cache(tmp_path / "c", min_compile_seconds=0.0, store_stages=True)
    assert shapes(stage().eval_shape(*args)) == want and len(traces) == 1  # none stored: traced
    stage()(*args)  # exports (traces) and writes the program
    traces.clear()
    got = shapes(stage().eval_shape(*args))
    assert got == want and not traces
    assert got == {"n": ((), "float32"), "s": ((5, 3), "float64")}
    for f in (tmp_path / "c" / _exported.SUBDIR).glob("shapes-*.bin"):
        f.write_bytes(b"damaged")
    assert shapes(stage().eval_shape(*args)) == want and len(traces) == 1  # traced instead
    jm.disable_cache()
    traces.clear()
    assert shapes(stage().eval_shape(*args)) == want and len(traces) == 1


def test_stored_stage_compiles_with_its_compiler_options(tmp_path, restore_cache):
    """A stage made with XLA options (the ν-gap's fusion emitters) is exported, loaded and
    compiled with the same ones. An option XLA does not know fails that compile, so the store
    keeps nothing and runs the jitted stage: the options do reach the loader's compile."""
    from jaxmode.pipeline import _exported

    jm.enable_cache(tmp_path / "c", min_compile_seconds=0.0, store_stages=True)
    x = jnp.linspace(0.0, 1.0, 7)
    jitted = jax.jit(lambda v: jnp.cos(v) * v)
    want = jitted(x)

    def run(name, opts):
        _exported._LOADED.clear()  # a new process, as far as the store can tell
        c0 = _exported.stored_counts()
        out = _exported.StoredStage(name, jitted, "fp", opts)(x)
        c1 = _exported.stored_counts()
        assert jnp.array_equal(out, want)
        return c1["written"] - c0["written"], c1["loaded"] - c0["loaded"]

    ok = {"xla_cpu_use_fusion_emitters": True}
    assert run("opt", ok) == (1, 0)
    assert run("opt", ok) == (0, 1)
    assert run("bad", {"xla_no_such_option_here": True}) == (0, 0)


def test_static_fingerprints_refuse_what_pickles_by_name():
    """Plain settings give one hash per value; a user's function (pickled by its name only,
    so an edited body would keep the key) or a foreign object gives None (not stored)."""
    from jaxmode.pipeline._exported import static_fingerprint
    from jaxmode.pipeline._problem import Problem

    p = Problem.from_config()
    fp = static_fingerprint(p.weights, p.factor, p.track, p.sim, p.gamma_max, True)
    assert fp is not None
    assert fp == static_fingerprint(p.weights, p.factor, p.track, p.sim, p.gamma_max, True)
    assert fp != static_fingerprint(p.weights, p.factor, p.track, p.sim, 2.5, True)
    assert static_fingerprint(jm.CustomWeights(_module_level_weights, 2, 1, 1)) is None
    assert static_fingerprint(lambda: 0) is None
    assert static_fingerprint(object()) is None


def _module_level_weights(theta):  # pragma: no cover - only its pickle matters
    return theta
