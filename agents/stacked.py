"""``train.kernels=stacked``: the per-MU agents of a run computed as one network with a leading model axis.

The agents of the per-MU resources (w_ul, w_dl, power, α under RMAPPO) have the same network shapes: the
attention extractor, the per-MU actor head (:class:`agents.policies.PerMuMlpExtractor`) and the value MLP.
:class:`StackedGroup` stacks their parameters along a new first axis of length n (the models) and computes
all n at once, as model ensembles are computed (``torch.func.stack_module_state``; ALF's ``ParallelFC``):

- a linear layer is one batched matrix product, ``baddbmm`` over weights ``[n, out, in]``;
- the attention folds the model axis into batch × heads: one ``baddbmm`` and one ``bmm`` over ``n·B·H``;
- one Adam steps over the stacked parameters (Adam is elementwise: four Adams in lockstep), gradients are
  clipped per model (the norm over each model's own parameters), and each model's PPO loss is its own
  (the sum's gradient on model i's slice is model i's gradient), on its own pre-drawn minibatch order.

The function is that of ``train.kernels=fast`` (the same parameters and initialisation; tested to float32
rounding in ``tests/test_stacked.py``); each agent stays an SB3 ``PPO`` whose weights and Adam state are
copied back (:meth:`StackedGroup.sync_to_models`) before any save, checkpoint or evaluation.

The PPO update (:meth:`StackedGroup.train`) is a lean loop: no host sync per minibatch, one log-probability
over all MU slots at once, no distribution objects; the losses, clip fraction and KL stay tensors and are read
once per update, then logged under SB3's names.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.distributions import BernoulliDistribution, DiagGaussianDistribution
from torch import nn
from torch.nn import functional as F

from agents import sb3_bridge as sb3
from agents.attention import MuAttentionExtractor
from agents.policies import PerMuLinear, PerMuMlpExtractor

__all__ = ["StackedGroup", "stackable_groups"]

_LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))


def _signature(model: PPO):
    """What must agree for models to be stacked: the parameter shapes (log std aside), the activations and the
    PPO hyperparameters; None for a model this module cannot compute."""
    policy = model.policy
    if not (isinstance(policy.features_extractor, MuAttentionExtractor) and isinstance(policy.mlp_extractor, PerMuMlpExtractor)
            and isinstance(policy.action_net, PerMuLinear) and policy.share_features_extractor
            and isinstance(policy.action_dist, (DiagGaussianDistribution, BernoulliDistribution))):
        return None
    if model.clip_range_vf is not None or model.target_kl is not None or model.use_sde:
        return None
    shapes = tuple((name, tuple(p.shape)) for name, p in policy.named_parameters() if name != "log_std")
    acts = tuple(type(m).__name__ for m in policy.mlp_extractor.modules() if not isinstance(m, (nn.Linear, nn.Sequential)))
    hyper = (model.batch_size, model.n_epochs, model.ent_coef, model.vf_coef, model.max_grad_norm,
             model.normalize_advantage, model.clip_range(1.0), model.clip_range(0.5), model.lr_schedule(1.0),
             model.lr_schedule(0.5), model.n_envs, model.n_steps, repr(policy.optimizer.defaults))
    fx = policy.features_extractor
    arch = (fx.pooling, fx.keep_slots, fx.num_heads, fx.num_layers, policy.mlp_extractor.pooled)
    return shapes, acts, hyper, arch


def stackable_groups(models: dict[str, PPO]) -> list[list[str]]:
    """The names of the models that can be computed together (same signature), groups of two or more, in order."""
    groups: dict = {}
    for name, model in models.items():
        sig = _signature(model)
        if sig is not None:
            groups.setdefault(sig, []).append(name)
    return [names for names in groups.values() if len(names) > 1]


def _linear(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None) -> torch.Tensor:
    """``x W_iᵀ + b_i`` per model: x ``[n, …, in]``, weight ``[n, out, in]``, bias ``[n, out]`` → ``[n, …, out]``."""
    shape = x.shape
    flat = x.reshape(shape[0], -1, shape[-1])
    if bias is None:
        out = torch.bmm(flat, weight.transpose(1, 2))
    else:
        out = torch.baddbmm(bias.unsqueeze(1), flat, weight.transpose(1, 2))
    return out.view(*shape[:-1], weight.shape[1])


def _layer_norm(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor, eps: float) -> torch.Tensor:
    n, e = weight.shape
    view = (n,) + (1,) * (x.dim() - 2) + (e,)
    return torch.addcmul(bias.view(view), F.layer_norm(x, (e,), eps=eps), weight.view(view))


class StackedGroup:
    """n SB3 PPO models of one architecture (see :func:`stackable_groups`) computed and trained as one network.

    The stacked parameters are copies: :meth:`sync_to_models` writes them (and the Adam state) back into the
    models, :meth:`load_from_models` reads them again (after a model's state was loaded).
    """

    def __init__(self, models: Sequence[PPO]):
        self.models = list(models)
        if len(self.models) < 2 or len({_signature(m) for m in self.models}) != 1 or _signature(self.models[0]) is None:
            raise ValueError("StackedGroup needs two or more per-MU PPO models of one architecture (see stackable_groups)")
        self.n = len(self.models)
        p0 = self.models[0].policy
        fx, mx = p0.features_extractor, p0.mlp_extractor
        self.max_mus, self.embed_dim, self.num_heads = fx.max_mus, fx.embed_dim, fx.num_heads
        self.pooling, self.keep_slots, self.pooled_head = fx.pooling, fx.keep_slots, mx.pooled
        self.layer_norm_eps = [(b.norm1.eps, b.norm2.eps) for b in fx.blocks]
        self.names = [name for name, _ in p0.named_parameters() if name != "log_std"]
        self.params = {name: nn.Parameter(torch.empty(0)) for name in self.names}
        self.gaussian = [isinstance(m.policy.action_dist, DiagGaussianDistribution) for m in self.models]
        self.log_stds = [m.policy.log_std for m, g in zip(self.models, self.gaussian) if g]  # the models' own
        self._plan_pi = self._plan(mx.policy_net, "mlp_extractor.policy_net")
        self._plan_vf = self._plan(mx.value_net, "mlp_extractor.value_net")
        self.load_from_models(optimizer=False)
        defaults = p0.optimizer.defaults
        self.optimizer = type(p0.optimizer)(list(self.params.values()) + self.log_stds,
                                            **{k: v for k, v in defaults.items() if k not in ("differentiable",)})
        self.load_from_models(weights=False)

    @staticmethod
    def _plan(sequential: nn.Sequential, prefix: str) -> list:
        """The layers of an MLP as ('linear', parameter prefix) or ('act', module)."""
        return [("linear", f"{prefix}.{i}") if isinstance(layer, nn.Linear) else ("act", layer)
                for i, layer in enumerate(sequential)]

    # ------------------------------------------------------------------ weights ⇄ models
    def load_from_models(self, weights: bool = True, optimizer: bool = True) -> None:
        """Stack the models' current weights and Adam states (after a checkpoint was loaded into them)."""
        policies = [m.policy for m in self.models]
        if weights:
            with torch.no_grad():
                for name in self.names:
                    self.params[name].data = torch.stack([p.get_parameter(name).detach() for p in policies]).contiguous()
        if not optimizer:
            return
        self.optimizer.state.clear()
        states = [p.optimizer.state for p in policies]
        for name in self.names:
            per_model = [s.get(p.get_parameter(name)) for s, p in zip(states, policies)]
            if all(x is not None for x in per_model):
                self.optimizer.state[self.params[name]] = self._stack_state(per_model)
        for log_std, policy in zip(self.log_stds, [p for p, g in zip(policies, self.gaussian) if g]):
            if log_std in policy.optimizer.state:
                self.optimizer.state[log_std] = {k: v.clone() for k, v in policy.optimizer.state[log_std].items()}
        self.optimizer.param_groups[0]["lr"] = policies[0].optimizer.param_groups[0]["lr"]

    @staticmethod
    def _stack_state(states: list[dict]) -> dict:
        out = {}
        for key in states[0]:
            values = [s[key] for s in states]
            out[key] = values[0].clone() if values[0].dim() == 0 else torch.stack(values).contiguous()
        return out

    def sync_to_models(self) -> None:
        """Write the stacked weights, the Adam state and the learning rate back into each model."""
        state = self.optimizer.state
        lr = self.optimizer.param_groups[0]["lr"]
        with torch.no_grad():
            for i, model in enumerate(self.models):
                policy = model.policy
                for name in self.names:
                    stacked = self.params[name]
                    param = policy.get_parameter(name)
                    param.copy_(stacked[i])
                    if stacked in state:
                        policy.optimizer.state[param] = {k: (v.clone() if v.dim() == 0 else v[i].clone())
                                                         for k, v in state[stacked].items()}
                if self.gaussian[i] and policy.log_std in state:
                    policy.optimizer.state[policy.log_std] = {k: v.clone() for k, v in state[policy.log_std].items()}
                for group in policy.optimizer.param_groups:
                    group["lr"] = lr

    # ------------------------------------------------------------------ the network
    def features(self, mus: torch.Tensor, mu_mask: torch.Tensor, uav: torch.Tensor) -> torch.Tensor:
        """:meth:`MuAttentionExtractor.forward` (fast kernels) per model: ``[n, B, M, F]``, ``[n, B, M]``,
        ``[n, B, F_uav]`` → ``[n, B, features_dim]``."""
        w = self.params
        n, b, m, _ = mus.shape
        heads, e = self.num_heads, self.embed_dim
        d = e // heads
        present = mu_mask > 0.5
        keep = present.unsqueeze(-1)
        zero = torch.zeros((), dtype=mus.dtype)
        x = torch.where(keep, mus, zero)
        h = torch.relu(_linear(x, w["features_extractor.mu_embed.0.weight"], w["features_extractor.mu_embed.0.bias"]))
        h = torch.where(keep, h, zero)
        empty = ~present.any(dim=-1, keepdim=True)
        bias = torch.zeros(present.shape, dtype=h.dtype).masked_fill_(~present & ~empty, float("-inf"))
        bias = bias.unsqueeze(2).expand(n, b, heads, m).reshape(n * b * heads, 1, m)
        for layer, (eps1, eps2) in enumerate(self.layer_norm_eps):
            p = f"features_extractor.blocks.{layer}."
            qkv = _linear(h, w[p + "attn.in_proj_weight"], w[p + "attn.in_proj_bias"])  # [n, B, M, 3E]
            q, k, v = qkv.view(n, b, m, 3, heads, d).permute(3, 0, 1, 4, 2, 5).reshape(3, n * b * heads, m, d).unbind(0)
            scores = torch.baddbmm(bias, q, k.transpose(1, 2), alpha=d ** -0.5)
            out = torch.bmm(torch.softmax(scores, dim=-1), v).view(n, b, heads, m, d).transpose(2, 3).reshape(n, b, m, e)
            att = _linear(out, w[p + "attn.out_proj.weight"], w[p + "attn.out_proj.bias"])
            h = _layer_norm(h + att, w[p + "norm1.weight"], w[p + "norm1.bias"], eps1)
            ff = _linear(torch.relu(_linear(h, w[p + "ff.0.weight"], w[p + "ff.0.bias"])), w[p + "ff.2.weight"], w[p + "ff.2.bias"])
            h = _layer_norm(h + ff, w[p + "norm2.weight"], w[p + "norm2.bias"], eps2)
            h = torch.where(keep, h, zero)
        e_uav = torch.relu(_linear(uav, w["features_extractor.uav_embed.0.weight"], w["features_extractor.uav_embed.0.bias"]))
        slots = h.reshape(n, b, m * e)
        if self.pooling == "concat":
            pooled = slots
        else:
            count = present.sum(dim=-1, keepdim=True).to(h.dtype)
            pooled = h.sum(dim=2) / count.clamp(min=1.0)
            if self.keep_slots:
                pooled = torch.cat([slots, pooled], dim=-1)
        return torch.cat([pooled, e_uav], dim=-1)

    def _mlp(self, x: torch.Tensor, plan: list) -> torch.Tensor:
        for kind, item in plan:
            x = _linear(x, self.params[item + ".weight"], self.params[item + ".bias"]) if kind == "linear" else item(x)
        return x

    def heads(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The per-MU actor's output (Gaussian means or Bernoulli logits) ``[n, B, M]`` and the values ``[n, B]``."""
        m, e = self.max_mus, self.embed_dim
        n, b, _ = features.shape
        slots, context = features[..., : m * e].reshape(n, b, m, e), features[..., m * e:]
        plan = self._plan_pi
        if plan:  # W [h_j, c] + b = W_h h_j + (W_c c + b): the context's part once per row (as the fast kernels)
            first = self.params[plan[0][1] + ".weight"]
            z = _linear(slots, first[:, :, :e], None) + _linear(context, first[:, :, e:], self.params[plan[0][1] + ".bias"]).unsqueeze(2)
            z = self._mlp(z, plan[1:])
        else:
            z = torch.cat([slots, context.unsqueeze(2).expand(n, b, m, context.shape[-1])], dim=-1)
        action = _linear(z, self.params["action_net.linear.weight"], self.params["action_net.linear.bias"]).squeeze(-1)
        critic_in = context if self.pooled_head else features
        latent_vf = self._mlp(critic_in, self._plan_vf)
        values = _linear(latent_vf, self.params["value_net.weight"], self.params["value_net.bias"]).squeeze(-1)
        return action, values

    def forward(self, obs: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """``obs`` stacked ``[n, B, …]`` (or shared ``[B, …]``, broadcast to every model) → (actor output, values)."""
        mus, mask, uav = obs["mus"].float(), obs["mu_mask"].float(), obs["uav"].float()
        if mus.dim() == 3:
            mus, mask, uav = (t.unsqueeze(0).expand(self.n, *t.shape) for t in (mus, mask, uav))
        return self.heads(self.features(mus, mask, uav))

    def _log_std(self) -> torch.Tensor:
        return torch.stack(self.log_stds)  # [n_gaussian, M or 1]

    def evaluate_actions(self, obs: dict[str, torch.Tensor], actions: torch.Tensor):
        """Per model, as SB3's ``evaluate_actions``: values, log-probabilities and entropies, each ``[n, B]``,
        the log-probability of all MU slots in one expression per distribution kind."""
        out, values = self.forward(obs)
        gauss = [i for i, g in enumerate(self.gaussian) if g]
        bern = [i for i, g in enumerate(self.gaussian) if not g]
        parts: dict[int, tuple[torch.Tensor, torch.Tensor]] = {}
        if gauss:
            idx = gauss if len(gauss) < self.n else slice(None)
            mean, a = out[idx], actions[idx]
            log_std = self._log_std().unsqueeze(1)  # [g, 1, M or 1]
            lp = (-(a - mean) ** 2 * torch.exp(-2.0 * log_std) / 2 - log_std - _LOG_SQRT_2PI).sum(-1)
            ent = (0.5 + _LOG_SQRT_2PI + log_std).expand_as(mean).sum(-1)
            for j, i in enumerate(gauss):
                parts[i] = (lp[j], ent[j])
        if bern:
            idx = bern if len(bern) < self.n else slice(None)
            logits, a = out[idx], actions[idx]
            lp = -F.binary_cross_entropy_with_logits(logits, a, reduction="none").sum(-1)
            ent = F.binary_cross_entropy_with_logits(logits, torch.sigmoid(logits), reduction="none").sum(-1)
            for j, i in enumerate(bern):
                parts[i] = (lp[j], ent[j])
        if len(gauss) == self.n or len(bern) == self.n:
            return values, lp, ent
        return values, torch.stack([parts[i][0] for i in range(self.n)]), torch.stack([parts[i][1] for i in range(self.n)])

    # ------------------------------------------------------------------ rollout
    def rollout(self, obs: dict[str, torch.Tensor]) -> list["_Sampler"]:
        """One stacked forward on the rows every model observes; per model a sampler that gives the (actions,
        values, log-probs) of ``policy(obs, deterministic)``, from the model's own SB3 distribution, when called
        (so the caller samples in its agents' order, as the per-model forwards would)."""
        with torch.inference_mode():
            out, values = self.forward(obs)
        return [_Sampler(model, out[i], values[i], self.gaussian[i]) for i, model in enumerate(self.models)]

    def predict_values(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """V(obs) per model ``[n, B]`` (no gradients)."""
        with torch.inference_mode():
            return self.forward(obs)[1]

    # ------------------------------------------------------------------ update
    def train(self, orders: Sequence[np.ndarray]) -> None:
        """One PPO update of every model (``PPO.train``'s loss, clipping and logs) on its finished rollout
        buffer, model i's minibatches in the order ``orders[i]`` (``[epochs, N]`` row indices)."""
        models, n = self.models, self.n
        m0 = models[0]
        progress = sb3.progress_remaining(m0)
        lr = m0.lr_schedule(progress)
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        clip = m0.clip_range(progress)
        batch, epochs = m0.batch_size, m0.n_epochs
        bufs = [m.rollout_buffer for m in models]
        data = {key: torch.from_numpy(np.stack([b.observations[key] for b in bufs])) for key in bufs[0].observations}
        actions = torch.from_numpy(np.stack([b.actions for b in bufs]))
        old_log_prob = torch.from_numpy(np.stack([b.log_probs.reshape(-1) for b in bufs]))
        advantages = torch.from_numpy(np.stack([b.advantages.reshape(-1) for b in bufs]))
        returns = torch.from_numpy(np.stack([b.returns.reshape(-1) for b in bufs]))
        order = torch.from_numpy(np.stack([np.asarray(o) for o in orders]))  # [n, epochs, N]
        total = order.shape[-1]
        rows = torch.arange(n).unsqueeze(1)
        sums = torch.zeros(4, n)  # policy, value, entropy losses and clip fraction, summed over minibatches
        kl_sum, kl_count, count = torch.zeros(n), 0, 0
        last_loss = torch.zeros(n)
        for epoch in range(epochs):
            kl_sum.zero_()
            kl_count = 0
            for start in range(0, total, batch):
                idx = order[:, epoch, start:start + batch]
                obs = {key: value[rows, idx] for key, value in data.items()}
                values, log_prob, entropy = self.evaluate_actions(obs, actions[rows, idx])
                adv = advantages[rows, idx]
                if m0.normalize_advantage and idx.shape[1] > 1:
                    adv = (adv - adv.mean(dim=1, keepdim=True)) / (adv.std(dim=1, keepdim=True) + 1e-8)
                log_ratio = log_prob - old_log_prob[rows, idx]
                ratio = torch.exp(log_ratio)
                policy_loss = -torch.min(adv * ratio, adv * torch.clamp(ratio, 1 - clip, 1 + clip)).mean(dim=1)
                value_loss = (returns[rows, idx] - values).pow(2).mean(dim=1)
                entropy_loss = -entropy.mean(dim=1)
                loss = policy_loss + m0.ent_coef * entropy_loss + m0.vf_coef * value_loss  # [n]: each model's own
                with torch.no_grad():
                    clipped = ((ratio - 1).abs() > clip).float().mean(dim=1)
                    sums += torch.stack([policy_loss, value_loss, entropy_loss, clipped])
                    kl_sum += ((ratio - 1) - log_ratio).mean(dim=1)
                    last_loss = loss.detach()
                kl_count += 1
                count += 1
                self.optimizer.zero_grad()
                loss.sum().backward()
                self._clip_gradients(m0.max_grad_norm)
                self.optimizer.step()
        self._log(sums / count, kl_sum / kl_count, last_loss, clip)

    def _clip_gradients(self, max_norm: float) -> None:
        """``clip_grad_norm_`` per model: the norm over model i's own parameters scales model i's gradients."""
        n = self.n
        grads = [p.grad for p in self.params.values() if p.grad is not None]
        norms = [torch.linalg.vector_norm(g.reshape(n, -1), dim=1) for g in grads]
        if self.log_stds:
            std_norms = torch.zeros(n)
            gi = [i for i, g in enumerate(self.gaussian) if g]
            std_norms[gi] = torch.stack([torch.linalg.vector_norm(ls.grad) for ls in self.log_stds])
            norms.append(std_norms)
        total = torch.linalg.vector_norm(torch.stack(norms), dim=0)  # [n]
        coef = torch.clamp(max_norm / (total + 1e-6), max=1.0)
        for g in grads:
            g.mul_(coef.view(n, *([1] * (g.dim() - 1))))
        for j, i in enumerate(i for i, g in enumerate(self.gaussian) if g):
            self.log_stds[j].grad.mul_(coef[i])

    def _log(self, means: torch.Tensor, kl: torch.Tensor, last_loss: torch.Tensor, clip: float) -> None:
        """SB3's ``train/*`` scalars per model, read from the update's tensors once."""
        means, kl, last_loss = means.tolist(), kl.tolist(), last_loss.tolist()
        stds = iter(torch.exp(ls).mean().item() for ls in self.log_stds) if self.log_stds else iter(())
        for i, model in enumerate(self.models):
            losses = {"policy_gradient_loss": means[0][i], "value_loss": means[1][i], "entropy_loss": means[2][i]}
            sb3.record_update(model, losses, kl[i], means[3][i], last_loss[i], clip,
                              next(stds) if self.gaussian[i] else None)


class _Sampler:
    """One model's slice of a stacked forward: ``policy(obs)``'s (actions, values, log-probs) on demand, from the
    model's own SB3 distribution (so sampling draws from torch's RNG as ``policy(obs)`` would)."""

    def __init__(self, model: PPO, out: torch.Tensor, values: torch.Tensor, gaussian: bool):
        self.model, self.out, self.values, self.gaussian = model, out, values, gaussian

    def __call__(self, deterministic: bool = False):
        policy = self.model.policy
        with torch.inference_mode():
            if self.gaussian:
                dist = policy.action_dist.proba_distribution(self.out, policy.log_std)
            else:
                dist = policy.action_dist.proba_distribution(action_logits=self.out)
            actions = dist.get_actions(deterministic=deterministic)
            log_prob = dist.log_prob(actions)
        return actions.reshape((-1, *policy.action_space.shape)), self.values.reshape(-1, 1), log_prob
