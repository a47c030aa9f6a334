"""reproduce.py: the smoke budget end to end, a repeated grid skipping finished jobs, failures reported,
and the Ray backend on a local Ray instance."""
import json
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import reproduce  # noqa: E402

TINY_TRAIN = ["--set", "scenario.num_slots=4", "--set", "train.total_steps=48", "--set", "train.rollout_transitions=24",
              "--set", "train.batch_size=24", "--set", "eval.episodes=1", "--set", "train.hidden_units=16",
              "--no-progress"]


SMOKE = pytest.mark.xdist_group("smoke")
"""The tests of the ``smoke`` grid, on one xdist worker: the module fixture then trains the grid once, not once per
worker."""


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("results")
    runs = tmp_path_factory.mktemp("runs")
    code = reproduce.main(["--budget", "smoke", "--jobs", "2", "--out", str(out), "--runs-root", str(runs)])
    return code, out, runs


@SMOKE
def test_smoke_budget_end_to_end(smoke):
    code, out, runs = smoke
    assert code == 0
    text = (out / "RESULTS.md").read_text()
    assert "The paper's claims beside ours" in text and "utility vs fixed α = 0.3" in text
    summary = json.loads((out / "eval" / "summary.json").read_text())
    assert {"rmappo", "gmappo", "fairness_w", "fairness_p", "fixed_alpha_0.3", "fairness_all", "random",
            "optimization"} <= set(summary["methods"])
    assert (out / "generalisation" / "generalisation.csv").exists()
    assert (out / "tradeoff" / "tradeoff.csv").exists()
    import pandas as pd

    churn = pd.read_csv(out / "churn" / "churn.csv")
    assert set(churn.study) == {"arrival_rate", "mu_speed"}
    assert {"rmappo_dynamic", "rmappo_static", "fairness_all", "optimization"} <= set(churn.method)
    reference = churn[churn.method == "optimization"]
    assert (reference.vs_reference_pct == 0).all() and churn.vs_reference_ci95_pct.notna().all()
    assert "Cost above `optimization` against the MU arrival rate" in text
    assert "main" not in summary["methods"] and "rmappo_dynamic" not in summary["methods"]
    assert (out / "figures" / "fig_churn_arrivals.png").exists() and (out / "figures" / "fig_churn_speed.png").exists()
    assert "Dynamic network" in text
    loss = pd.read_csv(out / "generalisation" / "generalisation_loss.csv")
    assert loss.loss_ci95_pct.notna().all()
    assert sorted(loss[loss.method == "rmappo_mean"].num_mus) == [20, 80]  # the smoke budget's U ≠ 50
    assert sorted(loss[loss.method == "rmappo_range"].num_mus) == [20, 50, 80]  # the range model at every U
    assert set(loss[loss.method == "rmappo_range"].against) == {"rmappo_mean_at20", "rmappo_mean", "rmappo_mean_at80"}
    assert "rmappo_range" in set(churn.method)  # pooled methods keep apart in the churn study
    assert "Generalisation loss" in text
    assert "## Ablation" in text
    assert "| ORB | + the move as a residual on the economical orbit (the default until the cruise frame)" in text
    assert "Fairness_All flown on the economical orbit" in text
    assert "What the power agent can gain at most" in text
    pngs = list((out / "figures").glob("*.png"))
    assert len(pngs) >= 8 and all(p.stat().st_size > 0 for p in pngs)
    import re

    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert len(images) >= 8 and all((out / image).is_file() for image in images), images  # no '.png.png' links


@SMOKE
def test_power_ceiling_prices_the_reference_powers_against_equal_splits(smoke, tmp_path):
    """The reference's powers are the optimum for its α and shares, so no equal split costs less; and a trace
    whose powers already are the equal split over all MUs prices that split exactly as its own."""
    import pandas as pd

    from agents.reproduce.studies import power_ceiling

    _, out, _ = smoke
    traces = out / "eval" / "traces" / "optimization"
    costs = power_ceiling(traces / "trace_mu.csv")
    assert costs["slots"] > 0
    for split in ("equal over all MUs", "equal over the offloaders"):
        assert costs[split] >= costs["reference"] - 1e-9 * costs["reference"], split
    trace = pd.read_csv(traces / "trace_mu.csv")
    count = trace.groupby(["episode", "scenario", "slot", "uav"])["task_bits"].transform("size")
    from thz_uav.trace import read_params

    trace["p_dl_w"] = read_params(traces).channel.power_dl_max_w / count
    copy = tmp_path / "equal"
    copy.mkdir()
    for f in traces.iterdir():
        if f.name != "trace_mu.csv":
            (copy / f.name).write_bytes(f.read_bytes())
    trace.to_csv(copy / "trace_mu.csv", index=False)
    equal = power_ceiling(copy / "trace_mu.csv")
    assert equal["reference"] == pytest.approx(equal["equal over all MUs"], rel=1e-12)


@SMOKE
def test_repeated_grid_skips_finished_jobs(smoke):
    _, _, runs = smoke
    jobs = reproduce.make_jobs("smoke", 1, runs, runs / "logs")
    assert all(j.finished for j in jobs)
    reproduce.run_jobs(jobs, 2, "local")
    assert {j.status for j in jobs} == {"done (cached)"}


@SMOKE
def test_repeated_grid_runs_no_evaluation_again(smoke, capsys):
    """Every study's evaluation is held by its folder, so the repeated grid only redraws and rewrites the report."""
    _, out, runs = smoke
    before = {p: p.read_text() for p in out.rglob("summary.json")}
    capsys.readouterr()
    assert reproduce.main(["--budget", "smoke", "--jobs", "2", "--out", str(out), "--runs-root", str(runs)]) == 0
    assert re.search(r"studies: 0 evaluation\(s\) run, \d+ already held", capsys.readouterr().out)
    assert {p: p.read_text() for p in out.rglob("summary.json")} == before
    runs_table = (out / "RESULTS.md").read_text().split("## Runs", 1)[1]
    assert "| rmappo__s0 | done (cached) | " in runs_table and "| — |" not in runs_table  # the first run's times


@SMOKE
def test_studies_run_ahead_of_the_grid_make_the_grids_requests(smoke, capsys, tmp_path):
    """experiments/grid_ahead.py runs the grid's own studies: over a finished grid every evaluation is already held;
    over a grid with nothing finished, the studies that wait for trained methods do not run."""
    sys.path.insert(0, str(ROOT / "experiments"))
    import grid_ahead

    _, out, runs = smoke
    before = {p: p.read_text() for p in out.rglob("summary.json")}
    capsys.readouterr()
    assert grid_ahead.main(["--budget", "smoke", "--runs-root", str(runs), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "not yet" not in printed and re.search(r"studies: 0 evaluation\(s\) run, \d+ already held", printed)
    assert {p: p.read_text() for p in out.rglob("summary.json")} == before
    assert grid_ahead.main(["--budget", "smoke", "--runs-root", str(tmp_path / "runs"), "--out", str(tmp_path / "out"),
                            "--studies", "main", "churn"]) == 0
    printed = capsys.readouterr().out
    assert "main: not yet; waiting for rmappo" in printed and "churn: not yet" in printed
    assert "studies: 0 evaluation(s) run, 0 already held" in printed and not (tmp_path / "out").exists()


@SMOKE
def test_a_changed_default_reruns_only_the_jobs_it_acts_on(smoke, tmp_path):
    """A run folder whose config differs from what its arguments give today is not finished, unless the key cannot
    act on it (the network section of a static-network run)."""
    import shutil

    import yaml

    _, _, runs = smoke
    by_name = {j.name: j for j in reproduce.make_jobs("smoke", 1, runs, runs / "logs")}
    for name, acts in (("rmappo_dynamic__s0", True), ("rmappo__s0", False)):
        job = by_name[name]
        copy = tmp_path / name
        shutil.copytree(job.run_dir, copy)
        moved = reproduce.Job(name, job.args, copy, tmp_path / f"{name}.log")
        assert moved.finished
        config = yaml.safe_load((copy / "config.yaml").read_text())
        config["network"]["unserved_cost"] = "none"  # as a run written before the key existed ran
        (copy / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
        assert moved.finished is not acts, name


@SMOKE
def test_a_run_with_auto_resolved_by_hand_is_the_same_job(smoke, tmp_path):
    """``reward.alpha_credit: per_mu`` written out is what ``auto`` means under the binary α map, so a run trained
    with it is the job that gives ``auto`` today; ``slot`` is another run."""
    import shutil

    import yaml

    _, _, runs = smoke
    job = {j.name: j for j in reproduce.make_jobs("smoke", 1, runs, runs / "logs")}["rmappo__s0"]
    for credit, same in (("per_mu", True), ("slot", False)):
        copy = tmp_path / credit
        shutil.copytree(job.run_dir, copy)
        config = yaml.safe_load((copy / "config.yaml").read_text())
        assert config["reward"]["alpha_credit"] == "auto" and config["actions"]["alpha"] in ("auto", "binary")
        config["reward"]["alpha_credit"] = credit
        (copy / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
        assert reproduce.Job("rmappo__s0", job.args, copy, tmp_path / f"{credit}.log").finished is same, credit


def test_methods_select_part_of_the_grid(tmp_path):
    jobs = reproduce.make_jobs("smoke", 2, tmp_path, tmp_path / "logs", ["rmappo", "rmappo_dynamic"])
    assert [j.name for j in jobs] == ["rmappo__s0", "rmappo__s1", "rmappo_dynamic__s0", "rmappo_dynamic__s1"]
    assert jobs[2].args[3:5] == ["--config", "dynamic"]
    retrained = reproduce.make_jobs("smoke", 3, tmp_path, tmp_path / "logs", ["rmappo_mean_at20", "rmappo_mean_at35"])
    assert [j.name for j in retrained] == ["rmappo_mean_at20__s0"]  # one seed; U = 35 is no U of the smoke budget
    with pytest.raises(ValueError, match="unknown grid method"):
        reproduce.make_jobs("smoke", 1, tmp_path, tmp_path / "logs", ["rmapo"])
    assert reproduce.main(["--budget", "smoke", "--methods", "rmapo", "--runs-root", str(tmp_path)]) == 2


def _tiny_jobs(root: Path, names_and_extra):
    jobs = []
    for name, extra in names_and_extra:
        run_dir = root / name
        jobs.append(reproduce.Job(name, ["--run-dir", str(run_dir)] + TINY_TRAIN + extra, run_dir, root / f"{name}.log"))
    return jobs


def test_failed_job_is_reported_without_losing_the_others(tmp_path):
    jobs = _tiny_jobs(tmp_path, [("ok", []), ("bad", ["--set", "scenario.num_mus=-3"])])
    reproduce.run_jobs(jobs, 2, "local")
    status = {j.name: j.status for j in jobs}
    assert status["ok"] == "done"
    assert status["bad"].startswith("FAILED")
    assert "scenario.num_mus" in (tmp_path / "bad.log").read_text()


def test_a_job_that_exits_0_without_its_run_says_why(tmp_path):
    """train.py exits 0 but the folder does not hold the job's run (here: nothing at all; in practice a config.yaml
    written by code newer than the grid's): the status names the folder and what to do, not just the exit code."""
    from agents.reproduce.jobs import _finish

    (job,) = _tiny_jobs(tmp_path, [("ran", [])])
    _finish(job, 0, 1.0)
    assert job.status.startswith("FAILED (train.py exited 0") and str(job.run_dir) in job.status
    assert "The same command" in job.status


def test_a_jobs_training_time_adds_up_over_its_attempts(tmp_path):
    """Each attempt the grid sees end adds its wall seconds to the folder's job_time.json, so a job found done
    by a later invocation still reports how long it trained; a folder without the record says so."""
    from agents.reproduce.jobs import JOB_TIME, _finish, training_time_text

    a, b = _tiny_jobs(tmp_path, [("a", []), ("b", [])])
    assert a.training_seconds is None and training_time_text([a]) == "no training time recorded"
    a.run_dir.mkdir(parents=True)
    _finish(a, 130, 100.0)  # stopped at a checkpoint
    _finish(a, 0, 50.25)  # resumed to the end
    assert a.training_seconds == pytest.approx(150.2, abs=0.1)
    assert json.loads((a.run_dir / JOB_TIME).read_text())["attempts"] == 2
    assert training_time_text([a, b]) == ("the training jobs ran 0.0 h of train.py wall time in all, one core each "
                                          "(1 of 2 jobs recorded)")
    b.run_dir.mkdir(parents=True)
    (b.run_dir / JOB_TIME).write_text(json.dumps({"seconds": 1.0, "attempts": 1, "pad": "x" * 5000}))
    assert b.training_seconds is None  # over 4 KiB: never written by the grid, not read
    (b.run_dir / JOB_TIME).write_text(json.dumps({"seconds": float("nan"), "attempts": 1}))
    assert b.training_seconds is None


@pytest.mark.xdist_group("ray")  # one Ray cluster at a time under pytest -n
def test_ray_backend_two_job_grid(tmp_path):
    pytest.importorskip("ray")
    jobs = _tiny_jobs(tmp_path, [("a", []), ("b", ["--set", "seed=1"])])
    reproduce.run_jobs(jobs, 2, "ray")
    import ray

    ray.shutdown()
    assert [j.status for j in jobs] == ["done", "done"]


@pytest.mark.xdist_group("ray")  # one Ray cluster at a time under pytest -n
def test_ray_retry_resumes_a_job_whose_worker_was_killed(tmp_path):
    """kill -9 of the Ray worker running a job, after the job's first checkpoint: Ray retries the task, the
    retry's ``train.py --resume-or-start`` resumes from that checkpoint, and the job ends with the parameters
    of an uninterrupted run."""
    ray = pytest.importorskip("ray")
    import os
    import signal
    import threading
    import time

    import torch

    import train
    from agents.coordinator import latest_checkpoint, read_checkpoint

    # long enough after the first checkpoint that a loaded machine still kills the worker mid-run
    extra = ["--set", "train.total_steps=480", "--set", "train.checkpoint_steps=24"]
    (job,) = _tiny_jobs(tmp_path, [("killed", extra)])
    killed = {}

    def kill_the_worker() -> None:
        deadline = time.time() + 900  # a safeguard only: on a loaded machine the first checkpoint can take minutes
        while time.time() < deadline and not list((job.run_dir / "checkpoints").glob("checkpoint_*.pt")):
            time.sleep(0.02)
        while time.time() < deadline and not (job.run_dir / ".lock").exists():
            time.sleep(0.02)
        pid = int((job.run_dir / ".lock").read_text().split()[2])  # "train.py pid N on HOST since ..."
        worker = int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
        killed["cmdline"] = Path(f"/proc/{worker}/cmdline").read_bytes().decode(errors="replace")
        os.kill(worker, signal.SIGKILL)

    killer = threading.Thread(target=kill_the_worker)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        killer.start()
        reproduce.run_jobs([job], 1, "ray")
        killer.join()
    finally:
        ray.shutdown()
    assert killed["cmdline"].startswith("ray::"), killed  # it was the Ray worker that died
    assert job.status == "done", job.status
    log = job.log.read_text()
    assert log.count("=== attempt on ") == 2 and "resuming" not in log.split("=== attempt on ")[1]
    resumed = re.search(rf"resuming {re.escape(str(job.run_dir))} from checkpoint_(\d+)\.pt at (\d+) steps",
                        log.split("=== attempt on ")[2])
    assert resumed and 24 <= int(resumed.group(2)) < 480 and int(resumed.group(1)) == int(resumed.group(2)), log
    straight = tmp_path / "straight"
    args = list(job.args)
    args[args.index("--run-dir") + 1] = str(straight)
    assert train.main(args) == 0
    ours, theirs = (read_checkpoint(latest_checkpoint(r / "checkpoints")) for r in (job.run_dir, straight))
    assert ours["num_timesteps"] == theirs["num_timesteps"] == 480
    for name, model in theirs["models"].items():
        assert all(torch.equal(ours["models"][name]["policy"][k], v) for k, v in model["policy"].items()), name
