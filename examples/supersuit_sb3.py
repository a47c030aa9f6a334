"""Parameter sharing with SuperSuit and SB3: one PPO policy for the offloading agents of every UAV.

    pip install -e ".[examples]"        # supersuit
    python examples/supersuit_sb3.py [--steps 20000]

The PettingZoo env with ``resources=("alpha",)`` has one agent per UAV, all of one type (same spaces); the
shares, powers and trajectories follow Fairness_All. SuperSuit turns the agents into the rows of a vector
env (``pettingzoo_env_to_vec_env_v1``), several copies side by side (``concat_vec_envs_v1``), and SB3's PPO
trains one shared policy over them, with the project's attention encoder over the MUs.
"""
from __future__ import annotations

import argparse

import numpy as np
import supersuit as ss
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecEnvWrapper

from agents.attention import MuAttentionExtractor
from thz_uav.envs import parallel_env


class CastActions(VecEnvWrapper):
    """SB3 samples MultiBinary actions as float32; SuperSuit stacks them into the space's int8 buffer."""

    def step_async(self, actions):
        self.venv.step_async(np.asarray(actions).astype(self.action_space.dtype))

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        return self.venv.step_wait()


def make_vec_env(copies: int = 2, overrides: dict | None = None, seed: int = 0):
    env = parallel_env(resources=("alpha",), naming="resource", overrides=overrides)
    vec = ss.pettingzoo_env_to_vec_env_v1(env)
    vec = ss.concat_vec_envs_v1(vec, copies, num_cpus=0, base_class="stable_baselines3")
    vec.venv.reset(seed=seed)  # copy i gets seed + i: different scenarios, reproducible
    return CastActions(vec)


def train(steps: int, copies: int = 2, overrides: dict | None = None, seed: int = 0) -> PPO:
    from stable_baselines3.common.utils import set_random_seed

    vec = make_vec_env(copies, overrides, seed)
    set_random_seed(seed)  # not PPO(seed=...): SuperSuit's ConcatVecEnv has no seed() for SB3 to call
    model = PPO("MultiInputPolicy", vec, n_steps=64, batch_size=96, n_epochs=3, device="cpu", verbose=0,
                policy_kwargs=dict(features_extractor_class=MuAttentionExtractor,
                                   features_extractor_kwargs=dict(embed_dim=32, num_heads=4)))
    model.learn(steps)
    return model


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20_000)
    args = parser.parse_args(argv)
    model = train(args.steps)
    env = parallel_env(resources=("alpha",), naming="resource")
    obs, _ = env.reset(seed=10_000)
    total = 0.0
    while env.agents:
        actions = {a: model.predict(o, deterministic=True)[0] for a, o in obs.items()}
        obs, rewards, *_ = env.step(actions)
        total += float(np.mean(list(rewards.values())))
    print(f"one evaluation episode: mean reward per agent and slot {total / env.params.scenario.num_slots:.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
