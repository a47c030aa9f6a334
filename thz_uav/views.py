"""Per-agent views over the core: observations, action spaces, action mapping and rewards.

A *resource agent* controls a tuple of resources of every UAV; each UAV is one row of its batch
(rows ordered scenario-major: row = k·V + v). The same mechanism serves RMAPPO's five agents (one
resource each), GMAPPO's single agent (all five) and fixed-policy baselines.

Resources (:data:`thz_uav.resources.REGISTRY`: size, budget, penalty) and how a learned agent's block becomes physics
(``actions`` section; every fixed policy speaks the ``linear`` encoding, x = (a + 1)/2 ∈ [0, 1]):

=========  =====  ===========================================================================
resource   size   physical value
=========  =====  ===========================================================================
``w_ul``   M      uplink share of B_ul per MU: ``softmax`` (default) budget · softmax(scale · a) over
                  the present MUs (× α under ``share_weight=offload``), or ``penalty``: x per MU
``w_dl``   M      downlink share of B_dl per MU, as ``w_ul``
``power``  M      downlink power per MU in W: P_max · the same softmax, or x · P_max
``alpha``  M      offloaded fraction: ``binary`` α = 1[a > 0] (``MultiBinary(M)`` for an agent of α
                  alone: a Bernoulli policy), or ``box`` α = x
``move``   2      displacement (Δx, Δy) = a · V_max τ (m), then limited to V_max τ (and a_max)
=========  =====  ===========================================================================

Padded MU slots' actions are ignored. Under the paper's ``penalty`` map, sums over a UAV's MUs above
the budget are scaled back by the core and penalised (:func:`penalty`); the softmax map never exceeds them.

Observation of every agent for UAV v (``gymnasium.spaces.Dict``, float32):

==========  ================  ==============================================================
key         shape             content
==========  ================  ==============================================================
``uav``     (2 + 2(V−1) + 1    own position 2·l_v/area − 1; others' (l_w − l_v)/area; n / N; with
            [+ 4] [+ 1],)     ``observation.motion`` (default) also its MUs' centroid (c_v − l_v)/area (the
                              move frame's centre under ``observation.centre=frame``) and its last
                              velocity v/V_max; with ``observation.mu_count`` its MUs' number / M
``mus``     (M, 5)            per MU: (l_u − l_v)/area (2), d/area, D_pre/D_max, C_min/C_u^max
``mu_mask`` (M,)              1 for a present MU, 0 for a padded slot (its ``mus`` row is 0)
==========  ================  ==============================================================
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
from gymnasium import spaces

from thz_uav import channel, mobility, trajectory
from thz_uav import resources as registry
from thz_uav.core import PhysicalActions, SimCore, SlotResult
from thz_uav.params import Params, churns

from thz_uav.resources import Resource


def __getattr__(name: str):
    """``RESOURCES`` and ``BUDGETED``, read from the registry when asked (so that a registered resource is in them)."""
    if name == "RESOURCES":
        return registry.names()
    if name == "BUDGETED":
        return registry.budgeted()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


ENCODINGS = ("linear", "softmax", "binary", "move", "move_centroid", "move_orbit", "move_flight", "move_cruise")
MOVE_ENCODINGS = ("move", "move_centroid", "move_orbit", "move_flight", "move_cruise")
"""How a block of Box(−1, 1) (or MultiBinary) actions is read:

- ``linear``: x = (a + 1)/2 ∈ [0, 1] of the budget per MU (shares, powers) or α = x: the paper's map,
  and the encoding of every fixed policy (:mod:`thz_uav.baselines`, the optimisation reference);
- ``softmax``: shares or powers = budget · softmax over the present MUs of ``softmax_scale · a``, times
  α under ``actions.share_weight=offload``; feasible by construction, zero action = equal split;
- ``binary``: α = 1 if a > 0 else 0 (a MultiBinary action in {0, 1} reads the same);
- ``move``: (Δx, Δy) = a · V_max τ;
- ``move_centroid``: a · V_max τ along (radial, tangential) axes, radial = towards the MUs' centroid;
- ``move_orbit``: the economical orbit's step (:func:`thz_uav.mobility.orbit_step_m`, Fairness_All-on-the-orbit's
  trajectory) plus ``move_centroid``'s displacement, at most V_max τ: zero action = the economical orbit;
- ``move_flight``: the same on the economical flight's step (:func:`thz_uav.trajectory.economical_step_m`);
- ``move_cruise``: the same on the cruise flight's step (:func:`thz_uav.trajectory.cruise_step_m`, v* τ long).
"""
FRAME_ENCODINGS = ("move_orbit", "move_flight", "move_cruise")
"""The move encodings whose zero action flies a frame's own step (the residual is added to it)."""

MU_FEATURES = 5
"""Features per MU slot in the observation."""

MU_REL_XY = slice(0, 2)
"""The ``mus`` columns of the MU's position relative to its UAV, over the area side."""
MU_DISTANCE, MU_TASK, MU_CPU_MIN = 2, 3, 4
"""The ``mus`` columns of the UAV-MU distance over the area side, the task size over its maximum, and C_min
over the MU's maximum CPU frequency (see :func:`observe`)."""
UAV_OWN_XY = slice(0, 2)
"""The ``uav`` columns of the UAV's own position, mapped to [−1, 1] over the area."""


def uav_slot_column(params: Params) -> int:
    """The ``uav`` column of the slot index n / N."""
    return 2 + 2 * (params.scenario.num_uavs - 1)


def row_geometry(obs: Mapping[str, np.ndarray], params: Params):
    """From raw observation rows: (each UAV's position ``[B, 2]`` in m, the slot index, its MUs' positions
    ``[B, M, 2]`` in m, the MU mask ``[B, M]``), for fixed policies that fly by geometry."""
    s = params.scenario
    area = s.area_side_m
    uav = np.asarray(obs["uav"], dtype=np.float64)
    own = (uav[:, UAV_OWN_XY] + 1.0) / 2.0 * area
    slot = int(round(float(uav[0, uav_slot_column(params)]) * s.num_slots))
    mu_xy = own[:, None, :] + np.asarray(obs["mus"], dtype=np.float64)[..., MU_REL_XY] * area
    return own, slot, mu_xy, np.asarray(obs["mu_mask"]) > 0.5


def resource_size(resource: str, params: Params) -> int:
    """Action entries of ``resource`` per UAV: M for per-MU resources, 2 for ``move``."""
    return get_resource(resource).size(params)


def get_resource(resource: str) -> Resource:
    """The registry's entry of ``resource`` (:func:`thz_uav.resources.get`)."""
    return registry.get(resource)


def check_resources(resources: Sequence[str]) -> tuple[str, ...]:
    resources = tuple(resources)
    for r in resources:
        get_resource(r)  # raises on an unknown name
    if len(set(resources)) != len(resources) or not resources:
        raise ValueError(f"resources must be a non-empty tuple without repeats, got {resources}")
    return resources


def alpha_map(params: Params) -> str:
    """``binary`` or ``box``: ``actions.alpha`` with ``auto`` resolved by the delay model."""
    choice = params.actions.alpha
    if choice == "auto":
        return "binary" if params.compute.delay_model == "sequential" else "box"
    return choice


def alpha_credit(params: Params) -> str:
    """``per_mu`` or ``slot``: ``reward.alpha_credit`` with ``auto`` resolved by the α map (per-MU credit needs the
    binary one)."""
    choice = params.reward.alpha_credit
    if choice == "auto":
        return "per_mu" if alpha_map(params) == "binary" else "slot"
    return choice


def encoding(resource: str, params: Params, learned: bool = True) -> str:
    """The encoding (:data:`ENCODINGS`) of a ``resource`` block: the configured map for a learned agent,
    ``linear`` (or ``move``) for a fixed policy."""
    r = get_resource(resource)
    if r.learned_map == "move":
        if not learned or params.actions.move_frame == "world":
            return "move"
        return {"centroid": "move_centroid", "orbit": "move_orbit", "flight": "move_flight",
                "cruise": "move_cruise"}[params.actions.move_frame]
    if not learned or r.learned_map == "linear":
        return "linear"
    if r.learned_map == "budget":
        return "softmax" if params.actions.budget == "softmax" else "linear"
    return "binary" if alpha_map(params) == "binary" else "linear"  # the α map


def encodings(resources: Sequence[str], params: Params, learned: bool = True) -> dict[str, str]:
    return {r: encoding(r, params, learned) for r in resources}


def uav_feature_size(params: Params) -> int:
    o = params.observation
    return 2 + 2 * (params.scenario.num_uavs - 1) + 1 + (4 if o.motion else 0) + (1 if o.mu_count else 0)


class ObservationDict(spaces.Dict):
    """The observation space: a plain :class:`gymnasium.spaces.Dict` whose repr also names the flat form, since
    libraries with one default model per space type print the space when they refuse it (RLlib's catalog:
    "No default encoder config for obs space=...")."""

    def __repr__(self) -> str:
        return (super().__repr__() + " [a Dict; flat_observations=True gives one Box; RLlib: "
                "thz_uav.integrations.rllib]")


class AlphaMultiBinary(spaces.MultiBinary):
    """α's ``MultiBinary(M)`` (a Bernoulli policy); its repr names the ``Box`` form for libraries that refuse it
    (RLlib: "Unsupported action space")."""

    def __repr__(self) -> str:
        return super().__repr__() + " [box_actions=True gives Box(-1, 1) read as 1[a > 0]; RLlib: thz_uav.integrations.rllib]"


def observation_space(params: Params) -> spaces.Dict:
    """The per-UAV observation space shared by every resource agent (see the module docstring)."""
    M = params.scenario.max_mus_per_uav
    return ObservationDict({
        "uav": spaces.Box(-1.0, 1.0, shape=(uav_feature_size(params),), dtype=np.float32),
        "mus": spaces.Box(-2.0, 2.0, shape=(M, MU_FEATURES), dtype=np.float32),
        "mu_mask": spaces.Box(0.0, 1.0, shape=(M,), dtype=np.float32),
    })


def action_space(params: Params, resources: Sequence[str], learned: bool = True) -> spaces.Space:
    """The action space of an agent controlling ``resources`` for one UAV: Box(−1, 1) of the concatenated
    blocks, or ``MultiBinary(M)`` for a learned agent of α alone under the binary map (a Bernoulli policy)."""
    resources = check_resources(resources)
    if learned and resources == ("alpha",) and encoding("alpha", params) == "binary":
        return AlphaMultiBinary(params.scenario.max_mus_per_uav)
    size = sum(resource_size(r, params) for r in resources)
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
    mask = core.mu_mask
    mu_xy = core.padded_mu_xy_m
    rel_mu = (mu_xy - uav_xy[:, :, None, :]) / area
    parts = [own, rel_uav, slot]
    if p.observation.motion:
        if p.observation.centre == "frame" and p.actions.move_centre == "demand" and churns(p):
            parts.append(frame_offset_m(core) / area)  # the move frame's centre, relative
        else:
            count = np.maximum(mask.sum(axis=-1), 1)[..., None]
            parts.append(np.where(mask[..., None], rel_mu, 0.0).sum(axis=2) / count)  # centroid of its MUs, relative
        parts.append(core.uav_velocity_mps / p.uav.speed_max_mps)
    if p.observation.mu_count:
        parts.append(mask.sum(axis=-1, keepdims=True) / M)
    uav_feat = np.concatenate(parts, axis=-1)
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


def _masked_softmax(logits: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Σ-to-1 fractions ``[..., M]`` ∝ weight · exp(logits) (weight ≥ 0, 0 in padded slots); 0 where Σ weight = 0."""
    present = weight > 0
    top = np.max(np.where(present, logits, -np.inf), axis=-1, keepdims=True)
    top = np.where(np.isfinite(top), top, 0.0)
    raw = np.where(present, weight * np.exp(np.where(present, logits - top, 0.0)), 0.0)
    total = raw.sum(axis=-1, keepdims=True)
    return raw / np.where(total > 0, total, 1.0)


def share_weight(alpha: np.ndarray, mask: np.ndarray, params: Params) -> np.ndarray:
    """Weights ``[..., M]`` of the softmax map: 1 per present MU (``equal``), or α per present MU
    (``offload``; every present MU alike on a UAV where no MU offloads)."""
    mask = np.asarray(mask, dtype=bool)
    ones = mask.astype(np.float64)
    if params.actions.share_weight == "equal":
        return ones
    w = np.where(mask, np.asarray(alpha, dtype=np.float64), 0.0)
    return np.where(w.sum(axis=-1, keepdims=True) > 0, w, ones)


def block_to_physical(resource: str, block: np.ndarray, enc: str, params: Params, mask: np.ndarray | None = None,
                      alpha: np.ndarray | None = None, frame: np.ndarray | None = None,
                      centroid_m: np.ndarray | None = None) -> np.ndarray:
    """One block ``[..., size]`` in encoding ``enc`` -> its physical value (shares, W, α or m).

    ``mask`` (present MUs) and ``alpha`` (this slot's physical α, for ``share_weight=offload``) are needed
    by the ``softmax`` encoding only; ``frame`` ``[..., 2]`` (unit vectors towards the MUs' centroid) by
    ``move_centroid`` and ``move_orbit``; ``centroid_m`` ``[..., 2]`` (the centroid relative to the UAV, m) and
    ``mask`` by ``move_orbit``."""
    r = get_resource(resource)
    a = np.asarray(block, dtype=np.float64)
    if enc in MOVE_ENCODINGS:
        step_m = params.uav.speed_max_mps * params.scenario.slot_s
        a = np.clip(np.nan_to_num(a), -1.0, 1.0) * step_m
        if enc == "move":
            return a
        if frame is None or (enc in FRAME_ENCODINGS and (centroid_m is None or mask is None)):
            raise ValueError(f"the '{enc}' map of 'move' needs the MUs' centroid (and, for the orbit, the MU mask)")
        if enc in FRAME_ENCODINGS and params.actions.move_residual_scale != 1.0:
            a = a * params.actions.move_residual_scale  # the residual's range around the frame's own step
        ux, uy = frame[..., 0], frame[..., 1]  # radial axis (ux, uy), tangential (−uy, ux)
        move = np.stack([a[..., 0] * ux - a[..., 1] * uy, a[..., 0] * uy + a[..., 1] * ux], axis=-1)
        if enc == "move_centroid":
            return move
        s, u = params.scenario, params.uav
        if enc == "move_flight":
            orbit = trajectory.economical_step_m(centroid_m, params)
        elif enc == "move_cruise":
            orbit = trajectory.cruise_step_m(centroid_m, params)
        else:
            orbit = mobility.orbit_step_m(centroid_m, *mobility.orbit_geometry(params), step_m, s.slot_s, u.accel_max_mps2)
        # no MUs and no demand to fly to (``move_centre=demand``, :func:`frame_offset_m`): no orbit
        centred = np.asarray(mask).any(axis=-1) | np.any(np.asarray(centroid_m) != 0.0, axis=-1)
        orbit = np.where(centred[..., None], orbit, 0.0)
        return mobility.limit_move_m(orbit + move, step_m)
    if enc == "binary":
        return (a > 0).astype(np.float64)
    if enc == "linear":
        return (np.clip(a, -1.0, 1.0) + 1.0) / 2.0 * r.budget_value(params)
    if enc == "softmax":
        if mask is None:
            raise ValueError(f"the softmax map of '{resource}' needs the MU mask")
        logits = params.actions.softmax_scale * np.clip(np.nan_to_num(a), -1.0, 1.0)
        weight = share_weight(np.zeros(np.shape(mask)) if alpha is None else alpha, mask, params)
        return _masked_softmax(logits, weight) * r.budget_value(params)
    raise ValueError(f"unknown encoding '{enc}' of '{resource}'; choose from {', '.join(ENCODINGS)}")


def to_physical(blocks: Mapping[str, np.ndarray], params: Params, mask: np.ndarray | None = None,
                encoding_of: Mapping[str, str] | None = None, frame: np.ndarray | None = None,
                centroid_m: np.ndarray | None = None) -> PhysicalActions:
    """Map blocks ``{resource: [K, V, size]}`` covering all of :data:`RESOURCES` to physics.

    ``encoding_of``: the encoding of each block (default: the learned agents' configured maps,
    :func:`encoding`); ``mask`` ``[K, V, M]``: the present MUs (needed by the softmax map); ``frame``: see
    :func:`block_to_physical` (:func:`physical_actions` supplies both from a core)."""
    names = registry.names()
    missing = [r for r in names if r not in blocks]
    if missing:
        raise ValueError(f"no agent controls {', '.join(missing)}: every resource needs an agent or a fixed policy")
    enc = {r: encoding(r, params) for r in names}
    enc.update(encoding_of or {})
    alpha = block_to_physical("alpha", blocks["alpha"], enc["alpha"], params)  # the softmax maps weigh by it
    phys = {r: block_to_physical(r, blocks[r], enc[r], params, mask, alpha, frame, centroid_m)
            for r in names if r != "alpha"}
    phys["alpha"] = alpha
    return PhysicalActions.of(phys)


def centroid_offset_m(core: SimCore) -> np.ndarray:
    """The centroid of each UAV's present MUs relative to the UAV ``[K, V, 2]`` in m (0 where it has no MU)."""
    mask = core.mu_mask
    count = np.maximum(mask.sum(axis=-1), 1)[..., None]
    rel = np.where(mask[..., None], core.padded_mu_xy_m, 0.0).sum(axis=2) / count - core.uav_xy_m
    return np.where(mask.any(axis=-1)[..., None], rel, 0.0)


def frame_offset_m(core: SimCore) -> np.ndarray:
    """The centre the move frames fly around, relative to each UAV ``[K, V, 2]`` in m (``actions.move_centre``).

    ``own``: :func:`centroid_offset_m` (0 for a UAV without MUs: it circles where it is). ``demand``, where MUs
    arrive, leave or hand over (:func:`thz_uav.params.churns`; elsewhere it is ``own``): the centroid of what the UAV
    could serve. Each MU the network refused for capacity and that is still present (an arrival blocked at a full
    UAV) also counts towards the centroid of the nearest UAV with a free slot, so a UAV with room flies towards the
    demand its neighbours cannot serve: where the next arrivals will be, and where their MUs can hand over to it. A
    UAV left with neither MUs nor such demand flies towards the centroid of every MU in the network (served or
    blocked) instead of idling where it is. Where nobody is blocked and every UAV has MUs, ``demand`` is ``own``.
    The observation carries it under ``observation.centre=frame``; by default its centroid stays the own one."""
    if core.params.actions.move_centre == "own" or not churns(core.params):
        return centroid_offset_m(core)
    mask = core.mu_mask
    K, V, M = mask.shape
    served = mask.sum(axis=-1)  # [K, V]
    total = np.where(mask[..., None], core.padded_mu_xy_m, 0.0).sum(axis=2)  # [K, V, 2]
    count = served.astype(np.float64)
    blocked = (core.mu_blocked_by >= 0) & (core.mu_leave_slot > core.slot)  # [K, U]
    kk, uu = np.nonzero(blocked)
    room = (served < M)[kk]  # [C, V]
    ok = room.any(axis=-1)
    if ok.any():  # each blocked MU to the nearest UAV with a free slot
        kk, uu, room = kk[ok], uu[ok], room[ok]
        demand_xy = core.mu_xy_m[kk, uu]  # [C', 2]
        dist = mobility.norm_xy(demand_xy[:, None, :] - core.uav_xy_m[kk])
        flat = kk * V + np.argmin(np.where(room, dist, np.inf), axis=-1)
        total += np.stack([np.bincount(flat, demand_xy[:, i], minlength=K * V) for i in range(2)],
                          axis=-1).reshape(K, V, 2)
        count += np.bincount(flat, minlength=K * V).reshape(K, V)
    centre = total / np.maximum(count, 1.0)[..., None]
    idle = count == 0
    if idle.any():  # a UAV with nothing to serve: the centroid of the network's MUs (none: where it is)
        everyone = (core.mu_uav >= 0) | blocked
        network_xy = (np.where(everyone[..., None], core.mu_xy_m, 0.0).sum(axis=1)
                      / np.maximum(everyone.sum(axis=1), 1)[:, None])
        centre = np.where(idle[..., None], network_xy[:, None, :], centre)
        idle &= ~everyone.any(axis=1)[:, None]
    return np.where(idle[..., None], 0.0, centre - core.uav_xy_m)


def centroid_frame(core: SimCore, rel: np.ndarray | None = None) -> np.ndarray:
    """Unit vectors ``[K, V, 2]`` from each UAV towards the centroid of its present MUs, or towards ``rel`` where given
    (the frame's centre, :func:`frame_offset_m`); (1, 0) where the UAV is at that centre or has none."""
    rel = centroid_offset_m(core) if rel is None else rel
    norm = np.sqrt(rel[..., 0] ** 2 + rel[..., 1] ** 2)[..., None]
    return np.where(norm > 1e-9, rel / np.where(norm > 1e-9, norm, 1.0), np.array([1.0, 0.0]))


def physical_actions(core: SimCore, blocks: Mapping[str, np.ndarray],
                     encoding_of: Mapping[str, str] | None = None) -> PhysicalActions:
    """:func:`to_physical` for the current slot of ``core`` (its MU mask and the frame around its centre,
    :func:`frame_offset_m`)."""
    enc = {r: encoding(r, core.params) for r in registry.names()}
    enc.update(encoding_of or {})
    rel = frame_offset_m(core) if enc["move"] in MOVE_ENCODINGS[1:] else None
    frame = None if rel is None else centroid_frame(core, rel)
    return to_physical(blocks, core.params, core.mu_mask, enc, frame, rel)


def block_from_physical(resource: str, value: np.ndarray, enc: str, params: Params,
                        mask: np.ndarray | None = None) -> np.ndarray:
    """Inverse of :func:`block_to_physical` (values outside the map's range are clipped; under ``softmax``
    exact when the shares of a UAV differ at most e^{2·softmax_scale}-fold, with the equal weighting)."""
    r = get_resource(resource)
    x = np.asarray(value, dtype=np.float64)
    if enc == "move":
        return np.clip(x / (params.uav.speed_max_mps * params.scenario.slot_s), -1.0, 1.0)
    if enc == "binary":
        return np.where(x >= 0.5, 1.0, -1.0)
    if enc == "linear":
        return np.clip(2.0 * x / r.budget_value(params) - 1.0, -1.0, 1.0)
    if enc == "softmax":
        present = (np.ones(x.shape, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)) & (x > 0)
        logx = np.log(np.where(present, x, 1.0))
        count = np.maximum(present.sum(axis=-1, keepdims=True), 1)
        centre = np.where(present, logx, 0.0).sum(axis=-1, keepdims=True) / count
        return np.where(present, np.clip((logx - centre) / params.actions.softmax_scale, -1.0, 1.0), -1.0)
    raise ValueError(f"unknown encoding '{enc}' of '{resource}'; choose from {', '.join(ENCODINGS)}")


def from_physical(actions: PhysicalActions, params: Params, mask: np.ndarray | None = None,
                  encoding_of: Mapping[str, str] | None = None) -> dict[str, np.ndarray]:
    """Inverse of :func:`to_physical`: physical actions -> blocks in each resource's encoding (default
    ``linear``, the fixed policies' encoding)."""
    names = registry.names()
    enc = {r: encoding(r, params, learned=False) for r in names}
    enc.update(encoding_of or {})
    return {r: block_from_physical(r, actions[r], enc[r], params, mask) for r in names}


def idle_physical(resource: str, params: Params, mask: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """The physical value of ``resource`` at its idle action, ``[..., M]``: the zero action of its map for
    shares and powers (the equal split, or the α-weighted one), α = 1/2 for α (Fairness_All's)."""
    r = get_resource(resource)
    mask = np.asarray(mask, dtype=bool)
    if not r.per_mu:
        raise ValueError("the move has no per-slot idle action here (its effect outlives the slot)")
    if r.budget is None:
        return np.where(mask, r.fair_value, 0.0)
    weight = share_weight(alpha, mask, params) if encoding(resource, params) == "softmax" else mask.astype(np.float64)
    return _masked_softmax(np.zeros(mask.shape), weight) * r.budget_value(params)


def penalty(result: SlotResult, resources: Sequence[str], params: Params) -> np.ndarray:
    """Constraint penalty ``[K, V]`` ≥ 0 of an agent controlling ``resources``:
    ζ_ul (Σω_ul − 1)⁺, ζ_dl (Σω_dl − 1)⁺, ν (Σp − P_max)⁺, ξ h_v (C14), for the resources it controls."""
    total = np.zeros_like(result.cost)
    for name in resources:
        r = get_resource(name)
        if r.penalty_key is None:
            continue
        total = total + getattr(params.reward, r.penalty_key) * getattr(result, r.excess_field)
    return total
