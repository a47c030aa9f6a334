"""Training-speed benchmark: the lockstep coordinator against five independent SB3 learners.

    python benchmarks/train_speed.py [--rollouts 3]

Measured side by side in one run on the paper preset (RMAPPO, default hyperparameters):

- coordinator ticks/s and transitions/s (acting, simulating and PPO updates included) at K = 1 and K = 8;
- the same five PPO models trained as five independent SB3 learners (``model.learn`` on a real
  ``VecEnv`` over its own simulator core, the other resources held by the fair policy), on the same
  spaces and rows: the coordinator's overhead ratio against the sum of their times;
- the simulator's share of a coordinator tick;
- the projected wall time of the default 200,000-step run.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from stable_baselines3.common.vec_env import VecEnv  # noqa: E402

from agents.config import load_run_config  # noqa: E402
from agents.coordinator import Coordinator  # noqa: E402
from thz_uav import views  # noqa: E402
from thz_uav.baselines import fairness_all  # noqa: E402
from thz_uav.core import SimCore  # noqa: E402
from thz_uav.rewards import RewardModel  # noqa: E402


class OneAgentVecEnv(VecEnv):
    """A real VecEnv of K·V rows for one resource agent; the other resources follow Fairness_All."""

    def __init__(self, cfg, resources):
        self.params = cfg.params
        self.resources = resources
        self.core = SimCore(self.params, cfg.train.num_scenarios)
        self.core.reset(seed=cfg.seed)
        self.others = fairness_all(self.params, tuple(r for r in views.RESOURCES if r not in resources))
        self.rewards = RewardModel(self.params, {"agent": tuple(resources)})
        self.encoding_of = {**views.encodings(self.others.resources, self.params, learned=False),
                            **views.encodings(resources, self.params)}
        K, V = self.core.num_scenarios, self.params.scenario.num_uavs
        super().__init__(K * V, views.observation_space(self.params), views.action_space(self.params, resources))
        self._actions = None

    def reset(self):
        return views.rows(views.observe(self.core))

    def step_async(self, actions):
        self._actions = actions

    def step_wait(self):
        K, V = self.core.num_scenarios, self.params.scenario.num_uavs
        obs = views.rows(views.observe(self.core))
        blocks = views.split_action(np.asarray(self._actions).reshape(K, V, -1), self.resources, self.params)
        if self.others.resources:
            blocks.update(views.split_action(self.others.predict(obs)[0].reshape(K, V, -1), self.others.resources, self.params))
        result = self.core.step(views.physical_actions(self.core, blocks, self.encoding_of))
        rewards = self.rewards(result, blocks, self.encoding_of)[0]["agent"].reshape(-1).astype(np.float32)
        dones = np.full(self.num_envs, result.truncated)
        infos = [{} for _ in range(self.num_envs)]
        if result.truncated:
            terminal = views.rows(views.observe(self.core))
            for i, info in enumerate(infos):
                info["terminal_observation"] = {k: v[i] for k, v in terminal.items()}
                info["TimeLimit.truncated"] = True
            self.core.reset()
            self.rewards.reset()
        return views.rows(views.observe(self.core)), rewards, dones, infos

    def close(self):
        pass

    def get_attr(self, attr_name, indices=None):
        return [None] * self.num_envs

    def set_attr(self, attr_name, value, indices=None):
        pass

    def env_method(self, method_name, *args, indices=None, **kwargs):
        return [None] * self.num_envs

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * self.num_envs


def bench_coordinator(num_scenarios: int, rollouts: int) -> dict[str, float]:
    cfg = load_run_config("paper", [f"train.num_scenarios={num_scenarios}"])
    coordinator = Coordinator(cfg)
    steps = rollouts * coordinator.rollout_steps
    start = time.perf_counter()
    coordinator.learn(total_steps=steps)
    elapsed = time.perf_counter() - start
    ticks = steps // coordinator.rows
    return {"K": num_scenarios, "seconds": elapsed, "ticks_per_s": ticks / elapsed, "transitions_per_s": steps / elapsed,
            "sim_share": coordinator.sim_seconds / elapsed, "steps": steps}


def bench_independent(num_scenarios: int, rollouts: int) -> dict[str, float]:
    """Five ``PPO.learn`` runs, one per resource, each with its own VecEnv and core."""
    cfg = load_run_config("paper", [f"train.num_scenarios={num_scenarios}"])
    coordinator = Coordinator(cfg)  # only to build identically configured models
    total = 0.0
    steps = rollouts * coordinator.rollout_steps
    for spec in coordinator.specs:
        model = coordinator.models[spec.name]
        model.set_env(OneAgentVecEnv(cfg, spec.resources))
        start = time.perf_counter()
        model.learn(total_timesteps=steps, reset_num_timesteps=True)
        total += time.perf_counter() - start
    return {"K": num_scenarios, "seconds": total, "transitions_per_s": steps / total, "steps": steps}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rollouts", type=int, default=3, help="PPO updates timed per configuration")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    print(f"RMAPPO on the paper preset, {args.rollouts} rollouts per measurement (torch threads = 1)")
    print(f"{'setup':<34} {'seconds':>8} {'ticks/s':>8} {'transitions/s':>14} {'sim share':>10}")
    results = {}
    for K in (1, 8):
        c = bench_coordinator(K, args.rollouts)
        results[K] = c
        print(f"{'coordinator, K = ' + str(K):<34} {c['seconds']:>8.2f} {c['ticks_per_s']:>8.1f} "
              f"{c['transitions_per_s']:>14.0f} {100 * c['sim_share']:>9.1f}%")
    ind = bench_independent(8, args.rollouts)
    print(f"{'5 independent SB3 learners, K = 8':<34} {ind['seconds']:>8.2f} {'':>8} {ind['transitions_per_s']:>14.0f}")
    ratio = results[8]["seconds"] / ind["seconds"]
    print(f"\ncoordinator / independent learners (K = 8, same transitions per model): {ratio:.3f}")
    cfg = load_run_config("paper")
    per_step = results[8]["seconds"] / results[8]["steps"]
    print(f"projected wall time of the default {cfg.train.total_steps}-step run (K = 8): "
          f"{per_step * cfg.train.total_steps / 60:.1f} min (+ evaluation)")


if __name__ == "__main__":
    main()
