"""The examples run (tiny budgets): SuperSuit + SB3 parameter sharing over the offloading agents."""
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
torch.set_num_threads(1)
TINY = {"scenario.num_slots": 8, "scenario.num_mus": 9, "scenario.max_mus_per_uav": 4}


def test_supersuit_sb3_parameter_sharing_trains_reproducibly():
    pytest.importorskip("supersuit")
    import supersuit_sb3 as example

    from thz_uav.envs import parallel_env

    a, b = example.train(192, overrides=TINY, seed=3), example.train(192, overrides=TINY, seed=3)
    assert a.num_timesteps >= 192 and a.env.num_envs == 2 * 3  # 2 copies × 3 UAVs' α agents
    env = parallel_env(resources=("alpha",), naming="resource", overrides=TINY)
    obs, _ = env.reset(seed=0)
    for agent, o in obs.items():
        np.testing.assert_array_equal(a.predict(o, deterministic=True)[0], b.predict(o, deterministic=True)[0])


def test_torchrl_groups_one_resource_per_group_and_checks_specs():
    pytest.importorskip("torchrl")
    import torchrl_rollout as example
    from torchrl.envs.utils import check_env_specs

    env = example.make_env(TINY, seed=1)
    check_env_specs(env)
    assert set(env.group_map) == {"w_ul", "w_dl", "power", "alpha", "move"}
    td = env.rollout(4)
    assert tuple(td["alpha", "observation", "mus"].shape) == (4, 3, 4, 5)  # steps, UAVs, M slots, features
    # one seed, the same episode (the rollouts' random actions come from torch's global RNG: compare the start)
    first, second = (example.make_env(TINY, seed=1).rollout(2) for _ in range(2))
    assert torch.equal(first["alpha", "observation", "mus"][0], second["alpha", "observation", "mus"][0])
