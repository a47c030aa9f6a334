"""The optimisation reference's solve time per episode: its per-slot allocations, and the planning of its flight.

    python benchmarks/reference.py [--config paper] [--episodes 4] [--rounds 3] [--set KEY=VALUE ...]

Times, interleaved over ``--rounds`` rounds (load on a shared machine falls on all alike), ``--episodes`` episodes of
100 slots side by side for: the orbit reference (the per-slot BCD allocations on a fixed flight, no planning),
``optimization`` planning on the mean task sizes (``plan_task_samples=0``) and on 4 task draws (the default).
The planning time is the difference to the orbit reference. Prints seconds per episode (median round).
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from agents.evaluation import fixed_predict, run_episodes
from thz_uav import views
from thz_uav.params import load_params
from thz_uav.reference import OptimizationReference


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", default="paper")
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="preset override")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    p = load_params(args.config, args.set)
    setups = {"orbit (allocations only)": dict(trajectory="orbit"),
              "optimization, mean tasks": dict(plan_task_samples=0),
              "optimization, 4 task draws": dict(plan_task_samples=4)}
    times = {k: [] for k in setups}
    for _ in range(args.rounds):
        for name, kwargs in setups.items():
            ref = OptimizationReference(p, **kwargs)
            start = time.perf_counter()
            run_episodes(p, [(views.RESOURCES, fixed_predict(ref))], args.episodes, seed=50000)
            times[name].append((time.perf_counter() - start) / args.episodes)
    base = float(np.median(times["orbit (allocations only)"]))
    print(f"{args.config} preset, {p.scenario.num_uavs} UAVs, {p.scenario.num_mus} MUs, {p.scenario.num_slots} slots, "
          f"{args.episodes} episodes side by side, {args.rounds} rounds")
    print(f"{'reference':<28} {'s / episode':>12} {'planning s':>11}   rounds")
    for name, t in times.items():
        med = float(np.median(t))
        print(f"{name:<28} {med:12.2f} {med - base:11.2f}   " + ", ".join(f"{x:.2f}" for x in t))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
