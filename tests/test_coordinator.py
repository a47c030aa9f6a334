"""The lockstep coordinator: every algorithm runs, determinism, resume, bootstrapping, saved models."""
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.utils import obs_as_tensor

from agents.algorithms import agent_specs
from agents.config import ALGOS, load_run_config
from agents.coordinator import Coordinator, latest_checkpoint
from agents.normalize import load_normalizer
from thz_uav import views
from thz_uav.rewards import RewardModel

torch.set_num_threads(1)

TINY = ["scenario.num_slots=3", "scenario.num_mus=6", "scenario.max_mus_per_uav=2", "train.num_scenarios=2",
        "train.rollout_transitions=12", "train.batch_size=6", "train.total_steps=36", "train.hidden_units=16",
        "train.embed_dim=8", "train.num_heads=2", "train.checkpoint_steps=12", "eval.episodes=2"]


def tiny(*extra):
    return load_run_config("paper", TINY + list(extra))


def parameters(coordinator):
    return {f"{name}.{k}": v.detach().clone() for name, m in coordinator.models.items()
            for k, v in m.policy.state_dict().items()}


def assert_same_parameters(a, b):
    assert a.keys() == b.keys()
    for key in a:
        torch.testing.assert_close(a[key], b[key], rtol=0, atol=0, msg=key)


@pytest.mark.parametrize("algo", ALGOS)
def test_agent_lists_cover_every_resource_once(algo):
    specs = agent_specs(tiny(f"train.algo={algo}"))
    controlled = sorted(r for s in specs for r in s.resources)
    assert controlled == sorted(views.RESOURCES)
    learnable = [s.name for s in specs if s.learnable]
    expected = {"rmappo": 5, "rmappo_opt": 2, "gmappo": 1, "fairness_w": 3, "fairness_p": 4, "fixed_alpha": 4, "fairness_all": 0, "random": 0}
    assert len(learnable) == expected[algo]


def test_gmappo_has_three_hidden_layers():
    c = Coordinator(tiny("train.algo=gmappo"))
    net = c.models["gmappo"].policy.mlp_extractor.policy_net
    assert sum(isinstance(layer, torch.nn.Linear) for layer in net) == 3
    assert c.models["gmappo"].action_space.shape == (4 * 2 + 2,)


def test_models_get_distinct_seeds_and_weights():
    c = Coordinator(tiny())
    seeds = {m.seed for m in c.models.values()}
    assert len(seeds) == 5
    first = [next(iter(m.policy.mlp_extractor.policy_net.parameters())).detach() for m in c.models.values()]
    assert not torch.equal(first[0], first[1])


def test_same_seed_twice_gives_identical_parameters():
    a, b = Coordinator(tiny()), Coordinator(tiny())
    a.learn(), b.learn()
    assert_same_parameters(parameters(a), parameters(b))
    c = Coordinator(tiny("seed=1"))
    c.learn()
    assert not all(torch.equal(x, y) for x, y in zip(parameters(a).values(), parameters(c).values()))


def test_updates_on_two_workers_equal_updates_on_one():
    """The minibatch orders are drawn on the coordinator's thread, so threads do not change anything."""
    one, two = Coordinator(tiny(), workers=1), Coordinator(tiny(), workers=2)
    one.learn(), two.learn()
    assert_same_parameters(parameters(one), parameters(two))
    assert [r["utility"] for r in one.history] == [r["utility"] for r in two.history]
    two.close()


def test_predrawn_minibatches_are_sb3s_own():
    """Drawn ahead or drawn by SB3 inside ``get``: the same permutations, batches and global RNG after."""
    from stable_baselines3.common.buffers import DictRolloutBuffer

    from agents.sb3_bridge import PredrawnRolloutBuffer

    space, action_space = views.observation_space(tiny().params), views.action_space(tiny().params, ("alpha",))
    rng = np.random.default_rng(0)
    batches = {}
    for cls in (DictRolloutBuffer, PredrawnRolloutBuffer):
        buffer = cls(3, space, action_space, n_envs=4)
        for _ in range(3):
            obs = {k: rng.standard_normal((4, *s.shape)).astype(np.float32) for k, s in space.spaces.items()}
            buffer.add(obs, rng.integers(0, 2, (4, 2)).astype(np.float32), rng.standard_normal(4), np.zeros(4),
                       torch.zeros(4), torch.zeros(4))
        rng = np.random.default_rng(0)  # the same rows for both classes
        buffer.compute_returns_and_advantage(torch.zeros(4), np.zeros(4, dtype=bool))
        np.random.seed(7)
        if cls is PredrawnRolloutBuffer:
            buffer.draw(batch_size=5, epochs=2)
        batches[cls] = [[b.actions.clone() for b in buffer.get(5)] for _ in range(2)]
        batches[cls, "next"] = np.random.rand()
    for epoch_a, epoch_b in zip(batches[DictRolloutBuffer], batches[PredrawnRolloutBuffer]):
        assert len(epoch_a) == len(epoch_b) == 3  # 12 rows in batches of 5
        for a, b in zip(epoch_a, epoch_b):
            assert torch.equal(a, b)
    assert batches[DictRolloutBuffer, "next"] == batches[PredrawnRolloutBuffer, "next"]


def test_fast_and_reference_kernels_share_parameters_and_agree():
    fast, reference = Coordinator(tiny("train.kernels=fast")), Coordinator(tiny("train.kernels=reference"))
    assert_same_parameters(parameters(fast), parameters(reference))  # same initialisation, same state dicts
    obs = obs_as_tensor(fast.normalizer(fast._raw_obs), "cpu")
    for name in fast.models:
        with torch.no_grad():
            actions = reference.models[name].policy(obs, deterministic=True)[0]
            for a, b in zip(fast.models[name].policy.evaluate_actions(obs, actions),
                            reference.models[name].policy.evaluate_actions(obs, actions)):
                torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5)
    assert fast.models["alpha"].policy.optimizer.defaults["fused"] is True
    assert reference.models["alpha"].policy.optimizer.defaults.get("fused") in (None, False)


def test_interrupted_and_resumed_equals_uninterrupted(tmp_path):
    straight = Coordinator(tiny())
    straight.learn()

    interrupted = Coordinator(tiny())

    def stop_mid_rollout(coordinator):
        if coordinator.num_timesteps == 18:  # after 3 ticks: mid-rollout (n_steps = 2) and mid-episode
            coordinator.request_stop()

    assert interrupted.learn(on_tick=stop_mid_rollout, checkpoint_dir=tmp_path) is False
    assert interrupted.num_timesteps == 18
    resumed = Coordinator.from_checkpoint(latest_checkpoint(tmp_path))
    assert resumed.num_timesteps == 18 and resumed.rollout_pos == 1
    assert resumed.learn() is True
    assert resumed.num_timesteps == straight.num_timesteps
    assert_same_parameters(parameters(straight), parameters(resumed))
    assert [r["utility"] for r in resumed.history] == [r["utility"] for r in straight.history]


def test_training_over_a_range_of_network_sizes_resumes_bit_for_bit(tmp_path):
    cfg = tiny("train.num_mus_min=2", "train.total_steps=72")
    straight = Coordinator(cfg)
    sizes = set()
    straight.learn(on_tick=lambda c: sizes.update(c.core.mu_mask.sum(axis=(1, 2)).tolist()))
    assert len(sizes) >= 2 and sizes <= set(range(2, 7))  # the episodes' U, drawn from [2, 6]
    interrupted = Coordinator(cfg)

    def stop(coordinator):
        if coordinator.num_timesteps == 30:
            coordinator.request_stop()

    assert interrupted.learn(on_tick=stop, checkpoint_dir=tmp_path) is False
    resumed = Coordinator.from_checkpoint(latest_checkpoint(tmp_path))
    assert resumed.core.num_mus_min == 2 and resumed.learn() is True
    assert_same_parameters(parameters(straight), parameters(resumed))
    assert [r["utility"] for r in resumed.history] == [r["utility"] for r in straight.history]


def test_checkpoints_are_periodic_and_pruned(tmp_path):
    c = Coordinator(tiny("train.keep_checkpoints=2"))
    c.learn(checkpoint_dir=tmp_path)
    names = sorted(p.name for p in tmp_path.glob("checkpoint_*.pt"))
    assert names == ["checkpoint_000000024.pt", "checkpoint_000000036.pt"]
    assert not list(tmp_path.glob("*.tmp"))


def test_corrupt_newest_checkpoint_falls_back(tmp_path):
    c = Coordinator(tiny())
    c.learn(checkpoint_dir=tmp_path)
    newest = sorted(tmp_path.glob("checkpoint_*.pt"))[-1]
    newest.write_bytes(b"torn write")
    assert latest_checkpoint(tmp_path).name == "checkpoint_000000024.pt"


def test_episode_starts_and_truncation_bootstrap_hand_checked():
    """Two-slot episodes, rollouts of two ticks: the buffer must hold the SB3 semantics exactly."""
    cfg = tiny("scenario.num_slots=2", "train.total_steps=12", "train.normalize_reward=false", "reward.credit=shared")
    c = Coordinator(cfg)
    captured = {}
    original_step, original_reset = c.core.step, c.core.reset

    def step(actions):
        captured["result"] = original_step(actions)
        return captured["result"]

    def reset(*args, **kwargs):
        raw = views.rows(views.observe(c.core))
        captured["terminal"] = c.normalizer(raw)
        return original_reset(*args, **kwargs)

    c.core.step, c.core.reset = step, reset
    model = c.models["w_ul"]
    gamma, lam = model.gamma, model.gae_lambda
    params = c.params
    obs0 = {k: v.copy() for k, v in model._last_obs.items()}

    c.tick()  # slot 0: not the end of the episode
    rewards = RewardModel(params, {"w_ul": ("w_ul",)})
    r0 = rewards(captured["result"])[0]["w_ul"].reshape(-1)
    prev_cost = captured["result"].cost
    c.tick()  # slot 1: truncated, bootstrapped from the terminal observation
    assert np.array_equal(rewards.prev_cost, prev_cost)
    r1 = rewards(captured["result"])[0]["w_ul"].reshape(-1)
    with torch.no_grad():
        v_terminal = model.policy.predict_values(obs_as_tensor(captured["terminal"], "cpu")).numpy().reshape(-1)
        v0 = model.policy.predict_values(obs_as_tensor(obs0, "cpu")).numpy().reshape(-1)
    buf = model.rollout_buffer
    np.testing.assert_array_equal(buf.episode_starts[:2], np.array([[1.0] * c.rows, [0.0] * c.rows]))
    np.testing.assert_allclose(buf.rewards[0], r0, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(buf.rewards[1], r1 + gamma * v_terminal, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(buf.values[0], v0, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(model._last_episode_starts, np.ones(c.rows, dtype=bool))
    assert np.all(model._last_obs["uav"][:, -1] == c.normalizer(views.rows(views.observe(c.core)))["uav"][:, -1])

    # GAE by hand over the two stored transitions (SB3's compute_returns_and_advantage, dones = last starts)
    values = buf.values[:2].copy()
    rewards = buf.rewards[:2].copy()
    with torch.no_grad():
        last_values = model.policy.predict_values(obs_as_tensor(model._last_obs, "cpu"))
    buf.compute_returns_and_advantage(last_values=last_values, dones=model._last_episode_starts)
    adv1 = rewards[1] + gamma * last_values.numpy().reshape(-1) * 0.0 - values[1]  # the episode ended: no bootstrap
    adv0 = rewards[0] + gamma * values[1] - values[0] + gamma * lam * adv1
    np.testing.assert_allclose(buf.advantages[1], adv1, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(buf.advantages[0], adv0, rtol=1e-5, atol=1e-5)


def tick_capturing_alpha(c):
    """One tick of ``c``; (the α model's stored rollout actions, the physical actions the core received)."""
    captured = {}
    original_step = c.core.step

    def step(actions):
        captured["actions"] = actions
        return original_step(actions)

    c.core.step = step
    c.tick()
    return c.models["alpha"].rollout_buffer.actions[0], captured["actions"]


def test_raw_action_stored_clipped_action_applied():
    c = Coordinator(tiny("train.log_std_init=1.0", "actions.alpha=box"))
    stored, applied_actions = tick_capturing_alpha(c)
    assert np.abs(stored).max() > 1.0  # with std e ≈ 2.7 some raw samples leave [-1, 1]
    applied = applied_actions.alpha.reshape(-1, stored.shape[-1])
    expected = (np.clip(stored, -1, 1) + 1) / 2
    mask = c.core.mu_mask.reshape(-1, stored.shape[-1])
    np.testing.assert_allclose(applied[mask], expected[mask], rtol=1e-6)


def test_bernoulli_alpha_stored_and_applied():
    c = Coordinator(tiny())
    from gymnasium import spaces

    assert isinstance(c.models["alpha"].action_space, spaces.MultiBinary)
    stored, applied_actions = tick_capturing_alpha(c)
    assert set(np.unique(stored)) <= {0.0, 1.0}
    applied = applied_actions.alpha.reshape(-1, stored.shape[-1])
    mask = c.core.mu_mask.reshape(-1, stored.shape[-1])
    np.testing.assert_array_equal(applied[mask], stored[mask])


def test_observations_handed_to_models_are_fresh_arrays():
    c = Coordinator(tiny())
    before = c.models["w_ul"]._last_obs
    c.tick()
    after = c.models["w_ul"]._last_obs
    assert after["mus"] is not before["mus"]
    stored = c.models["w_ul"].rollout_buffer.observations["mus"][0].copy()
    after["mus"][:] = 123.0
    np.testing.assert_array_equal(c.models["w_ul"].rollout_buffer.observations["mus"][0], stored)


def test_saved_models_load_with_plain_ppo_load(tmp_path):
    c = Coordinator(tiny())
    c.learn()
    c.save_models(tmp_path)
    normalizer = load_normalizer(tmp_path / "obs_normalizer.pt")
    raw = views.rows(views.observe(c.core))
    blocks, _ = c.act(raw, deterministic=True)
    K, V = c.core.num_scenarios, c.params.scenario.num_uavs
    for name in c.models:
        loaded = PPO.load(tmp_path / f"{name}.zip", device="cpu")
        action, _ = loaded.predict(normalizer(raw), deterministic=True)
        np.testing.assert_allclose(action.reshape(K, V, -1), np.clip(blocks[name], -1, 1), rtol=1e-6, atol=1e-6)


def test_fixed_policies_need_no_learning():
    c = Coordinator(tiny("train.algo=fairness_all"))
    assert c.models == {}
    c.tick()
    assert c.num_timesteps == c.rows


def test_coordinator_refuses_incomplete_agent_lists():
    from agents.algorithms import AgentSpec

    with pytest.raises(ValueError, match="exactly once"):
        Coordinator(tiny(), specs=[AgentSpec("w_ul", ("w_ul",))])


def test_an_untested_sb3_release_is_named():
    """The bridge relies on SB3 internals: the tested minor release passes silently, another one is named with the fix."""
    import stable_baselines3

    from agents.sb3_bridge import SB3_TESTED, _check_sb3_version

    assert _check_sb3_version(stable_baselines3.__version__) is None  # what setup.cfg installs
    assert _check_sb3_version(f"{SB3_TESTED}.7") is None
    message = _check_sb3_version("2.3.1")
    assert "2.3.1" in message and f"~={SB3_TESTED}" in message


def test_move_decay_shrinks_the_move_agents_mean_action_after_each_update_and_nothing_else():
    """``train.move_decay=d``: after one update the move agent's output layer is (1 − d) times what the same run
    without it learned (the rollout and the update are the same), every other parameter equal; and the mean action
    itself shrinks by that factor."""
    from agents import sb3_bridge as sb3
    from thz_uav.params import ConfigError

    steps = "train.total_steps=12"  # one rollout, one update
    plain, decayed = (Coordinator(tiny(steps, f"train.move_decay={d}")) for d in (0.0, 0.25))
    for c in (plain, decayed):
        c.learn()
    a, b = parameters(plain), parameters(decayed)
    for key in a:
        want = a[key] * 0.75 if key.startswith("move.action_net.") else a[key]
        torch.testing.assert_close(b[key], want, rtol=1e-6, atol=0, msg=key)
    assert any(key.startswith("move.action_net.") for key in a)
    policy = plain.models["move"].policy
    obs = obs_as_tensor(plain.normalizer(plain._raw_obs), "cpu")
    with torch.no_grad():
        before = policy.get_distribution(obs).distribution.mean
        sb3.decay_mean_action(plain.models["move"], 0.5)
        torch.testing.assert_close(policy.get_distribution(obs).distribution.mean, 0.5 * before, rtol=1e-6, atol=1e-7)
    with pytest.raises(ConfigError, match="train.move_decay"):
        tiny("train.move_decay=1.0")


def test_move_decay_is_on_by_default_and_a_run_folder_from_before_the_key_reads_it_off():
    """The default decays the move (0.05); a ``config.yaml`` or checkpoint written before the key existed is read as
    0, what it trained with, so it resumes and is judged (the suite's stale rows) as it ran."""
    from agents.config import load_run_config, run_config_from_dict

    assert load_run_config("paper").train.move_decay == 0.05
    assert load_run_config("dynamic").train.move_decay == 0.05
    data = load_run_config("paper").to_dict()
    del data["train"]["move_decay"]
    assert run_config_from_dict(data).train.move_decay == 0.0
