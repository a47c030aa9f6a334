"""Where the churn study's RMAPPO models lose to the optimisation reference, part by part (issue 11).

    python experiments/churn_gap.py [results/paper/churn/arrival_rate_0.5/per_slot.csv] [--eta 0.05]

Reads a churn study's per-slot table (every method on the same episodes), averages each method over its runs per
(episode, slot), and splits each RMAPPO model's cost above the reference's on the same slots into flight energy,
the other energies, delay and the unserved MUs' cost (the rest), for the approach (slots 0–24), the steady state
(25–99) and the whole episode; with the mean α of both and the unserved MUs above the reference's. Then each run's
mean cost, α, flight energy and delay.
"""
from __future__ import annotations

import argparse
import sys

import pandas as pd

PARTS = {"approach": (0, 25), "steady state": (25, 100), "episode": (0, 100)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("per_slot", nargs="?", default="results/paper/churn/arrival_rate_0.5/per_slot.csv")
    parser.add_argument("--eta", type=float, default=0.05, help="objective.eta of the study")
    parser.add_argument("--reference", default="optimization")
    args = parser.parse_args(argv)
    eta = args.eta
    table = pd.read_csv(args.per_slot)
    cols = ["cost", "energy_j", "delay_s", "e_fly_j", "alpha_mean", "unserved_mus"]
    mean = table.groupby(["method", "episode", "slot"])[cols].mean()
    ref = mean.loc[args.reference]
    learned = [m for m in table.method.unique() if m.startswith("rmappo")]
    print(f"per slot above {args.reference} on the same slots (cost = eta E + (1 - eta) D + unserved MUs' cost)")
    for method in learned:
        a = mean.loc[method]
        slot = a.index.get_level_values("slot")
        for part, (lo, hi) in PARTS.items():
            s = (slot >= lo) & (slot < hi)
            gap = {"cost": (a.cost - ref.cost)[s].mean(),
                   "flight": (eta * (a.e_fly_j - ref.e_fly_j))[s].mean(),
                   "other energy": (eta * ((a.energy_j - a.e_fly_j) - (ref.energy_j - ref.e_fly_j)))[s].mean(),
                   "delay": ((1 - eta) * (a.delay_s - ref.delay_s))[s].mean()}
            gap["unserved"] = gap["cost"] - gap["flight"] - gap["other energy"] - gap["delay"]
            print(f"  {method:<15} {part:<13} " + "  ".join(f"{k} {v:+.3f}" for k, v in gap.items())
                  + f"  | alpha {a.alpha_mean[s].mean():.3f} (reference {ref.alpha_mean[s].mean():.3f})"
                  f"  unserved MUs {(a.unserved_mus - ref.unserved_mus)[s].mean():+.2f}")
    runs = table[table.method.isin(learned)].groupby(["method", "run"])[["cost", "alpha_mean", "e_fly_j", "delay_s"]].mean()
    print(runs.round(3).to_string())
    return 0


if __name__ == "__main__":
    sys.exit(main())
