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


# The per-MU head and its policy live in agents.policies; they are named here too, because model zips written before
# (read by plain PPO.load) refer to them by this module.
from agents.policies import PerMuLinear, PerMuMlpExtractor, per_mu_policy_class  # noqa: E402,F401
