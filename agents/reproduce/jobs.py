"""The training jobs of the grid: one ``train.py`` process each, run locally or as Ray tasks, cached when
finished, resumed when interrupted, never deleted.

Each job runs ``train.py --resume-or-start <its folder>``: whether it resumes is decided when the process
starts, so a Ray task retried after its worker died (``max_retries``) continues the run from its newest
checkpoint. A job whose folder another live process holds is reported as running elsewhere, never run twice.
SIGTERM or SIGINT to the grid forwards SIGTERM to its running jobs (each checkpoints and stops) and starts no
more; the same command resumes them."""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from agents.reproduce.grid import BUDGETS, GRID, PRESETS, RETRAINED, SEEDS
from agents.run_folder import IN_USE_EXIT, RunLock

RAY_MAX_RETRIES = 3
"""Ray retries of a job whose worker died (or whose train.py was killed by a signal); each resumes."""

STOPPED_EXIT = 130
"""train.py's exit code when a signal stopped it after a checkpoint."""

JOB_TIME = "job_time.json"
"""In a job's folder: ``{"seconds": …, "attempts": …}``, the wall time of its attempts
(:attr:`Job.training_seconds`)."""


@dataclass
class Job:
    name: str
    args: list[str]
    run_dir: Path
    log: Path
    status: str = "pending"
    seconds: float = 0.0
    extra: dict = field(default_factory=dict)

    resume: bool = False
    """Whether its folder held a checkpoint when the grid started (the job then resumes it)."""

    @property
    def training_seconds(self) -> float | None:
        """Wall seconds its ``train.py`` attempts ran, summed over every grid invocation that saw one end
        (``job_time.json`` in its folder, added to by :func:`_finish`); None when none was recorded (a
        folder trained before this was kept, or by hand). An attempt killed with its grid is not counted."""
        return _job_time(self.run_dir)[0]

    def command(self, threads: int) -> list[str]:
        """train.py's arguments: the job's own with ``--resume-or-start <folder>`` for ``--run-dir``, so that
        every attempt, a retry too, resumes the run if it has a checkpoint by then; ``threads`` for its PPO
        updates (the results do not depend on it, so it is not part of the job's identity)."""
        args = list(self.args)
        i = args.index("--run-dir")
        args[i] = "--resume-or-start"
        return args + ["--workers", str(threads)]

    @property
    def finished(self) -> bool:
        """Trained and evaluated with exactly these arguments and the configuration they give today (a budget
        change re-runs the job, and so does a changed default that acts on it, e.g. of the dynamic preset)."""
        spec = self.run_dir / "job.json"
        return ((self.run_dir / "eval" / "summary.json").exists() and spec.exists()
                and json.loads(spec.read_text()) == self.args and self.same_config)

    @property
    def same_config(self) -> bool:
        """Whether the run folder's ``config.yaml`` is what the arguments give now (:meth:`gives`)."""
        from thz_uav.params import ConfigError, read_yaml

        try:
            return self.gives(read_yaml(self.run_dir / "config.yaml"))
        except (ConfigError, OSError, ValueError):
            return False

    def gives(self, config) -> bool:
        """Whether a run's configuration (its ``config.yaml`` as data; keys it predates as they ran) is what the
        arguments give now, keys that cannot act aside (:func:`agents.config.effective_config`); False for
        ``None`` or a configuration that does not read."""
        from agents.train_args import config_from_args, parse_args
        from agents.config import effective_config, run_config_from_dict
        from thz_uav.params import ConfigError

        if config is None:
            return False
        try:
            ran = run_config_from_dict(config)
        except (ConfigError, ValueError, TypeError):
            return False
        return effective_config(ran) == effective_config(config_from_args(parse_args(self.args)))


def make_jobs(budget: str, seeds: int, runs_root: Path, logs: Path, methods: list[str] | None = None) -> list[Job]:
    """The grid's jobs, ``seeds`` per method (only ``methods`` when given: labels of ``grid.yaml``)."""
    labels = [label for label, _ in GRID]
    unknown = sorted(set(methods or ()) - set(labels))
    if unknown:
        raise ValueError(f"unknown grid method(s) {', '.join(unknown)}; the grid has {', '.join(labels)}")
    jobs = []
    for label, extra in GRID:
        if methods is not None and label not in methods:
            continue
        if label in RETRAINED and RETRAINED[label][1] not in BUDGETS[budget]["num_mus"]:
            continue  # a yardstick of the generalisation study at a U this budget does not study
        algo = [] if any(o.startswith("train.algo=") for o in extra) else [f"train.algo={label}"]
        for seed in range(min(seeds, SEEDS[label] or seeds)):
            name = f"{label}__s{seed}"
            overrides = BUDGETS[budget]["overrides"] + algo + extra + [f"seed={seed}"]
            args = ["--run-dir", str(runs_root / name), "--no-progress"]
            if PRESETS[label] != "paper":
                args += ["--config", PRESETS[label]]
            for o in overrides:
                args += ["--set", o]
            jobs.append(Job(name, args, runs_root / name, logs / f"{name}.log"))
    return jobs


class _Stop:
    """Set by SIGTERM or SIGINT while :func:`run_jobs` runs: no more jobs start, the running ones get SIGTERM."""

    event = threading.Event()
    running: set[subprocess.Popen] = set()
    lock = threading.Lock()

    @classmethod
    def request(cls, signum=None, frame=None) -> None:
        if not cls.event.is_set() and signum is not None:
            print(f"\n{signal.Signals(signum).name}: stopping the grid; each running job writes a checkpoint and "
                  "stops (the same command resumes them)", file=sys.stderr, flush=True)
        cls.event.set()
        with cls.lock:
            for proc in cls.running:
                if proc.poll() is None:
                    proc.send_signal(signal.SIGTERM)


def _run_command(args: list[str], log: str, cwd: str, die_with_parent: bool = False) -> int:
    """One ``train.py`` process; its output is appended to ``log`` (one header per attempt). A stop request
    or an exception in the caller (a cancelled Ray task) sends it SIGTERM: it checkpoints and exits.
    ``die_with_parent``: it is killed with the process that started it (a Ray worker killed -9 leaves no
    orphan holding the run folder's lock for the retry)."""
    env = dict(os.environ, PYTHONHASHSEED="0")
    if die_with_parent:
        env["THZ_UAV_DIE_WITH_PARENT"] = str(os.getpid())
    with open(log, "a") as fh:
        fh.write(f"=== attempt on {os.uname().nodename}, pid {os.getpid()}, {time.strftime('%Y-%m-%d %H:%M:%S')}: "
                 f"train.py {' '.join(args)}\n")
        fh.flush()
        proc = subprocess.Popen([sys.executable, "-m", "agents.cli.train", *args], cwd=cwd, stdout=fh,
                                stderr=subprocess.STDOUT, env=env)
        with _Stop.lock:
            _Stop.running.add(proc)
        try:
            return proc.wait()
        except BaseException:
            proc.send_signal(signal.SIGTERM)
            proc.wait()
            raise
        finally:
            with _Stop.lock:
                _Stop.running.discard(proc)


class TrainKilled(RuntimeError):
    """train.py ended by a signal it did not handle (e.g. SIGKILL from the OOM killer): Ray retries it."""


def _ray_job(args: list[str], log: str, cwd: str) -> tuple[int, float]:
    """The body of a Ray task: one attempt of a job, raising :class:`TrainKilled` for Ray to retry; its exit
    code and wall seconds."""
    start = time.perf_counter()
    code = _run_command(args, log, cwd, die_with_parent=True)
    if code < 0:
        raise TrainKilled(f"train.py was killed by {signal.Signals(-code).name}")
    return code, time.perf_counter() - start


def _has_checkpoint(job: "Job") -> bool:
    """Whether the job's folder holds a checkpoint that verifies (an interrupted job to resume), files over
    the size its config allows refused unread."""
    from agents.train_args import config_from_args, parse_args
    from agents.coordinator import newest_verified_checkpoint
    from agents.run_folder import checkpoint_bound_bytes

    from thz_uav.params import ConfigError

    if not any((job.run_dir / "checkpoints").glob("checkpoint_*.pt")):
        return False
    try:
        bound = checkpoint_bound_bytes(config_from_args(parse_args(job.args)))
    except ConfigError:
        return False  # its train.py will say what is wrong
    return newest_verified_checkpoint(job.run_dir / "checkpoints", bound) is not None


def run_jobs(jobs: list[Job], workers: int, backend: str) -> None:
    """Run the jobs not finished yet, ``workers`` at a time (local backend) or as Ray tasks; each job's
    ``status`` says how it ended: done, done (cached), running elsewhere, stopped, not started or FAILED."""
    pending = []
    for j in jobs:
        holder = RunLock(j.run_dir).holder() if j.run_dir.is_dir() else None
        if j.finished:
            j.status = "done (cached)"
        elif holder is not None:
            j.status = f"running elsewhere ({holder})"
            print(f"  {j.name:<22} {j.status}", flush=True)
        else:
            pending.append(j)
    if not pending:
        return
    for j in pending:
        j.log.parent.mkdir(parents=True, exist_ok=True)
        spec = j.run_dir / "job.json"
        if j.run_dir.exists() and not (spec.exists() and json.loads(spec.read_text()) == j.args
                                       and (not (j.run_dir / "config.yaml").exists() or j.same_config)):
            # an attempt with other settings (or other defaults): kept beside, never deleted
            aside = j.run_dir.with_name(f"{j.run_dir.name}.outdated-{time.strftime('%Y%m%d-%H%M%S')}")
            j.run_dir.rename(aside)
            print(f"  {j.name}: its folder held other settings; moved to {aside.name}")
        j.resume = _has_checkpoint(j)  # an interrupted attempt: train.py will continue it
        j.run_dir.mkdir(parents=True, exist_ok=True)
        spec.write_text(json.dumps(j.args))
    from agents.coordinator import available_cpus

    threads = max(1, available_cpus() // max(1, workers))
    print(f"running {len(pending)} job(s) ({len(jobs) - len(pending)} already finished or elsewhere) on {backend} "
          f"with {workers} worker(s)")
    with _stop_on_signals():
        if backend == "ray":
            _run_ray(pending)
        else:
            _run_local(pending, workers, threads)


def training_time_text(jobs: list[Job]) -> str:
    """How long the jobs trained, for a report: their ``train.py`` wall seconds summed (each ran on its own
    core), and for how many of them a time was recorded."""
    known = [t for t in (j.training_seconds for j in jobs) if t is not None]
    if not known:
        return "no training time recorded"
    return (f"the training jobs ran {sum(known) / 3600:.1f} h of train.py wall time in all, one core each "
            f"({len(known)} of {len(jobs)} jobs recorded)")


def _job_time(run_dir: Path) -> tuple[float | None, int]:
    """``job_time.json``'s seconds (None when absent or unreadable) and attempts; a file over 4 KiB, which
    :func:`_add_job_time` never writes, is not read."""
    try:
        with open(run_dir / JOB_TIME, "rb") as fh:
            data = json.loads(fh.read(4097)) if os.fstat(fh.fileno()).st_size <= 4096 else None
        seconds, attempts = float(data["seconds"]), int(data["attempts"])
    except (OSError, ValueError, KeyError, TypeError):
        return None, 0
    return (seconds, attempts) if math.isfinite(seconds) and seconds >= 0 else (None, 0)


def _add_job_time(job: Job, seconds: float) -> None:
    """Add one attempt's wall seconds to the job folder's ``job_time.json`` (written atomically)."""
    from agents.safe_io import write_bytes

    if not job.run_dir.is_dir():
        return
    before, attempts = _job_time(job.run_dir)
    record = {"seconds": round((before or 0.0) + seconds, 1), "attempts": attempts + 1}
    try:
        write_bytes(job.run_dir / JOB_TIME, json.dumps(record).encode())
    except OSError as exc:  # only the report's time column lacks it; the job's own outcome stands
        print(f"  {job.name}: its training time was not recorded ({exc})", file=sys.stderr, flush=True)


class _stop_on_signals:
    """SIGTERM and SIGINT call :meth:`_Stop.request` while the jobs run (main thread only: signals are
    delivered there)."""

    def __enter__(self):
        _Stop.event.clear()
        self.previous = {}
        if threading.current_thread() is threading.main_thread():
            self.previous = {sig: signal.signal(sig, _Stop.request) for sig in (signal.SIGTERM, signal.SIGINT)}
        return self

    def __exit__(self, *exc) -> None:
        for sig, handler in self.previous.items():
            signal.signal(sig, handler)


def _run_local(pending: list[Job], workers: int, threads: int) -> None:
    def one(job: Job) -> None:
        if _Stop.event.is_set():
            job.status = "not started (the grid was stopped)"
            return
        start = time.perf_counter()
        _finish(job, _run_command(job.command(threads), str(job.log), str(Path.cwd())), time.perf_counter() - start)

    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(one, job) for job in pending]
        while not all(f.done() for f in futures):
            time.sleep(0.2)  # the main thread stays free to take a signal
        for f in futures:
            f.result()


def _run_ray(pending: list[Job]) -> None:
    import ray

    ray.init(address=os.environ.get("RAY_ADDRESS") or None, ignore_reinit_error=True, log_to_driver=False)
    task = ray.remote(num_cpus=1, max_retries=RAY_MAX_RETRIES, retry_exceptions=[TrainKilled])(_ray_job)
    refs = {task.remote(j.command(1), str(j.log), str(Path.cwd())): j for j in pending}
    start, cancelled = time.perf_counter(), False  # a task that raised: its time since all were started
    while refs:
        if _Stop.event.is_set() and not cancelled:
            for ref in refs:
                ray.cancel(ref)  # KeyboardInterrupt in the task: its train.py gets SIGTERM and checkpoints
            cancelled = True
        ready, _ = ray.wait(list(refs), num_returns=1, timeout=0.5)
        if not ready:
            continue
        job = refs.pop(ready[0])
        try:
            code, seconds = ray.get(ready[0])
        except Exception as exc:  # noqa: BLE001 - a failed task must not lose the others
            code = STOPPED_EXIT if cancelled else f"ray error: {str(exc).splitlines()[0][:300]}"
            seconds = time.perf_counter() - start
        _finish(job, code, seconds)


def _finish(job: Job, code, seconds: float) -> None:
    job.seconds = seconds
    _add_job_time(job, seconds)
    if code == 0 and job.finished:
        job.status = "done"
    elif code == IN_USE_EXIT:
        job.status = f"running elsewhere (its folder is locked by another process; log {job.log})"
    elif code == STOPPED_EXIT and _Stop.event.is_set():
        job.status = "stopped at a checkpoint (the same command resumes it)"
    elif code == 0:  # train.py finished, but the folder does not hold what this job gives
        job.status = (f"FAILED (train.py exited 0, but {job.run_dir} does not hold this job's finished run: its "
                      "config.yaml is not the configuration the job gives, or eval/summary.json is missing. Was the "
                      "code or a default changed while the grid ran? The same command, with today's code, judges it "
                      f"again; log {job.log})")
    else:
        job.status = f"FAILED ({code}; log {job.log})"
    print(f"  {job.name:<22} {job.status} in {seconds:.0f} s", flush=True)
