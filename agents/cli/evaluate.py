"""Evaluate trained runs and the non-learning baselines on the same seeded episodes.

    python evaluate.py runs/rmappo__s0__* runs/gmappo__s0__* [--episodes 20] [--seeds 10000]
                       [--baselines fairness_all random] [--set scenario.num_mus=35] [--out eval_out]
    python evaluate.py softmax=runs/a_s0,runs/a_s1 paper=runs/b_s0 --baselines optimization --paired-with optimization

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
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch

from agents.config import load_run_config
from agents.evaluation import (BASELINES, baseline_agents, load_run, mean_ci95, method_label, metric_names, physics,
                               run_episodes)
from thz_uav.params import ConfigError, apply_overrides, parse_overrides, validate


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
    return parser.parse_args(argv)


def evaluate(args: argparse.Namespace) -> dict:
    torch.set_num_threads(1)
    if args.episodes < 1:
        raise ConfigError(f"--episodes must be ≥ 1, got {args.episodes}")
    if args.trace_episodes < 0 or args.trace_episodes > args.episodes:
        raise ConfigError(f"--trace-episodes must lie in [0, --episodes = {args.episodes}], got {args.trace_episodes}")
    methods: dict[str, list[tuple[str, object, list]]] = {}
    params = None
    for arg in args.runs:
        name, _, dirs = arg.rpartition("=") if "=" in arg else ("", "", arg)
        for run in dirs.split(","):
            cfg, agents = load_run(Path(run), args.set)
            params = params or cfg.params
            if physics(cfg.params) != physics(params):
                raise ConfigError(f"{run} was trained with other simulator parameters than the first run; "
                                  "evaluate runs of one preset together (or align them with --set)")
            methods.setdefault(name or method_label(cfg), []).append((str(run), cfg.params, agents))
    if params is None:
        base = load_run_config(args.config)
        params = validate(apply_overrides(base.params, parse_overrides(args.set)))
    seeds = args.seeds or [load_run_config(args.config).eval.seed]
    for name in args.baselines:
        methods[name] = [(name, params, baseline_agents(name, params))]
    if not methods:
        raise ConfigError("nothing to evaluate: give run folders and/or --baselines")

    out = args.out or Path("runs") / f"eval__{time.strftime('%Y%m%d-%H%M%S')}"
    out.mkdir(parents=True, exist_ok=True)
    rows, summary = [], {}
    for label, runs in methods.items():
        per_run_means: dict[str, list[float]] = defaultdict(list)
        pooled: dict[str, list[np.ndarray]] = defaultdict(list)
        rates = []
        for i, (run_name, run_params, agents) in enumerate(runs):
            run_values: dict[str, list[np.ndarray]] = defaultdict(list)
            for j, seed in enumerate(seeds):
                trace_dir = out / "traces" / label if (i == 0 and j == 0 and args.trace_episodes) else None
                per_slot = run_episodes(run_params, agents, args.episodes, seed, trace_dir=trace_dir,
                                        trace_episodes=args.trace_episodes)
                names = metric_names(per_slot)
                for key in names:
                    episode_means = per_slot[key].mean(axis=1)
                    run_values[key].append(episode_means)
                    pooled[key].append(episode_means)
                rates.append(np.nanmean(per_slot["rate_ul_bps"]))
                n_episodes, n_slots = per_slot["utility"].shape
                for e in range(n_episodes):
                    for n in range(n_slots):
                        rows.append({"method": label, "run": run_name, "eval_seed": seed, "episode": e, "slot": n,
                                     **{k: float(per_slot[k][e, n]) for k in names}})
            for key in run_values:
                per_run_means[key].append(float(np.concatenate(run_values[key]).mean()))
        summary[label] = {"runs": [r[0] for r in runs], "episodes": args.episodes * len(seeds)}
        for key in pooled:
            mean, half = mean_ci95(np.concatenate(pooled[key]))
            _, half_seeds = mean_ci95(np.asarray(per_run_means[key]))
            summary[label][key] = {"mean": mean, "ci95": half, "ci95_seeds": half_seeds}
        print(f"{label:<18} utility {summary[label]['utility']['mean']:9.3f} ± {summary[label]['utility']['ci95']:.3f}"
              f"  energy {summary[label]['energy_j']['mean']:8.2f} J  delay {summary[label]['delay_s']['mean']:7.3f} s"
              f"  QoS ul/dl {summary[label]['qos_ul']['mean']:.2f}/{summary[label]['qos_dl']['mean']:.2f}")

    import pandas as pd

    frame = pd.DataFrame(rows)
    frame.to_csv(out / "per_slot.csv", index=False)
    if args.paired_with:
        paired = paired_differences(frame, args.paired_with)
        paired.to_csv(out / "paired.csv", index=False)
        print(f"cost minus {args.paired_with}'s on the same episodes (mean ± 95 % CI over episodes):")
        for r in paired.itertuples():
            print(f"  {r.method:<22} {r.diff:+8.3f} ± {r.ci95:.3f}   ({100 * r.rel:+6.2f} % ± {100 * r.rel_ci95:.2f})")
    flat = [{"method": label, "metric": key, **values} for label, body in summary.items()
            for key, values in body.items() if isinstance(values, dict)]
    pd.DataFrame(flat).to_csv(out / "summary.csv", index=False)
    meta = {"seeds": seeds, "episodes_per_seed": args.episodes, "overrides": args.set, "methods": summary}
    (out / "summary.json").write_text(json.dumps(meta, indent=2))
    print(f"wrote {out / 'summary.csv'}, {out / 'summary.json'}, {out / 'per_slot.csv'}")
    return meta


def paired_differences(frame, reference: str):
    """Per method: cost − the reference's cost per episode (runs averaged), mean and 95 % CI over episodes."""
    import pandas as pd

    if reference not in set(frame["method"]):
        raise ConfigError(f"--paired-with {reference}: no such method; evaluated: {', '.join(sorted(set(frame['method'])))}")
    per_episode = (frame.groupby(["method", "run", "eval_seed", "episode"])["cost"].mean()
                   .groupby(["method", "eval_seed", "episode"]).mean().unstack("method"))
    ref = per_episode[reference]
    out = []
    for method in per_episode.columns:
        diff = (per_episode[method] - ref).to_numpy()
        mean, half = mean_ci95(diff)
        rel_mean, rel_half = mean_ci95(diff / ref.to_numpy())
        out.append({"method": method, "diff": mean, "ci95": half, "rel": rel_mean, "rel_ci95": rel_half,
                    "cost": float(per_episode[method].mean()), "reference_cost": float(ref.mean())})
    return pd.DataFrame(out)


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
