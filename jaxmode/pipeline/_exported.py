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
  pickled weight structure, controller factor, tracked outputs, simulation settings, γ limit),
* the argument shapes and dtypes (the values are arguments, not constants),
* the jax and jaxlib versions, the backend, the ``jax_enable_x64`` setting,
* the bytes of every source file of the ``jaxmode`` package (any code change gives new keys).

It is active only while the compilation cache is enabled (the command line's default; the
library uses it after :func:`jaxmode.enable_cache`), on one device. Any failure to export,
write or read falls back to the ordinary jitted stage, so the results never depend on it:
the stored program is the same StableHLO the jitted stage compiles.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import sys
import tempfile
from collections.abc import Callable
from functools import cache
from pathlib import Path

import jax
import jax.numpy as jnp
import jaxlib

from ._cache import cache_info

#: Subfolder of the compilation cache that holds the serialized stages.
SUBDIR = "exported"
#: Most files kept in it (the newest); about 1 MB each for the UUV's stages.
MAX_FILES = 100

_counts = {"loaded": 0, "written": 0}
#: Calls loaded or exported in this process, by key (shared by every Problem).
_LOADED: dict[str, Callable] = {}


@cache
def _source_digest() -> str:
    """Hash of every ``.py`` file of the installed ``jaxmode`` package (computed once)."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def static_fingerprint(*values) -> str | None:
    """Hash of the pickled static values a kernel closes over (None if they do not pickle)."""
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
    """

    def __init__(self, name: str, jitted: Callable, fingerprint: str | None):
        self.name, self.jitted, self.fingerprint = name, jitted, fingerprint
        self._calls: dict[tuple, Callable] = {}

    def __call__(self, *args):
        info = cache_info()
        if self.fingerprint is None or not info.enabled or jax.device_count() != 1:
            return self.jitted(*args)
        # every argument committed to the one device: the loaded call is compiled for one
        # placement, and a population from ``ask`` (committed) after an initial one (not)
        # would otherwise compile it twice
        args = jax.device_put(args, jax.devices()[0])
        sig = _signature(args)
        call = self._calls.get(sig)
        if call is None:
            call = self._calls[sig] = self._load_or_export(Path(info.path) / SUBDIR, sig, args)
        return call(*args)

    def _key(self, sig: tuple) -> str:
        h = hashlib.sha256()
        for part in (
            self.name,
            self.fingerprint,
            repr(sig),
            jax.__version__,
            jaxlib.__version__,
            jax.default_backend(),
            str(jax.config.jax_enable_x64),
            _source_digest(),
        ):
            h.update(part.encode())
            h.update(b"\0")
        return h.hexdigest()[:40]

    def _load_or_export(self, folder: Path, sig: tuple, args) -> Callable:
        _register_namedtuples()
        key = self._key(sig)
        if key in _LOADED:  # another Problem with the same stage: share its compiled call
            return _LOADED[key]
        path = folder / f"{self.name}-{key}.bin"
        try:
            call = _LOADED[key] = _callable(path.read_bytes())
            _counts["loaded"] += 1
            return call
        except FileNotFoundError:
            pass
        except Exception:  # noqa: BLE001 - a damaged or foreign file: export afresh
            pass
        try:
            blob = jax.export.export(self.jitted)(*args).serialize()
            # the program every later process will run, bit for bit (and the same compilation
            # cache key: an in-process Exported lowers with other metadata than a loaded one)
            call = _callable(blob)
        except Exception:  # noqa: BLE001 - not exportable: run the jitted stage
            return self.jitted
        _LOADED[key] = call
        try:
            folder.mkdir(parents=True, exist_ok=True)
            # write-then-rename: a concurrent reader sees the whole file or none
            fd, tmp = tempfile.mkstemp(dir=folder, prefix=path.name, suffix=".tmp")
            with os.fdopen(fd, "wb") as fh:
                fh.write(blob)
            os.replace(tmp, path)
            _counts["written"] += 1
            _evict(folder)
        except OSError:
            pass
        return call


def _callable(blob: bytes) -> Callable:
    """The jitted call of a serialized :class:`jax.export.Exported`."""
    return jax.jit(jax.export.deserialize(bytearray(blob)).call)


def _evict(folder: Path, keep: int = MAX_FILES) -> None:
    """Remove the least recently written files beyond ``keep`` (each code change adds keys)."""
    files = sorted(folder.glob("*.bin"), key=lambda f: f.stat().st_mtime, reverse=True)
    for old in files[keep:]:
        old.unlink(missing_ok=True)


def stored_counts() -> dict:
    """Stages loaded from and written to the store in this process."""
    return dict(_counts)


__all__ = ["SUBDIR", "StoredStage", "static_fingerprint", "stored_counts"]
