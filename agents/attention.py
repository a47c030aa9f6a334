"""Masked multi-head self-attention features extractor over a variable set of MUs.

Each UAV agent observes a ``gymnasium.spaces.Dict`` with

* ``"uav"``     -- ``Box(shape=(F_uav,))``: the UAV's own features;
* ``"mus"``     -- ``Box(shape=(M, F_mu))``: per-MU features, padded to ``M`` slots;
* ``"mu_mask"`` -- ``Box(low=0, high=1, shape=(M,))``: 1 for a present MU, 0 for a
  padded slot (values > 0.5 count as present).

:class:`MuAttentionExtractor` embeds every MU, runs masked self-attention over the
present MUs (padded slots never influence anything and their outputs are exactly
zero), pools the per-slot outputs and concatenates an embedding of ``"uav"``.
"""

from __future__ import annotations

from typing import Dict

import gymnasium as gym
import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn
from torch.nn import functional as F

__all__ = ["KERNELS", "MuAttentionExtractor", "POOLINGS", "REQUIRED_KEYS"]

POOLINGS = ("concat", "mean")
KERNELS = ("fast", "reference")
REQUIRED_KEYS = ("uav", "mus", "mu_mask")

_HINT = (
    "build the env's observation space with thz_uav (a gymnasium.spaces.Dict with "
    "keys 'uav': Box(F_uav,), 'mus': Box(M, F_mu), 'mu_mask': Box(0, 1, (M,)))"
)


def _check_positive_int(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be a positive int, got {value!r}; pass e.g. {name}=64")
    return value


def _validate_space(observation_space: gym.Space) -> tuple[int, int, int]:
    """Return (F_uav, M, F_mu) or raise ValueError explaining what is wrong."""
    if not isinstance(observation_space, spaces.Dict):
        raise ValueError(
            f"MuAttentionExtractor needs a gymnasium.spaces.Dict observation space, got "
            f"{type(observation_space).__name__}; {_HINT} and use PPO('MultiInputPolicy', ...)"
        )
    keys = set(observation_space.spaces.keys())
    missing = [k for k in REQUIRED_KEYS if k not in keys]
    extra = sorted(keys - set(REQUIRED_KEYS))
    if missing:
        raise ValueError(
            f"observation space is missing key(s) {missing} (has {sorted(keys)}); "
            f"expected exactly {list(REQUIRED_KEYS)}; {_HINT}"
        )
    if extra:
        raise ValueError(
            f"observation space has unexpected key(s) {extra}; expected exactly "
            f"{list(REQUIRED_KEYS)}; {_HINT}"
        )
    for k in REQUIRED_KEYS:
        if not isinstance(observation_space[k], spaces.Box):
            raise ValueError(
                f"observation space key '{k}' must be a gymnasium.spaces.Box, got "
                f"{type(observation_space[k]).__name__}; {_HINT}"
            )
    uav_shape = tuple(observation_space["uav"].shape)
    mus_shape = tuple(observation_space["mus"].shape)
    mask_shape = tuple(observation_space["mu_mask"].shape)
    if len(uav_shape) != 1 or uav_shape[0] < 1:
        raise ValueError(f"expected 'uav' of shape (F_uav,) with F_uav >= 1, got {uav_shape}; {_HINT}")
    if len(mus_shape) != 2 or mus_shape[0] < 1 or mus_shape[1] < 1:
        raise ValueError(
            f"expected 'mus' of shape (M, F) (M padded MU slots, F features per MU, both >= 1), "
            f"got {mus_shape}; {_HINT}"
        )
    m, f_mu = mus_shape
    if mask_shape != (m,):
        raise ValueError(
            f"expected 'mu_mask' of shape ({m},) to match 'mus' of shape {mus_shape}, got "
            f"{mask_shape}; {_HINT}"
        )
    return uav_shape[0], m, f_mu


class _AttentionBlock(nn.Module):
    """Post-norm transformer encoder block: MHA + residual + LN, FF + residual + LN.

    Two implementations of one function, with the same parameters (those of ``nn.MultiheadAttention``, so a
    state dict loads into either): ``reference`` calls ``nn.MultiheadAttention``; ``fast`` does the same
    masked attention with one QKV projection and two batched matrix products over (batch × head), the mask
    an additive bias built once per forward. They agree to float32 rounding (about 1e-7).
    """

    def __init__(self, embed_dim: int, num_heads: int, kernels: str = "fast") -> None:
        super().__init__()
        self.attn = nn.MultiheadAttention(embed_dim, num_heads, batch_first=True)
        self.norm1 = nn.LayerNorm(embed_dim)
        self.ff = nn.Sequential(
            nn.Linear(embed_dim, 2 * embed_dim), nn.ReLU(), nn.Linear(2 * embed_dim, embed_dim)
        )
        self.norm2 = nn.LayerNorm(embed_dim)
        self.num_heads, self.head_dim = num_heads, embed_dim // num_heads
        self.kernels = kernels

    def forward(self, h: torch.Tensor, key_padding_mask: torch.Tensor, bias: torch.Tensor | None = None) -> torch.Tensor:
        if self.kernels == "fast":
            att = self._attention(h, bias)
        else:
            att, _ = self.attn(h, h, h, key_padding_mask=key_padding_mask, need_weights=False)
        h = self.norm1(h + att)
        return self.norm2(h + self.ff(h))

    def _attention(self, h: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
        """softmax(Q Kᵀ / √d + bias) V per head; ``bias`` is [B·H, 1, M], −inf on masked keys."""
        b, m, e = h.shape
        heads, d = self.num_heads, self.head_dim
        qkv = F.linear(h, self.attn.in_proj_weight, self.attn.in_proj_bias)  # [B, M, 3E]
        q, k, v = qkv.view(b, m, 3, heads, d).permute(2, 0, 3, 1, 4).reshape(3, b * heads, m, d).unbind(0)
        scores = torch.baddbmm(bias, q, k.transpose(1, 2), alpha=self.head_dim ** -0.5)  # [B·H, M, M]
        out = torch.bmm(torch.softmax(scores, dim=-1), v).view(b, heads, m, d).transpose(1, 2).reshape(b, m, e)
        return self.attn.out_proj(out)


class MuAttentionExtractor(BaseFeaturesExtractor):
    """Masked multi-head self-attention over the MUs served by one UAV.

    :param observation_space: ``spaces.Dict`` with keys ``"uav"`` (F_uav,),
        ``"mus"`` (M, F_mu) and ``"mu_mask"`` (M,) -- see the module docstring.
    :param embed_dim: width of each MU's embedding / attention output; must be
        divisible by ``num_heads``.
    :param num_heads: number of attention heads.
    :param pooling: ``"concat"`` -- the paper's Concat(Att_1 ... Att_M): the
        [M, embed_dim] per-slot outputs (zero for padded slots) are flattened, so
        slot order matters and the model is tied to M; ``"mean"`` -- masked mean
        over present MUs: permutation invariant and independent of M (zero when
        no MU is present).
    :param uav_embed_dim: width of the Linear+ReLU embedding of ``"uav"``.
    :param num_layers: number of stacked attention blocks.
    :param kernels: ``"fast"`` (one QKV projection and batched matrix products) or ``"reference"``
        (``nn.MultiheadAttention``): the same function and parameters, see :class:`_AttentionBlock`.
    :param keep_slots: with ``pooling="mean"``, also output the per-slot outputs before the pooled ones, for
        the per-MU head (:class:`PerMuMlpExtractor`): ``[h_1 … h_M, mean h, e_uav]``.

    ``features_dim = M * embed_dim + uav_embed_dim`` (concat),
    ``embed_dim + uav_embed_dim`` (mean) or ``(M + 1) * embed_dim + uav_embed_dim`` (mean, keep_slots).
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        embed_dim: int = 64,
        num_heads: int = 4,
        pooling: str = "concat",
        uav_embed_dim: int = 64,
        num_layers: int = 1,
        kernels: str = "fast",
        keep_slots: bool = False,
    ) -> None:
        f_uav, m, f_mu = _validate_space(observation_space)
        _check_positive_int("embed_dim", embed_dim)
        _check_positive_int("num_heads", num_heads)
        _check_positive_int("uav_embed_dim", uav_embed_dim)
        _check_positive_int("num_layers", num_layers)
        if embed_dim % num_heads != 0:
            lo = (embed_dim // num_heads) * num_heads
            hint = f"embed_dim={lo} or {lo + num_heads}" if lo else f"embed_dim={num_heads}"
            raise ValueError(
                f"embed_dim ({embed_dim}) must be divisible by num_heads ({num_heads}); "
                f"use e.g. {hint}, or a num_heads that divides {embed_dim}"
            )
        if pooling not in POOLINGS:
            raise ValueError(f"unknown pooling {pooling!r}; use one of {POOLINGS}")
        if kernels not in KERNELS:
            raise ValueError(f"unknown kernels {kernels!r}; use one of {KERNELS}")

        if keep_slots and pooling != "mean":
            raise ValueError("keep_slots adds the per-slot outputs to the mean-pooled features; concat already has them")
        pooled = m * embed_dim if pooling == "concat" else embed_dim * (1 + m * keep_slots)
        super().__init__(observation_space, features_dim=pooled + uav_embed_dim)
        self.keep_slots = bool(keep_slots)

        self.max_mus = m
        self.mu_feature_dim = f_mu
        self.uav_feature_dim = f_uav
        self.embed_dim = embed_dim
        self.num_heads = num_heads
        self.pooling = pooling
        self.uav_embed_dim = uav_embed_dim
        self.num_layers = num_layers
        self.kernels = kernels

        self.mu_embed = nn.Sequential(nn.Linear(f_mu, embed_dim), nn.ReLU())
        self.blocks = nn.ModuleList(_AttentionBlock(embed_dim, num_heads, kernels) for _ in range(num_layers))
        self.uav_embed = nn.Sequential(nn.Linear(f_uav, uav_embed_dim), nn.ReLU())

    def per_slot(self, mus: torch.Tensor, mu_mask: torch.Tensor) -> torch.Tensor:
        """Per-slot attention outputs [B, M, embed_dim]; padded slots are exactly 0."""
        present = mu_mask > 0.5  # [B, M] bool
        keep = present.unsqueeze(-1)
        # Garbage (even inf/NaN) in padded rows must not leak: zero it before anything.
        x = torch.where(keep, mus, torch.zeros((), dtype=mus.dtype, device=mus.device))
        h = self.mu_embed(x)
        h = torch.where(keep, h, torch.zeros((), dtype=h.dtype, device=h.device))

        # key_padding_mask: True = ignore. A fully masked row makes attention return NaN (softmax over all
        # -inf), so for a UAV without any MU some keys stay unmasked (their inputs are zeroed above) and the
        # outputs are zeroed again below: the result is exactly 0 and finite.
        padding = ~present
        empty = ~present.any(dim=1, keepdim=True)  # [B, 1]
        bias = None
        if self.kernels == "fast":
            # every key of an empty row stays unmasked; no host sync on whether any row is empty
            masked = padding & ~empty
            bias = torch.zeros(masked.shape, dtype=h.dtype, device=h.device).masked_fill_(masked, float("-inf"))
            bias = bias.repeat_interleave(self.num_heads, dim=0).unsqueeze(1)  # [B·H, 1, M]
        elif bool(empty.any()):
            # the reference unmasks slot 0 of an empty row only (nn.MultiheadAttention's fast path needs it)
            dummy = torch.zeros_like(padding)
            dummy[:, 0] = True
            padding = padding & ~(dummy & empty)

        for block in self.blocks:
            h = block(h, padding, bias)
            h = torch.where(keep, h, torch.zeros((), dtype=h.dtype, device=h.device))
        return h

    def forward(self, observations: Dict[str, torch.Tensor]) -> torch.Tensor:
        mus = observations["mus"].float()
        mu_mask = observations["mu_mask"].float()
        uav = observations["uav"].float()
        h = self.per_slot(mus, mu_mask)
        if self.pooling == "concat":
            pooled = h.reshape(h.shape[0], self.max_mus * self.embed_dim)
        else:
            count = (mu_mask > 0.5).sum(dim=1, keepdim=True).to(h.dtype)
            pooled = h.sum(dim=1) / count.clamp(min=1.0)
            if self.keep_slots:
                pooled = torch.cat([h.reshape(h.shape[0], self.max_mus * self.embed_dim), pooled], dim=1)
        return torch.cat([pooled, self.uav_embed(uav)], dim=1)


# ---------------------------------------------------------------------------------------------
# A permutation-equivariant actor head for per-MU actions
# ---------------------------------------------------------------------------------------------

class PerMuMlpExtractor(nn.Module):
    """SB3 ``mlp_extractor`` whose actor is one MLP shared by the MU slots.

    The features of :class:`MuAttentionExtractor` with ``pooling="concat"`` are ``[h_1 … h_M, e_uav]``
    (each h_j the attention output of slot j, which already carries the context of the other MUs). The
    actor maps every slot's ``[h_j, e_uav]`` through the same MLP to a latent ``z_j``, so MU j's action
    depends on MU j's features the same way in every slot (permuting the MUs permutes the actions), instead
    of one 256-wide MLP having to learn the diagonal structure once per slot. The critic is the usual MLP
    over all the features. ``latent_dim_pi = M · width``; :class:`PerMuLinear` then gives one output per slot.

    ``pooled=True`` (``pooling=mean`` with ``keep_slots``): the features are ``[h_1 … h_M, mean h, e_uav]``; each
    slot's actor input is ``[h_j, mean h, e_uav]`` and the critic reads ``[mean h, e_uav]`` only, so no weight
    depends on M: the set version, for MU sets that change in size (the dynamic network).
    """

    def __init__(self, feature_dim: int, max_mus: int, embed_dim: int, uav_embed_dim: int,
                 actor_hidden: tuple[int, ...], critic_hidden: tuple[int, ...], activation_fn=nn.ReLU,
                 kernels: str = "fast", pooled: bool = False):
        super().__init__()
        self.kernels = kernels
        self.pooled = bool(pooled)
        context = uav_embed_dim + embed_dim * self.pooled  # what every slot's actor reads beside its own h_j
        if feature_dim != max_mus * embed_dim + context:
            raise ValueError(f"the per-MU head needs the per-slot features of MuAttentionExtractor "
                             f"(M·embed_dim + {context} = {max_mus * embed_dim + context}), got {feature_dim}; "
                             "use pooling='concat', or pooling='mean' with keep_slots=True")
        self.max_mus, self.embed_dim, self.uav_embed_dim = max_mus, embed_dim, uav_embed_dim
        self.context_dim = context
        layers, width = [], embed_dim + context
        for units in actor_hidden:
            layers += [nn.Linear(width, units), activation_fn()]
            width = units
        self.policy_net = nn.Sequential(*layers)
        self.slot_width = width
        critic, width_vf = [], context if self.pooled else feature_dim
        for units in critic_hidden:
            critic += [nn.Linear(width_vf, units), activation_fn()]
            width_vf = units
        self.value_net = nn.Sequential(*critic)
        self.latent_dim_pi = max_mus * self.slot_width
        self.latent_dim_vf = width_vf

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.forward_actor(features), self.forward_critic(features)

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        b, m, e = features.shape[0], self.max_mus, self.embed_dim
        slots = features[:, : m * e].reshape(b, m, e)
        if self.kernels == "fast" and len(self.policy_net):
            # W [h_j, e_uav] + c = W_h h_j + (W_u e_uav + c): the UAV's part once per row, not once per slot
            first = self.policy_net[0]
            z = F.linear(slots, first.weight[:, :e]) + F.linear(features[:, m * e:], first.weight[:, e:], first.bias).unsqueeze(1)
            return self.policy_net[1:](z).reshape(b, m * self.slot_width)
        context = features[:, m * e:].unsqueeze(1).expand(b, m, self.context_dim)
        return self.policy_net(torch.cat([slots, context], dim=-1)).reshape(b, m * self.slot_width)

    def forward_critic(self, features: torch.Tensor) -> torch.Tensor:
        return self.value_net(features[:, self.max_mus * self.embed_dim:] if self.pooled else features)


class PerMuLinear(nn.Module):
    """One linear output per MU slot, the same weights for every slot: ``[B, M · width] -> [B, M]``."""

    def __init__(self, width: int, max_mus: int):
        super().__init__()
        self.width, self.max_mus = width, max_mus
        self.linear = nn.Linear(width, 1)

    def forward(self, latent: torch.Tensor) -> torch.Tensor:
        return self.linear(latent.reshape(latent.shape[0], self.max_mus, self.width)).squeeze(-1)


def per_mu_policy_class():
    """The SB3 policy with the per-MU actor head (imported lazily: SB3's policies are heavy)."""
    from functools import partial

    from stable_baselines3.common.policies import MultiInputActorCriticPolicy

    class PerMuActorCriticPolicy(MultiInputActorCriticPolicy):
        """``MultiInputActorCriticPolicy`` with :class:`PerMuMlpExtractor` and a :class:`PerMuLinear` action
        net, for an agent with one action per MU slot (Bernoulli or diagonal Gaussian; the log std stays
        per slot). ``net_arch`` = ``dict(pi=actor hidden per slot, vf=critic hidden)``."""

        def _build_mlp_extractor(self) -> None:
            fx = self.features_extractor
            arch = self.net_arch if isinstance(self.net_arch, dict) else {"pi": self.net_arch, "vf": self.net_arch}
            self.mlp_extractor = PerMuMlpExtractor(self.features_dim, fx.max_mus, fx.embed_dim, fx.uav_embed_dim,
                                                   tuple(arch["pi"]), tuple(arch["vf"]), self.activation_fn,
                                                   kernels=getattr(fx, "kernels", "reference"),
                                                   pooled=getattr(fx, "keep_slots", False))

        def _build(self, lr_schedule) -> None:
            super()._build(lr_schedule)
            m = self.features_extractor.max_mus
            if self.action_space.shape != (m,):
                raise ValueError(f"the per-MU head needs one action per MU slot ({m}), got {self.action_space.shape}")
            self.action_net = PerMuLinear(self.mlp_extractor.slot_width, m)
            if self.mlp_extractor.pooled and isinstance(getattr(self, "log_std", None), nn.Parameter):
                # the set version: one log std for every slot (slots are interchangeable), so no weight depends on M
                self.log_std = nn.Parameter(torch.full((1,), float(self.log_std_init)), requires_grad=True)
            if self.ortho_init:
                self.action_net.apply(partial(self.init_weights, gain=0.01))
            self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)

    return PerMuActorCriticPolicy
