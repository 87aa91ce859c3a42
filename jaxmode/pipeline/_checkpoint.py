"""Atomic checkpoints of pytree state (the MODE state after each generation).

A checkpoint is one ``.npz`` file holding the leaves of a pytree in flattening order plus a
small JSON header (generation, a fingerprint of the settings). It is written to a temporary file
in the same folder, flushed and fsynced, then moved over the old one with ``os.replace``, which
is atomic on POSIX: a run killed at any instant leaves either the previous or the new checkpoint,
never a torn one. Restoring needs a template pytree of the same structure (a freshly initialized
state), so no pickling of code objects is involved.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import jax
import numpy as np


def fingerprint(settings: dict[str, Any]) -> str:
    """A short stable hash of JSON-serializable settings (detects resuming a different run)."""
    blob = json.dumps(settings, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def settings_diff(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """Dotted keys (``mode.seed``, ``plant.A``) whose values differ between two settings dicts.

    Nested dicts are compared key by key; any other value (lists included) as a whole.

    Examples
    --------
    >>> settings_diff({"mode": {"seed": 0, "runs": 6}, "name": "uuv"},
    ...               {"mode": {"seed": 1, "runs": 6}, "name": "uuv"})
    ['mode.seed']
    """
    out: list[str] = []

    def walk(a: Any, b: Any, prefix: str) -> None:
        if isinstance(a, dict) and isinstance(b, dict):
            for k in sorted(set(a) | set(b), key=str):
                walk(a.get(k, _MISSING), b.get(k, _MISSING), f"{prefix}{k}.")
        elif json.dumps(a, sort_keys=True, default=str) != json.dumps(
            b, sort_keys=True, default=str
        ):
            out.append(prefix[:-1])

    walk(old, new, "")
    return out


_MISSING = "<missing>"

#: What a damaged or foreign file raises inside ``np.load`` and the header decoding.
_DAMAGE = (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, UnicodeDecodeError)


def _damaged(path: Path, exc: BaseException) -> ValueError:
    what = str(exc).split("\n")[0][:120] or type(exc).__name__
    return ValueError(
        f"checkpoint {path} is damaged or not a jaxmode checkpoint ({type(exc).__name__}: "
        f"{what}); delete it, or run without --resume to start afresh"
    )


def read_meta(path: str | Path) -> dict[str, Any]:
    """The JSON header of a checkpoint (generation, settings fingerprint, settings).

    Raises
    ------
    FileNotFoundError
        If there is no checkpoint at ``path``.
    ValueError
        If the file is damaged or not a checkpoint of :func:`save_checkpoint`.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        # our own file handle: np.load leaks its own when the zip is torn
        with open(path, "rb") as fh, np.load(fh) as data:
            meta = json.loads(bytes(data["__meta__"]).decode())
    except _DAMAGE as exc:  # np.load of a torn file says "pickled (object) data": say what it is
        raise _damaged(path, exc) from None
    if not isinstance(meta, dict):
        raise _damaged(path, ValueError("its header is not a JSON object"))
    return meta


def save_checkpoint(
    path: str | Path, state: Any, meta: dict[str, Any], extra: dict[str, Any] | None = None
) -> None:
    """Write ``state`` (any pytree of arrays) and ``meta`` (JSON-able) to ``path`` atomically.

    ``extra``: named arrays of any shape stored beside the state in the same file (read back
    by :func:`read_arrays`; :func:`load_checkpoint` ignores them). Their names must not start
    with ``leaf_`` or be ``__meta__``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    leaves = jax.tree_util.tree_leaves(state)
    arrays = {f"leaf_{i:04d}": np.asarray(leaf) for i, leaf in enumerate(leaves)}
    for k, v in (extra or {}).items():
        if k.startswith("leaf_") or k == "__meta__":
            raise ValueError(f"save_checkpoint: extra array name {k!r} is reserved")
        arrays[k] = np.asarray(v)
    arrays["__meta__"] = np.frombuffer(json.dumps(meta, default=str).encode(), dtype=np.uint8)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def read_arrays(path: str | Path, prefix: str) -> dict[str, np.ndarray]:
    """The ``extra`` arrays of a checkpoint whose names start with ``prefix``, by the rest of
    their name (empty when it has none, as a checkpoint written before they existed).

    Raises
    ------
    FileNotFoundError
        If there is no checkpoint at ``path``.
    ValueError
        If the file is damaged.
    """
    return {k[len(prefix) :]: v for k, v in _arrays(path, prefix).items()}


def _arrays(path: str | Path, prefix: str) -> dict[str, np.ndarray]:
    """The arrays of a checkpoint whose names start with ``prefix``, by their full names."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        with open(path, "rb") as fh, np.load(fh) as data:
            return {k: data[k] for k in data.files if k.startswith(prefix)}
    except _DAMAGE as exc:
        raise _damaged(path, exc) from None


def load_checkpoint(path: str | Path, template: Any) -> tuple[Any, dict[str, Any]]:
    """Restore a pytree saved by :func:`save_checkpoint` into the structure of ``template``.

    Raises
    ------
    FileNotFoundError
        If there is no checkpoint at ``path``.
    ValueError
        If the checkpoint is damaged, or does not match the template's structure, shapes or
        dtypes.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no checkpoint at {path}")
    leaves, treedef = jax.tree_util.tree_flatten(template)
    meta = read_meta(path)
    arrays = _arrays(path, "leaf_")
    if len(arrays) != len(leaves):
        raise ValueError(
            f"checkpoint {path} holds {len(arrays)} arrays, the current settings need "
            f"{len(leaves)} (written with other settings or by another jaxmode version, whose "
            "engine state differs: delete it or run without --resume)"
        )
    restored = []
    for i, ref in enumerate(leaves):
        arr = arrays.get(f"leaf_{i:04d}")
        if arr is None:
            raise _damaged(path, KeyError(f"leaf_{i:04d}"))
        ref = np.asarray(ref)
        if arr.shape != ref.shape or arr.dtype != ref.dtype:
            raise ValueError(
                f"checkpoint {path}: array {i} has shape {arr.shape} {arr.dtype}, "
                f"expected {ref.shape} {ref.dtype} (were the settings changed?)"
            )
        restored.append(jax.numpy.asarray(arr))
    return jax.tree_util.tree_unflatten(treedef, restored), meta
