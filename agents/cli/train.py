"""Train RMAPPO (or another algorithm) on a preset, log to TensorBoard, checkpoint, evaluate.

    python train.py                                   # RMAPPO on the paper preset, seed 0
    python train.py --algo gmappo --seed 1
    python train.py --algo fixed_alpha --alpha 0.3
    python train.py --algo rmappo_opt                 # hybrid: α and trajectory learned, shares/powers solved
    python train.py --set train.total_steps=20000 --set reward.basis=delta
    python train.py --resume runs/rmappo__s0__20261214-170000  # continue an interrupted run
    python train.py --seed 1 --resume-or-start runs/s1   # resume the run in runs/s1, or start it there

The run folder (default ``runs/{algo}__s{seed}__{time}``) receives ``config.yaml`` (everything
resolved), ``tb/`` (TensorBoard: ``tensorboard --logdir runs``), ``checkpoints/``, ``models/<agent>.zip``,
``history.csv`` (one row per training episode: each agent's reward and penalty, the network's utility,
energy, delay, QoS and violation rates) and ``eval/`` (``summary.json`` and per-slot traces of the final
policies). Ctrl-C writes a checkpoint and exits; ``--resume`` continues the same run to its budget.
``--resume-or-start DIR`` decides when the process starts: it resumes the run in DIR from its newest
checkpoint if DIR holds one (refusing it if the run has other settings than the arguments give), and
starts the run there otherwise, so a job retried after a crash (a batch scheduler's, Ray's) continues.

A full disk, a read-only folder or a permission error ends the run with a message naming the file, the
free space and the size needed (exit code 1); the newest complete checkpoint stays intact, so free space
and ``--resume``. A folder in use by another ``train.py`` is refused with exit code 75 (EX_TEMPFAIL).
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import time
import warnings
from pathlib import Path

import torch
import yaml

from agents import train_args
from agents.config import RunConfig
from agents.coordinator import (Coordinator, latest_checkpoint, newest_verified_checkpoint, read_checkpoint,
                                remove_stale_temp_files)
from agents.evaluation import evaluate_coordinator
from agents.run_folder import (IN_USE_EXIT, FolderInUse, RunLock, check_resume_config, check_same_settings,
                               checkpoint_bound_bytes, prepare_fresh, run_checkpoint_bound_bytes)
from agents.safe_io import WRITE_ERRNOS, UnsafeFileError, WriteFailed, writing
from agents.train_args import config_from_args, default_workers  # noqa: F401 (the command's interface)
from thz_uav.params import ConfigError


def parse_args(argv=None):
    """The command's arguments (:func:`agents.train_args.parse_args`, with this module's help text)."""
    return train_args.parse_args(argv, description=__doc__)


def build(args: argparse.Namespace) -> tuple[Coordinator, Path, RunLock]:
    """A fresh coordinator and its run folder, or the resumed one; the folder stays locked by this process."""
    if args.resume is not None:
        if args.algo or args.alpha is not None or args.seed is not None or args.set or args.config != "paper":
            raise ConfigError("--resume continues a run with its own config.yaml; only --total-steps may be given with it")
        if args.resume_or_start is not None or args.run_dir is not None:
            raise ConfigError("give one of --resume, --resume-or-start and --run-dir")
        run_dir = args.resume
        if not (run_dir / "checkpoints").is_dir():
            raise ConfigError(f"--resume {run_dir}: no checkpoints/ folder there; is it a run folder of train.py?")
        lock = RunLock(run_dir).acquire()
        return _locked(lock, lambda: _resume(args, run_dir)), run_dir, lock
    cfg = config_from_args(args)
    if args.resume_or_start is not None:
        if args.run_dir is not None:
            raise ConfigError("--resume-or-start DIR is the run folder; give it without --run-dir")
        run_dir = args.resume_or_start
    else:
        run_dir = args.run_dir or Path("runs") / f"{cfg.train.algo}__s{cfg.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        lock = RunLock(run_dir).acquire()
    except OSError as exc:
        raise ConfigError(f"--run-dir {run_dir}: cannot write a run folder there ({exc.strerror or exc})") from None
    if args.resume_or_start is not None:  # decided now, under the lock, not when the job was submitted
        def resume_or_start() -> Coordinator:
            remove_stale_temp_files(run_dir / "checkpoints")
            if newest_verified_checkpoint(run_dir / "checkpoints", _bound_if_any(run_dir, cfg, args)) is None:
                return _fresh(args, cfg, run_dir)
            check_same_settings(run_dir, cfg)
            return _resume(args, run_dir)

        return _locked(lock, resume_or_start), run_dir, lock
    return _locked(lock, lambda: _fresh(args, cfg, run_dir)), run_dir, lock


def _locked(lock: RunLock, make):
    """``make()``, releasing ``lock`` if it fails."""
    try:
        return make()
    except BaseException:
        lock.release()
        raise


def _resume(args: argparse.Namespace, run_dir: Path) -> Coordinator:
    """The coordinator of the run in ``run_dir`` at its newest checkpoint that verifies (files over the size
    its config allows refused unread)."""
    remove_stale_temp_files(run_dir / "checkpoints")
    bound = run_checkpoint_bound_bytes(run_dir, args.total_steps)
    with warnings.catch_warnings(record=True) as skipped:
        warnings.simplefilter("always")
        path = latest_checkpoint(run_dir / "checkpoints", bound)
    for w in skipped:
        print(f"warning: {w.message}", file=sys.stderr)
    check_resume_config(run_dir, read_checkpoint(path, bound)["config"])
    coordinator = Coordinator.from_checkpoint(path, run_dir=run_dir, workers=args.workers, max_bytes=bound)
    print(f"resuming {run_dir} from {path.name} at {coordinator.num_timesteps} steps")
    return coordinator


def _bound_if_any(run_dir: Path, cfg: RunConfig, args: argparse.Namespace) -> int | None:
    """The size bound of ``cfg``'s checkpoints where ``run_dir`` holds any (else None: nothing to bound)."""
    if not any((run_dir / "checkpoints").glob("checkpoint_*.pt")):
        return None
    return checkpoint_bound_bytes(cfg, args.total_steps)


def _fresh(args: argparse.Namespace, cfg: RunConfig, run_dir: Path) -> Coordinator:
    purge_old_events = prepare_fresh(run_dir, _bound_if_any(run_dir, cfg, args))
    with writing(run_dir / "config.yaml"):
        (run_dir / "config.yaml").write_text(yaml.safe_dump(cfg.to_dict(), sort_keys=False))
    return Coordinator(cfg, run_dir=run_dir, workers=args.workers, _purge_step=0 if purge_old_events else None)


class Progress:
    """tqdm bar with steps, steps/s, ETA and the latest episodes' mean utility per slot."""

    def __init__(self, total: int, initial: int, enabled: bool):
        self.enabled = enabled
        self.last_episode = 0
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=initial, unit="step", dynamic_ncols=True, smoothing=0.05)
        self.done = self.initial = initial
        self.start = time.perf_counter()

    def __call__(self, coordinator: Coordinator) -> None:
        if self.bar is not None:
            self.bar.update(coordinator.num_timesteps - self.done)
        self.done = coordinator.num_timesteps
        if coordinator.history and coordinator.episodes_done != self.last_episode:
            self.last_episode = coordinator.episodes_done
            row = coordinator.history[-1]
            text = f"ep {row['episode']} utility {row['utility']:.2f} qos_ul {row['qos_ul']:.2f}"
            if self.bar is not None:
                self.bar.set_postfix_str(text)
            else:
                rate = (self.done - self.initial) / max(time.perf_counter() - self.start, 1e-9)  # this process's
                print(f"{self.done} steps ({rate:.0f}/s): {text}", flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _die_with_parent() -> None:
    """Under reproduce.py's Ray backend (``THZ_UAV_DIE_WITH_PARENT`` = the worker's pid): be killed with the
    worker that started this process (Linux), so that a retry finds the run folder free to resume."""
    parent = os.environ.pop("THZ_UAV_DIE_WITH_PARENT", None)
    if parent is None or not sys.platform.startswith("linux"):
        return
    import ctypes

    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    if os.getppid() != int(parent):  # the worker died before the line above
        os._exit(1)


def main(argv=None) -> int:
    args = parse_args(argv)
    _die_with_parent()
    torch.set_num_threads(1)
    if args.workers < 1:
        print(f"error: --workers must be ≥ 1, got {args.workers}", file=sys.stderr)
        return 2
    try:
        coordinator, run_dir, lock = build(args)
    except FolderInUse as exc:
        print(f"error: {exc}", file=sys.stderr)
        return IN_USE_EXIT
    except (ConfigError, FileNotFoundError, UnsafeFileError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        if exc.errno not in WRITE_ERRNOS:
            raise
        print(f"error: {exc if isinstance(exc, WriteFailed) else WriteFailed(exc.filename or '.', exc)}", file=sys.stderr)
        return 1
    try:
        return run(args, coordinator, run_dir)
    except OSError as exc:
        if exc.errno not in WRITE_ERRNOS:
            raise
        coordinator.close()
        print(f"error: {_continue_after(exc, run_dir)}", file=sys.stderr)
        return 1
    finally:
        lock.release()


def _continue_after(exc: OSError, run_dir: Path) -> str:
    """A failed write's message and how to continue: the newest complete checkpoint, then ``--resume``."""
    failure = exc if isinstance(exc, WriteFailed) else WriteFailed(exc.filename or run_dir, exc)
    newest = newest_verified_checkpoint(run_dir / "checkpoints")
    kept = (f"the newest complete checkpoint, {newest.name}, is intact" if newest is not None
            else "no checkpoint was completed yet")
    return (f"{failure}; {kept}. Then continue with: python train.py --resume {run_dir}" if newest is not None
            else f"{failure}; {kept}. Then start again with the same command")


def run(args: argparse.Namespace, coordinator: Coordinator, run_dir: Path) -> int:
    """Train (to the budget or a signal), save, evaluate; the exit code."""
    cfg = coordinator.cfg
    total = args.total_steps or cfg.train.total_steps
    target = coordinator.target_steps(total) if coordinator.models else 0
    learners = ", ".join(coordinator.models) or "none (fixed policies)"
    print(f"{cfg.train.algo}: {target} steps, K = {cfg.train.num_scenarios} scenarios × V = {cfg.scenario.num_uavs} "
          f"UAVs, learners: {learners}\nrun folder: {run_dir}  (tensorboard --logdir {run_dir.parent})")

    def on_signal(signum, frame):
        print(f"\n{signal.Signals(signum).name}: writing a checkpoint at the end of this tick…", file=sys.stderr)
        coordinator.request_stop()

    # Ctrl-C and a batch scheduler's SIGTERM alike: checkpoint, then exit
    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    progress = Progress(target, coordinator.num_timesteps, enabled=not args.no_progress and sys.stderr.isatty())
    try:
        finished = coordinator.learn(total, on_tick=progress, checkpoint_dir=run_dir / "checkpoints") if coordinator.models else True
    finally:
        progress.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if coordinator.history:
        import pandas as pd

        with writing(run_dir / "history.csv"):
            pd.DataFrame(coordinator.history).to_csv(run_dir / "history.csv", index=False)
    if not finished:
        coordinator.close()
        print(f"stopped at {coordinator.num_timesteps} steps; continue with: python train.py --resume {run_dir}")
        return 130
    if coordinator.models:
        coordinator.save_checkpoint(run_dir / "checkpoints")
        coordinator.save_models(run_dir / "models")
    with writing(run_dir / "eval"):
        summary = evaluate_coordinator(coordinator, cfg.eval.episodes, cfg.eval.seed, out_dir=run_dir / "eval",
                                       trace_episodes=cfg.eval.trace_episodes)
    coordinator.close()
    ours, fair = summary["policy"], summary["fairness_all"]
    print(f"evaluation over {cfg.eval.episodes} episodes (seed {cfg.eval.seed}), per slot:")
    for key, label in (("utility", "utility"), ("energy_j", "energy [J]"), ("delay_s", "delay [s]"),
                       ("qos_ul", "UL QoS"), ("qos_dl", "DL QoS")):
        print(f"  {label:<11} {cfg.train.algo}: {ours[key]['mean']:9.3f} ± {ours[key]['ci95']:.3f}   "
              f"fairness_all: {fair[key]['mean']:9.3f} ± {fair[key]['ci95']:.3f}")
    print(f"  cost reduction vs Fairness_All: {100 * summary['cost_reduction_vs_fairness_all']:.2f} %")
    print(f"wrote {run_dir / 'eval' / 'summary.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
