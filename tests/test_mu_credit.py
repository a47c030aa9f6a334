"""``reward.alpha_credit=per_mu``: the α agent's per-MU advantages, its update, and a run that uses them."""
import numpy as np
import pytest
import torch

from agents.coordinator import Coordinator, latest_checkpoint

from test_coordinator import assert_same_parameters, parameters, tiny

PER_MU = "reward.alpha_credit=per_mu"


def offload_probability(coordinator, obs):
    policy = coordinator.models["alpha"].policy
    with torch.no_grad():
        latent_pi, _ = policy.mlp_extractor(policy.extract_features(obs))
        return torch.sigmoid(policy.action_net(latent_pi))


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_the_update_moves_each_mu_towards_its_better_choice(monkeypatch, sign):
    """With a flip gain that says offloading is better by 1 (or worse) for every MU, every present MU's
    probability of offloading rises (or falls), and nothing else of the run changes."""
    from thz_uav.rewards import RewardModel

    def gain(self, result, blocks, encoding_of):
        return np.where(result.mu_mask, sign * np.where(result.alpha > 0.5, 1.0, -1.0), 0.0)

    monkeypatch.setattr(RewardModel, "alpha_flip_gain", gain)
    cfg = tiny(PER_MU, "train.total_steps=72", "train.learning_rate=0.003")
    c = Coordinator(cfg)
    from stable_baselines3.common.utils import obs_as_tensor

    obs = obs_as_tensor(c.normalizer(c._raw_obs), "cpu")
    present = obs["mu_mask"] > 0.5
    before = offload_probability(c, obs)
    c.learn()
    change = (offload_probability(c, obs) - before)[present]
    assert torch.all(sign * change > 0), change


def test_a_per_mu_run_is_deterministic_resumes_bit_for_bit_and_leaves_the_other_agents_alone(tmp_path):
    straight, again, slot = Coordinator(tiny(PER_MU)), Coordinator(tiny(PER_MU), workers=2), Coordinator(tiny("reward.alpha_credit=slot"))
    for c in (straight, again, slot):
        c.learn()
    assert_same_parameters(parameters(straight), parameters(again))
    a, b = parameters(straight), parameters(slot)
    assert any(not torch.equal(a[k], b[k]) for k in a if k.startswith("alpha."))
    assert type(straight.models["alpha"].rollout_buffer).__name__ == "MuCreditBuffer"
    assert type(straight.models["w_ul"].rollout_buffer).__name__ == "PredrawnRolloutBuffer"

    interrupted = Coordinator(tiny(PER_MU))
    interrupted.learn(on_tick=lambda c: c.request_stop() if c.num_timesteps == 18 else None, checkpoint_dir=tmp_path)
    resumed = Coordinator.from_checkpoint(latest_checkpoint(tmp_path))
    assert resumed.rollout_pos == 1  # mid-rollout: the buffer's per-MU gains were restored with it
    resumed.learn()
    assert_same_parameters(parameters(straight), parameters(resumed))


def test_the_default_is_per_mu_under_the_binary_map_and_slot_under_box():
    assert Coordinator(tiny())._mu_credit == {"alpha"}
    assert Coordinator(tiny("compute.delay_model=parallel"))._mu_credit == set()


def test_stacked_kernels_leave_the_per_mu_alpha_agent_out_of_the_group():
    c = Coordinator(tiny(PER_MU, "train.kernels=stacked"))
    assert [names for names, _ in c.groups] == [["w_ul", "w_dl", "power"]]
    c.learn()
    assert all(np.isfinite(r["utility"]) for r in c.history)


def test_the_update_logs_sb3s_scalars_and_the_credit():
    c = Coordinator(tiny(PER_MU))
    logged = {}
    c.models["alpha"].logger.record = lambda key, value, exclude=None: logged.__setitem__(key, value)
    c.learn()
    for key in ("train/policy_gradient_loss", "train/value_loss", "train/entropy_loss", "train/approx_kl",
                "train/clip_fraction", "train/loss", "train/explained_variance", "train/n_updates",
                "train/clip_range", "train/learning_rate", "train/mu_credit_abs"):
        assert np.isfinite(logged[key]), key
    assert logged["train/mu_credit_abs"] > 0
