"""Per-agent views over the core: observations, action spaces, action mapping and rewards.

A *resource agent* controls a tuple of resources of every UAV; each UAV is one row of its batch
(rows ordered scenario-major: row = k·V + v). The same mechanism serves RMAPPO's five agents (one
resource each), GMAPPO's single agent (all five) and fixed-policy baselines.

Resources and their Box(−1, 1) action blocks (x = (a + 1) / 2 ∈ [0, 1]):

=========  =====  ===========================================================
resource   size   physical value
=========  =====  ===========================================================
``w_ul``   M      uplink share ω_ul = x of B_ul per MU slot
``w_dl``   M      downlink share ω_dl = x of B_dl per MU slot
``power``  M      downlink power p = x · P_max per MU slot (W)
``alpha``  M      offloaded fraction α = x per MU slot
``move``   2      displacement (Δx, Δy) = a · V_max τ (m), then limited to V_max τ
=========  =====  ===========================================================

Padded MU slots' actions are ignored. Sums over a UAV's MUs above the budget are scaled back by the
core and penalised here.

Observation of every agent for UAV v (``gymnasium.spaces.Dict``, float32):

==========  ================  ==============================================================
key         shape             content
==========  ================  ==============================================================
``uav``     (2 + 2(V−1) + 1,)  own position 2·l_v/area − 1; others' (l_w − l_v)/area; n / N
``mus``     (M, 5)            per MU: (l_u − l_v)/area (2), d/area, D_pre/D_max, C_min/C_u^max
``mu_mask`` (M,)              1 for a present MU, 0 for a padded slot (its ``mus`` row is 0)
==========  ================  ==============================================================
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
from gymnasium import spaces

from thz_uav import channel
from thz_uav.core import PhysicalActions, SimCore, SlotResult
from thz_uav.params import Params

RESOURCES: tuple[str, ...] = ("w_ul", "w_dl", "power", "alpha", "move")
"""Every resource an agent can control, in the order of a combined action vector."""

MU_FEATURES = 5
"""Features per MU slot in the observation."""


def resource_size(resource: str, params: Params) -> int:
    """Action entries of ``resource`` per UAV: M for per-MU resources, 2 for ``move``."""
    if resource not in RESOURCES:
        raise ValueError(f"unknown resource '{resource}'; choose from {', '.join(RESOURCES)}")
    return 2 if resource == "move" else params.scenario.max_mus_per_uav


def check_resources(resources: Sequence[str]) -> tuple[str, ...]:
    resources = tuple(resources)
    for r in resources:
        resource_size(r, Params())  # raises on an unknown name
    if len(set(resources)) != len(resources) or not resources:
        raise ValueError(f"resources must be a non-empty tuple without repeats, got {resources}")
    return resources


def uav_feature_size(params: Params) -> int:
    return 2 + 2 * (params.scenario.num_uavs - 1) + 1


def observation_space(params: Params) -> spaces.Dict:
    """The per-UAV observation space shared by every resource agent (see the module docstring)."""
    M = params.scenario.max_mus_per_uav
    return spaces.Dict({
        "uav": spaces.Box(-1.0, 1.0, shape=(uav_feature_size(params),), dtype=np.float32),
        "mus": spaces.Box(-2.0, 2.0, shape=(M, MU_FEATURES), dtype=np.float32),
        "mu_mask": spaces.Box(0.0, 1.0, shape=(M,), dtype=np.float32),
    })


def action_space(params: Params, resources: Sequence[str]) -> spaces.Box:
    """Box(−1, 1) of the concatenated action blocks of ``resources`` for one UAV."""
    size = sum(resource_size(r, params) for r in check_resources(resources))
    return spaces.Box(-1.0, 1.0, shape=(size,), dtype=np.float32)


def observe(core: SimCore) -> dict[str, np.ndarray]:
    """Observations of every UAV, ``[K, V, ...]`` float32 arrays (fresh arrays each call)."""
    p = core.params
    s = p.scenario
    K, V, M = core.shape
    area = s.area_side_m
    uav_xy = core.uav_xy_m
    own = 2.0 * uav_xy / area - 1.0
    rel_uav = (uav_xy[:, None, :, :] - uav_xy[:, :, None, :]) / area  # [K, v, w, 2] = (l_w - l_v)/area
    others = ~np.eye(V, dtype=bool)
    rel_uav = rel_uav[:, others].reshape(K, V, (V - 1) * 2)
    slot = np.full((K, V, 1), core.slot / s.num_slots)
    uav_feat = np.concatenate([own, rel_uav, slot], axis=-1)

    mask = core.mu_mask
    mu_xy = core.padded_mu_xy_m
    rel_mu = (mu_xy - uav_xy[:, :, None, :]) / area
    dist = channel.distance_m(uav_xy[:, :, None, :], mu_xy, s.altitude_m) / area
    task = core.task_bits / s.task_bits_max
    cmin = np.full((K, V, M), p.compute.cpu_min_hz / p.compute.cpu_mu_max_hz)
    mus = np.concatenate([rel_mu, dist[..., None], task[..., None], cmin[..., None]], axis=-1)
    mus = np.where(mask[..., None], mus, 0.0)
    return {"uav": uav_feat.astype(np.float32), "mus": mus.astype(np.float32), "mu_mask": mask.astype(np.float32)}


def rows(obs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``[K, V, ...]`` -> ``[K·V, ...]`` (scenario-major rows)."""
    return {k: v.reshape((-1,) + v.shape[2:]) for k, v in obs.items()}


def split_action(action: np.ndarray, resources: Sequence[str], params: Params) -> dict[str, np.ndarray]:
    """Cut a ``[..., D]`` action of an agent into its resource blocks ``{resource: [..., size]}``."""
    out, start = {}, 0
    action = np.asarray(action)
    for r in resources:
        size = resource_size(r, params)
        out[r] = action[..., start:start + size]
        start += size
    if start != action.shape[-1]:
        raise ValueError(f"action has {action.shape[-1]} entries, resources {tuple(resources)} need {start}")
    return out


def to_physical(blocks: Mapping[str, np.ndarray], params: Params) -> PhysicalActions:
    """Map normalised blocks ``{resource: [K, V, size]}`` covering all of :data:`RESOURCES` to physics."""
    missing = [r for r in RESOURCES if r not in blocks]
    if missing:
        raise ValueError(f"no agent controls {', '.join(missing)}: every resource needs an agent or a fixed policy")

    def unit(r):
        return (np.clip(np.asarray(blocks[r], dtype=np.float64), -1.0, 1.0) + 1.0) / 2.0

    step_m = params.uav.speed_max_mps * params.scenario.slot_s
    return PhysicalActions(
        w_ul=unit("w_ul"), w_dl=unit("w_dl"), p_dl_w=unit("power") * params.channel.power_dl_max_w,
        alpha=unit("alpha"), move_m=np.clip(np.asarray(blocks["move"], dtype=np.float64), -1.0, 1.0) * step_m,
    )


def from_physical(actions: PhysicalActions, params: Params) -> dict[str, np.ndarray]:
    """Inverse of :func:`to_physical` (values outside the ranges are clipped)."""
    step_m = params.uav.speed_max_mps * params.scenario.slot_s

    def signed(x):
        return np.clip(2.0 * np.asarray(x, dtype=np.float64) - 1.0, -1.0, 1.0)

    return {"w_ul": signed(actions.w_ul), "w_dl": signed(actions.w_dl),
            "power": signed(np.asarray(actions.p_dl_w) / params.channel.power_dl_max_w),
            "alpha": signed(actions.alpha), "move": np.clip(np.asarray(actions.move_m) / step_m, -1.0, 1.0)}


def penalty(result: SlotResult, resources: Sequence[str], params: Params) -> np.ndarray:
    """Constraint penalty ``[K, V]`` ≥ 0 of an agent controlling ``resources``:
    ζ_ul (Σω_ul − 1)⁺, ζ_dl (Σω_dl − 1)⁺, ν (Σp − P_max)⁺, ξ h_v (C14), for the resources it controls."""
    r = params.reward
    total = np.zeros_like(result.cost)
    if "w_ul" in resources:
        total = total + r.zeta_ul * result.excess_w_ul
    if "w_dl" in resources:
        total = total + r.zeta_dl * result.excess_w_dl
    if "power" in resources:
        total = total + r.nu_per_w * result.excess_power_w
    if "move" in resources:
        total = total + r.xi * result.too_close
    return total


def base_reward(result: SlotResult, prev_cost: np.ndarray | None, params: Params) -> np.ndarray:
    """Shared part of every agent's reward ``[K, V]``: c_v(n−1) − c_v(n) (``delta``; 0 at the first
    slot, ``prev_cost=None``) or −c_v(n) / cost_scale (``utility``)."""
    if params.reward.basis == "delta":
        return np.zeros_like(result.cost) if prev_cost is None else prev_cost - result.cost
    return -result.cost / params.reward.cost_scale


def reward(result: SlotResult, prev_cost: np.ndarray | None, resources: Sequence[str], params: Params) -> np.ndarray:
    """Reward ``[K, V]`` of the agent controlling ``resources`` (paper §IV-B, penalties as violations)."""
    return base_reward(result, prev_cost, params) - penalty(result, resources, params)
