"""Attack the optimisation reference's flight: the same per-slot allocation (the reference's BCD) under other flights.

    python experiments/attack_reference.py [--config paper] [--set KEY=VALUE ...] [--episodes 10] [--seed 30000]
        [--learner RUN_DIR ...] [--only PREFIX ...] [--out runs/attack/paper.json]

Flights, each with the reference's own allocation, on the same episodes (common random numbers):
- ``optimization`` (the searched flight), ``optimization_orbit`` (V_max approach, economical orbit), hovering;
- constant speed v on a circle of radius R around the MUs' centroid, for a grid of v and R (R = min: the
  smallest the chord and the acceleration limit allow);
- a straight segment through the centroid, flown back and forth at v (half-length L);
- ``learner:RUN`` the UAV path a trained run flies on these episodes, replayed.

Prints each flight's mean cost per slot, flight energy per slot, and its paired difference from ``optimization``
(mean over episodes, 95 % CI); a flight that beats the reference has a negative difference.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents.evaluation import fixed_predict, run_episodes, run_slots  # noqa: E402
from thz_uav import views  # noqa: E402
from thz_uav.energy import economical_speed_mps  # noqa: E402
from thz_uav.metrics import ci95  # noqa: E402
from thz_uav.params import load_params  # noqa: E402
from thz_uav.reference import OptimizationReference  # noqa: E402
from thz_uav.trajectory import FixedFlight, MoveTracker, centroid_m, fly_m, min_radius_m  # noqa: E402


class SegmentFlight:
    """Back and forth along the segment centroid ± L·(1, 0) at speed v (turning on the spot at its ends)."""

    def __init__(self, params, speed_mps: float, half_length_m: float):
        self.params, self.v, self.half = params, float(speed_mps), float(half_length_m)
        self.sign, self.tracker = None, MoveTracker()

    def move_m(self, slot, xy_m, mu_xy_m, mask):
        prev = self.tracker.prev_move_m(slot, xy_m)
        if slot == 0 or self.sign is None:
            self.sign = np.ones(xy_m.shape[0])
        centroid = centroid_m(mu_xy_m, mask, xy_m)
        step = self.v * self.params.scenario.slot_s
        target = centroid + self.sign[:, None] * np.array([self.half, 0.0])
        rel = target - xy_m
        dist = np.linalg.norm(rel, axis=-1)
        arrive = dist <= step
        self.sign = np.where(arrive, -self.sign, self.sign)
        request = np.where(arrive[:, None], rel, rel / np.maximum(dist, 1e-12)[:, None] * step)
        new_xy, _, _ = fly_m(xy_m, request, prev, self.params)
        return new_xy - xy_m, new_xy


class ReplayFlight:
    """Fly recorded positions ``[N, B, 2]`` (a trained run's path on the same episodes)."""

    def __init__(self, params, positions_m: np.ndarray):
        self.params, self.positions = params, positions_m
        self.tracker = MoveTracker()

    def move_m(self, slot, xy_m, mu_xy_m, mask):
        prev = self.tracker.prev_move_m(slot, xy_m)
        new_xy, _, _ = fly_m(xy_m, self.positions[slot] - xy_m, prev, self.params)
        return new_xy - xy_m, new_xy


def learner_positions(run_dir: str, episodes: int, seed: int) -> np.ndarray:
    """The UAV positions ``[N, K·V, 2]`` a trained run flies on the evaluation episodes."""
    return np.stack([r.uav_xy_m.reshape(-1, 2) for _, r in run_slots(run_dir, episodes, seed)])


def flights(params, learners=(), episodes=10, seed=30000):
    """``{name: OptimizationReference}``: the reference and its attackers."""
    v_star = economical_speed_mps(params.uav, params.scenario.slot_s)
    out = {"optimization": OptimizationReference(params), "optimization_orbit": OptimizationReference(params, trajectory="orbit"),
           "hover": OptimizationReference(params, trajectory="centroid")}
    for v in sorted({5.0, 8.0, round(v_star, 2), 12.0, 15.0, params.uav.speed_max_mps}):
        r_min = float(min_radius_m(v, params))
        for r in sorted({r_min, *(x for x in (10.0, 20.0, 40.0, 80.0) if x > r_min)}):
            out[f"const v={v:g} R={r:.3g}"] = OptimizationReference(params, planner=FixedFlight(params, v, v, r))
    for half in (20.0, 50.0, 100.0):
        for v in sorted({round(v_star, 2), params.uav.speed_max_mps}):
            out[f"segment v={v:g} L={half:g}"] = OptimizationReference(params, planner=SegmentFlight(params, v, half))
    for run in learners:
        out[f"learner:{Path(run).name}"] = OptimizationReference(
            params, planner=ReplayFlight(params, learner_positions(run, episodes, seed)))
    return out


def scenario_parser(doc: str) -> argparse.ArgumentParser:
    """The arguments every flight attack takes: the scenario, the episodes and seed, and where the table goes."""
    parser = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", default="paper")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=30000, help="evaluation seed (default 30000, unused elsewhere)")
    parser.add_argument("--out", default=None, help="write the table as JSON here")
    return parser


def fly_all(params, refs: dict, episodes: int, seed: int) -> list[dict]:
    """Each reference in ``refs`` (``"optimization"`` among them) on the same episodes: one row per flight with its
    mean cost and flight energy per slot, its paired difference from ``optimization`` (fraction of its mean cost,
    95 % CI half-width) and its wall seconds, in the order of ``refs``."""
    per_episode = {}
    for name, ref in refs.items():
        t0 = time.perf_counter()
        out = run_episodes(params, [(views.RESOURCES, fixed_predict(ref))], episodes, seed)
        per_episode[name] = {"cost": out["cost"].mean(axis=1), "e_fly_j": out["e_fly_j"].mean(axis=1),
                             "seconds": time.perf_counter() - t0}
    base = per_episode["optimization"]["cost"]
    rows = []
    for name, m in per_episode.items():
        mean, half, _ = ci95((m["cost"] - base) / base.mean())
        rows.append({"flight": name, "cost": float(m["cost"].mean()), "e_fly_j": float(m["e_fly_j"].mean()),
                     "vs_optimization": float(mean), "ci95": float(half), "seconds": m["seconds"]})
    return rows


def write_rows(args, rows: list[dict], **extra) -> None:
    """The table as JSON into ``args.out`` (nothing without it), with the scenario and episodes it was flown on."""
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps({"config": args.config, "set": args.set, "episodes": args.episodes,
                                              "seed": args.seed, **extra, "rows": rows}, indent=2))


def main(argv=None):
    parser = scenario_parser(__doc__)
    parser.add_argument("--learner", action="append", default=[], metavar="RUN_DIR")
    parser.add_argument("--only", nargs="+", metavar="PREFIX", help="only the flights whose names start so")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    params = load_params(args.config, args.set)
    refs = {name: ref for name, ref in flights(params, args.learner, args.episodes, args.seed).items()
            if not args.only or name == "optimization" or name.startswith(tuple(args.only))}
    rows = sorted(fly_all(params, refs, args.episodes, args.seed), key=lambda r: r["cost"])
    print(f"{args.config} {' '.join(args.set)}: {args.episodes} episodes, seed {args.seed}")
    print(f"{'flight':28s} {'cost/slot':>10s} {'E_fly [J]':>10s} {'vs optimization':>18s} {'s':>6s}")
    for r in rows:
        print(f"{r['flight']:28s} {r['cost']:10.3f} {r['e_fly_j']:10.1f} {100 * r['vs_optimization']:+8.2f} % ± "
              f"{100 * r['ci95']:.2f} {r['seconds']:6.1f}")
    write_rows(args, rows)


if __name__ == "__main__":
    main()
