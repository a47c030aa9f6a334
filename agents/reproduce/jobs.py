"""The training jobs of the grid: one ``train.py`` process each, run locally or as Ray tasks, cached when
finished, resumed when interrupted, never deleted."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from agents.reproduce.grid import BUDGETS, GRID, PRESETS, RETRAINED, SEEDS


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

    def command(self, threads: int) -> list[str]:
        """train.py's arguments: the job's own, or ``--resume`` of its folder; ``threads`` for its PPO updates
        (the results do not depend on it, so it is not part of the job's identity)."""
        args = ["--resume", str(self.run_dir), "--no-progress"] if self.resume else list(self.args)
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
        """Whether the run folder's ``config.yaml`` (keys it predates as they ran) is what the arguments give
        now, keys that cannot act aside (:func:`agents.config.effective_config`)."""
        from agents.cli.train import config_from_args, parse_args
        from agents.config import effective_config, run_config_from_dict
        from thz_uav.params import ConfigError, read_yaml

        try:
            ran = run_config_from_dict(read_yaml(self.run_dir / "config.yaml"))
        except (ConfigError, OSError, ValueError):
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


def _run_command(args: list[str], log: str, cwd: str) -> int:
    """One ``train.py`` process; its output goes to ``log``. Also the body of the Ray task."""
    env = dict(os.environ, PYTHONHASHSEED="0")
    with open(log, "w") as fh:
        return subprocess.call([sys.executable, "-m", "agents.cli.train", *args], cwd=cwd, stdout=fh,
                               stderr=subprocess.STDOUT, env=env)


def _has_checkpoint(run_dir: Path) -> bool:
    """Whether ``run_dir`` holds a checkpoint that verifies (an interrupted job to resume)."""
    from agents.coordinator import newest_verified_checkpoint

    return newest_verified_checkpoint(run_dir / "checkpoints") is not None


def run_jobs(jobs: list[Job], workers: int, backend: str) -> None:
    pending = [j for j in jobs if not j.finished]
    for j in jobs:
        if j.finished:
            j.status = "done (cached)"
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
        j.resume = _has_checkpoint(j.run_dir)  # an interrupted attempt: continue it
        j.run_dir.mkdir(parents=True, exist_ok=True)
        spec.write_text(json.dumps(j.args))
    from agents.coordinator import available_cpus

    threads = max(1, available_cpus() // max(1, workers))
    print(f"running {len(pending)} job(s) ({len(jobs) - len(pending)} already finished) on {backend} with {workers} worker(s)")
    if backend == "ray":
        import ray

        ray.init(address=os.environ.get("RAY_ADDRESS") or None, ignore_reinit_error=True, log_to_driver=False)
        task = ray.remote(num_cpus=1)(_run_command)
        refs = {task.remote(j.command(1), str(j.log), str(Path.cwd())): j for j in pending}
        start = time.perf_counter()
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1)
            job = refs.pop(ready[0])
            try:
                code = ray.get(ready[0])
            except Exception as exc:  # noqa: BLE001 - a failed task must not lose the others
                code = f"ray error: {exc}"
            _finish(job, code, time.perf_counter() - start)
        return

    def one(job: Job) -> None:
        start = time.perf_counter()
        _finish(job, _run_command(job.command(threads), str(job.log), str(Path.cwd())), time.perf_counter() - start)

    with ThreadPoolExecutor(max_workers=workers) as pool:
        list(pool.map(one, pending))


def _finish(job: Job, code, seconds: float) -> None:
    job.seconds = seconds
    job.status = "done" if code == 0 and job.finished else f"FAILED ({code}; log {job.log})"
    print(f"  {job.name:<22} {job.status} in {seconds:.0f} s", flush=True)
