"""Run-folder files as data, never code: verified writes and reads of checkpoints and the normaliser.

A file is ``MAGIC``, the SHA-256 of the payload in hex, a newline, then the payload: a ``torch.save`` of the
state with every numpy array and scalar turned into a tensor (or a plain number) under a marker. Reading
checks the magic and the digest before anything is parsed, then parses with ``torch.load(weights_only=True)``,
which builds tensors, numbers, strings, lists, tuples and dicts and refuses every other object: a crafted
file can fail to load, but it cannot run code. Writes go to a temporary file that is fsynced and renamed.

SB3 model zips are read the same way: only their ``policy.pth`` entry (a state dict of tensors), with
``weights_only=True``; the cloudpickled ``data`` entry is never touched (see :func:`read_policy_weights`).
"""
from __future__ import annotations

import hashlib
import io
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

MAGIC = b"THZ-UAV-DATA 1\n"
_ARRAY, _SCALAR = "__numpy_array__", "__numpy_scalar__"
_VIEW_AS = {np.dtype(np.uint16): np.int16, np.dtype(np.uint32): np.int32, np.dtype(np.uint64): np.int64}
"""Unsigned dtypes stored bit for bit as the signed tensor of the same width."""


class UnsafeFileError(ValueError):
    """A run-folder file that is not one of ours, is damaged, or holds something other than data."""


def encode(obj: Any, where: str = "state") -> Any:
    """``obj`` with numpy arrays and scalars as marked tensors; anything but plain data is refused."""
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind not in "biuf":
            raise TypeError(f"{where}: numpy arrays of dtype {obj.dtype} cannot be saved as data")
        arr = np.ascontiguousarray(obj)
        view = arr.view(_VIEW_AS[arr.dtype]) if arr.dtype in _VIEW_AS else arr
        return {_ARRAY: torch.from_numpy(view.copy()), "dtype": arr.dtype.str}
    if isinstance(obj, np.generic):
        return {_SCALAR: obj.item(), "dtype": obj.dtype.str}
    if isinstance(obj, dict):
        if not all(isinstance(k, (str, int)) for k in obj):
            raise TypeError(f"{where}: dict keys must be str or int")
        return {k: encode(v, f"{where}.{k}") for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        items = [encode(v, f"{where}[{i}]") for i, v in enumerate(obj)]
        return items if isinstance(obj, list) else tuple(items)
    if obj is None or isinstance(obj, (bool, int, float, str, torch.Tensor)):
        return obj
    raise TypeError(f"{where}: {type(obj).__name__} cannot be saved as data (tensors, numbers, strings, "
                    "lists, tuples and dicts only)")


def decode(obj: Any) -> Any:
    """The inverse of :func:`encode`."""
    if isinstance(obj, dict):
        if _ARRAY in obj:
            dtype = np.dtype(obj["dtype"])
            arr = obj[_ARRAY].numpy()
            return arr.view(dtype).copy() if dtype in _VIEW_AS else arr.copy()
        if _SCALAR in obj:
            return np.dtype(obj["dtype"]).type(obj[_SCALAR])
        return {k: decode(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [decode(v) for v in obj]
    if isinstance(obj, tuple):
        return tuple(decode(v) for v in obj)
    return obj


def to_bytes(obj: Any) -> bytes:
    buffer = io.BytesIO()
    torch.save(encode(obj), buffer)
    payload = buffer.getvalue()
    return MAGIC + hashlib.sha256(payload).hexdigest().encode() + b"\n" + payload


def from_bytes(data: bytes, name: str = "file") -> Any:
    """Verify and parse; raises :class:`UnsafeFileError` naming ``name`` and the reason."""
    if not data.startswith(MAGIC):
        raise UnsafeFileError(f"{name} is not a thz-uav data file (no '{MAGIC.decode().strip()}' header): written "
                              "by an older version or by something else; our tools do not unpickle files")
    digest, sep, payload = data[len(MAGIC):].partition(b"\n")
    if not sep or len(digest) != 64:
        raise UnsafeFileError(f"{name} is truncated (its header is incomplete)")
    if hashlib.sha256(payload).hexdigest().encode() != digest:
        raise UnsafeFileError(f"{name} is damaged or truncated: its SHA-256 does not match the one it was written with")
    try:
        return decode(torch.load(io.BytesIO(payload), map_location="cpu", weights_only=True))
    except Exception as exc:  # noqa: BLE001 - weights_only refuses non-data objects with pickle errors
        raise UnsafeFileError(f"{name} holds something other than tensors and plain data; refused "
                              f"({type(exc).__name__}: {str(exc).splitlines()[0][:200]})") from None


def write_file(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` to ``path`` atomically (``path.tmp``, fsync, rename); the temp file never outlives a failure."""
    path = Path(path)
    data = to_bytes(obj)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        read_file(tmp)  # raises unless it reads back through the same checks as any reader
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def read_file(path: str | Path) -> Any:
    path = Path(path)
    return from_bytes(path.read_bytes(), str(path))


def _numpy_globals() -> list:
    """What a pickle of numpy arrays and scalars needs, under both module spellings of numpy 1 and 2; each
    entry only builds an array, a dtype or a scalar."""
    core = getattr(np, "_core", None) or np.core
    out = []
    for module in ("numpy.core.multiarray", "numpy._core.multiarray"):
        out += [(core.multiarray._reconstruct, f"{module}._reconstruct"), (core.multiarray.scalar, f"{module}.scalar")]
    out += [np.ndarray, np.dtype]
    out += [type(np.dtype(t)) for t in ("float64", "float32", "float16", "int64", "int32", "int16", "int8",
                                        "uint64", "uint32", "uint16", "uint8", "bool")]
    return out


def read_legacy_file(path: str | Path) -> Any:
    """A file of an older thz-uav (a plain ``torch.save``, no digest), read with ``weights_only=True`` and numpy
    arrays allowed: data still, never code (anything else is refused), but unverified."""
    try:
        with torch.serialization.safe_globals(_numpy_globals()):
            return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001
        raise UnsafeFileError(f"{path} holds something other than tensors, numpy arrays and plain data; refused "
                              f"({type(exc).__name__}: {str(exc).splitlines()[0][:200]})") from None


def read_policy_weights(zip_path: str | Path) -> dict[str, torch.Tensor]:
    """The policy state dict of an SB3 model zip, read as tensors only (its ``data`` entry is ignored)."""
    zip_path = Path(zip_path)
    try:
        with zipfile.ZipFile(zip_path) as archive:
            raw = archive.read("policy.pth")
    except (zipfile.BadZipFile, KeyError, OSError) as exc:
        raise UnsafeFileError(f"{zip_path} is not an SB3 model file with a policy.pth entry ({exc})") from None
    try:
        state = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001
        raise UnsafeFileError(f"{zip_path}: policy.pth holds something other than tensors; refused "
                              f"({type(exc).__name__}: {str(exc).splitlines()[0][:200]})") from None
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise UnsafeFileError(f"{zip_path}: policy.pth is not a state dict of tensors")
    return state
