"""The PettingZoo env in TorchRL: one group per resource, checked specs, a grouped rollout.

    pip install -e ".[examples]"        # torchrl (installs against the project's torch)
    python examples/torchrl_rollout.py

``group_map()`` puts the agents of one resource (one per UAV) in one group, so each group's tensors are
stacked over the UAVs (``td["alpha", "observation", "mus"]`` is [steps, V, M, 5]): the layout for a
multi-agent PPO with one policy per resource, as RMAPPO has.
"""
from __future__ import annotations

from torchrl.envs.libs.pettingzoo import PettingZooWrapper
from torchrl.envs.utils import check_env_specs

from thz_uav.envs import parallel_env


def make_env(overrides: dict | None = None, seed: int = 0) -> PettingZooWrapper:
    pz = parallel_env(overrides=overrides, naming="resource")
    env = PettingZooWrapper(env=pz, group_map=pz.group_map(), use_mask=False)
    env.set_seed(seed)
    return env


def main() -> int:
    env = make_env()
    check_env_specs(env)
    td = env.rollout(10)
    for group in env.group_map:
        print(f"{group:<6} action {tuple(td[group, 'action'].shape)}  reward {tuple(td['next', group, 'reward'].shape)}  "
              f"mean reward {td['next', group, 'reward'].mean().item():+.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
