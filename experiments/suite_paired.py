"""Trained runs on one suite scenario's evaluation episodes, paired against the suite's cached yardsticks.

    python experiments/suite_paired.py uniform_nearest runs/exp/CNTU_s0 runs/exp/CNTU_s1 runs/exp/CNTU_s2
    python experiments/suite_paired.py dynamic runs/exp/MUCD_s0 runs/exp/MUCD_s1 --against runs/exp/MUD_s0 runs/exp/MUD_s1

Each run flies the scenario's 20 episodes (the suite's evaluation seed); its per-episode cost is paired with
`optimization`'s and with the suite's own RMAPPO (`results/suite/scenarios/<scenario>.json`, the default's seeds),
per run and for the mean over the runs, and with ``--against`` also with another set of runs' mean. Also printed: each run's mean α against the reference's on its own slots
(experiments/diagnose.py's statistic, first 2 episodes). Writes nothing.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from agents.reproduce.suite import SUITE, evaluate_runs, paired_percent  # noqa: E402
from experiments.alpha_vs_load import alpha_against_reference  # noqa: E402


def alpha_stats(run: Path, episodes: int) -> tuple[float, float, float]:
    """Agreement of α with the reference's, the run's mean α and the reference's, on the run's own slots."""
    _, mu = alpha_against_reference(run, episodes, SUITE["eval_seed"])
    learned, reference = mu[:, 2], mu[:, 3]
    return float((learned == reference).mean()), float(learned.mean()), float(reference.mean())


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("scenario")
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--budget", default="paper")
    parser.add_argument("--alpha-episodes", type=int, default=2)
    parser.add_argument("--against", nargs="+", type=Path, default=[],
                        help="other runs of the scenario: the runs' mean is also paired with these runs' mean")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    cached = json.loads((ROOT / "results" / "suite" / "scenarios" / f"{args.scenario}.json").read_text())
    opt = np.asarray(cached["methods"]["optimization"]["cost"])
    default = np.asarray(cached["rmappo"]["cost"]) if cached.get("rmappo") else None
    print(f"{args.scenario}: optimization {opt.mean():.3f}; the suite's RMAPPO ({len(cached.get('runs', []))} seed(s)) "
          f"{default.mean():.3f}" if default is not None else "")
    costs = []
    for run in args.runs:
        c = np.asarray(evaluate_runs(args.scenario, args.budget, [run])["cost"])
        costs.append(c)
        agree, mine, theirs = alpha_stats(run, args.alpha_episodes)
        vs_opt = paired_percent(c, opt)
        line = f"  {run}: {c.mean():.3f}, vs optimization {vs_opt[0]:+.2f} % ± {vs_opt[1]:.2f}"
        if default is not None:
            vs_def = paired_percent(c, default)
            line += f", vs the suite's RMAPPO {vs_def[0]:+.2f} % ± {vs_def[1]:.2f}"
        print(line + f"; α agreement {agree:.3f}, mean α {mine:.3f} (reference {theirs:.3f})", flush=True)
    mean = np.mean(costs, axis=0)
    vs_opt = paired_percent(mean, opt)
    line = f"  mean of {len(costs)} run(s): {mean.mean():.3f}, vs optimization {vs_opt[0]:+.2f} % ± {vs_opt[1]:.2f}"
    if default is not None:
        vs_def = paired_percent(mean, default)
        line += f", vs the suite's RMAPPO {vs_def[0]:+.2f} % ± {vs_def[1]:.2f}"
    if args.against:
        other = np.asarray(evaluate_runs(args.scenario, args.budget, args.against)["cost"])
        vs_other = paired_percent(mean, other)
        line += f", vs the mean of {len(args.against)} --against run(s) ({other.mean():.3f}) {vs_other[0]:+.2f} % ± {vs_other[1]:.2f}"
    print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
