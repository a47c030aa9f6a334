"""Does the per-MU credit point α toward the reference's choice once a flip is judged with the shares following it?
The flip gains of a trained run's own slots judged with the agents' shares and with exact ones.

    python experiments/alpha_exact_credit.py paper runs/suite_paper/paper__s0 [--episodes 2]

The run acts deterministically on the suite scenario's evaluation episodes (seed ``eval_seed`` of ``suite.yaml``),
as evaluation does. On every slot, for every present MU, the gain of flipping its choice
(:meth:`thz_uav.rewards.RewardModel.alpha_flip_gain`) is computed twice: with the agents' shares and powers of the
slot mapped again for the flipped α (``agents``, today's credit), and with the shares and powers solved for the
slot's α and for the flipped α alike (``exact``). The reference's α on the same slot (its exact per-slot BCD,
:meth:`thz_uav.reference.OptimizationReference.solve_slot`) tells which choice is right. Printed, per credit: how
many MUs the credit pushes to flip (their flip lowers c_v), how many of the MUs that disagree with the reference it
pushes toward the reference, how many that agree it pushes away, and, at the reference's own α, how many MUs would
still want to flip. Writes nothing.
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from experiments.alpha_credit_noise import on_suite_episodes  # noqa: E402
from thz_uav import views  # noqa: E402
from thz_uav.reference import OptimizationReference  # noqa: E402
from thz_uav.rewards import RewardModel  # noqa: E402

CREDITS = ("agents", "exact")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("scenario")
    parser.add_argument("runs", type=Path, nargs="+")
    parser.add_argument("--episodes", type=int, default=2)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    for run in args.runs:
        params, agents, _, core, encoding_of = on_suite_episodes(args.scenario, run, args.episodes)
        ref = OptimizationReference(params)
        rewards = RewardModel(params, {})
        K, V = core.num_scenarios, params.scenario.num_uavs
        t = {"mus": 0, "disagree": 0, "exact_ref_push": 0}
        for c in CREDITS:
            t.update({f"{c}_push": 0, f"{c}_toward": 0, f"{c}_away": 0})
        while not core.truncated:
            obs = views.rows(views.observe(core))
            blocks = {}
            for resources, _, predict, _ in agents:
                blocks.update(views.split_action(np.asarray(predict(obs)).reshape(K, V, -1), resources, params))
            result = core.step(views.physical_actions(core, blocks, encoding_of))
            m = np.asarray(result.mu_mask, dtype=bool)
            offload = np.asarray(result.alpha) > 0.5
            sol = ref.solve_slot(result.distance_m, result.task_bits, result.mu_mask)
            ref_off = sol["alpha"].reshape(offload.shape) > 0.5
            disagree = m & (offload != ref_off)
            t["mus"] += m.sum()
            t["disagree"] += disagree.sum()
            at_ref = dataclasses.replace(result, alpha=ref_off.astype(np.float64))
            for c in CREDITS:
                gain = rewards.alpha_flip_gain(result, blocks, encoding_of, exact_shares=c == "exact")
                push = m & (gain < 0)  # Q(α_u) < Q(1 − α_u)
                t[f"{c}_push"] += push.sum()
                t[f"{c}_toward"] += (push & disagree).sum()
                t[f"{c}_away"] += (push & ~disagree).sum()
            # at the reference's α the agents' blocks are not the reference's: judged with exact shares only
            at_ref_gain = rewards.alpha_flip_gain(at_ref, blocks, encoding_of, exact_shares=True)
            t["exact_ref_push"] += (m & (at_ref_gain < 0)).sum()
        n = t["mus"]
        print(f"{run}: {args.episodes} episodes, {n} MU slots; the policy disagrees with the reference on "
              f"{100 * t['disagree'] / n:.2f} %")
        for c in CREDITS:
            print(f"  {c:6s} shares: pushed to flip {100 * t[f'{c}_push'] / n:5.2f} % of MUs; of the disagreeing, "
                  f"toward the reference {100 * t[f'{c}_toward'] / max(t['disagree'], 1):5.1f} %; of the agreeing, "
                  f"away from it {100 * t[f'{c}_away'] / max(n - t['disagree'], 1):5.2f} %")
        print(f"  at the reference's α, exact shares: {100 * t['exact_ref_push'] / n:.2f} % of MUs would flip")
    return 0


if __name__ == "__main__":
    sys.exit(main())
