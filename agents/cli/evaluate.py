"""Evaluate trained runs and the non-learning baselines on the same seeded episodes.

    python evaluate.py runs/rmappo__s0__* runs/gmappo__s0__* [--episodes 20] [--seeds 10000]
                       [--baselines fairness_all random] [--set scenario.num_mus=35] [--out eval_out]
    python evaluate.py softmax=runs/a_s0,runs/a_s1 paper=runs/b_s0 --baselines optimization --paired-with optimization
    python evaluate.py rmappo=runs/a_s0,runs/a_s1 --alpha-polish --baselines optimization --paired-with optimization

Every method sees the same episodes (common random numbers: MU layouts, associations, UAV starts and
tasks depend on the evaluation seed and the episode index only). Several runs of one algorithm (other
training seeds) are pooled into one method with a confidence interval over the seeds as well.

Writes into ``--out`` (default ``runs/eval__{time}``):
``summary.csv`` / ``summary.json``: per method and metric, the mean over episodes and runs with 95 %
confidence half-widths over episodes (``ci95``) and over training runs (``ci95_seeds``, 0 with one run);
``paired.csv`` (with ``--paired-with M``): each method's cost minus M's on the same episodes (each method's
runs averaged per episode), mean and 95 % CI over episodes, absolute and relative to M's cost;
``per_slot.csv``: every method, run, episode and slot's metrics (for the utility-over-slots figures);
``traces/<method>/trace_mu.csv`` and ``trace_uav.csv``: the first run's first episodes, slot by slot.

``--alpha-polish`` adds ``<method>+polish`` for every run's method: the same agents, with the learned α improved in
every slot by greedy single flips per UAV on the simulator's own cost model (the slot simulated on a copy of the
state first; :class:`agents.evaluation.DecisionPolish`). A hybrid of the policy and a local search, not the policy
alone; its CPU time is about three times the plain evaluation's.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from agents.evaluation import BASELINES, evaluate_runs, paired_differences  # noqa: F401 (paired_differences: the command's interface)
from thz_uav.params import ConfigError


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="*", help="run folders written by train.py; NAME=DIR[,DIR...] pools the runs "
                        "under NAME (default: runs of one algorithm are pooled under its name)")
    parser.add_argument("--episodes", type=int, default=20, help="episodes per evaluation seed (default 20)")
    parser.add_argument("--seeds", type=int, nargs="+", help="evaluation seeds (default: the preset's eval.seed)")
    parser.add_argument("--baselines", nargs="*", default=["fairness_all", "random"],
                        help="non-learning methods to evaluate beside the runs: " + ", ".join(BASELINES)
                             + " (optimization: the BCD reference on its optimised flight; optimization_orbit: on the former economical orbit); default: fairness_all random")
    parser.add_argument("--paired-with", metavar="METHOD",
                        help="report every method's cost difference to METHOD on the same episodes (paired.csv)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="simulator override for every method, e.g. --set scenario.num_mus=35")
    parser.add_argument("--config", default="paper", help="preset for the baselines when no run is given")
    parser.add_argument("--out", type=Path, help="output folder (default runs/eval__{time})")
    parser.add_argument("--trace-episodes", type=int, default=1, help="episodes traced per method (default 1)")
    parser.add_argument("--alpha-polish", action="store_true",
                        help="also evaluate every run as <method>+polish: its learned α improved in every slot by "
                             "greedy single flips on the simulator's cost model (a decision-time local search; the "
                             "shares, powers and flight as the agents chose them)")
    return parser.parse_args(argv)


def evaluate(args: argparse.Namespace) -> dict:
    """:func:`agents.evaluation.evaluate_runs` with the command's arguments."""
    out = args.out or Path("runs") / f"eval__{time.strftime('%Y%m%d-%H%M%S')}"
    return evaluate_runs(args.runs, out, episodes=args.episodes, seeds=args.seeds, baselines=args.baselines,
                         paired_with=args.paired_with, overrides=args.set, config=args.config,
                         trace_episodes=args.trace_episodes, alpha_polish=args.alpha_polish)


def main(argv=None) -> int:
    args = parse_args(argv)
    from agents.safe_io import WRITE_ERRNOS, WriteFailed

    try:
        evaluate(args)
    except (ConfigError, FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a full disk, a read-only folder, a permission error: named, not a traceback
        if exc.errno not in WRITE_ERRNOS:
            raise
        failure = exc if isinstance(exc, WriteFailed) else WriteFailed(exc.filename or args.out or ".", exc)
        print(f"error: {failure}; then repeat the command", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
