"""RLlib's PPO (new API stack) on the env, one module per resource type, evaluated like every method of the project.

    pip install -e ".[rllib]"
    python examples/rllib_ppo.py [--iterations 5] [--set scenario.num_slots=20]

:func:`thz_uav.integrations.rllib.ppo_config` registers the env in RLlib's form (flat observations, α as a Box read
as 1[a > 0], agents ``alpha_0``, ``uplink_1``, …) and maps every UAV's agent of a resource to that resource's
module. The trained modules then fly the project's evaluation episodes (common random numbers: the same episodes
as the baselines, :func:`agents.evaluation.run_episodes`), beside Fairness_All and the optimisation reference.
"""
from __future__ import annotations

import argparse

from agents.evaluation import compare_methods, cost_lines
from thz_uav.integrations.rllib import make_parallel_env, ppo_config, rllib_agents


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=5, help="RLlib training iterations")
    parser.add_argument("--batch", type=int, default=2000, help="transitions per iteration (all agents)")
    parser.add_argument("--episodes", type=int, default=10, help="evaluation episodes")
    parser.add_argument("--seed", type=int, default=123, help="evaluation seed (the episodes every method faces)")
    parser.add_argument("--baselines", nargs="*", default=["fairness_all", "optimization"])
    parser.add_argument("--runs", nargs="*", default=[], help="run folders of train.py (RMAPPO) on the same preset")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a parameter override")
    args = parser.parse_args(argv)

    overrides = dict(item.partition("=")[::2] for item in args.set)
    algo = (ppo_config(overrides)
            .training(train_batch_size_per_learner=args.batch, minibatch_size=min(256, args.batch), num_epochs=3)
            .debugging(seed=0)
            .build_algo())
    for i in range(args.iterations):
        result = algo.train()
        ret = result.get("env_runners", {}).get("episode_return_mean", float("nan"))
        print(f"iteration {i + 1}: episode return (sum over agents) {ret:+.2f}", flush=True)

    params = make_parallel_env({"overrides": overrides}).params
    costs = compare_methods(params, {"rllib_ppo": rllib_agents(algo, params)}, args.episodes, args.seed, args.runs,
                            args.baselines)
    print(f"\ncost per slot over {args.episodes} episodes (seed {args.seed}; lower is better):")
    print("\n".join(cost_lines(costs)))
    algo.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
