"""How much can a downlink-power allocation gain over equal power? (the ceiling of RMAPPO over Fairness_P)

    python experiments/power_value.py results/paper/eval/traces/optimization/trace_mu.csv

Reads the optimisation reference's evaluation trace (every MU-slot of the traced episodes: distances, tasks,
α, shares, powers) and re-evaluates each slot's MU cost with the reference's own allocation, then with its
downlink powers replaced by (a) the equal split P_max / U_v over all the UAV's MUs (Fairness_P's power) and
(b) the equal split over the MUs that offload; the CPU frequencies are re-solved by P1.1 each time
(:func:`agents.reproduce.studies.power_ceiling`, which ``RESULTS.md`` also reports). Prints the mean cost per
slot (the MU part: flight energy is the same in all three) and the differences.
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from agents.reproduce.studies import POWER_ALLOCATIONS, power_ceiling  # noqa: E402


def main(argv=None) -> int:
    costs = power_ceiling(Path((argv or sys.argv[1:])[0]))
    base = costs["reference"]
    print(f"{costs['slots']:.0f} network slots; MU cost per network slot with the downlink powers:")
    for name in POWER_ALLOCATIONS:
        print(f"  {name:<28} {costs[name]:8.3f}   {costs[name] - base:+.4f} ({100 * (costs[name] - base) / base:+.3f} % of it)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
