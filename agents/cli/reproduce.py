"""Reproduce §V of the paper and go past it: train the grid, evaluate, draw every figure, write RESULTS.md.

    python reproduce.py --budget smoke                 # a few minutes (what CI runs)
    python reproduce.py --budget quick --jobs 2        # the whole grid, 3 seeds, 100,000 steps per run
    python reproduce.py --budget paper --seeds 5       # the paper's 200,000-step budget
    python reproduce.py --budget quick --backend ray   # the same jobs on a Ray cluster (RAY_ADDRESS)
    python reproduce.py --budget paper --methods rmappo gmappo   # a subset of the grid (its studies follow)
    python reproduce.py --suite --jobs 2               # the scenario suite: default RMAPPO on 14 scenarios, 3 seeds
    python reproduce.py --suite --evaluate-only        # the suite's yardsticks and bound only (no training)

The grid is every algorithm of the paper (RMAPPO, GMAPPO, Fairness_W, Fairness_P), RMAPPO with α fixed
to 0.3, 0.5, 0.7, RMAPPO with the set version of the attention encoder (masked-mean context, per-MU head)
for the generalisation study, and RMAPPO trained under the dynamic network (preset ``dynamic``), each for N
training seeds. A job is one ``train.py`` process writing ``runs/reproduce_<budget>/<job>``;
a job whose ``eval/summary.json`` exists is finished and is not run again when the command is repeated,
and a failed job is reported (its log kept) without stopping the others. Then:

1. ``evaluate.py`` over every run and the baselines Fairness_All (hovering, and flown on the economical
   orbit), random allocation and our optimisation reference (flying the orbit, and hovering), on the same
   seeded episodes;
2. generalisation: the set-encoder RMAPPO models, trained with U = 50, evaluated without retraining
   on U ∈ {20, 35, 50, 65, 80} (and the concat models where their M allows), against the baselines, and
   against the same model trained at each U (the generalisation loss, paired on the same episodes);
3. the energy–delay trade-off of the optimisation reference and Fairness_All over η;
4. the dynamic network (preset ``dynamic``): RMAPPO trained under churn and the static-trained set-encoder
   RMAPPO against the baselines and the reference, over the MU arrival rate and over the MU speed;
5. every figure (``plots/``) and ``RESULTS.md`` (our numbers beside each of the paper's claims, with
   95 % confidence intervals) into ``results/<budget>/``.

The studies' evaluations run in ``--jobs`` processes. One whose folder already holds it (the same runs, not
retrained since; the same baselines, episodes and overrides; the same reference planner and package version) is
not run again, so a repeated or interrupted grid resumes its studies too; ``--re-evaluate`` runs them all again
(after a change to the simulator's or a baseline's code).

The Ray backend (``pip install -e ".[ray]"``) submits the same job commands as Ray tasks; every node must
see this repository at the same path (a shared file system), and ``RAY_ADDRESS`` selects the cluster
(unset: a local Ray instance is started). Each job is ``train.py --resume-or-start <its folder>``, so a task
Ray retries after its worker died resumes the run from its newest checkpoint.

One grid per folder: the command holds an advisory lock on ``--runs-root`` and ``--out`` for its life; a
second one is refused at once, naming the holder. A job whose folder another live process holds is reported
as running elsewhere. SIGTERM (or Ctrl-C) stops the grid: each running job writes a checkpoint and stops,
and the same command resumes them. A full disk or a read-only folder is named with the free space; free
space and repeat the command. The exit code is 0 only if every job of the grid finished and the report was
written (1 otherwise, 75 when a folder is in use, 130 when stopped).
"""
from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
from pathlib import Path

from agents.run_folder import IN_USE_EXIT, FolderInUse, RunLock
from agents.safe_io import WriteFailed, writing

from agents.reproduce.grid import BASELINES, BUDGETS, GRID  # noqa: F401 - part of this module's interface
from agents.reproduce.jobs import Job, make_jobs, run_jobs  # noqa: F401
from agents.reproduce.report import PAPER_CLAIMS, write_results  # noqa: F401
from agents.reproduce.grid import POOLED, PRESETS, RETRAINED
from agents.reproduce.studies import CHURN_TRAINED, Evaluations, churn, generalisation, tradeoff


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--budget", choices=list(BUDGETS), default="smoke")
    parser.add_argument("--seeds", type=int, help="training seeds per algorithm (default: the budget's)")
    parser.add_argument("--jobs", type=int, default=2,
                        help="parallel training processes (local backend), and the studies' evaluation processes")
    parser.add_argument("--backend", choices=("local", "ray"), default="local")
    parser.add_argument("--out", type=Path, help="results folder (default results/<budget>)")
    parser.add_argument("--runs-root", type=Path, help="training runs (default runs/reproduce_<budget>)")
    parser.add_argument("--methods", nargs="+", metavar="METHOD",
                        help="train and study only these methods of the grid (default: all): " + ", ".join(l for l, _ in GRID))
    parser.add_argument("--suite", action="store_true",
                        help="run the scenario suite (agents/reproduce/suite.yaml) instead of the paper grid")
    parser.add_argument("--scenarios", nargs="+", metavar="NAME", help="with --suite: only these scenarios")
    parser.add_argument("--re-evaluate", action="store_true",
                        help="run every evaluation of the grid's studies again, even where its folder already holds "
                             "it (e.g. after changing the simulator or a baseline's code)")
    parser.add_argument("--evaluate-only", action="store_true",
                        help="with --suite: train nothing; evaluate the yardsticks, the bound and the finished runs")
    args = parser.parse_args(argv)
    if args.suite:
        return suite_main(args, argv)
    start = time.perf_counter()
    budget = BUDGETS[args.budget]
    seeds = args.seeds or budget["seeds"]
    out = args.out or Path("results") / args.budget
    runs_root = args.runs_root or Path("runs") / f"reproduce_{args.budget}"
    try:
        jobs = make_jobs(args.budget, seeds, runs_root, runs_root / "logs", args.methods)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    command = "python reproduce.py " + " ".join(argv if argv is not None else sys.argv[1:])
    return _locked(runs_root, out, command.strip(), lambda: _grid(args, budget, seeds, out, jobs, command.strip(), start))


def _locked(runs_root: Path, out: Path, command: str, body) -> int:
    """``body()`` while holding the grid's lock on ``runs_root`` and ``out``; a held lock or a failed write as a
    message and an exit code."""
    with contextlib.ExitStack() as held:
        try:
            folders = {runs_root.resolve(): (runs_root, "--runs-root"), out.resolve(): (out, "--out")}
            for folder, flag in folders.values():  # one lock where both are the same folder
                with writing(folder):
                    folder.mkdir(parents=True, exist_ok=True)
                    held.enter_context(RunLock(folder, owner="reproduce.py", name=GRID_LOCK,
                                               hint=f"wait for it to finish, or give another {flag}"))
            with writing(out):
                return body()
        except FolderInUse as exc:
            print(f"error: {exc}", file=sys.stderr)
            return IN_USE_EXIT
        except WriteFailed as exc:
            print(f"error: {exc}; then repeat the command: {command} (finished jobs are kept, "
                  "interrupted ones resume)", file=sys.stderr)
            return 1


GRID_LOCK = ".reproduce.lock"
"""The lock file reproduce.py holds in its ``--runs-root`` and its ``--out``."""


def _grid(args, budget: dict, seeds: int, out: Path, jobs: list[Job], command: str, start: float) -> int:
    """Train the jobs, run the studies, draw the figures and write the report; the exit code."""
    run_jobs(jobs, args.jobs, args.backend)
    done = [j for j in jobs if j.finished]
    failed = [j for j in jobs if not j.finished]
    stopped = [j for j in failed if j.status.startswith(("stopped", "not started"))]
    if stopped:
        print(f"stopped: {len(stopped)} job(s) not finished; the same command resumes them: {command}",
              file=sys.stderr)
        return 130
    if failed:
        print(f"{len(failed)} job(s) did not finish: " + ", ".join(f"{j.name} ({j.status})" for j in failed),
              file=sys.stderr)
    run_studies(list(grid_studies(jobs, budget, out).values()), args.jobs, args.re_evaluate)
    from plots import all as all_plots

    with writing(out / "figures"):
        figures = all_plots.make_all([j.run_dir for j in done], out / "eval", out / "figures",
                                     generalisation_csv=out / "generalisation" / "generalisation.csv",
                                     tradeoff_csv=out / "tradeoff" / "tradeoff.csv", churn_csv=out / "churn" / "churn.csv")
    with writing(out / "RESULTS.md"):
        path = write_results(out, args.budget, seeds, json.loads((out / "eval" / "summary.json").read_text()), jobs,
                             [Path(f) for f in figures], command, (time.perf_counter() - start) / 60)
    print(f"wrote {path}")
    return 0 if not failed and path.exists() else 1


PAPER_METHODS = [label for label, preset in PRESETS.items()
                 if preset == "paper" and label not in POOLED and label not in RETRAINED]
"""The methods of the paper's comparison (the main evaluation): trained on the paper preset, concat encoder."""


def grid_studies(jobs: list[Job], budget: dict, out: Path) -> dict:
    """The grid's studies over its finished jobs, by name (``main``, ``generalisation``, ``tradeoff`` and, once a
    learner of the dynamic network has finished, ``churn``): each a function of an
    :class:`~agents.reproduce.studies.Evaluations` that writes its folder under ``out``."""
    done = [j for j in jobs if j.finished]
    sim_overrides = [o for o in budget["overrides"] if not o.startswith(("train.", "eval."))]
    main_runs = [j.run_dir for j in done if j.name.rsplit("__", 1)[0] in PAPER_METHODS]
    episodes = budget["eval_episodes"]
    studies = {"main": lambda ev: ev.submit(main_runs, out / "eval", episodes, []).result(),
               "generalisation": lambda ev: generalisation(jobs, out / "generalisation", episodes, budget["num_mus"],
                                                           sim_overrides, ev),
               "tradeoff": lambda ev: tradeoff(out / "tradeoff", episodes, budget["etas"], sim_overrides, ev)}
    if any(j.name.rsplit("__", 1)[0] in POOLED + CHURN_TRAINED for j in done):  # the dynamic network's learners
        studies["churn"] = lambda ev: churn(jobs, out / "churn", episodes, budget["arrival_rates"],
                                            budget["mu_speeds_mps"], sim_overrides, ev)
    return studies


def run_studies(studies, workers: int, again: bool = False) -> None:
    """Run the studies (each a function of an :class:`~agents.reproduce.studies.Evaluations`) with their evaluations
    spread over ``workers`` processes: each study submits all of its evaluations before it waits for any, and the
    studies wait side by side, so the processes stay busy until the last evaluation (one worker: one after another,
    in this process). Evaluations their folders already hold are not run again unless ``again``."""
    from concurrent.futures import ThreadPoolExecutor

    start = time.perf_counter()
    with Evaluations(workers, again) as ev:
        if workers > 1:
            with ThreadPoolExecutor(len(studies)) as waiting:
                for done in [waiting.submit(study, ev) for study in studies]:
                    done.result()
        else:
            for study in studies:
                study(ev)
    print(f"studies: {ev.run} evaluation(s) run, {ev.cached} already held by their folders "
          f"({time.perf_counter() - start:.0f} s)", flush=True)


def suite_main(args, argv) -> int:
    """``--suite``: train the default RMAPPO on every scenario, evaluate each against the yardsticks and the bound."""
    from agents.reproduce import suite

    start = time.perf_counter()
    budget = suite.BUDGETS[args.budget]
    seeds = args.seeds or budget["seeds"]
    out = args.out or Path("results") / ("suite" if args.budget == "paper" else f"suite_{args.budget}")
    runs_root = args.runs_root or Path("runs") / f"suite_{args.budget}"
    scenarios = args.scenarios or list(suite.SCENARIOS)
    try:
        jobs = suite.make_suite_jobs(args.budget, seeds, runs_root, runs_root / "logs", scenarios)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    command = ("python reproduce.py " + " ".join(argv if argv is not None else sys.argv[1:])).strip()

    def body() -> int:
        if not args.evaluate_only:
            run_jobs(jobs, args.jobs, args.backend)
            if any(j.status.startswith(("stopped", "not started")) for j in jobs):
                print(f"stopped: the same command resumes the suite: {command}", file=sys.stderr)
                return 130
        summaries = suite.report_summaries(out, args.budget, suite.summaries_for(out, args.budget, jobs, scenarios))
        every_row = suite.make_suite_jobs(args.budget, seeds, runs_root, runs_root / "logs",
                                          [s["scenario"] for s in summaries])
        path = suite.write_suite_results(out, summaries, args.budget, command, (time.perf_counter() - start) / 60, jobs,
                                         timed=every_row)
        print(f"wrote {path}")
        unfinished = [j for j in jobs if not j.finished]
        return 1 if unfinished and not args.evaluate_only else 0

    return _locked(runs_root, out, command, body)


if __name__ == "__main__":
    sys.exit(main())
