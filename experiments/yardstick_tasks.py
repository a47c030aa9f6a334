"""`optimization` planned on the mean task sizes against the mean map of task draws, on the suite's episodes.

    python experiments/yardstick_tasks.py wide_clusters v5_u120 [--samples 4] [--episodes 20]

For each scenario of agents/reproduce/suite.yaml: the reference with ``plan_task_samples=0`` (the map at each MU's
mean task size) and with ``--samples`` draws, and the constant-speed orbit at the economical speed, on the suite's
evaluation episodes (common random numbers). Prints each one's cost per slot and the paired differences.
"""
from __future__ import annotations

import argparse

import numpy as np

from agents.evaluation import fixed_predict, run_episodes
from agents.reproduce import suite
from agents.reproduce.suite import constant_speed_agents, paired_percent
from thz_uav import views
from thz_uav.energy import economical_speed_mps
from thz_uav.reference import OptimizationReference


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("scenarios", nargs="+", choices=list(suite.SCENARIOS))
    parser.add_argument("--samples", type=int, default=4)
    parser.add_argument("--episodes", type=int, default=20)
    args = parser.parse_args(argv)
    seed = suite.SUITE["eval_seed"]
    for name in args.scenarios:
        p = suite.scenario_params(name, "paper")
        cost = {}
        for label, samples in (("mean tasks", 0), (f"{args.samples} draws", args.samples)):
            ref = OptimizationReference(p, plan_task_samples=samples)
            cost[label] = run_episodes(p, [(views.RESOURCES, fixed_predict(ref))], args.episodes, seed)["cost"].mean(axis=1)
        v = economical_speed_mps(p.uav, p.scenario.slot_s)
        cost["orbit at v*"] = run_episodes(p, constant_speed_agents("optimization_orbit", p, v), args.episodes,
                                           seed)["cost"].mean(axis=1)
        print(name, {k: round(float(np.mean(c)), 4) for k, c in cost.items()})
        for a, b in ((f"{args.samples} draws", "mean tasks"), (f"{args.samples} draws", "orbit at v*"),
                     ("mean tasks", "orbit at v*")):
            mean, half = paired_percent(cost[a], cost[b])
            print(f"  {a} vs {b}: {mean:+.3f} % ± {half:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
