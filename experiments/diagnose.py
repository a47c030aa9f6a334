"""What a trained run's agents do, slot by slot, against the optimisation reference on the same slots.

    python experiments/diagnose.py runs/exp/L3_s0 [--episodes 3] [--seed 10000]

For every slot of the evaluation episodes, the learned policy acts and the core steps; on the same slot
(the learned UAV positions after the move, the same tasks) the optimisation reference solves the
allocation (BCD). Printed: the learned α against the reference's per MU (agreement rate, offloading
shares), the MU part of the cost (learned allocation, equal shares with the learned α, equal shares with
the reference's α, the reference's), the trajectory (speed, acceleration, distance to the centroid) and
the share concentration. Writes nothing.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from agents.evaluation import run_slots  # noqa: E402
from thz_uav.reference import OptimizationReference, slot_cost  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path)
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--seed", type=int, default=10000)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    ref = None
    stats = {k: [] for k in ("agree", "off_learned", "off_ref", "c_learned", "c_eq_learned_alpha", "c_eq_ref_alpha",
                             "c_ref", "speed", "accel", "centroid_m", "share_top", "share_offloaders")}
    for p, r in run_slots(args.run, args.episodes, args.seed):
        ref = ref or OptimizationReference(p)
        m = r.mu_mask
        sol = ref.solve_slot(r.distance_m, r.task_bits, m)
        a_l, a_r = r.alpha > 0.5, sol["alpha"] > 0.5
        stats["agree"].append((a_l == a_r)[m].mean())
        stats["off_learned"].append(r.alpha[m].mean())
        stats["off_ref"].append(sol["alpha"][m].mean())
        eq = np.where(m, 1.0 / np.maximum(m.sum(-1, keepdims=True), 1), 0.0)
        pm = p.channel.power_dl_max_w
        stats["c_learned"].append(slot_cost(p, r.distance_m, r.task_bits, m, r.w_ul, r.w_dl, r.p_dl_w, r.alpha).sum(-1).mean())
        stats["c_eq_learned_alpha"].append(slot_cost(p, r.distance_m, r.task_bits, m, eq, eq, eq * pm, r.alpha).sum(-1).mean())
        stats["c_eq_ref_alpha"].append(slot_cost(p, r.distance_m, r.task_bits, m, eq, eq, eq * pm, sol["alpha"]).sum(-1).mean())
        stats["c_ref"].append(sol["cost"].sum(-1).mean())
        stats["speed"].append(r.speed_mps.mean())
        stats["accel"].append(r.accel_mps2.mean())
        cen = np.where(m[..., None], r.mu_xy_m, 0.0).sum(2) / np.maximum(m.sum(-1), 1)[..., None]
        stats["centroid_m"].append(np.linalg.norm(r.uav_xy_m - cen, axis=-1).mean())
        stats["share_top"].append(np.max(r.w_ul, axis=-1).mean())
        off = r.alpha > 0.5
        stats["share_offloaders"].append((np.where(off, r.w_ul, 0.0).sum(-1)).mean())
    profile = {n: (stats["centroid_m"][n], stats["speed"][n]) for n in (0, 5, 10, 20, 40, 60, 99) if n < len(stats["speed"])}
    s = {k: float(np.mean(v)) for k, v in stats.items()}
    print(f"{args.run}: {args.episodes} episodes, seed {args.seed}")
    print(f"  alpha: agreement with the reference {s['agree']:.3f}; mean alpha learned {s['off_learned']:.3f}, "
          f"reference {s['off_ref']:.3f}")
    print(f"  MU cost per slot (network): learned {s['c_learned']:.3f}; equal shares + learned alpha "
          f"{s['c_eq_learned_alpha']:.3f}; equal shares + reference alpha {s['c_eq_ref_alpha']:.3f}; reference {s['c_ref']:.3f}")
    print(f"  trajectory: speed {s['speed']:.2f} m/s, |dv| {s['accel']:.2f} m/s^2, distance to centroid {s['centroid_m']:.1f} m")
    print("  distance to centroid [m] / speed [m/s] at slot: "
          + ", ".join(f"{n}: {d:.0f}/{v:.1f}" for n, (d, v) in profile.items()))
    print(f"  UL shares: largest per UAV {s['share_top']:.3f}, sum over offloaders {s['share_offloaders']:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
