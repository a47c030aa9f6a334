"""A training run's folder: one writer at a time, no stale temp files, and resume only with the config it ran.

- :class:`RunLock` holds an advisory lock on ``<run>/.lock`` for the life of a ``train.py`` process; a second
  writer into the same folder is refused with the holder's pid, host and start time (the lock dies with its
  process, also on kill -9, so a crashed run never blocks its own resume).
- :func:`prepare_fresh` lets a folder start over unless it holds a complete checkpoint (then ``--resume``).
- :func:`check_resume_config` refuses a resume whose ``config.yaml`` was edited after the run began, and
  :func:`check_same_settings` a ``--resume-or-start`` whose arguments give another run.
- :func:`file_bounds` gives the largest checkpoint, normaliser and ``policy.pth`` a run's config can write, so
  that a reader refuses a larger file unread (a zip bomb or a padded file cannot exhaust memory).
"""
from __future__ import annotations

import dataclasses
import functools
import os
import socket
import time
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from thz_uav.params import ConfigError, read_yaml

LOCK_NAME = ".lock"

IN_USE_EXIT = 75
"""``train.py``'s exit code when its folder is locked by another live process (EX_TEMPFAIL: try later)."""

try:
    import fcntl
except ImportError:  # not POSIX: no advisory locks
    fcntl = None


class FolderInUse(ConfigError):
    """A folder is locked by another live process; the message names it (pid, host, start time)."""


class RunLock:
    """An exclusive advisory lock on ``run_dir/.lock`` until :meth:`release` (or the process ends). ``owner``
    names the program in the lock file, ``name`` the lock file and ``hint`` what a refused process may do."""

    def __init__(self, run_dir: str | Path, owner: str = "train.py", name: str = LOCK_NAME,
                 hint: str = "wait for it to finish, or give another --run-dir"):
        self.path = Path(run_dir) / name
        self.owner, self.hint = owner, hint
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
                raise FolderInUse(f"{self.path.parent} is in use by {holder}; {self.hint}") from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"{self.owner} pid {os.getpid()} on {socket.gethostname()} since {time.strftime('%Y-%m-%d %H:%M:%S')}\n")
        fh.flush()
        self._fh = fh
        return self

    def holder(self) -> str | None:
        """Who holds the lock now (program, pid, host and start time), or None when it is free: checked, not
        taken, and no lock file created."""
        if fcntl is None or not self.path.exists():
            return None
        with open(self.path) as fh:
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                return fh.read().strip() or "another process"
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
        return None

    def release(self) -> None:
        if self._fh is not None:
            self._fh.close()  # closing the descriptor releases the lock
            self._fh = None

    def __enter__(self) -> "RunLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def prepare_fresh(run_dir: Path, max_bytes: int | None = None) -> bool:
    """Check that a fresh run may start in ``run_dir``; True when a killed attempt's TensorBoard events are
    there to be purged. Stale ``*.pt.tmp`` files (a kill mid-write) are removed first; a folder with a
    complete checkpoint is refused (resume it), and so is one with only damaged checkpoints (they are the
    user's to delete; so is one over ``max_bytes``, read as refused)."""
    from agents.coordinator import newest_verified_checkpoint, remove_stale_temp_files

    folder = run_dir / "checkpoints"
    if folder.is_dir():
        remove_stale_temp_files(folder)
        existing = sorted(folder.glob("checkpoint_*.pt"))
        if existing and newest_verified_checkpoint(folder, max_bytes) is None:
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


def check_same_settings(run_dir: Path, cfg) -> None:
    """Refuse (naming the keys) to resume, for ``train.py --resume-or-start``, a run whose ``config.yaml`` is not
    what the arguments give (``cfg``), keys that cannot act aside (:func:`agents.config.effective_config`)."""
    from agents.config import effective_config, run_config_from_dict

    ran, given = effective_config(run_config_from_dict(read_yaml(run_dir / "config.yaml"))), effective_config(cfg)
    if ran == given:
        return
    a, b = _flatten(ran.to_dict()), _flatten(given.to_dict())
    differ = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
    shown = ", ".join(f"{k} ({a.get(k)!r} there, {b.get(k)!r} given)" for k in differ[:6])
    raise ConfigError(f"--resume-or-start {run_dir}: it holds a run with other settings: {shown}; give the "
                      "settings it ran with, or another folder")


_FLOOR_BYTES = 16 << 20
"""Room for torch.save's per-tensor records and the small entries (counters, config, RNG states)."""


def _nbytes(obj) -> int:
    """The bytes of the arrays and tensors in a nested state (numbers and strings counted as 64 bytes)."""
    if hasattr(obj, "nbytes"):
        return int(obj.nbytes)
    if hasattr(obj, "element_size"):
        return obj.numel() * obj.element_size()
    if isinstance(obj, dict):
        return sum(_nbytes(v) for v in obj.values())
    if isinstance(obj, (list, tuple)):
        return sum(_nbytes(v) for v in obj)
    return 64


def weights_bound_bytes(policy_state: Mapping[str, Any]) -> int:
    """The largest ``policy.pth`` read for a policy with this state dict (built from the run's config): twice
    its tensors' bytes and 1 MiB."""
    return 2 * _nbytes(policy_state) + (1 << 20)


def normaliser_bound_bytes(cfg) -> int:
    """The largest ``obs_normalizer.pt`` of a run of ``cfg``: twice its arrays' bytes and 1 MiB."""
    from agents.normalize import ObsNormalizer
    from thz_uav import views

    space = views.observation_space(cfg.params).spaces
    state = ObsNormalizer(space["uav"].shape[-1], space["mus"].shape[-1]).state_dict()
    return 2 * (_nbytes(state) + 8 * cfg.rows) + (1 << 20)  # 8 bytes a row: its running returns


@functools.lru_cache(maxsize=8)
def _state_bytes(cfg) -> int:
    """The bytes of a checkpoint's arrays and tensors bar the history: each learnable agent's weights with
    Adam's two moments, its rollout buffer and last observations, and the simulator's state."""
    from agents.algorithms import agent_specs
    from agents.sb3_bridge import build_model
    from thz_uav import views
    from thz_uav.core import SimCore

    obs_bytes = cfg.rows * 8 * sum(int(np.prod(s.shape)) for s in views.observation_space(cfg.params).spaces.values())
    total = 0
    for spec in agent_specs(cfg):
        if spec.learnable:
            model = build_model(cfg, spec)
            total += 3 * _nbytes(model.policy.state_dict()) + _nbytes(vars(model.rollout_buffer)) + obs_bytes
    core = SimCore(cfg.params, cfg.train.num_scenarios)
    core.reset(seed=0)
    metrics = cfg.scenario.num_slots * cfg.rows * 64 * 8  # an unfinished episode's per-slot metrics
    return total + _nbytes(core.state_dict()) + normaliser_bound_bytes(cfg) + metrics


def checkpoint_bound_bytes(cfg, total_steps: int | None = None) -> int:
    """The largest checkpoint read for a run of ``cfg`` (a :class:`agents.config.RunConfig`) trained to
    ``total_steps`` (default: its own budget; the history grows with it): twice what the network and
    simulator sizes give, and 16 MiB."""
    steps = max(total_steps or 0, cfg.train.total_steps)
    history = (steps // max(1, cfg.scenario.num_slots) + 16) * 4096  # a row per episode, a few kB at most
    return 2 * (_state_bytes(dataclasses.replace(cfg, seed=0)) + history) + _FLOOR_BYTES


def run_checkpoint_bound_bytes(run_dir: Path, total_steps: int | None = None) -> int:
    """:func:`checkpoint_bound_bytes` of the run whose ``config.yaml`` is in ``run_dir`` (read as bounded
    YAML; a ConfigError when it is missing or refused)."""
    from agents.config import run_config_from_dict

    path = Path(run_dir) / "config.yaml"
    if not path.exists():
        raise ConfigError(f"{path} is missing: the size its checkpoints may have is read from it; restore it")
    return checkpoint_bound_bytes(run_config_from_dict(read_yaml(path)), total_steps)
