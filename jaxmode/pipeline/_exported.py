"""Population stages stored on disk as serialized programs, so a second process skips tracing.

JAX's persistent compilation cache (:mod:`jaxmode.pipeline._cache`) stores the compiled
executables, but a cache hit still traces the Python kernels to a jaxpr and lowers them to
StableHLO before it can look the executable up: for the UUV's stages about 4 s of tracing and
3 s of lowering on two cores, most of a second ``jaxmode design``'s first generation. Here
each stage, the first time it meets a set of argument shapes, is exported
(:func:`jax.export.export`) and its serialized StableHLO written beside the compilation
cache; a later process deserializes it and calls it, which needs no tracing of the kernels
(and the compilation cache then serves the executable).

A stored program is used only when everything that went into it matches. Its file name is a
hash of

* the stage's name and a fingerprint of the static values the kernel closes over (the
  pickled weight structure, controller factor, tracked outputs, simulation settings, γ limit);
  only plain values qualify (numbers, arrays, jaxmode's own dataclasses and NamedTuples of
  them): a user's weight function pickles by name only, so a Problem with ``CustomWeights``
  is never stored,
* the argument shapes and dtypes (the values are arguments, not constants),
* the jax, jaxlib and numpy versions, the platform and device kind, the x64, matmul precision,
  dtype promotion and shardy settings,
* the bytes of every source file of the ``jaxmode`` package (any code change gives new keys).

It is active only while the compilation cache is enabled with ``store_stages=True`` (the
command line's default; the library after ``jaxmode.enable_cache(store_stages=True)``) in a
local folder, on one device, with no
``jax_default_device`` set. A stored program is deserialized, lowered and compiled inside the
loader; any failure there (a damaged or foreign file) removes the file and exports afresh,
and any failure to export or write runs the ordinary jitted stage, so the results never
depend on the store: the stored program is the same StableHLO the jitted stage compiles.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import pickle
import secrets
import sys
import threading
from collections.abc import Callable
from functools import cache
from pathlib import Path

import jax
import jax.numpy as jnp
import jaxlib
import numpy as np

from ._cache import cache_info

#: Subfolder of the compilation cache that holds the serialized stages.
SUBDIR = "exported"
#: Most files kept in it (the most recently used); 12–200 kB each for the UUV's stages.
MAX_FILES = 400

_counts = {"loaded": 0, "written": 0}
#: Calls loaded or exported in this process, by key (shared by every Problem).
_LOADED: dict[str, Callable] = {}
#: One lock per key, held while that stage is loaded or exported and its file written: two
#: threads never load the same program, and different stages load side by side.
_LOCKS: dict[str, threading.Lock] = {}
_LOCKS_LOCK = threading.Lock()


def _lock(key: str) -> threading.Lock:
    with _LOCKS_LOCK:
        return _LOCKS.setdefault(key, threading.Lock())


@cache
def _source_digest() -> str | None:
    """Hash of every ``.py`` file of the installed ``jaxmode`` package (computed once per
    process); None, which turns the store off, if a file cannot be read."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    try:
        for path in sorted(root.rglob("*.py")):
            if path.name.startswith(".") or not path.is_file():  # editor lock files
                continue
            h.update(str(path.relative_to(root)).encode())
            h.update(path.read_bytes())
    except OSError:
        return None
    return h.hexdigest()


_SCALARS = (bool, int, float, complex, str, bytes, type(None))


def _plain(v) -> bool:
    """True when ``v`` is made only of values whose pickle is their whole content.

    Scalars, strings, numpy arrays and tuples/lists/dicts of them, and the dataclasses and
    NamedTuples of jaxmode's own modules (whose code the source digest covers) made of them.
    Anything else — a user's function (pickled by name only, so an edited body would keep its
    key), a class or an object from another module — is refused.
    """
    if isinstance(v, _SCALARS):
        return True
    if isinstance(v, np.ndarray | np.generic):
        return v.dtype != object
    if isinstance(v, jax.Array):
        return True
    mod = type(v).__module__ or ""
    if isinstance(v, tuple) and (type(v) is tuple or mod.startswith("jaxmode.")):
        return all(_plain(x) for x in v)
    if type(v) is list:
        return all(_plain(x) for x in v)
    if type(v) is dict:
        return all(_plain(k) and _plain(x) for k, x in v.items())
    if dataclasses.is_dataclass(v) and not isinstance(v, type) and mod.startswith("jaxmode."):
        return all(_plain(getattr(v, f.name)) for f in dataclasses.fields(v))
    return False


def static_fingerprint(*values) -> str | None:
    """Hash of the static values a kernel closes over, or None (do not store) unless each is
    :func:`_plain` (so that equal hashes mean equal values, hence the same program)."""
    if not all(_plain(v) for v in values):
        return None
    try:
        return hashlib.sha256(pickle.dumps(values, protocol=4)).hexdigest()
    except Exception:  # noqa: BLE001 - an unpicklable static just means: do not store
        return None


_registered: set = set()


def _register_namedtuples() -> None:
    """Make every NamedTuple of the loaded ``jaxmode`` modules serializable in a pytree.

    :func:`jax.export.Exported.serialize` stores the input and output tree structures and
    accepts only registered node types; ours are NamedTuples (``SS``, ``ProblemData``,
    ``Synthesis``, …), registered under their module-qualified names, the same in every
    process that imports the same modules.
    """
    for mod in [m for name, m in sorted(sys.modules.items()) if name.startswith("jaxmode.")]:
        for obj in list(vars(mod).values()):
            if not (isinstance(obj, type) and issubclass(obj, tuple) and hasattr(obj, "_fields")):
                continue
            if obj in _registered or not obj.__module__.startswith("jaxmode."):
                continue
            try:
                jax.export.register_namedtuple_serialization(
                    obj, serialized_name=f"{obj.__module__}.{obj.__qualname__}"
                )
            except ValueError:  # registered before (by another import path)
                pass
            _registered.add(obj)


def _signature(args) -> tuple:
    """Tree structure, shapes and dtypes of ``args`` (what the stored program depends on)."""
    leaves, tree = jax.tree_util.tree_flatten(args)
    return (str(tree), tuple((tuple(jnp.shape(x)), str(jnp.result_type(x))) for x in leaves))


class StoredStage:
    """A jitted stage that loads (or writes) its serialized program per argument signature.

    Parameters
    ----------
    name : str
        The stage's name (part of the key).
    jitted : callable
        The ``jax.jit`` function; it is what runs whenever the store is not active.
    fingerprint : str or None
        :func:`static_fingerprint` of the values ``jitted`` closes over; None disables the
        store for this stage.
    compiler_options : dict, optional
        The XLA options ``jitted`` was made with (``jax.jit(..., compiler_options=...)``); a
        loaded program is compiled with the same ones. They are not part of the file's key:
        the stored StableHLO does not depend on them (the compilation cache's key does).
    """

    def __init__(
        self,
        name: str,
        jitted: Callable,
        fingerprint: str | None,
        compiler_options: dict | None = None,
    ):
        self.name, self.jitted, self.fingerprint = name, jitted, fingerprint
        self.compiler_options = compiler_options or None

    def _folder(self) -> Path | None:
        """The store's folder while it is active for this stage, else None."""
        info = cache_info()
        if (
            self.fingerprint is None
            or not (info.enabled and info.store_stages)
            or "://" in str(info.path)  # a remote compilation cache: no local folder
            or jax.device_count() != 1
            or jax.config.jax_default_device is not None
            or _source_digest() is None
        ):
            return None
        return Path(info.path) / SUBDIR

    def eval_shape(self, *args):
        """The output shapes and dtypes for ``args`` (:func:`jax.eval_shape` of the stage),
        read from the stored program where there is one, so that, unlike
        :func:`jax.eval_shape`, a second process does not trace the kernel for them (the
        UUV's synthesis: 3–4 s). Loads, compiles and writes nothing."""
        folder = self._folder()
        if folder is not None:
            key = self._key(_signature(args))
            try:
                _register_namedtuples()
                exp = jax.export.deserialize(
                    bytearray((folder / f"{self.name}-{key}.bin").read_bytes())
                )
                leaves = [jax.ShapeDtypeStruct(a.shape, a.dtype) for a in exp.out_avals]
                return jax.tree_util.tree_unflatten(exp.out_tree, leaves)
            except Exception:  # noqa: BLE001 - none stored, or a damaged file: trace instead
                pass
        return jax.eval_shape(self.jitted, *args)

    def __call__(self, *args):
        folder = self._folder()
        if folder is None:
            return self.jitted(*args)
        # every argument committed to the one device: the loaded call is compiled for one
        # placement, and a population from ``ask`` (committed) after an initial one (not)
        # would otherwise compile it twice
        args = jax.device_put(args, jax.devices()[0])
        key = self._key(_signature(args))
        call = _LOADED.get(key)  # this stage (or another Problem's same one) seen before
        if call is None:
            with _lock(key):  # threads of one evaluation (Problem._evaluate_chunks)
                call = _LOADED.get(key)
                if call is None:
                    call = _LOADED[key] = self._load_or_export(folder, key, args)
        return call(*args)

    def prepare(self, *args) -> Callable[[], None]:
        """Trace and lower the stage for ``args`` on this thread; return its XLA compile.

        Tracing and lowering hold Python's lock, XLA's compile does not: a first generation
        prepares its stages one after the other on one thread and runs the returned compiles
        two at a time beside it (``Problem._compile_side_by_side``). Once the returned
        function has run, a call with ``args``' shapes compiles nothing: JAX keeps the
        executable of an ahead-of-time compile for the jitted function's own calls, and a
        stored program's compiled call is kept here. The returned function never raises: a
        failure anywhere (a damaged file, a program that does not export or compile) leaves
        the stage as it was, and the first call then loads, exports or compiles it the
        ordinary way (and raises there if it must).
        """
        folder = self._folder()
        if folder is None:
            lowered = self.jitted.trace(*args).lower()
            return _quietly(lowered.compile)
        args = jax.device_put(args, jax.devices()[0])  # as __call__ keys them
        key = self._key(_signature(args))
        if key in _LOADED:
            return lambda: None
        _register_namedtuples()
        path = self._path(folder, key)
        try:
            blob, fresh = path.read_bytes(), False
        except FileNotFoundError:
            try:
                blob, fresh = self._export(args), True
            except Exception:  # noqa: BLE001 - not exportable: the first call finds out
                return lambda: None
        except OSError:
            return lambda: None
        try:
            lowered = _lowered(blob, args, self.compiler_options)
        except Exception:  # noqa: BLE001 - a damaged file: the first call replaces it
            return lambda: None

        def finish() -> None:
            compiled = lowered.compile()
            with _lock(key):
                if key in _LOADED:
                    return
                _LOADED[key] = compiled
                _kept(path, blob, fresh)

        return _quietly(finish)

    def _path(self, folder: Path, key: str) -> Path:
        return folder / f"{self.name}-{key}.bin"

    def _export(self, args) -> bytes:
        # the program every later process will run, bit for bit (and the same compilation
        # cache key: an in-process Exported lowers with other metadata than a loaded one)
        return jax.export.export(self.jitted)(*args).serialize()

    def _key(self, sig: tuple) -> str:
        h = hashlib.sha256()
        for part in (
            self.name,
            self.fingerprint,
            repr(sig),
            jax.__version__,
            jaxlib.__version__,
            np.__version__,
            jax.devices()[0].platform,
            jax.devices()[0].device_kind,
            repr(
                [
                    getattr(jax.config, f, None)
                    for f in (
                        "jax_enable_x64",
                        "jax_default_matmul_precision",
                        "jax_numpy_dtype_promotion",
                        "jax_use_shardy_partitioner",
                    )
                ]
            ),
            _source_digest(),
        ):
            h.update(part.encode())
            h.update(b"\0")
        return h.hexdigest()[:40]

    def _load_or_export(self, folder: Path, key: str, args) -> Callable:
        """The compiled call for ``key``: loaded from its file, else exported and written,
        else (not exportable) the jitted stage."""
        _register_namedtuples()
        path = self._path(folder, key)
        try:
            blob = path.read_bytes()
            call = _compiled(blob, args, self.compiler_options)
            _kept(path, blob, fresh=False)
            return call
        except FileNotFoundError:
            pass
        except Exception:  # noqa: BLE001 - a damaged or foreign file: remove it, export afresh
            path.unlink(missing_ok=True)
        try:
            blob = self._export(args)
            call = _compiled(blob, args, self.compiler_options)
        except Exception:  # noqa: BLE001 - not exportable: run the jitted stage from now on
            return self.jitted
        _kept(path, blob, fresh=True)
        return call


def _compiled(blob: bytes, args, compiler_options: dict | None = None) -> Callable:
    """The compiled call of a serialized :class:`jax.export.Exported` for ``args``' shapes.

    Compiled here, not at the first call, so that a file which deserializes but whose program
    does not lower or compile (damaged bytes, another platform) fails inside the loader's
    ``try`` and is replaced, instead of raising from the user's evaluation.
    """
    return _lowered(blob, args, compiler_options).compile()


def _lowered(blob: bytes, args, compiler_options: dict | None = None):
    """A serialized :class:`jax.export.Exported` lowered for ``args``' shapes (not compiled)."""
    call = jax.export.deserialize(bytearray(blob)).call
    return jax.jit(call, compiler_options=compiler_options).lower(*args)


def _kept(path: Path, blob: bytes, fresh: bool) -> None:
    """Book a program just compiled from ``path``'s ``blob``: a fresh export is written, a
    loaded file counted and marked recently used (the eviction keeps it)."""
    if fresh:
        _write(path, blob)
    else:
        _counts["loaded"] += 1
        os.utime(path)


def _quietly(fn: Callable) -> Callable[[], None]:
    """``fn()`` with every exception swallowed and its result dropped (a compile ahead of the
    first call, which redoes whatever failed: :meth:`StoredStage.prepare`)."""

    def run() -> None:
        try:
            fn()
        except Exception:  # noqa: BLE001 - the first call compiles it again and raises there
            pass

    return run


def _write(path: Path, blob: bytes) -> None:
    """Write-then-rename (a concurrent reader sees the whole file or none), readable like any
    file the user creates (the umask decides), then evict; an OS error only skips storing."""
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        # a unique name, created 0o644 less the umask by the OS itself (no os.umask round
        # trip, which two threads writing at once could leave at 0)
        tmp = str(path.parent / f"{path.name}.{os.getpid()}.{secrets.token_hex(8)}.tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        with os.fdopen(fd, "wb") as fh:
            fh.write(blob)
        os.replace(tmp, path)
        tmp = None
        _counts["written"] += 1
        _evict(path.parent)
    except OSError:
        pass
    finally:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)


def _evict(folder: Path, keep: int = MAX_FILES) -> None:
    """Remove the least recently used files beyond ``keep`` (each code change adds keys)."""
    files = sorted(folder.glob("*.bin"), key=lambda f: f.stat().st_mtime, reverse=True)
    for old in files[keep:]:
        old.unlink(missing_ok=True)


def stored_counts() -> dict:
    """Stages loaded from and written to the store in this process."""
    return dict(_counts)


__all__ = ["SUBDIR", "StoredStage", "static_fingerprint", "stored_counts"]
