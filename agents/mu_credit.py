r"""``reward.alpha_credit=per_mu``: the α agent's PPO update on one advantage per MU, not one per UAV.

Under the binary map the α agent's policy is a product of Bernoullis, one per MU slot, and α acts on its
own slot only. So the advantage of MU u's choice :math:`a_u`, given the slot and every other choice, is known
exactly from the slot re-evaluated with that choice flipped
(:meth:`thz_uav.rewards.RewardModel.alpha_flip_gain`, :math:`g_u = Q(a_u) - Q(1 - a_u)`):

.. math:: A_u = Q(a_u) - \mathbb{E}_{a'_u \sim \pi}[Q(a'_u)] = (1 - \pi(a_u))\, g_u .

The update is PPO's, with MU u's own ratio :math:`r_u = \pi(a_u) / \pi_{old}(a_u)` and advantage in each MU's
clipped surrogate, summed over the UAV's MUs (each MU's log-probability gets the gradient weight a row's
advantage gives it under the per-UAV credit) and averaged over the rows; the advantages are normalised over the
minibatch's present MUs. The other n − 1 MUs' choices, the tasks and the other agents leave MU u's signal.
The value loss, the entropy bonus and every ``train/*`` scalar are SB3's; the critic still learns the UAV's
return (it logs the explained variance), but no advantage comes from it.

:math:`\pi_{old}` is the policy that collected the rollout, evaluated once at the start of the update.

``train.alpha_loss=target`` replaces the clipped surrogate by a cross-entropy toward the better choice: MU u's
target is :math:`a^*_u = a_u` if :math:`g_u > 0`, else :math:`1 - a_u`, weighted by :math:`|g_u|` (normalised to
mean 1 over the minibatch's present MUs),

.. math:: L = -\frac{1}{B} \sum_{rows} \sum_u w_u \log \pi(a^*_u).

Its gradient on MU u's logit is :math:`w_u (\pi(1) - a^*_u)`: where the policy is sure of the worse choice it is
about :math:`w_u`, where the surrogate's expected gradient, :math:`\pi (1 - \pi) g_u`, has faded. Its fixed point is
a Bernoulli that offloads with the |g|-weighted frequency of the draws where offloading was the better choice.

``train.alpha_loss=polish`` trains the same cross-entropy toward the rollout's α improved by greedy single flips
(:meth:`thz_uav.rewards.RewardModel.alpha_polish`), with unit weights: the coordinator stores the credit as +1 where
the polished α keeps the drawn choice and −1 where it flips it. Each MU's better choice alone is a best response to
the others' choices; many MUs' best responses taken together can cost more than none (on a trained paper run,
flipping every MU whose single flip helps costs 4 % more, `experiments/alpha_credit_noise.py`), while the polished α
is one consistent choice for the UAV's MUs. ``polish_mean`` polishes the α policy's mode instead of its draw, with
the other agents at their mean actions: the α and the shares evaluation acts with.
"""
from __future__ import annotations

import numpy as np
import torch
from stable_baselines3 import PPO
from torch.nn import functional as F

from agents import sb3_bridge as sb3
from agents.config import POLISH_LOSSES

__all__ = ["train_with_mu_credit"]


def _logits_and_values(model: PPO, obs: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
    """The per-MU Bernoulli logits ``[B, M]`` and the values ``[B]`` of the model's policy."""
    policy = model.policy
    latent_pi, latent_vf = policy.mlp_extractor(policy.extract_features(obs))
    return policy.action_net(latent_pi), policy.value_net(latent_vf).flatten()


def _bernoulli_log_prob(logits: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    return -F.binary_cross_entropy_with_logits(logits, actions, reduction="none")


def _target_loss(logits: torch.Tensor, actions: torch.Tensor, gain: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """``train.alpha_loss=target``: the |g|-weighted cross-entropy of each present MU's Bernoulli toward the better of
    its two choices (module docstring), summed over the MU slots and averaged over the rows."""
    better = torch.where(gain > 0, actions, 1.0 - actions)
    weight = torch.where(mask, gain.abs(), torch.zeros(()))
    scale = weight[mask].mean() if mask.any() else torch.ones(())
    weight = weight / torch.where(scale > 0, scale, torch.ones(()))
    cross_entropy = F.binary_cross_entropy_with_logits(logits, better, reduction="none")
    return (weight * cross_entropy).sum(-1).mean()


def train_with_mu_credit(model: PPO, orders: np.ndarray, chunk: int = 4096, loss: str = "ppo") -> None:
    """One PPO update of the α model on its finished rollout buffer (a :class:`agents.sb3_bridge.MuCreditBuffer`,
    flattened by :func:`agents.sb3_bridge.prepare_update` with ``orders=True``), minibatches in ``orders``
    (``[epochs, N]`` row indices), with the per-MU advantages of the module docstring; ``loss`` is
    ``train.alpha_loss`` (``ppo`` or ``target``)."""
    buf = model.rollout_buffer
    progress = sb3.progress_remaining(model)
    lr = model.lr_schedule(progress)
    for group in model.policy.optimizer.param_groups:
        group["lr"] = lr
    clip = model.clip_range(progress)
    data = {key: torch.from_numpy(value) for key, value in buf.observations.items()}
    actions = torch.from_numpy(buf.actions).float()
    returns = torch.from_numpy(buf.returns.reshape(-1))
    gain = torch.from_numpy(buf.swap_and_flatten(buf.mu_credit))  # [N, M]
    present = data["mu_mask"] > 0.5
    with torch.no_grad():  # π_old: the policy as it collected the rollout
        old = torch.cat([_bernoulli_log_prob(_logits_and_values(model, {k: v[i:i + chunk] for k, v in data.items()})[0],
                                             actions[i:i + chunk]) for i in range(0, len(actions), chunk)])
    advantages = torch.where(present, (1.0 - torch.exp(old)) * gain, torch.zeros(()))
    model.policy.set_training_mode(True)
    optimizer = model.policy.optimizer
    target = loss != "ppo"  # target and the polish losses: a cross-entropy toward the credit's better choice
    sums = torch.zeros(4)  # policy, value, entropy losses and clip fraction, summed over minibatches
    kl_sum, kl_count, count = torch.zeros(()), 0, 0
    last_loss = torch.zeros(())
    for epoch in range(model.n_epochs):
        kl_sum.zero_()
        kl_count = 0
        for start in range(0, orders.shape[1], model.batch_size):
            idx = torch.from_numpy(orders[epoch, start:start + model.batch_size])
            logits, values = _logits_and_values(model, {k: v[idx] for k, v in data.items()})
            a, mask = actions[idx], present[idx]
            log_prob = _bernoulli_log_prob(logits, a)
            entropy = F.binary_cross_entropy_with_logits(logits, torch.sigmoid(logits), reduction="none").sum(-1)
            log_ratio = log_prob - old[idx]
            ratio = torch.exp(log_ratio)
            if target:
                policy_loss = _target_loss(logits, a, gain[idx], mask)
            else:
                adv = advantages[idx]
                if model.normalize_advantage and mask.sum() > 1:
                    mean = adv[mask].mean()
                    adv = torch.where(mask, (adv - mean) / (adv[mask].std() + 1e-8), torch.zeros(()))
                surrogate = torch.min(adv * ratio, adv * torch.clamp(ratio, 1 - clip, 1 + clip))
                policy_loss = -torch.where(mask, surrogate, torch.zeros(())).sum(-1).mean()
            value_loss = F.mse_loss(returns[idx], values)
            entropy_loss = -entropy.mean()
            loss = policy_loss + model.ent_coef * entropy_loss + model.vf_coef * value_loss
            with torch.no_grad():
                clipped = (((ratio - 1).abs() > clip) & mask).sum() / mask.sum().clamp(min=1)
                sums += torch.stack([policy_loss, value_loss, entropy_loss, clipped])
                joint = log_ratio.sum(-1)  # the KL of the joint policy, as SB3 logs it
                kl_sum += ((torch.exp(joint) - 1) - joint).mean()
                last_loss = loss.detach()
            kl_count += 1
            count += 1
            optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.policy.parameters(), model.max_grad_norm)
            optimizer.step()
    means = (sums / count).tolist()
    losses = {"policy_gradient_loss": means[0], "value_loss": means[1], "entropy_loss": means[2]}
    sb3.record_update(model, losses, (kl_sum / kl_count).item(), means[3], last_loss.item(), clip)
    if loss in POLISH_LOSSES:  # the credit is ±1: the share of the rollout's choices the polish flipped
        model.logger.record("train/alpha_polish_flips", (gain[present] < 0).float().mean().item())
    else:
        model.logger.record("train/mu_credit_abs", gain[present].abs().mean().item())
