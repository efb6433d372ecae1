"""Checkpoints of the learned network: msgpack, versioned, written atomically.

A checkpoint is a msgpack map ``{"format": "teseo.learner", "version": 1, "state": ...}``;
numpy arrays inside the state are maps ``{"__ndarray__": dtype, "shape": [...], "data": raw bytes}``
(little-endian, C order), so they round-trip exactly. A write goes to a temporary
file in the same folder, is fsynced, then renamed over the old one: a crash (even
kill -9) during a write leaves the previous checkpoint intact and loadable.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import msgpack
import numpy as np

FORMAT = "teseo.learner"
VERSION = 1
LATEST = "learner.ckpt"


class CheckpointError(ValueError):
    pass


def _pack(obj):
    if isinstance(obj, np.ndarray):
        arr = np.ascontiguousarray(obj)
        return {"__ndarray__": arr.dtype.newbyteorder("<").str, "shape": list(arr.shape),
                "data": arr.astype(arr.dtype.newbyteorder("<"), copy=False).tobytes()}
    if isinstance(obj, int):  # beyond 64 bits (the RNG's state): as a decimal string
        return {"__bigint__": str(obj)}
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    raise TypeError(f"cannot checkpoint {type(obj).__name__}")


def _unpack(obj: dict):
    if "__ndarray__" in obj:
        return np.frombuffer(obj["data"], dtype=np.dtype(obj["__ndarray__"])).reshape(obj["shape"]).copy()
    if "__bigint__" in obj:
        return int(obj["__bigint__"])
    return obj


def dumps(state: dict) -> bytes:
    return msgpack.packb({"format": FORMAT, "version": VERSION, "state": state}, default=_pack, use_bin_type=True)


def loads(payload: bytes) -> dict:
    try:
        doc = msgpack.unpackb(payload, object_hook=_unpack, raw=False, strict_map_key=False)
    except Exception as exc:  # noqa: BLE001 -- msgpack raises many kinds for garbage
        raise CheckpointError(f"not a checkpoint: {exc}") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise CheckpointError("not a teseo learner checkpoint")
    if doc.get("version") != VERSION:
        raise CheckpointError(f"checkpoint version {doc.get('version')} is not {VERSION}")
    return doc["state"]


def save(directory: str | Path, state: dict, name: str = LATEST) -> Path:
    """Write ``state`` atomically to ``directory/name``; returns the path."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    target = directory / name
    fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=directory)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(dumps(state))
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    dir_fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)
    return target


def load(path: str | Path) -> dict:
    path = Path(path)
    if path.is_dir():
        path = path / LATEST
    return loads(path.read_bytes())
