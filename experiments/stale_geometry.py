"""What the allocation agents lose by deciding on the geometry before the slot's move: a test without training.

    python experiments/stale_geometry.py paper runs/suite_paper/paper__s0 [--episodes 3]

Every agent acts at once at the start of a slot, so the α, share and power agents see the MUs' distances from where
the UAV is, while the slot's links are those after the UAV's move (`SimCore.step`: "links at the new positions").
The reference solves each slot at its post-move distances. If the policy's α errors came from that lag, the
reference given the pre-move distances would lose about as much, and the policy's α would agree with it more than
with the reference at the slot's own distances.

The run acts on the suite scenario's evaluation episodes. On every slot but the first (whose pre-move positions
the yielded slots do not hold), at the run's own positions and tasks, it prints:

- ``reference``: the reference's MU cost at the slot's (post-move) distances (:meth:`OptimizationReference.solve_slot`);
- ``reference on the pre-move distances``: the reference's allocation solved at the distances from where the UAV
  was before the move, its α, shares and powers evaluated at the slot's own distances (CPU frequencies by P1.1 for
  that α, as the core does), in % above ``reference``;
- the learned α's agreement with each reference's α, per MU.

The MUs' positions are the slot's own (what the agents observed, where the MUs do not move in the slot). Writes
nothing.
"""
from __future__ import annotations

import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from agents.evaluation import episode_slots, load_run  # noqa: E402
from agents.reproduce.suite import SUITE  # noqa: E402
from experiments.allocation_gap import allocation_state, check_scenario, suite_runs_parser  # noqa: E402
from thz_uav import channel  # noqa: E402
from thz_uav.core import SimCore  # noqa: E402
from thz_uav.metrics import ci95  # noqa: E402
from thz_uav.reference import OptimizationReference  # noqa: E402


def stale_cost(ref: OptimizationReference, post_m, pre_m, bits, mask) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """MU costs ``[rows]`` of the reference at the post-move distances and of its allocation solved at the pre-move
    ones (evaluated at the post-move ones), and the two α ``[rows, M]``."""
    M = mask.shape[-1]
    post_m, pre_m, bits, mask = (np.reshape(x, (-1, M)) for x in (post_m, pre_m, bits, mask))
    g = ref._geometry(post_m, bits, mask)
    exact = ref.solve_slot(post_m, bits, mask)
    stale = ref.solve_slot(pre_m, bits, mask)
    st = allocation_state(ref, g, SimpleNamespace(**{k: stale[k] for k in ("alpha", "w_ul", "w_dl", "p_dl_w")}))
    return exact["cost"], ref._cost(g, st), np.stack([exact["alpha"], stale["alpha"]])


def main(argv=None) -> int:
    args = suite_runs_parser(__doc__).parse_args(argv)
    torch.set_num_threads(1)
    for run in args.runs:
        cfg, agents = load_run(run)
        check_scenario(cfg, run, args.scenario)
        p = cfg.params
        ref = OptimizationReference(p)
        core = SimCore(p, num_scenarios=args.episodes)
        K, V = args.episodes, p.scenario.num_uavs
        exact, stale, agree_exact, agree_stale, n = np.zeros(K), np.zeros(K), np.zeros(K), np.zeros(K), 0
        prev_xy = None
        for r in episode_slots(p, agents, args.episodes, SUITE["eval_seed"], core=core):
            if prev_xy is not None:
                mask = np.asarray(r.mu_mask, dtype=bool)
                pre_m = np.where(mask, channel.distance_m(prev_xy[:, :, None, :], r.mu_xy_m, p.scenario.altitude_m),
                                 p.scenario.altitude_m)
                c_exact, c_stale, alphas = stale_cost(ref, r.distance_m, pre_m, r.task_bits, mask)
                exact += c_exact.reshape(K, V).sum(-1)
                stale += c_stale.reshape(K, V).sum(-1)
                learned = np.asarray(r.alpha).reshape(K, V, -1) > 0.5
                for total, a in ((agree_exact, alphas[0]), (agree_stale, alphas[1])):
                    same = (a.reshape(K, V, -1) > 0.5) == learned
                    total += np.array([same[k][mask[k]].mean() for k in range(K)])
                n += 1
            prev_xy = core.uav_xy_m.copy()
        mean, half, _ = ci95((stale - exact) / exact.mean())
        print(f"{run}: {K} episodes, slots 1–{n} (the suite's seed {SUITE['eval_seed']})")
        print(f"  reference at the slot's distances          {exact.mean() / n:9.4f} per slot")
        print(f"  reference on the pre-move distances        {stale.mean() / n:9.4f} per slot, "
              f"{100 * mean:+.3f} % ± {100 * half:.3f} of the MU cost")
        print(f"  learned α agrees with the exact reference's {agree_exact.mean() / n:.4f}, "
              f"with the stale one's {agree_stale.mean() / n:.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
