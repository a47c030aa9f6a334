"""Reproduce §V of the paper and go past it: train the grid, evaluate, draw every figure, write RESULTS.md.

    python reproduce.py --budget smoke                 # a few minutes (what CI runs)
    python reproduce.py --budget quick --jobs 2        # the whole grid, 3 seeds, 100,000 steps, under an hour on 2 cores
    python reproduce.py --budget paper --seeds 5       # the paper's 200,000-step budget
    python reproduce.py --budget quick --backend ray   # the same jobs on a Ray cluster (RAY_ADDRESS)

The grid is every algorithm of the paper (RMAPPO, GMAPPO, Fairness_W, Fairness_P), RMAPPO with α fixed
to 0.3, 0.5, 0.7, and RMAPPO with the pooled (masked-mean) attention encoder for the generalisation
study, each for N training seeds. A job is one ``train.py`` process writing ``runs/reproduce_<budget>/<job>``;
a job whose ``eval/summary.json`` exists is finished and is not run again when the command is repeated,
and a failed job is reported (its log kept) without stopping the others. Then:

1. ``evaluate.py`` over every run and the baselines Fairness_All (hovering, and flown on the economical
   orbit), random allocation and our optimisation reference (flying the orbit, and hovering), on the same
   seeded episodes;
2. generalisation: the pooled-encoder RMAPPO models, trained with U = 50, evaluated without retraining
   on U ∈ {20, 35, 50, 65, 80} (and the concat models where their M allows), against the baselines;
3. the energy–delay trade-off of the optimisation reference and Fairness_All over η;
4. every figure (``plots/``) and ``RESULTS.md`` (our numbers beside each of the paper's claims, with
   95 % confidence intervals) into ``results/<budget>/``.

The Ray backend (``pip install -e ".[ray]"``) submits the same job commands as Ray tasks; every node must
see this repository at the same path (a shared file system), and ``RAY_ADDRESS`` selects the cluster
(unset: a local Ray instance is started).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


BUDGETS = {
    "smoke": {"overrides": ["scenario.num_slots=10", "train.total_steps=480", "train.rollout_transitions=240",
                            "train.batch_size=48", "eval.episodes=2"],
              "seeds": 1, "eval_episodes": 2, "num_mus": [20, 50, 80], "etas": [0.05, 0.5]},
    "quick": {"overrides": ["train.total_steps=100000"], "seeds": 3, "eval_episodes": 10,
              "num_mus": [20, 35, 50, 65, 80], "etas": [0.01, 0.05, 0.2, 0.5, 0.9]},
    "paper": {"overrides": [], "seeds": 3, "eval_episodes": 20,
              "num_mus": [20, 35, 50, 65, 80], "etas": [0.01, 0.05, 0.2, 0.5, 0.9]},
}
"""Training overrides, default seeds, evaluation episodes and study grids of each budget."""

GRID = [("rmappo", []), ("rmappo_opt", []), ("gmappo", []), ("fairness_w", []), ("fairness_p", []),
        ("fixed_alpha_0.3", ["train.algo=fixed_alpha", "train.fixed_alpha=0.3"]),
        ("fixed_alpha_0.5", ["train.algo=fixed_alpha", "train.fixed_alpha=0.5"]),
        ("fixed_alpha_0.7", ["train.algo=fixed_alpha", "train.fixed_alpha=0.7"]),
        ("rmappo_mean", ["train.pooling=mean", "train.head=mlp", f"scenario.max_mus_per_uav={math.ceil(80 / 3)}"])]
"""(label, extra overrides) of every trained method; the label doubles as ``train.algo`` when no override sets it.
The pooled-encoder runs get M = 27 MU slots, enough for U = 80 with V = 3: the encoder takes any number of MUs,
but the per-MU action heads fix M at training time."""

BASELINES = ["fairness_all", "fairness_all_orbit", "random", "optimization", "optimization_hover"]

PAPER_CLAIMS = {
    "utility": "RMAPPO's network utility beats the benchmarks by 2.22 %, 15.55 % and 17.77 %",
    "rates": "MU rates beat fair and random allocation by 3.53 % and 19.74 %",
    "alpha": "optimised α beats fixed α = 0.3, 0.5, 0.7 by 30.45 %, 13.97 % and 5.22 %",
}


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
        """Trained and evaluated with exactly these arguments (a budget change re-runs the job)."""
        spec = self.run_dir / "job.json"
        return ((self.run_dir / "eval" / "summary.json").exists() and spec.exists()
                and json.loads(spec.read_text()) == self.args)


def make_jobs(budget: str, seeds: int, runs_root: Path, logs: Path) -> list[Job]:
    jobs = []
    for label, extra in GRID:
        algo = [] if any(o.startswith("train.algo=") for o in extra) else [f"train.algo={label.split('_mean')[0]}"]
        for seed in range(seeds):
            name = f"{label}__s{seed}"
            overrides = BUDGETS[budget]["overrides"] + algo + extra + [f"seed={seed}"]
            args = ["--run-dir", str(runs_root / name), "--no-progress"]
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


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _has_checkpoint(run_dir: Path) -> bool:
    """Whether ``run_dir`` holds a checkpoint that verifies (an interrupted job to resume)."""
    import warnings

    from agents.coordinator import latest_checkpoint

    if not (run_dir / "checkpoints").is_dir():
        return False
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            latest_checkpoint(run_dir / "checkpoints")
            return True
        except FileNotFoundError:
            return False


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
        if j.run_dir.exists() and not (spec.exists() and json.loads(spec.read_text()) == j.args):
            # an attempt with other settings: kept beside, never deleted
            aside = j.run_dir.with_name(f"{j.run_dir.name}.outdated-{time.strftime('%Y%m%d-%H%M%S')}")
            j.run_dir.rename(aside)
            print(f"  {j.name}: its folder held other settings; moved to {aside.name}")
        j.resume = _has_checkpoint(j.run_dir)  # an interrupted attempt: continue it
        j.run_dir.mkdir(parents=True, exist_ok=True)
        spec.write_text(json.dumps(j.args))
    threads = max(1, _cpus() // max(1, workers))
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


def evaluate(run_dirs: list[Path], out: Path, episodes: int, overrides: list[str], baselines=BASELINES) -> dict:
    from agents.cli import evaluate as evaluate_cli

    args = [str(r) for r in run_dirs] + ["--episodes", str(episodes), "--out", str(out), "--baselines", *baselines]
    for o in overrides:
        args += ["--set", o]
    if evaluate_cli.main(args) != 0:
        raise RuntimeError(f"evaluation into {out} failed")
    return json.loads((out / "summary.json").read_text())


def generalisation(jobs: list[Job], out: Path, episodes: int, num_mus: list[int], base_overrides: list[str]) -> Path:
    rows = []
    for u in num_mus:
        m = max(20, math.ceil(u / 3))
        sets = [f"scenario.num_mus={u}", f"scenario.max_mus_per_uav={m}"]
        groups = {}
        if u <= 80:  # the pooled runs keep their M = 27 slots
            groups["rmappo_mean"] = ([j.run_dir for j in jobs if j.name.startswith("rmappo_mean") and j.finished],
                                     [f"scenario.num_mus={u}"])
        if m == 20:  # the concat encoder's M is fixed at training time
            groups["rmappo"] = ([j.run_dir for j in jobs if j.name.startswith("rmappo__") and j.finished], sets)
        for label, (dirs, run_sets) in groups.items():
            if not dirs:
                continue
            summary = evaluate(dirs, out / f"U{u}_{label}", episodes, run_sets, baselines=[])
            body = next(iter(summary["methods"].values()))
            rows.append({"method": label, "num_mus": u, "utility_mean": body["utility"]["mean"],
                         "utility_ci95": body["utility"]["ci95"], "cost_per_mu": body["cost"]["mean"] / u})
        summary = evaluate([], out / f"U{u}_baselines", episodes, base_overrides + sets,
                           baselines=["fairness_all", "optimization"])
        for label, body in summary["methods"].items():
            rows.append({"method": label, "num_mus": u, "utility_mean": body["utility"]["mean"],
                         "utility_ci95": body["utility"]["ci95"], "cost_per_mu": body["cost"]["mean"] / u})
    import pandas as pd

    path = out / "generalisation.csv"
    pd.DataFrame(rows).to_csv(path, index=False)
    return path


def tradeoff(out: Path, episodes: int, etas: list[float], base_overrides: list[str]) -> Path:
    rows = []
    for eta in etas:
        summary = evaluate([], out / f"eta{eta:g}", episodes, base_overrides + [f"objective.eta={eta}"],
                           baselines=["fairness_all", "optimization"])
        for label, body in summary["methods"].items():
            rows.append({"method": label, "eta": eta, "energy_j_mean": body["energy_j"]["mean"],
                         "energy_j_ci95": body["energy_j"]["ci95"], "delay_s_mean": body["delay_s"]["mean"],
                         "delay_s_ci95": body["delay_s"]["ci95"]})
    import pandas as pd

    path = out / "tradeoff.csv"
    pd.DataFrame(rows).to_csv(path, index=False)
    return path


# ------------------------------------------------------------------------------------------ RESULTS.md
def _paired(per_slot, ours: str, other: str, metric: str, higher_is_better: bool):
    """Improvement of ``ours`` over ``other`` per evaluation episode (paired by common random numbers),
    averaged over training runs: mean and 95 % CI in %."""
    from agents.evaluation import mean_ci95

    def per_episode(method):
        df = per_slot[per_slot.method == method]
        return df.groupby(["eval_seed", "episode"])[metric].mean()

    a, b = per_episode(ours), per_episode(other)
    a, b = a.align(b, join="inner")
    if a.empty:
        return None
    if higher_is_better:
        values = 100 * (a.values - b.values) / np.abs(b.values)
    else:  # a cost: improvement is the relative reduction
        values = 100 * (b.values - a.values) / np.abs(b.values)
    return mean_ci95(values)


def _budget_steps(budget: str) -> str:
    steps = [o.split("=", 1)[1] for o in BUDGETS[budget]["overrides"] if o.startswith("train.total_steps=")]
    return f"{int(steps[0]):,}" if steps else "200,000"


def _fmt(result) -> str:
    if result is None:
        return "n/a"
    mean, half = result
    return f"{mean:+.2f} % ± {half:.2f}"


def write_results(out: Path, budget: str, seeds: int, eval_summary: dict, jobs: list[Job], figures: list[Path],
                  command: str, minutes: float) -> Path:
    import pandas as pd

    per_slot = pd.read_csv(out / "eval" / "per_slot.csv")
    methods = eval_summary["methods"]
    lines = [f"# Results ({budget} budget, {seeds} training seed(s))", "",
             f"Produced by `{command}` in {minutes:.0f} minutes on a 2-core CPU machine, "
             f"{_budget_steps(budget)} training steps per run (the paper: 200,000). "
             f"Evaluation: {eval_summary['episodes_per_seed']} episodes × seeds {eval_summary['seeds']}, the same "
             "episodes for every method (common random numbers). ± is a 95 % confidence half-width over "
             "episodes (paired differences for the improvements).", ""]
    failed = [j for j in jobs if not j.status.startswith("done")]
    if failed:
        lines += ["**Failed jobs:** " + ", ".join(f"{j.name} ({j.status})" for j in failed), ""]
    lines += ["## Every method, per slot", "",
              "| method | utility | energy [J] | delay [s] | UL rate [Gbit/s] | UL / DL QoS | violations (ω_ul, ω_dl, p, C14) |",
              "|---|---|---|---|---|---|---|"]
    for label, body in methods.items():
        v = [body[k]["mean"] for k in ("violation_w_ul", "violation_w_dl", "violation_power", "violation_separation")]
        lines.append(f"| {label} | {body['utility']['mean']:.3f} ± {body['utility']['ci95']:.3f}"
                     f"{' (seeds ± ' + format(body['utility']['ci95_seeds'], '.3f') + ')' if len(body['runs']) > 1 else ''}"
                     f" | {body['energy_j']['mean']:.1f} | {body['delay_s']['mean']:.3f} | "
                     f"{body['mean_rate_ul_bps']['mean'] / 1e9:.1f} | {body['qos_ul']['mean']:.2f} / {body['qos_dl']['mean']:.2f} | "
                     + " / ".join(f"{x:.2f}" for x in v) + " |")
    lines += ["", "## The paper's claims beside ours", "",
              "| claim (paper §V) | paper | ours: RMAPPO's improvement | agrees? |", "|---|---|---|---|"]

    def row(claim, paper, ours_result, expect_positive=True):
        agrees = "n/a" if ours_result is None else (
            "yes" if (ours_result[0] - ours_result[1] > 0) == expect_positive and ours_result[0] - ours_result[1] > 0
            else ("no (CI spans 0)" if ours_result[0] - ours_result[1] <= 0 <= ours_result[0] + ours_result[1]
                  else "no"))
        lines.append(f"| {claim} | {paper} | {_fmt(ours_result)} | {agrees} |")

    for other in ("gmappo", "fairness_w", "fairness_p", "fairness_all"):
        row(f"utility vs {other}", "one of 2.22 / 15.55 / 17.77 %", _paired(per_slot, "rmappo", other, "cost", False))
    row("mean UL rate vs fair allocation (Fairness_All)", "+3.53 %", _paired(per_slot, "rmappo", "fairness_all", "mean_rate_ul_bps", True))
    row("mean UL rate vs random allocation", "+19.74 %", _paired(per_slot, "rmappo", "random", "mean_rate_ul_bps", True))
    for alpha, claim in (("0.3", "+30.45 %"), ("0.5", "+13.97 %"), ("0.7", "+5.22 %")):
        row(f"utility vs fixed α = {alpha}", claim, _paired(per_slot, "rmappo", f"fixed_alpha_{alpha}", "cost", False))
    gap = _paired(per_slot, "optimization", "rmappo", "cost", False)
    if gap is None:
        gap_text = "not evaluated"
    elif gap[0] > 0:
        gap_text = (f"the reference's cost is {gap[0]:.2f} % ± {gap[1]:.2f} below RMAPPO's (the reference circles its "
                    "MUs' centroid at the flight model's economical speed, 126 W against 168.5 W hovering)")
    else:
        gap_text = (f"RMAPPO's cost is {-gap[0]:.2f} % ± {gap[1]:.2f} below the flying reference's")
    lines += ["", "## Beyond the paper", "",
              f"- **Gap to the optimisation reference** (economical orbit around the centroid, BCD over ω, p, α, c each "
              f"slot): {gap_text}."]
    hist = []
    for j in jobs:
        if j.name.startswith("rmappo__") and (j.run_dir / "history.csv").exists():
            hist.append(pd.read_csv(j.run_dir / "history.csv"))
    if hist:
        agents = [c.split("/")[0] for c in hist[0].columns if c.endswith("/reward")]
        finals = {a: np.mean([h[f"{a}/reward"].tail(5).mean() for h in hist]) for a in agents}
        firsts = {a: np.mean([h[f"{a}/reward"].head(5).mean() for h in hist]) for a in agents}
        best = max(finals, key=finals.get)
        lines.append("- **Convergence** (RMAPPO's per-episode reward, first 5 → last 5 training episodes, mean over "
                     "seeds): " + ", ".join(f"{a} {firsts[a]:.1f} → {finals[a]:.1f}" for a in agents)
                     + f". Largest final reward: **{best}** (paper: the trajectory agent). Rewards of agents differ "
                     "by their penalties, so this ordering says little about influence on utility.")
    gen = out / "generalisation" / "generalisation.csv"
    if gen.exists():
        g = pd.read_csv(gen)
        lines += ["", "**Generalisation** (trained with U = 50, evaluated on other U without retraining; utility per slot):", "",
                  "| method | " + " | ".join(f"U = {u}" for u in sorted(g.num_mus.unique())) + " |",
                  "|---|" + "---|" * g.num_mus.nunique()]
        for label, body in g.groupby("method"):
            cells = {r.num_mus: f"{r.utility_mean:.2f} ± {r.utility_ci95:.2f}" for r in body.itertuples()}
            lines.append(f"| {label} | " + " | ".join(cells.get(u, "—") for u in sorted(g.num_mus.unique())) + " |")
    lines += ["", "## Figures", ""]
    for fig in figures:
        if fig.suffix == ".png":
            lines.append(f"![{fig.stem}](figures/{fig.name})")
    lines += ["", "## Runs", "", "| job | status | seconds |", "|---|---|---|"]
    lines += [f"| {j.name} | {j.status} | {j.seconds:.0f} |" for j in jobs]
    path = out / "RESULTS.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--budget", choices=list(BUDGETS), default="smoke")
    parser.add_argument("--seeds", type=int, help="training seeds per algorithm (default: the budget's)")
    parser.add_argument("--jobs", type=int, default=2, help="parallel training processes (local backend)")
    parser.add_argument("--backend", choices=("local", "ray"), default="local")
    parser.add_argument("--out", type=Path, help="results folder (default results/<budget>)")
    parser.add_argument("--runs-root", type=Path, help="training runs (default runs/reproduce_<budget>)")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    budget = BUDGETS[args.budget]
    seeds = args.seeds or budget["seeds"]
    out = args.out or Path("results") / args.budget
    runs_root = args.runs_root or Path("runs") / f"reproduce_{args.budget}"
    out.mkdir(parents=True, exist_ok=True)
    jobs = make_jobs(args.budget, seeds, runs_root, runs_root / "logs")
    run_jobs(jobs, args.jobs, args.backend)
    done = [j for j in jobs if j.finished]
    failed = [j for j in jobs if not j.finished]
    if failed:
        print(f"{len(failed)} job(s) failed: " + ", ".join(f"{j.name} (log {j.log})" for j in failed), file=sys.stderr)
    sim_overrides = [o for o in budget["overrides"] if not o.startswith(("train.", "eval."))]
    main_runs = [j.run_dir for j in done if not j.name.startswith("rmappo_mean")]
    eval_summary = evaluate(main_runs, out / "eval", budget["eval_episodes"], [])
    generalisation(jobs, out / "generalisation", budget["eval_episodes"], budget["num_mus"], sim_overrides)
    tradeoff(out / "tradeoff", budget["eval_episodes"], budget["etas"], sim_overrides)
    from plots import all as all_plots

    figures = all_plots.make_all([j.run_dir for j in done], out / "eval", out / "figures",
                                 generalisation_csv=out / "generalisation" / "generalisation.csv",
                                 tradeoff_csv=out / "tradeoff" / "tradeoff.csv")
    command = "python reproduce.py " + " ".join(argv if argv is not None else sys.argv[1:])
    path = write_results(out, args.budget, seeds, json.loads((out / "eval" / "summary.json").read_text()), jobs,
                         [Path(f) for f in figures], command.strip(), (time.perf_counter() - start) / 60)
    print(f"wrote {path}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
