"""An evaluation folder's method, paired per episode with the methods of another folder on the same episodes.

    python evaluate.py rmappo_dynamic=runs/exp/DEM_s0,runs/exp/DEM_s1,runs/exp/DEM_s2 --baselines --episodes 20 \\
        --seeds 10000 --set network.arrival_rate_per_slot=0.5 --out runs/exp/DEM_l0.5
    python experiments/churn_pair.py runs/exp/DEM_l0.5 results/paper/churn/arrival_rate_0.5

Both folders must hold ``per_slot.csv`` of the same evaluation seeds and episodes (common random numbers: every
method sees the same MU arrivals, walks and tasks), as `evaluate.py` writes them; a method's runs are averaged per
episode first. Prints the new method's cost against each method of the other folder as the mean of the per-episode
differences over the other method's mean cost, with a 95 % CI over episodes (t quantile), as
`evaluate.py --paired-with` computes it, and the episodes that differ most. Writes nothing.
"""
from __future__ import annotations

import argparse
import csv
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from thz_uav.metrics import ci95  # noqa: E402


def episode_costs(folder: Path) -> dict[str, dict[tuple[int, int], float]]:
    """{method: {(eval seed, episode): cost per slot, the method's runs averaged}} from ``folder/per_slot.csv``."""
    sums: dict = defaultdict(lambda: defaultdict(lambda: defaultdict(float)))
    counts: dict = defaultdict(lambda: defaultdict(lambda: defaultdict(int)))
    with open(folder / "per_slot.csv", newline="") as f:
        for row in csv.DictReader(f):
            key = (int(row["eval_seed"]), int(row["episode"]))
            sums[row["method"]][key][row["run"]] += float(row["cost"])
            counts[row["method"]][key][row["run"]] += 1
    return {m: {k: float(np.mean([sums[m][k][r] / counts[m][k][r] for r in sums[m][k]])) for k in sums[m]}
            for m in sums}


def paired(new: dict, old: dict) -> tuple[float, float, np.ndarray, list]:
    """(mean %, 95 % half-width %, per-episode differences, their episodes) of ``new`` − ``old`` over old's mean."""
    keys = sorted(set(new) & set(old))
    if len(keys) < 2 or len(keys) != len(old):
        raise SystemExit(f"the folders share {len(keys)} of {len(old)} episodes; evaluate the same seeds and episodes")
    diff = np.array([new[k] - old[k] for k in keys])
    base = float(np.mean([old[k] for k in keys]))
    mean, half, _ = ci95(100.0 * diff / base)
    return float(mean), float(half), diff, keys


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("new", type=Path, help="evaluation folder of the new method")
    ap.add_argument("other", type=Path, help="evaluation folder of the methods to pair with")
    ap.add_argument("--method", default=None, help="the new folder's method (default: its only one)")
    args = ap.parse_args(argv)
    new_all, other = episode_costs(args.new), episode_costs(args.other)
    method = args.method or (list(new_all)[0] if len(new_all) == 1 else None)
    if method is None:
        raise SystemExit(f"{args.new} holds {', '.join(new_all)}: name one with --method")
    new = new_all[method]
    print(f"{method} of {args.new}: {np.mean(list(new.values())):.3f} per slot over {len(new)} episodes")
    for name, costs in other.items():
        pct, half, diff, keys = paired(new, costs)
        worst = np.argsort(-np.abs(diff))[:3]
        print(f"  against {name} ({np.mean(list(costs.values())):.3f}): {pct:+.2f} % ± {half:.2f}; largest episode "
              "differences " + ", ".join(f"{keys[i][1]}: {diff[i]:+.2f}" for i in worst))


if __name__ == "__main__":
    main()
