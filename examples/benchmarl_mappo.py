"""BenchMARL's MAPPO (or IPPO, MASAC) on the env, evaluated on the project's episodes beside the baselines.

    pip install -e ".[benchmarl]"        # in its own venv: BenchMARL pins torchrl<0.12
    python examples/benchmarl_mappo.py [--algorithm mappo|ippo|masac] [--iterations 3] [--set scenario.num_slots=20]

The task (:class:`thz_uav.integrations.benchmarl.MecUavTask`) has one group per resource (its agents the UAVs),
flat observations, α as a Box read as 1[a > 0] and the global state for the centralised critics. BenchMARL's MLPs
take the place of the attention encoder. The trained policy then flies the evaluation episodes every method of
the project faces (common random numbers, :func:`agents.evaluation.run_episodes`).
"""
from __future__ import annotations

import argparse
import tempfile

from agents.evaluation import compare_methods, cost_lines
from thz_uav.integrations.benchmarl import MecUavTask, benchmarl_agents, make_parallel_env


def experiment(algorithm: str, overrides: dict, iterations: int, frames: int, seed: int, folder: str):
    from benchmarl.algorithms import IppoConfig, MappoConfig, MasacConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    algorithms = {"mappo": MappoConfig, "ippo": IppoConfig, "masac": MasacConfig}
    config = ExperimentConfig.get_from_yaml()
    config.max_n_iters, config.max_n_frames = iterations, None
    config.on_policy_collected_frames_per_batch = config.off_policy_collected_frames_per_batch = frames
    config.on_policy_n_envs_per_worker = config.off_policy_n_envs_per_worker = 1
    config.on_policy_minibatch_size = min(config.on_policy_minibatch_size, frames)
    config.on_policy_n_minibatch_iters = 3
    config.off_policy_n_optimizer_steps, config.off_policy_train_batch_size = 10, min(128, frames)
    config.evaluation, config.render, config.loggers, config.create_json = False, False, [], False
    config.checkpoint_at_end, config.save_folder = False, folder
    config.prefer_continuous_actions = True
    return Experiment(task=MecUavTask.PAPER.get_task({"overrides": overrides}),
                      algorithm_config=algorithms[algorithm].get_from_yaml(), model_config=MlpConfig.get_from_yaml(),
                      critic_model_config=MlpConfig.get_from_yaml(), seed=seed, config=config)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algorithm", choices=("mappo", "ippo", "masac"), default="mappo")
    parser.add_argument("--iterations", type=int, default=3, help="BenchMARL iterations")
    parser.add_argument("--frames", type=int, default=1000, help="environment steps collected per iteration")
    parser.add_argument("--episodes", type=int, default=10, help="evaluation episodes")
    parser.add_argument("--seed", type=int, default=123, help="evaluation seed (the episodes every method faces)")
    parser.add_argument("--baselines", nargs="*", default=["fairness_all", "optimization"])
    parser.add_argument("--runs", nargs="*", default=[], help="run folders of train.py (RMAPPO) on the same preset")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a parameter override")
    args = parser.parse_args(argv)

    overrides = dict(item.partition("=")[::2] for item in args.set)
    with tempfile.TemporaryDirectory() as folder:
        exp = experiment(args.algorithm, overrides, args.iterations, args.frames, 0, folder)
        exp.run()
        params = make_parallel_env({"overrides": overrides}).params
        costs = compare_methods(params, {f"benchmarl_{args.algorithm}": benchmarl_agents(exp.policy, params)},
                                args.episodes, args.seed, args.runs, args.baselines)
    print(f"\ncost per slot over {args.episodes} episodes (seed {args.seed}; lower is better):")
    print("\n".join(cost_lines(costs)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
