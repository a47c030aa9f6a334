"""Run the paper grid's studies ahead of the grid, into its own folders, while its training jobs still run.

    python experiments/grid_ahead.py --budget paper --seeds 3 --runs-root runs/reproduce_paper --out results/paper \\
        --studies main tradeoff generalisation

Each study is the grid's own (``agents.cli.reproduce.grid_studies``), so every evaluation it runs holds the request
the grid will make, and the grid then finds it in its folder and does not run it again. An evaluation over runs
that are not all finished would hold a request the grid never makes, so only the methods whose every seed has
finished take part: ``main`` waits for every method of the paper's comparison, ``churn`` for every learner of the
dynamic network, and ``generalisation`` evaluates the baselines and the finished methods only. A study's csv
written here covers what was finished; the grid writes it again in full. This takes no lock: run it beside the
grid, not instead of it.
"""
from __future__ import annotations

import argparse
import sys
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents.cli.reproduce import PAPER_METHODS, grid_studies, run_studies  # noqa: E402
from agents.reproduce.grid import BUDGETS, POOLED  # noqa: E402
from agents.reproduce.jobs import make_jobs  # noqa: E402
from agents.reproduce.studies import CHURN_TRAINED  # noqa: E402

NEEDS = {"main": PAPER_METHODS, "churn": CHURN_TRAINED + POOLED, "generalisation": [], "tradeoff": []}
"""The methods whose every seed must have finished before a study runs ahead."""


def complete_jobs(jobs) -> tuple[list, set[str]]:
    """The jobs of the methods whose every job has finished, and those methods' labels."""
    by_method = defaultdict(list)
    for job in jobs:
        by_method[job.name.rsplit("__", 1)[0]].append(job)
    labels = {label for label, group in by_method.items() if all(j.finished for j in group)}
    return [j for j in jobs if j.name.rsplit("__", 1)[0] in labels], labels


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--budget", choices=list(BUDGETS), default="paper")
    parser.add_argument("--seeds", type=int, help="the grid's training seeds (default: the budget's)")
    parser.add_argument("--runs-root", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--studies", nargs="+", choices=list(NEEDS), default=list(NEEDS))
    parser.add_argument("--jobs", type=int, default=1, help="evaluation processes")
    args = parser.parse_args(argv)
    budget = BUDGETS[args.budget]
    jobs = make_jobs(args.budget, args.seeds or budget["seeds"], args.runs_root, args.runs_root / "logs")
    finished, labels = complete_jobs(jobs)
    studies = grid_studies(finished, budget, args.out)
    run = []
    for name in args.studies:
        missing = [label for label in NEEDS[name] if label not in labels]
        if missing:  # (with every learner of the dynamic network finished, grid_studies has churn too)
            print(f"{name}: not yet; waiting for {', '.join(missing)}")
        else:
            run.append(studies[name])
            print(f"{name}: ahead of the grid")
    run_studies(run, args.jobs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
