"""Paired cost differences across several evaluate.py outputs on the same episodes.

    python experiments/paired.py runs/exp/eval_L3 runs/exp/eval_T1 --reference optimization
    python experiments/paired.py runs/exp/DEM_l0.5=new results/paper/churn/arrival_rate_0.5 --reference optimization

A folder given as ``DIR=TAG`` has its methods renamed ``METHOD@TAG``, so that new runs of a method can be paired
with an older folder's runs of the same name (``--reference rmappo_dynamic``) and with its cached reference.

Reads each folder's ``per_slot.csv`` (written by ``evaluate.py`` with the same ``--episodes`` and
``--seeds``), so that the expensive baselines (the optimisation reference) are evaluated once and the
training rows as they arrive. Prints, per method: utility, energy, delay, flight energy, |Δv|, α, and the
cost minus the reference's on the same episodes (each method's runs averaged per episode), mean ± 95 % CI
over the episodes, absolute and in per cent; with ``--markdown`` as a table.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from agents.evaluation import paired_differences  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folders", nargs="+", help="evaluate.py output folders; DIR=TAG renames its methods METHOD@TAG")
    parser.add_argument("--reference", default="optimization")
    parser.add_argument("--markdown", action="store_true")
    parser.add_argument("--per-run", action="store_true",
                        help="also each run's mean cost, delay and flight energy per slot (the spread over training seeds)")
    args = parser.parse_args(argv)
    frames = []
    for arg in args.folders:
        folder, _, tag = arg.partition("=")
        frame = pd.read_csv(Path(folder) / "per_slot.csv")
        if tag:
            frame["method"] = frame["method"] + "@" + tag
        frames.append(frame)
    frame = pd.concat(frames, ignore_index=True).drop_duplicates(["method", "run", "eval_seed", "episode", "slot"])
    keys = frame.groupby("method")[["eval_seed", "episode"]].apply(lambda g: frozenset(map(tuple, g.drop_duplicates().values)))
    if len(set(keys)) != 1:
        raise SystemExit("the folders were evaluated on different episodes; use the same --episodes and --seeds")
    paired = paired_differences(frame, args.reference).set_index("method")
    cols = [c for c in ("utility", "energy_j", "delay_s", "e_fly_j", "accel_mps2", "alpha_mean", "mean_rate_ul_bps",
                        "qos_ul") if c in frame.columns]
    means = frame.groupby("method")[cols].mean()
    rows = []
    for method in paired.sort_values("diff").index:
        r, m = paired.loc[method], means.loc[method]
        rows.append({"method": method, "runs": frame[frame.method == method]["run"].nunique(),
                     **{c: m[c] for c in cols}, "vs_ref_pct": 100 * r["rel"], "ci95_pct": 100 * r["rel_ci95"]})
    table = pd.DataFrame(rows)
    if "mean_rate_ul_bps" in table:
        table["mean_rate_ul_bps"] = table["mean_rate_ul_bps"] / 1e9
        table = table.rename(columns={"mean_rate_ul_bps": "ul_rate_gbps"})
    if args.markdown:  # (pandas' to_markdown needs tabulate)
        print("| " + " | ".join(table.columns) + " |")
        print("|" + "---|" * len(table.columns))
        for row in table.itertuples(index=False):
            print("| " + " | ".join(f"{x:.2f}" if isinstance(x, float) else str(x) for x in row) + " |")
    else:
        print(table.to_string(index=False, float_format=lambda x: f"{x:.2f}"))
    if args.per_run:
        cols = [c for c in ("cost", "delay_s", "e_fly_j", "served_mus", "unserved_mus") if c in frame.columns]
        runs = frame.groupby(["method", "run"])[cols].mean().reset_index()
        runs["run"] = runs["run"].map(lambda r: Path(str(r)).name)
        print()
        print(runs.to_string(index=False, float_format=lambda x: f"{x:.2f}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
