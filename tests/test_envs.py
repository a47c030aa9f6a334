"""The Gymnasium and PettingZoo views pass the official checkers and are deterministic."""
import warnings

import gymnasium as gym
import numpy as np
from gymnasium import spaces
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from pettingzoo.test import parallel_api_test, parallel_seed_test
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import thz_uav  # noqa: F401  (registers thz_uav/MecUav-v0)
from thz_uav.envs import MecUavEnv, MecUavParallelEnv
from thz_uav.params import load_params

SMALL = {"scenario.num_slots": 4, "scenario.num_mus": 9, "scenario.max_mus_per_uav": 4}


def test_gymnasium_check_env_warnings_as_errors():
    env = gym.make("thz_uav/MecUav-v0", overrides=SMALL)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped, skip_render_check=True)


def test_sb3_check_env_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(MecUavEnv(overrides=SMALL), warn=True)


def test_sb3_ppo_runs_out_of_the_box():
    from stable_baselines3 import PPO

    model = PPO("MultiInputPolicy", MecUavEnv(overrides=SMALL), n_steps=8, batch_size=8, n_epochs=1, seed=0)
    model.learn(16)


def test_gym_make_default_preset_steps():
    env = gym.make("thz_uav/MecUav-v0")
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert np.isfinite(reward) and not terminated and not truncated
    assert {"utility", "energy_j", "delay_s", "qos_ul", "qos_dl"} <= set(info)


def test_episode_truncates_after_num_slots():
    env = MecUavEnv(overrides=SMALL)
    env.reset(seed=0)
    flags = [env.step(env.action_space.sample())[3] for _ in range(SMALL["scenario.num_slots"])]
    assert flags == [False] * (SMALL["scenario.num_slots"] - 1) + [True]


def _rollout(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, r, *_ = env.step(a)
        out.append((obs, r))
    return out


def test_two_envs_one_seed_step_identically():
    env_a, env_b = MecUavEnv(overrides=SMALL), MecUavEnv(overrides=SMALL)
    env_a.action_space.seed(1)
    actions = [env_a.action_space.sample() for _ in range(4)]
    roll_a, roll_b = _rollout(env_a, 7, actions), _rollout(env_b, 7, actions)
    for x, y in zip(roll_a[1:], roll_b[1:]):
        assert x[1] == y[1]
        for key in x[0]:
            np.testing.assert_array_equal(x[0][key], y[0][key])
    other = _rollout(MecUavEnv(overrides=SMALL), 8, actions)
    assert not np.array_equal(other[0]["mus"], roll_a[0]["mus"])


def test_pettingzoo_parallel_api():
    parallel_api_test(MecUavParallelEnv(overrides=SMALL), num_cycles=10)


def test_pettingzoo_parallel_seed():
    parallel_seed_test(lambda: MecUavParallelEnv(overrides=SMALL))


def test_pettingzoo_agents_and_rewards():
    paper_maps = {"actions.budget": "penalty", "actions.alpha": "box", "reward.credit": "shared"}
    env = MecUavParallelEnv(overrides={**SMALL, "reward.basis": "delta", **paper_maps})
    obs, _ = env.reset(seed=0)
    p = env.params
    assert len(env.agents) == p.scenario.num_uavs * 5
    assert env.observation_space("uav0_w_ul") is env.observation_space("uav0_w_ul")
    assert env.action_space("uav1_move").shape == (2,)
    assert env.action_space("uav1_alpha").shape == (p.scenario.max_mus_per_uav,)
    # every agent asks for everything: shares over budget are penalised only for their own agent
    actions = {a: np.ones(env.action_space(a).shape, dtype=np.float32) for a in env.agents}
    actions.update({a: np.zeros(2, dtype=np.float32) for a in env.agents if a.endswith("move")})
    _, rewards, *_ = env.step(actions)
    assert rewards["uav0_w_ul"] < rewards["uav0_alpha"]
    assert rewards["uav0_alpha"] == pytest.approx(0.0)  # delta basis: 0 at the first slot, no penalty


def test_pettingzoo_default_maps_binary_alpha_and_counterfactual_rewards():
    env = MecUavParallelEnv(overrides=SMALL)
    env.reset(seed=0)
    M = env.params.scenario.max_mus_per_uav
    assert env.action_space("uav0_alpha") == spaces.MultiBinary(M)
    assert env.action_space("uav0_w_ul").shape == (M,)
    # zero share actions are the equal split: the share agents' counterfactual gain is exactly 0
    actions = {a: np.zeros(env.action_space(a).shape, dtype=np.float32) for a in env.agents}
    _, rewards, *_ = env.step(actions)
    for v in range(env.params.scenario.num_uavs):
        for r in ("w_ul", "w_dl", "power"):
            assert rewards[f"uav{v}_{r}"] == pytest.approx(0.0, abs=1e-12)


def test_env_rejects_bad_override():
    from thz_uav.params import ConfigError

    with pytest.raises(ConfigError, match="did you mean 'scenario.num_mus'"):
        MecUavEnv(overrides={"scenario.num_mu": 3})


def test_env_accepts_params_object():
    params = load_params("paper", SMALL)
    env = MecUavEnv(params=params)
    assert env.params is params


def _pz_module():
    import types

    from thz_uav import envs

    return types.SimpleNamespace(parallel_env=lambda **kw: envs.parallel_env(overrides=SMALL, **kw),
                                 env=lambda **kw: envs.env(overrides=SMALL, **kw))


def test_pettingzoo_aec_api_seed_max_cycles_render_and_state():
    """Every PettingZoo test utility that applies passes (the performance benchmark is quoted in the README)."""
    import warnings

    from pettingzoo.test import api_test, max_cycles_test, render_test, seed_test, state_test

    mod = _pz_module()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # api_test's notes on mixed Box/MultiBinary action spaces, by design
        api_test(mod.env(), num_cycles=10)
    seed_test(mod.env)
    max_cycles_test(mod)
    render_test(lambda render_mode=None: mod.env(render_mode=render_mode))
    state_test(mod.env(), mod.parallel_env())


def test_pettingzoo_infos_are_per_agent_with_the_same_keys_at_reset():
    env = _pz_module().parallel_env()
    _, infos = env.reset(seed=0)
    reset_keys = {k for info in infos.values() for k in info}
    _, _, _, _, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
    a, b = env.agents[:2]
    assert infos[a] is not infos[b]
    infos[a]["terminal_observation"] = "only a's"
    assert "terminal_observation" not in infos[b]
    assert reset_keys == set(infos[b]) and "utility" in reset_keys


@pytest.mark.parametrize("preset", ["paper", "dynamic"])
def test_pettingzoo_reset_and_step_infos_have_the_same_keys_under_every_preset(preset):
    from thz_uav import envs
    from thz_uav.params import load_params

    small = dict(SMALL, **({"scenario.max_mus_per_uav": 24} if preset == "dynamic" else {}))
    env = envs.parallel_env(params=load_params(preset, small))
    _, infos = env.reset(seed=1)
    reset_keys = {a: set(info) for a, info in infos.items()}
    _, _, _, _, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
    assert all(reset_keys[a] == set(infos[a]) for a in env.agents)
    if preset == "dynamic":
        assert {"arrivals", "blocked", "served_mus", "cost_per_mu"} <= reset_keys[env.agents[0]]


def test_pettingzoo_resource_naming_group_map_and_render():
    import re

    from thz_uav.envs import parallel_env

    env = parallel_env(overrides=SMALL, naming="resource", render_mode="rgb_array")
    env.reset(seed=0)
    assert env.possible_agents[:5] == ["uplink_0", "downlink_0", "power_0", "alpha_0", "move_0"]
    assert all(re.fullmatch(r"[a-z]+_[0-9]+", a) for a in env.possible_agents)  # SuperSuit's type_only form
    groups = env.group_map()
    assert groups["alpha"] == ["alpha_0", "alpha_1", "alpha_2"]
    assert all(env.action_space(a) == env.action_space(group[0]) for group in groups.values() for a in group)
    image = env.render()
    assert image.dtype == np.uint8 and image.shape[2] == 3 and image.std() > 0
    text = parallel_env(overrides=SMALL, render_mode="ansi")
    text.reset(seed=0)
    assert "UAV 0 at (" in text.render()
    with pytest.raises(ValueError, match="naming"):
        parallel_env(naming="nope")


def test_pettingzoo_resource_subset_others_follow_fairness_all():
    from pettingzoo.test import parallel_api_test

    from thz_uav.envs import parallel_env

    env = parallel_env(overrides=SMALL, resources=("alpha",))
    assert env.possible_agents == ["uav0_alpha", "uav1_alpha", "uav2_alpha"] and list(env.group_map()) == ["alpha"]
    parallel_api_test(parallel_env(overrides=SMALL, resources=("alpha",)), num_cycles=5)
    env.reset(seed=0)
    captured = {}
    step = env.core.step
    env.core.step = lambda actions: captured.setdefault("a", actions) and step(actions)
    env.step({a: np.ones(env.action_space(a).shape, dtype=np.int8) for a in env.agents})
    phys, mask = captured["a"], env.core.mu_mask
    count = mask.sum(axis=-1, keepdims=True)
    np.testing.assert_allclose(np.where(mask, phys.w_ul, 0), np.where(mask, 1.0 / count, 0), rtol=1e-6)  # fair shares
    assert np.all(phys.alpha[mask] == 1.0)  # the agents' own α


def test_flat_observations_are_one_box_with_the_mask_inside():
    """``flat_observations=True`` gives every env one Box (the Dict's entries in its key order, the mask inside) that
    unflattens to the Dict env's observation on the same seed and actions; the envs' checkers pass; the default
    spaces stay Dicts."""
    from thz_uav.envs import MecUavResourceEnv

    small = {"scenario.num_slots": 6}
    flat, plain = MecUavEnv(overrides=small, flat_observations=True), MecUavEnv(overrides=small)
    assert isinstance(plain.observation_space, spaces.Dict) and isinstance(flat.observation_space, spaces.Box)
    assert flat.observation_space.shape == (spaces.flatdim(plain.observation_space),)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(MecUavEnv(overrides=small, flat_observations=True), skip_render_check=True)
        sb3_check_env(MecUavEnv(overrides=small, flat_observations=True), warn=True)
    a, _ = flat.reset(seed=3)
    b, _ = plain.reset(seed=3)
    for _ in range(3):
        assert flat.observation_space.contains(a)
        back = spaces.unflatten(flat.dict_observation_space, a)
        assert all(np.array_equal(back[k], b[k]) for k in b)
        action = plain.action_space.sample()
        a, *_ = flat.step(action)
        b, *_ = plain.step(action)
    one = MecUavResourceEnv("alpha", overrides=small, flat_observations=True)
    assert isinstance(one.observation_space, spaces.Box)
    gym_check_env(one, skip_render_check=True)
    row, _ = one.reset(seed=1, options={"uav": 1})
    ref, _ = MecUavResourceEnv("alpha", overrides=small).reset(seed=1, options={"uav": 1})
    back = spaces.unflatten(one.dict_observation_space, row)
    assert all(np.array_equal(back[k], ref[k]) for k in ref)
    penv = MecUavParallelEnv(overrides=small, flat_observations=True)
    parallel_api_test(penv, num_cycles=4)
    obs, _ = penv.reset(seed=2)
    ref, _ = MecUavParallelEnv(overrides=small).reset(seed=2)
    for agent in obs:
        assert penv.observation_space(agent).contains(obs[agent])
        back = spaces.unflatten(penv.dict_observation_space, obs[agent])
        assert all(np.array_equal(back[k], ref[agent][k]) for k in ref[agent])


@pytest.mark.parametrize("make", ["gym", "resource"])
def test_gymnasium_envs_render_rgb_array_and_ansi(make):
    """The Gymnasium envs draw as the PettingZoo env does, pass Gymnasium's render check, and accept the old API's
    ``render(mode)`` that RLlib's wrappers call."""
    from thz_uav.envs import MecUavResourceEnv

    def build(mode):
        if make == "gym":
            return gym.make("thz_uav/MecUav-v0", overrides=SMALL, render_mode=mode).unwrapped
        return MecUavResourceEnv("alpha", overrides=SMALL, render_mode=mode)

    env = build("rgb_array")
    gym_check_env(env)
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[-1] == 3
    assert isinstance(build("ansi").render("ansi"), str) and build(None).render() is None
    assert isinstance(env.render("ansi"), str)
    with pytest.raises(ValueError, match="render_mode"):
        build("video")
