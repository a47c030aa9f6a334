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


def offload_change_after_learning(loss: str) -> torch.Tensor:
    """How a short per-MU run under ``train.alpha_loss=loss`` changes each present MU's probability of offloading on
    its first observation."""
    from stable_baselines3.common.utils import obs_as_tensor

    c = Coordinator(tiny(PER_MU, "train.total_steps=72", "train.learning_rate=0.003", f"train.alpha_loss={loss}"))
    obs = obs_as_tensor(c.normalizer(c._raw_obs), "cpu")
    before = offload_probability(c, obs)
    c.learn()
    return (offload_probability(c, obs) - before)[obs["mu_mask"] > 0.5]


@pytest.mark.parametrize("loss", ["ppo", "target"])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_the_update_moves_each_mu_towards_its_better_choice(monkeypatch, sign, loss):
    """With a flip gain that says offloading is better by 1 (or worse) for every MU, every present MU's
    probability of offloading rises (or falls), under either α loss."""
    from thz_uav.rewards import RewardModel

    def gain(self, result, blocks, encoding_of):
        return np.where(result.mu_mask, sign * np.where(result.alpha > 0.5, 1.0, -1.0), 0.0)

    monkeypatch.setattr(RewardModel, "alpha_flip_gain", gain)
    change = offload_change_after_learning(loss)
    assert torch.all(sign * change > 0), change


@pytest.mark.parametrize("loss", ["polish", "polish_mean"])
@pytest.mark.parametrize("target", [1.0, 0.0])
def test_the_polish_loss_moves_each_mu_towards_the_polished_alpha(monkeypatch, target, loss):
    """With a polish that offloads every MU (or none), every present MU's probability of offloading rises (or
    falls)."""
    from thz_uav.rewards import RewardModel

    def polish(self, result, blocks, encoding_of, max_flips=None, alpha=None):
        return np.where(result.mu_mask, target, 0.0)

    monkeypatch.setattr(RewardModel, "alpha_polish", polish)
    change = offload_change_after_learning(loss)
    assert torch.all((1.0 if target else -1.0) * change > 0), change


def test_the_target_loss_is_the_weighted_cross_entropy_toward_the_better_choice():
    """By hand: the better choice is the taken one where the gain is positive and the other where it is negative,
    each present MU weighted by |g| over the mean |g|; absent MUs and zero gains weigh nothing. Its gradient on a
    logit the policy is sure of, wrongly, is about the weight, where the surrogate's expected gradient π(1 − π) g is
    about 100 times smaller."""
    from agents.mu_credit import _target_loss

    logits = torch.tensor([[4.6, -4.6, 0.0, 1.0]], requires_grad=True)
    actions = torch.tensor([[1.0, 0.0, 1.0, 1.0]])
    gain = torch.tensor([[-2.0, 1.0, 0.0, 5.0]])
    mask = torch.tensor([[True, True, True, False]])
    loss = _target_loss(logits, actions, gain, mask)
    weight = torch.tensor([2.0, 1.0, 0.0])  # mean |g| over the present MUs: (2 + 1 + 0) / 3 = 1
    better = torch.tensor([0.0, 0.0, 0.0])  # a zero gain keeps neither choice (its weight is 0)
    p = torch.sigmoid(logits[0, :3].detach())
    by_hand = -(weight * (better * torch.log(p) + (1 - better) * torch.log(1 - p))).sum()
    assert torch.allclose(loss, by_hand)
    loss.backward()
    assert torch.allclose(logits.grad[0, :3], weight * (p - better), atol=1e-6)
    assert logits.grad[0, 3] == 0.0
    sure_and_wrong = float(logits.grad[0, 0])  # π(offload) = 0.99, the gain says local is better by 2
    assert sure_and_wrong > 1.9 and float(p[0] * (1 - p[0]) * 2.0) < 0.02


def test_the_target_loss_needs_the_per_mu_credit():
    from thz_uav.params import ConfigError

    with pytest.raises(ConfigError, match="train.alpha_loss"):
        tiny("reward.alpha_credit=slot", "train.alpha_loss=target")
    with pytest.raises(ConfigError, match="train.alpha_loss"):
        tiny(PER_MU, "train.alpha_loss=tagret")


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


def test_polish_mean_draws_no_random_number():
    """The extra deterministic forward of ``polish_mean`` leaves the rollout's draws alone: the same ticks sample the
    same actions as under ``polish`` and leave torch's and numpy's generators in the same state."""
    seen = []
    for loss in ("polish", "polish_mean"):
        c = Coordinator(tiny(PER_MU, f"train.alpha_loss={loss}"))  # seeds the generators
        for _ in range(2):
            c.tick()
        seen.append(({name: m.rollout_buffer.actions.copy() for name, m in c.models.items()},
                     torch.get_rng_state(), np.random.get_state()[1].copy()))
    (first, torch_first, np_first), (second, torch_second, np_second) = seen
    for name in first:
        np.testing.assert_array_equal(first[name], second[name])
    assert torch.equal(torch_first, torch_second) and np.array_equal(np_first, np_second)
