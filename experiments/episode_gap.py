"""Where a trained run loses, episode by episode, on a suite scenario: its cost above `optimization`'s, its MU
cost above the reference's allocation on the run's own slots, the UAVs' loads and the mean α against the reference's.

    python experiments/episode_gap.py runs/suite_paper/uniform_nearest__s0 uniform_nearest

The run flies the suite's 20 evaluation episodes (seed 40000); on every slot the reference solves the allocation
for the learned positions. The episode costs come from `results/suite/scenarios/<scenario>.json` (the suite's
RMAPPO row must be this run). Writes nothing.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from agents.evaluation import run_slots  # noqa: E402
from agents.reproduce.suite import SUITE  # noqa: E402
from thz_uav.reference import OptimizationReference, slot_cost  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path)
    parser.add_argument("scenario")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    cached = json.loads((ROOT / "results" / "suite" / "scenarios" / f"{args.scenario}.json").read_text())
    opt, rmappo = np.asarray(cached["methods"]["optimization"]["cost"]), np.asarray(cached["rmappo"]["cost"])
    episodes = len(opt)
    ref, learned, reference, a_l, a_r, loads = None, [], [], [], [], None
    for p, r in run_slots(args.run, episodes, SUITE["eval_seed"]):  # every slot of all episodes at once: [K = episodes, V, M]
        ref = ref or OptimizationReference(p)
        m = r.mu_mask
        sol = ref.solve_slot(r.distance_m, r.task_bits, m)
        learned.append(slot_cost(p, r.distance_m, r.task_bits, m, r.w_ul, r.w_dl, r.p_dl_w, r.alpha).sum(-1))
        reference.append(sol["cost"].sum(-1))
        count = np.maximum(m.sum((1, 2)), 1)
        a_l.append(np.where(m, r.alpha > 0.5, 0).sum((1, 2)) / count)
        a_r.append(np.where(m, sol["alpha"] > 0.5, 0).sum((1, 2)) / count)
        loads = m.sum(-1) if loads is None else loads
    learned, reference = np.mean(learned, axis=0), np.mean(reference, axis=0)
    a_l, a_r = np.mean(a_l, axis=0), np.mean(a_r, axis=0)
    print(f"{args.run} on {args.scenario}: {episodes} episodes, seed {SUITE['eval_seed']}")
    print(f"{'episode':>7} {'vs optimization':>16} {'MU cost vs reference allocation':>32} {'mean α (reference)':>19}  loads at slot 0")
    for e in range(episodes):
        print(f"{e:>7} {100 * (rmappo[e] / opt[e] - 1):>+15.1f}% {100 * (learned[e] / reference[e] - 1):>+31.1f}% "
              f"{a_l[e]:>10.2f} ({a_r[e]:.2f})  {' / '.join(str(int(n)) for n in loads[e])}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
