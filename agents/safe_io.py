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

import contextlib
import errno
import hashlib
import io
import os
import shutil
import zipfile
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np
import torch

MAGIC = b"THZ-UAV-DATA 1\n"
_ARRAY, _SCALAR = "__numpy_array__", "__numpy_scalar__"
_VIEW_AS = {np.dtype(np.uint16): np.int16, np.dtype(np.uint32): np.int32, np.dtype(np.uint64): np.int64}
"""Unsigned dtypes stored bit for bit as the signed tensor of the same width."""


class UnsafeFileError(ValueError):
    """A run-folder file that is not one of ours, is damaged, or holds something other than data."""


WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EACCES, errno.EPERM})
"""The errors of a file system that refuses a write: full, over quota, read-only, not ours to write."""


def _mib(nbytes: float) -> str:
    return f"{nbytes / 2**20:.1f} MiB"


class WriteFailed(OSError):
    """A file could not be written: the message names it, the reason, the free space on its file system and
    the size needed, and what to fix; the caller adds how to continue."""

    def __init__(self, path: str | Path, exc: OSError, needed_bytes: int | None = None):
        path = Path(path)
        super().__init__(exc.errno, exc.strerror or str(exc), str(path))
        self.path, self.needed_bytes = path, needed_bytes
        folder = next((p for p in (path, *path.parents) if p.is_dir()), Path("."))
        try:
            self.free_bytes: int | None = shutil.disk_usage(folder).free
        except OSError:
            self.free_bytes = None
        free = "unknown" if self.free_bytes is None else _mib(self.free_bytes)
        needed = "" if needed_bytes is None else f", {_mib(needed_bytes)} needed"
        if exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM):
            fix = f"make {folder} writable"
        else:
            fix = "free space there"
        self.fix = fix
        self.message = f"cannot write {path}: {exc.strerror or exc} ({free} free on its file system{needed}); {fix}"

    def __str__(self) -> str:
        return self.message


@contextlib.contextmanager
def writing(path: str | Path, needed_bytes: int | None = None) -> Iterator[None]:
    """Turn a full, read-only or forbidden file system met while writing ``path`` (a file, or the folder of
    several) into a :class:`WriteFailed` naming it."""
    try:
        yield
    except WriteFailed:
        raise
    except OSError as exc:
        if exc.errno not in WRITE_ERRNOS:
            raise
        raise WriteFailed(exc.filename if exc.filename and Path(path).is_dir() else path, exc, needed_bytes) from None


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


def write_bytes(path: str | Path, data: bytes, verify: Callable[[Path], Any] | None = None) -> Path:
    """Write ``data`` to ``path`` atomically (``path.tmp``, fsync, ``verify(tmp)``, rename): ``path`` is the old
    file or the new one, never part of one, and the temp file never outlives a failure. A full, read-only or
    forbidden file system is a :class:`WriteFailed` naming ``path``."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with writing(path, len(data)):  # outside the clean-up: the free space it names is without the temp file
        try:
            with open(tmp, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            if verify is not None:
                verify(tmp)
            os.replace(tmp, path)
        finally:
            try:
                tmp.unlink(missing_ok=True)
            except OSError:
                pass  # a read-only folder: nothing was written there either
    return path


def write_file(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` to ``path`` as a verified data file, atomically (:func:`write_bytes`), read back through
    the same checks as any reader before it replaces the old file."""
    return write_bytes(path, to_bytes(obj), verify=read_file)


def check_size(path: str | Path, size_bytes: int, max_bytes: int | None, what: str = "") -> None:
    """Refuse (:class:`UnsafeFileError` naming ``path``) a file or zip entry of ``size_bytes`` over ``max_bytes``
    before any of it is read (None: no bound)."""
    if max_bytes is not None and size_bytes > max_bytes:
        raise UnsafeFileError(f"{path}{what} is {size_bytes / 2**20:.1f} MiB, over the {max_bytes / 2**20:.1f} MiB "
                              "that the network sizes in its run's config.yaml allow; refused unread (not written "
                              "by this run's train.py)")


def _read_bounded(path: Path, max_bytes: int | None) -> bytes:
    """A file's bytes, refused unread when its size is over ``max_bytes`` (and never more than that read)."""
    with open(path, "rb") as fh:
        check_size(path, os.fstat(fh.fileno()).st_size, max_bytes)
        data = fh.read() if max_bytes is None else fh.read(max_bytes + 1)
    check_size(path, len(data), max_bytes)  # a file that grew after the check, or a device
    return data


def read_file(path: str | Path, max_bytes: int | None = None) -> Any:
    """A data file written by :func:`write_file`, verified; over ``max_bytes`` it is refused unread."""
    path = Path(path)
    return from_bytes(_read_bounded(path, max_bytes), str(path))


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


def read_legacy_file(path: str | Path, max_bytes: int | None = None) -> Any:
    """A file of an older thz-uav (a plain ``torch.save``, no digest), read with ``weights_only=True`` and numpy
    arrays allowed: data still, never code (anything else is refused), but unverified; over ``max_bytes`` it
    is refused unread."""
    raw = _read_bounded(Path(path), max_bytes)
    try:
        with torch.serialization.safe_globals(_numpy_globals()):
            return torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001
        raise UnsafeFileError(f"{path} holds something other than tensors, numpy arrays and plain data; refused "
                              f"({type(exc).__name__}: {str(exc).splitlines()[0][:200]})") from None


def read_policy_weights(zip_path: str | Path, max_bytes: int | None = None) -> dict[str, torch.Tensor]:
    """The policy state dict of an SB3 model zip, read as tensors only (its ``data`` entry is ignored). An entry
    whose declared size is over ``max_bytes`` is refused before it is inflated, and no more than that is ever
    inflated (a zip bomb's entry may lie about its size)."""
    zip_path = Path(zip_path)
    try:
        with zipfile.ZipFile(zip_path) as archive:
            info = archive.getinfo("policy.pth")
            check_size(zip_path, info.file_size, max_bytes, ": its policy.pth entry")
            with archive.open(info) as entry:
                raw = entry.read() if max_bytes is None else entry.read(max_bytes + 1)
            check_size(zip_path, len(raw), max_bytes, ": its policy.pth entry")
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
