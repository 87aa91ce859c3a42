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
from pathlib import Path
from typing import Any

import jax
import numpy as np


def fingerprint(settings: dict[str, Any]) -> str:
    """A short stable hash of JSON-serializable settings (detects resuming a different run)."""
    blob = json.dumps(settings, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def save_checkpoint(path: str | Path, state: Any, meta: dict[str, Any]) -> None:
    """Write ``state`` (any pytree of arrays) and ``meta`` (JSON-able) to ``path`` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    leaves = jax.tree_util.tree_leaves(state)
    arrays = {f"leaf_{i:04d}": np.asarray(leaf) for i, leaf in enumerate(leaves)}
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


def load_checkpoint(path: str | Path, template: Any) -> tuple[Any, dict[str, Any]]:
    """Restore a pytree saved by :func:`save_checkpoint` into the structure of ``template``.

    Raises
    ------
    FileNotFoundError
        If there is no checkpoint at ``path``.
    ValueError
        If the checkpoint does not match the template's structure, shapes or dtypes.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no checkpoint at {path}")
    leaves, treedef = jax.tree_util.tree_flatten(template)
    with np.load(path) as data:
        meta = json.loads(bytes(data["__meta__"]).decode())
        n_saved = sum(1 for k in data.files if k.startswith("leaf_"))
        if n_saved != len(leaves):
            raise ValueError(
                f"checkpoint {path} holds {n_saved} arrays, the current settings need {len(leaves)}"
            )
        restored = []
        for i, ref in enumerate(leaves):
            arr = data[f"leaf_{i:04d}"]
            ref = np.asarray(ref)
            if arr.shape != ref.shape or arr.dtype != ref.dtype:
                raise ValueError(
                    f"checkpoint {path}: array {i} has shape {arr.shape} {arr.dtype}, "
                    f"expected {ref.shape} {ref.dtype} (were the settings changed?)"
                )
            restored.append(jax.numpy.asarray(arr))
    return jax.tree_util.tree_unflatten(treedef, restored), meta
