"""How much can a downlink-power allocation gain over equal power? (the ceiling of RMAPPO over Fairness_P)

    python experiments/power_value.py results/paper/eval/traces/optimization/trace_mu.csv

Reads the optimisation reference's evaluation trace (every MU-slot of the traced episodes: distances, tasks,
α, shares, powers) and re-evaluates each slot's MU cost with the reference's own allocation, then with its
downlink powers replaced by (a) the equal split P_max / U_v over all the UAV's MUs (Fairness_P's power) and
(b) the equal split over the MUs that offload; the CPU frequencies are re-solved by P1.1 each time. Prints the
mean cost per slot (the MU part: flight energy is the same in all three) and the differences.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from thz_uav.computation import uav_cost  # noqa: E402
from thz_uav.core import mu_slot_quantities  # noqa: E402
from thz_uav.p11 import make_p11_solver  # noqa: E402
from thz_uav.trace import read_params  # noqa: E402


def main(argv=None) -> int:
    path = Path((argv or sys.argv[1:])[0])
    params = read_params(path.parent)
    p11 = make_p11_solver(params)
    t = pd.read_csv(path)
    pmax = params.channel.power_dl_max_w
    groups = [g for _, g in t.groupby(["episode", "scenario", "slot", "uav"], sort=False)]
    width = max(len(g) for g in groups)

    def padded(col):
        out = np.zeros((len(groups), width))
        for i, g in enumerate(groups):
            out[i, :len(g)] = g[col].to_numpy()
        return out

    mask = padded("task_bits") > 0
    alpha, dist, bits = padded("alpha"), np.where(mask, padded("distance_m"), 50.0), padded("task_bits")
    w_ul, w_dl, p_ref = padded("w_ul"), padded("w_dl"), padded("p_dl_w")
    count = mask.sum(axis=-1, keepdims=True)
    offload = mask & (alpha > 0)
    p_all = np.where(mask, pmax / np.maximum(count, 1), 0.0)
    p_off = np.where(offload, pmax / np.maximum(offload.sum(axis=-1, keepdims=True), 1), 0.0)
    eta = params.objective.eta
    costs = {}
    for name, power in (("reference power", p_ref), ("equal over all MUs (Fairness_P)", p_all),
                        ("equal over the offloaders", p_off)):
        q = mu_slot_quantities(params, dist, bits, mask, w_ul, w_dl, power, alpha, p11)
        energy = np.sum(q["e_local_j"] + q["e_ul_j"] + q["e_mec_j"] + q["e_dl_j"], axis=-1)
        costs[name] = uav_cost(eta, energy, q["delay_s"].sum(axis=-1))
    slots = t.groupby(["episode", "scenario", "slot"]).ngroups
    base = costs["reference power"].sum() / slots
    print(f"{len(groups)} UAV-slots, {slots} network slots; MU cost per network slot:")
    for name, c in costs.items():
        per_slot = c.sum() / slots
        print(f"  {name:<34} {per_slot:8.3f}   {per_slot - base:+.3f} ({100 * (per_slot - base) / 33.33:+.2f} % of the reference's total cost 33.33)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
