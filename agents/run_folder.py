"""A training run's folder: one writer at a time, no stale temp files, and resume only with the config it ran.

- :class:`RunLock` holds an advisory lock on ``<run>/.lock`` for the life of a ``train.py`` process; a second
  writer into the same folder is refused with the holder's pid, host and start time (the lock dies with its
  process, also on kill -9, so a crashed run never blocks its own resume).
- :func:`prepare_fresh` lets a folder start over unless it holds a complete checkpoint (then ``--resume``).
- :func:`check_resume_config` refuses a resume whose ``config.yaml`` was edited after the run began.
"""
from __future__ import annotations

import os
import socket
import time
from pathlib import Path
from typing import Any, Mapping

from thz_uav.params import ConfigError, read_yaml

LOCK_NAME = ".lock"

try:
    import fcntl
except ImportError:  # not POSIX: no advisory locks
    fcntl = None


class RunLock:
    """An exclusive advisory lock on ``run_dir/.lock`` until :meth:`release` (or the process ends)."""

    def __init__(self, run_dir: str | Path):
        self.path = Path(run_dir) / LOCK_NAME
        self._fh = None

    def acquire(self) -> "RunLock":
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fh = open(self.path, "a+")
        if fcntl is not None:
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                fh.seek(0)
                holder = fh.read().strip() or "another process"
                fh.close()
                raise ConfigError(f"{self.path.parent} is in use by {holder}; wait for it to finish, or give "
                                  "another --run-dir") from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"train.py pid {os.getpid()} on {socket.gethostname()} since {time.strftime('%Y-%m-%d %H:%M:%S')}\n")
        fh.flush()
        self._fh = fh
        return self

    def release(self) -> None:
        if self._fh is not None:
            self._fh.close()  # closing the descriptor releases the lock
            self._fh = None

    def __enter__(self) -> "RunLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def prepare_fresh(run_dir: Path) -> bool:
    """Check that a fresh run may start in ``run_dir``; True when a killed attempt's TensorBoard events are
    there to be purged. Stale ``*.pt.tmp`` files (a kill mid-write) are removed first; a folder with a
    complete checkpoint is refused (resume it), and so is one with only damaged checkpoints (they are the
    user's to delete)."""
    from agents.coordinator import newest_verified_checkpoint, remove_stale_temp_files

    folder = run_dir / "checkpoints"
    if folder.is_dir():
        remove_stale_temp_files(folder)
        existing = sorted(folder.glob("checkpoint_*.pt"))
        if existing and newest_verified_checkpoint(folder) is None:
            names = ", ".join(p.name for p in existing)
            raise ConfigError(f"{run_dir} holds only damaged checkpoints ({names}); delete them to start "
                              "over, or give another --run-dir")
        if existing:
            raise ConfigError(f"{run_dir} already holds a run; use --resume {run_dir} or another --run-dir")
    return any((run_dir / "tb").glob("*/events.out.tfevents.*"))


def _flatten(data: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out = {}
    for key, value in data.items():
        if isinstance(value, Mapping):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


RESUME_HINT = "A resume continues the run as it ran: undo the edit, or start a new run with --set"


def check_resume_config(run_dir: Path, checkpoint_config: Mapping[str, Any], hint: str = RESUME_HINT) -> None:
    """Refuse (naming the keys) when ``run_dir/config.yaml`` no longer describes the run the checkpoint holds."""
    from agents.config import run_config_from_dict

    path = run_dir / "config.yaml"
    if not path.exists():
        raise ConfigError(f"{path} is missing; the checkpoint's own config would be used silently: restore it")
    on_disk = _flatten(run_config_from_dict(read_yaml(path)).to_dict())
    ran = _flatten(run_config_from_dict(checkpoint_config).to_dict())
    differ = sorted(k for k in set(on_disk) | set(ran) if on_disk.get(k) != ran.get(k))
    if differ:
        shown = ", ".join(f"{k} ({ran.get(k)!r} in the checkpoint, {on_disk.get(k)!r} in config.yaml)" for k in differ[:6])
        more = f" and {len(differ) - 6} more" if len(differ) > 6 else ""
        raise ConfigError(f"{path} was edited after the run started: {shown}{more}. {hint}")
