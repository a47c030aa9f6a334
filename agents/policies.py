"""The SB3 policy classes of the project: the per-MU actor head (:class:`PerMuMlpExtractor`, :class:`PerMuLinear`) and
the policy built on it (:func:`per_mu_policy_class`). Together with :mod:`agents.sb3_bridge` this is the only code that
extends SB3's classes (the policy overrides SB3's ``_build_mlp_extractor`` and ``_build``, as SB3's custom-policy
guide does); the attention extractor (:mod:`agents.attention`) is a plain ``BaseFeaturesExtractor``.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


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
