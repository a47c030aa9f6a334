"""Simulator benchmark: slot throughput for K = 1, 8, 64 and the exact P1.1 solver against CVXPY.

    python benchmarks/sim.py [--slots 300] [--instances 200]

Everything is measured side by side in one run on the paper preset and printed as a table.
Throughput counts scenario-slots per second (K scenarios advanced by one slot = K scenario-slots),
for ``core.step`` alone and for ``core.step`` plus the agents' observations (what a training tick needs),
from the median time per slot (robust to other load on a shared machine).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from thz_uav import views  # noqa: E402
from thz_uav.core import SimCore  # noqa: E402
from thz_uav.params import load_params  # noqa: E402


def bench_throughput(num_scenarios: int, num_slots: int, seed: int = 0) -> dict[str, float]:
    """Scenario-slots/s of ``step`` and of ``step`` + ``observe`` with random Box(−1, 1) actions."""
    params = load_params("paper")
    core = SimCore(params, num_scenarios)
    rng = np.random.default_rng(seed)
    K, V, M = core.shape
    size = views.action_space(params, views.RESOURCES).shape[0]
    actions = [views.to_physical(views.split_action(rng.uniform(-1, 1, (K, V, size)), views.RESOURCES, params), params)
               for _ in range(16)]
    timings = {}
    for with_obs in (False, True):
        core.reset(seed=seed)
        samples = []
        for done in range(num_slots):
            if core.truncated:
                core.reset()
            start = time.perf_counter()
            core.step(actions[done % len(actions)])
            if with_obs:
                views.observe(core)
            samples.append(time.perf_counter() - start)
        timings["step+obs" if with_obs else "step"] = float(np.median(samples))  # robust to a shared machine
    return {"K": K, "ms_per_slot": 1e3 * timings["step"], "ms_per_slot_obs": 1e3 * timings["step+obs"],
            "scenario_slots_per_s": K / timings["step"], "scenario_slots_per_s_obs": K / timings["step+obs"]}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--slots", type=int, default=300, help="slots timed per K")
    parser.add_argument("--instances", type=int, default=200, help="random P1.1 instances for the solver comparison")
    args = parser.parse_args(argv)

    s = load_params("paper").scenario
    print(f"Slot throughput, paper preset (V = {s.num_uavs}, U = {s.num_mus}, M = {s.max_mus_per_uav}), random actions")
    print(f"{'K':>4} {'ms/slot':>9} {'ms/slot+obs':>12} {'scen-slots/s':>13} {'+obs':>10} {'vs K=1':>8}")
    base = None
    for K in (1, 8, 64):
        r = bench_throughput(K, args.slots)
        base = base or r["scenario_slots_per_s"]
        print(f"{K:>4} {r['ms_per_slot']:>9.3f} {r['ms_per_slot_obs']:>12.3f} {r['scenario_slots_per_s']:>13.0f} "
              f"{r['scenario_slots_per_s_obs']:>10.0f} {r['scenario_slots_per_s'] / base:>7.1f}x")
    print()
    from p11_bench import bench_p11, print_p11  # noqa: E402  (same folder)

    print_p11(bench_p11(num_instances=args.instances))


if __name__ == "__main__":
    main()
