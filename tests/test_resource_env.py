"""thz_uav/MecUavResource-v0: one resource agent of the coordinator as a plain Gymnasium env, trained by plain
SB3 and plugged into the coordinator."""
import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import thz_uav  # noqa: F401 - registers the envs
from thz_uav import views

torch.set_num_threads(1)
SMALL = {"scenario.num_slots": 4, "scenario.num_mus": 6, "scenario.max_mus_per_uav": 2}


@pytest.mark.parametrize("resource", views.RESOURCES)
def test_passes_both_checkers_with_the_coordinators_spaces(resource):
    env = gym.make("thz_uav/MecUavResource-v0", resource=resource, overrides=SMALL).unwrapped
    check_env(env, skip_render_check=True)
    with pytest.warns(UserWarning, match="unconventional shape"):  # the (M, F) MU features, by design
        sb3_check_env(env)
    assert env.observation_space == views.observation_space(env.params)
    assert env.action_space == views.action_space(env.params, (resource,))


def test_the_agent_acts_for_the_chosen_uav_only():
    env = gym.make("thz_uav/MecUavResource-v0", resource="power", overrides=SMALL).unwrapped
    obs, info = env.reset(seed=3, options={"uav": 2})
    assert info["uav"] == 2
    rows = views.rows(views.observe(env.core))
    for key in obs:
        np.testing.assert_array_equal(obs[key], rows[key][2].astype(np.float32))
    *_, info = env.step(np.ones(2, dtype=np.float32))
    assert info["uav"] == 2
    with pytest.raises(ValueError, match="not a UAV index"):
        env.reset(options={"uav": 7})
    with pytest.raises(ValueError, match="unknown resource"):
        gym.make("thz_uav/MecUavResource-v0", resource="cpu")


def test_a_plain_sb3_alpha_agent_plugs_into_the_coordinator():
    from agents.algorithms import AgentSpec
    from agents.attention import MuAttentionExtractor
    from agents.config import load_run_config
    from agents.coordinator import Coordinator
    from agents.evaluation import evaluate_coordinator

    tiny = ["scenario.num_slots=4", "scenario.num_mus=6", "scenario.max_mus_per_uav=2", "train.num_scenarios=2",
            "train.rollout_transitions=12", "train.batch_size=6", "train.hidden_units=16", "train.embed_dim=8",
            "train.num_heads=2", "train.total_steps=24"]
    cfg = load_run_config("paper", tiny)
    env = gym.make("thz_uav/MecUavResource-v0", resource="alpha", params=cfg.params)
    model = PPO("MultiInputPolicy", env, n_steps=16, batch_size=8, n_epochs=1, seed=0, device="cpu",
                policy_kwargs=dict(features_extractor_class=MuAttentionExtractor,
                                   features_extractor_kwargs=dict(embed_dim=8, num_heads=2), net_arch=[16]))
    model.learn(32)
    specs = [AgentSpec(r, (r,)) for r in ("w_ul", "w_dl", "power", "move")]
    specs.insert(3, AgentSpec("alpha_sb3", ("alpha",), policy=model, learned_encoding=True))
    coordinator = Coordinator(cfg, specs=specs)
    assert coordinator.encoding_of["alpha"] == views.encoding("alpha", cfg.params)  # binary α, as it was trained
    obs = coordinator._raw_obs
    blocks, _ = coordinator.act(obs)
    expected = model.predict(obs, deterministic=True)[0]  # the plain SB3 model's own decision, row by row
    np.testing.assert_array_equal(blocks["alpha"].reshape(-1, 2), expected)
    assert coordinator.learn() is True
    summary = evaluate_coordinator(coordinator, 2, 10_000)
    assert np.isfinite(summary["policy"]["utility"]["mean"])
