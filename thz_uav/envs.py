"""Gymnasium and PettingZoo environments over one scenario of the simulator core (K = 1).

- :class:`MecUavEnv` (registered as ``thz_uav/MecUav-v0``): a single agent controls every resource of
  every UAV, so any SB3 algorithm runs on it out of the box.
- :class:`MecUavParallelEnv`: a PettingZoo ``ParallelEnv`` with one agent per (UAV, resource), named
  ``uav{v}_{resource}``, for users of other MARL libraries.

The lockstep coordinator of ``agents/`` does not use these wrappers: it steps the core directly with
K scenarios at once. They share its views (:mod:`thz_uav.views`), so observations, actions and
rewards are the same.
"""
from __future__ import annotations

import functools
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from thz_uav import resources as registry
from thz_uav import views
from thz_uav.rewards import RewardModel
from thz_uav.core import SimCore, SlotResult
from thz_uav.metrics import slot_metrics
from thz_uav.params import Params, load_params


def slot_info(result: SlotResult, params: Params, k: int = 0) -> dict[str, Any]:
    """Scalar metrics of scenario ``k`` in one slot (:func:`thz_uav.metrics.slot_metrics`), for ``info``."""
    return {name: float(value[k]) for name, value in slot_metrics(result, params).items()}


def _resolve_params(params: Params | None, overrides) -> Params:
    if params is None:
        return load_params("paper", overrides or {})
    return params.replace(**dict(overrides)) if overrides else params


RENDER_MODES = ["rgb_array", "ansi"]
"""What every env of this module draws: ``rgb_array`` (UAVs, MUs and associations seen from above) or ``ansi``."""


def _check_render_mode(render_mode: str | None) -> str | None:
    if render_mode not in (None, "human", *RENDER_MODES):
        raise ValueError(f"render_mode '{render_mode}' is not one of {RENDER_MODES} (or None)")
    return render_mode


def _render(core: SimCore, mode: str | None):
    if mode is not None and not core._reset_done:  # before the first reset: nothing to draw yet
        return "" if mode == "ansi" else np.full((400, 400, 3), 255, dtype=np.uint8)
    if mode == "ansi":
        return render_ansi(core)
    if mode == "rgb_array":
        return render_rgb(core)
    return None



class MecUavEnv(gym.Env):
    """MEC-UAV network, one agent controlling everything.

    **Description.** V UAVs at altitude H serve U static MUs over sub-THz links (SPEC.md). Each step is
    one slot of τ s: the agent sets every UAV's uplink and downlink shares, downlink powers, offloading
    ratios and move; the CPU frequencies come from P1.1; the step returns the network's reward.

    **Action space.** ``Box(−1, 1, (V · (4M + 2),))``: per UAV, in order, the blocks ``w_ul`` (M),
    ``w_dl`` (M), ``power`` (M), ``alpha`` (M), ``move`` (2), mapped as in :mod:`thz_uav.views` (the
    configured ``actions`` maps; under the binary α map an α entry above 0 offloads the MU).

    **Observation space.** ``Dict`` of the per-UAV views (:mod:`thz_uav.views`) stacked over UAVs and
    flattened to 1-D, so SB3's ``MultiInputPolicy`` takes it as is (reshape to recover the structure):

    ==========  ============  ==========================================================
    key         shape         content (all normalised to O(1)), UAV-major
    ==========  ============  ==========================================================
    ``uav``     (V·(2V+1),)   own position, others' relative positions, slot index n / N
    ``mus``     (V·M·5,)      per MU slot: relative position, distance, task size, C_min
    ``mu_mask`` (V·M,)        1 for a present MU, 0 for padding
    ==========  ============  ==========================================================

    **Reward.** Σ_v of the basis (``reward.basis``: Δ cost or −cost / scale) minus every penalty
    (budget excesses and the separation indicator); one agent of everything has no counterfactual credit.

    **Starting state.** MUs in V Gaussian clusters, each cluster served by a random UAV; UAVs uniform in
    the area at least L_min apart; task sizes U[D_min, D_max] per MU and slot. All from ``reset(seed)``.

    **Episode end.** Never terminated; truncated after N slots.

    **Arguments.** ``params`` (a :class:`~thz_uav.params.Params`, default the ``paper`` preset),
    ``overrides`` (dotted keys, e.g. ``{"scenario.num_mus": 20}``) and ``flat_observations`` (one ``Box``, the
    Dict's entries concatenated in its key order with the mask inside, for learners that take flat vectors;
    ``dict_observation_space`` is the Dict, :func:`gymnasium.spaces.unflatten` recovers it).
    """

    metadata = {"render_modes": RENDER_MODES, "render_fps": 1}

    def __init__(self, params: Params | None = None, overrides: dict | None = None, flat_observations: bool = False,
                 render_mode: str | None = None):
        self.params = _resolve_params(params, overrides)
        self.render_mode = _check_render_mode(render_mode)
        self.core = SimCore(self.params, num_scenarios=1)
        s = self.params.scenario
        per_uav = views.observation_space(self.params)
        self.dict_observation_space = spaces.Dict({
            key: spaces.Box(np.tile(box.low.reshape(-1), s.num_uavs), np.tile(box.high.reshape(-1), s.num_uavs),
                            dtype=np.float32)
            for key, box in per_uav.spaces.items()})
        self.flat_observations = bool(flat_observations)
        self.observation_space = _flat_or_dict(self.dict_observation_space, self.flat_observations)
        self._per_uav_actions = views.action_space(self.params, views.RESOURCES).shape[0]
        self.action_space = spaces.Box(-1.0, 1.0, shape=(s.num_uavs * self._per_uav_actions,), dtype=np.float32)
        self.rewards = RewardModel(self.params, {"network": views.RESOURCES})

    def _obs(self):
        obs = {k: v[0].reshape(-1) for k, v in views.observe(self.core).items()}
        return spaces.flatten(self.dict_observation_space, obs) if self.flat_observations else obs

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is None and self.core.episode < 0:
            seed = int(self.np_random.integers(2**63 - 1))
        self.core.reset(seed=seed)
        self.rewards.reset()
        return self._obs(), {}

    def step(self, action):
        V = self.params.scenario.num_uavs
        action = _finite_action(action, "action").reshape(1, V, self._per_uav_actions)
        blocks = views.split_action(action, views.RESOURCES, self.params)
        result = self.core.step(views.physical_actions(self.core, blocks))
        reward = self.rewards(result, blocks)[0]["network"]
        return self._obs(), float(reward.sum()), False, bool(result.truncated), slot_info(result, self.params)

    def render(self, mode: str | None = None):
        """``rgb_array`` or ``ansi`` (see :class:`MecUavParallelEnv`); ``mode`` overrides ``render_mode``."""
        return _render(self.core, _check_render_mode(mode) if mode is not None else self.render_mode)


def _flat_or_dict(space: spaces.Dict, flat: bool) -> spaces.Space:
    """``space`` itself, or with ``flat_observations`` one ``Box``: its entries concatenated in its key order (the
    mask inside), which :func:`gymnasium.spaces.unflatten` with the env's ``dict_observation_space`` undoes."""
    return spaces.flatten_space(space) if flat else space


def _finite_action(action, name: str) -> np.ndarray:
    """The action as float64; a NaN or infinite entry is the caller's bug, refused here with its position
    (the core itself maps non-finite actions to 0 for its internal callers, see :mod:`thz_uav.core`)."""
    arr = np.asarray(action, dtype=np.float64)
    bad = ~np.isfinite(arr)
    if bad.any():
        where = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{name} has a non-finite entry ({arr[where]} at index {where}); actions must be finite "
                         "numbers (a NaN usually means the policy diverged)")
    return arr


AGENT_TYPES = {r.name: r.agent_type for r in registry.BUILT_IN}
"""The agent type of each built-in resource under ``naming="resource"`` (a registered one's is its entry's
``agent_type``): ``<type>_<n>`` names with ``[a-z]+`` types, the form SuperSuit's ``agent_indicator_v0(type_only=True)``
and TorchRL's default grouping expect."""


def _agent_name(v: int, resource: str, naming: str = "uav") -> str:
    """``uav{v}_{resource}`` (default) or typed by resource, ``{type}_{v}`` (``alpha_0``, ``uplink_2``)."""
    return f"uav{v}_{resource}" if naming == "uav" else f"{registry.get(resource).agent_type}_{v}"


class MecUavParallelEnv(ParallelEnv):
    """PettingZoo ``ParallelEnv``: one agent per (UAV, resource), ``uav{v}_{resource}``.

    ``resources`` (default all five) are the agents' resources; the others follow ``others`` (default
    Fairness_All over them), e.g. ``resources=("alpha",)`` for three offloading agents of one type, which
    SuperSuit can share one policy over (``examples/supersuit_sb3.py``). ``flat_observations`` makes every
    observation one ``Box`` (the mask inside); ``box_actions`` makes every action space a ``Box(−1, 1)``, α's
    included (read as 1[a > 0] under the binary map, as its ``MultiBinary`` is): the form libraries with one
    default model per space type want (RLlib: :mod:`thz_uav.integrations.rllib`).

    Every agent of UAV v observes UAV v's view (:func:`thz_uav.views.observation_space`); its action is
    its resource's block (Box(−1, 1), M entries, or 2 for ``move``; ``MultiBinary(M)`` for α under the
    binary map); its reward is UAV v's reward of its resource (:class:`thz_uav.rewards.RewardModel`:
    the counterfactual gain or the basis, minus the penalty of its own resource, paper §IV-B). All agents are truncated after N slots.
    """

    metadata = {"render_modes": RENDER_MODES, "render_fps": 1, "name": "thz_uav_mec_uav_v0", "is_parallelizable": True}

    def __init__(self, params: Params | None = None, overrides: dict | None = None, render_mode: str | None = None,
                 max_cycles: int | None = None, naming: str = "uav", resources=None, others=None,
                 flat_observations: bool = False, box_actions: bool = False):
        if max_cycles is not None:  # PettingZoo's name for the episode length: the number of slots N
            overrides = {**(overrides or {}), "scenario.num_slots": int(max_cycles)}
        self.params = _resolve_params(params, overrides)
        self.core = SimCore(self.params, num_scenarios=1)
        self.render_mode = _check_render_mode(render_mode)
        if naming not in ("uav", "resource"):
            raise ValueError(f"naming '{naming}' is not 'uav' (uav0_alpha) or 'resource' (alpha_0, uplink_0)")
        self.naming = naming
        # the agents' resources; the others follow a fixed policy (default Fairness_All), as in the coordinator
        self.resources = views.check_resources(resources) if resources is not None else views.RESOURCES
        self._fixed = tuple(r for r in views.RESOURCES if r not in self.resources)
        if self._fixed:
            from thz_uav.baselines import fairness_all

            self.others = others if others is not None else fairness_all(self.params, self._fixed)
        self._encoding = {r: views.encoding(r, self.params, learned=r in self.resources) for r in views.RESOURCES}
        V = self.params.scenario.num_uavs
        self._names = {(v, r): _agent_name(v, r, naming) for v in range(V) for r in self.resources}
        self._of = {name: key for key, name in self._names.items()}  # name -> (uav, resource)
        self.possible_agents = list(self._names.values())
        self.agents: list[str] = []
        self._obs_space = views.observation_space(self.params)
        self.dict_observation_space = self._obs_space
        self.flat_observations = bool(flat_observations)
        self._agent_obs_space = _flat_or_dict(self._obs_space, self.flat_observations)
        # box_actions: α's MultiBinary(M) as Box(−1, 1) of M, read as 1[a > 0] under the binary map (the same meaning)
        self.box_actions = bool(box_actions)
        self._act_spaces = {r: views.action_space(self.params, (r,), learned=not self.box_actions) for r in views.RESOURCES}
        self.rewards = RewardModel(self.params, {r: (r,) for r in self.resources})
        self._np_random = None
        low = np.concatenate([np.broadcast_to(self._obs_space[k].low, (V, *self._obs_space[k].shape)).reshape(-1)
                              for k in self._obs_space.spaces])
        high = np.concatenate([np.broadcast_to(self._obs_space[k].high, (V, *self._obs_space[k].shape)).reshape(-1)
                               for k in self._obs_space.spaces])
        self.state_space = spaces.Box(low=low.astype(np.float32), high=high.astype(np.float32), dtype=np.float32)
        """Every UAV's view, concatenated (:meth:`state`)."""
        self._last_info = {k: 0.0 for k in slot_info_keys(self.params)}

    def group_map(self) -> dict[str, list[str]]:
        """One group per resource, its agents in UAV order (e.g. TorchRL's ``PettingZooWrapper(group_map=...)``;
        agents of one resource share spaces and may share a policy)."""
        return {r: [self._names[(v, r)] for v in range(self.params.scenario.num_uavs)] for r in self.resources}

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent: str) -> spaces.Space:
        return self._agent_obs_space

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent: str) -> spaces.Space:
        return self._act_spaces[self._of[agent][1]]

    def _observations(self) -> dict[str, dict[str, np.ndarray]]:
        obs = views.observe(self.core)
        out = {}
        for agent in self.agents:
            v = self._of[agent][0]
            out[agent] = {k: x[0, v].copy() for k, x in obs.items()}
            if self.flat_observations:
                out[agent] = spaces.flatten(self._obs_space, out[agent])
        return out

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is None and self.core.episode < 0:
            seed = int(np.random.SeedSequence().entropy % (2**63))
        self.core.reset(seed=seed)
        self.agents = list(self.possible_agents)
        self.rewards.reset()
        self._last_info = {k: 0.0 for k in self._last_info}
        # the same info keys as every step (metrics of the slot just simulated; 0 before the first), one dict per agent
        return self._observations(), {a: dict(self._last_info) for a in self.agents}

    def step(self, actions: dict[str, np.ndarray]):
        p = self.params
        V = p.scenario.num_uavs
        blocks = {}
        if self._fixed:  # the fixed policy's blocks, in its linear encoding
            rows = views.rows(views.observe(self.core))
            fixed = np.asarray(self.others.predict(rows)[0], dtype=np.float64).reshape(1, V, -1)
            blocks.update(views.split_action(fixed, self._fixed, p))
        for r in self.resources:
            size = views.resource_size(r, p)
            block = np.zeros((1, V, size))
            for v in range(V):
                name = self._names[(v, r)]
                if name in actions:
                    block[0, v] = _finite_action(actions[name], f"actions['{name}']").reshape(size)
                else:
                    block[0, v] = -1.0 if r != "move" else 0.0  # an absent agent allocates nothing, hovers
            blocks[r] = block
        result = self.core.step(views.physical_actions(self.core, blocks, self._encoding))
        per_resource = self.rewards(result, blocks, self._encoding)[0]  # once per agent resource, [1, V] each
        rewards, infos = {}, {}
        info = slot_info(result, p)
        self._last_info = info
        for agent in self.agents:
            v, r = self._of[agent]
            rewards[agent] = float(per_resource[r][0, v])
            infos[agent] = dict(info)  # each agent its own dict (wrappers write per-agent keys into it)
        truncated = bool(result.truncated)
        terminations = {a: False for a in self.agents}
        truncations = {a: truncated for a in self.agents}
        observations = self._observations()
        if truncated:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def render(self, mode: str | None = None):
        """``rgb_array``: UAVs, MUs and associations seen from above; ``ansi``: the same as text. ``mode`` (the old
        API's argument, which RLlib's PettingZoo wrapper passes) overrides the env's ``render_mode``."""
        return _render(self.core, _check_render_mode(mode) if mode is not None else self.render_mode)

    def close(self):
        pass

    def state(self) -> np.ndarray:
        obs = views.observe(self.core)  # in the order of the state space: the observation space's keys
        return np.concatenate([obs[k].reshape(-1) for k in self._obs_space.spaces]).astype(np.float32)


def slot_info_keys(params: Params) -> list[str]:
    """The keys of :func:`slot_info` (the per-slot metrics): :data:`~thz_uav.metrics.METRICS`, and under a dynamic
    network also :data:`~thz_uav.metrics.NETWORK_METRICS`, as :func:`thz_uav.metrics.slot_metrics` gives them."""
    from thz_uav.metrics import METRICS, NETWORK_METRICS
    from thz_uav.params import is_dynamic

    return list(METRICS) + (list(NETWORK_METRICS) if is_dynamic(params) else [])


def render_ansi(core: SimCore, k: int = 0) -> str:
    """One scenario's slot as text: each UAV's position, its MUs and their distances."""
    lines = [f"slot {core.slot} of {core.params.scenario.num_slots}"]
    for v in range(core.params.scenario.num_uavs):
        present = core.mu_mask[k, v]
        xy = core.uav_xy_m[k, v]
        mus = core.padded_mu_xy_m[k, v][present]
        d = np.sqrt(((mus - xy) ** 2).sum(axis=-1) + core.params.scenario.altitude_m ** 2) if len(mus) else np.zeros(0)
        lines.append(f"UAV {v} at ({xy[0]:7.1f}, {xy[1]:7.1f}) m serves {int(present.sum())} MUs"
                     + (f", {d.min():.1f}–{d.max():.1f} m away" if len(d) else ""))
    return "\n".join(lines)


def render_rgb(core: SimCore, k: int = 0, size_px: int = 400) -> np.ndarray:
    """One scenario's slot from above as an RGB array ``[size_px, size_px, 3]`` uint8: MUs as dots in their
    UAV's colour, a line from each UAV to each of its MUs, UAVs as triangles."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    side = core.params.scenario.area_side_m
    fig = plt.figure(figsize=(size_px / 100, size_px / 100), dpi=100)
    ax = fig.add_axes([0, 0, 1, 1])
    ax.set_xlim(0, side)
    ax.set_ylim(0, side)
    ax.set_axis_off()
    colours = plt.get_cmap("tab10")
    for v in range(core.params.scenario.num_uavs):
        present = core.mu_mask[k, v]
        mus = core.padded_mu_xy_m[k, v][present]
        xy = core.uav_xy_m[k, v]
        for m in mus:
            ax.plot([xy[0], m[0]], [xy[1], m[1]], color=colours(v), lw=0.5, alpha=0.4)
        ax.scatter(mus[:, 0], mus[:, 1], s=8, color=colours(v))
        ax.scatter([xy[0]], [xy[1]], s=80, marker="^", color=colours(v), edgecolors="black")
    fig.canvas.draw()
    image = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return image


def parallel_env(**kwargs) -> MecUavParallelEnv:
    """PettingZoo-style constructor: ``thz_uav.envs.parallel_env(overrides={...}, max_cycles=N, render_mode=...)``."""
    return MecUavParallelEnv(**kwargs)


def env(**kwargs):
    """The AEC form (PettingZoo's ``parallel_to_aec`` of :func:`parallel_env`), for tools that need one."""
    from pettingzoo.utils import parallel_to_aec

    return parallel_to_aec(parallel_env(**kwargs))




class MecUavResourceEnv(gym.Env):
    """One resource agent of the coordinator as a plain Gymnasium env (``thz_uav/MecUavResource-v0``).

    The agent sets ``resource`` (``w_ul``, ``w_dl``, ``power``, ``alpha`` or ``move``) of one UAV; every
    other decision, the same resource of the other UAVs included, comes from ``others`` (a policy of
    :mod:`thz_uav.baselines` with ``predict(obs_rows) -> (actions, state)`` over all five resources; default
    Fairness_All). The UAV is drawn per episode from the env's RNG, or given as ``reset(options={"uav": v})``.

    The spaces, observation and reward are the coordinator's for that agent: the observation is the UAV's
    row of :func:`thz_uav.views.observe` (raw, not normalised: wrap in SB3's ``VecNormalize`` if wanted),
    the action space :func:`thz_uav.views.action_space` with the configured maps, and the reward the
    agent's row of :class:`thz_uav.rewards.RewardModel` (counterfactual credit by default). So plain
    ``PPO("MultiInputPolicy", env).learn(...)`` trains one resource agent alone, and its model plugs into
    the coordinator as ``AgentSpec(name, (resource,), policy=model, learned_encoding=True)``.
    """

    metadata = {"render_modes": RENDER_MODES, "render_fps": 1}

    def __init__(self, resource: str = "alpha", others=None, params: Params | None = None, overrides=None,
                 flat_observations: bool = False, render_mode: str | None = None):
        super().__init__()
        self.params = _resolve_params(params, overrides)
        self.render_mode = _check_render_mode(render_mode)
        if resource not in views.RESOURCES:
            raise ValueError(f"unknown resource '{resource}'; choose from {', '.join(views.RESOURCES)}")
        self.resource = resource
        from thz_uav.baselines import fairness_all

        self.others = others if others is not None else fairness_all(self.params)
        self.core = SimCore(self.params, num_scenarios=1)
        self.rewards = RewardModel(self.params, {"agent": (resource,)})
        self.dict_observation_space = views.observation_space(self.params)
        self.flat_observations = bool(flat_observations)
        self.observation_space = _flat_or_dict(self.dict_observation_space, self.flat_observations)
        self.action_space = views.action_space(self.params, (resource,))
        self.uav = 0

    def _row(self):
        obs = views.rows(views.observe(self.core))
        row = {k: v[self.uav].astype(np.float32) for k, v in obs.items()}
        return spaces.flatten(self.dict_observation_space, row) if self.flat_observations else row

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.core.reset(seed=int(self.np_random.integers(2**63 - 1)))
        self.rewards.reset()
        V = self.params.scenario.num_uavs
        uav = (options or {}).get("uav")
        self.uav = int(self.np_random.integers(V)) if uav is None else int(uav)
        if not 0 <= self.uav < V:
            raise ValueError(f"options['uav'] = {uav} is not a UAV index in [0, {V})")
        return self._row(), {"uav": self.uav}

    def step(self, action):
        p, V = self.params, self.params.scenario.num_uavs
        size = views.resource_size(self.resource, p)
        mine = _finite_action(action, "action").reshape(size)
        linear = views.encodings(views.RESOURCES, p, learned=False)
        blocks = views.split_action(np.asarray(self.others.predict(views.rows(views.observe(self.core)))[0],
                                               dtype=np.float64).reshape(1, V, -1), views.RESOURCES, p)
        phys = views.physical_actions(self.core, blocks, linear)
        # the agent's block under the configured map, on its UAV's row only
        ours = dict(blocks, **{self.resource: np.broadcast_to(mine, (1, V, size)).copy()})
        learned = views.physical_actions(self.core, ours, {**linear, self.resource: views.encoding(self.resource, p)})
        values = np.array(phys[self.resource], dtype=np.float64)
        values[0, self.uav] = learned[self.resource][0, self.uav]
        phys = phys.replaced(self.resource, values)
        result = self.core.step(phys)
        applied = views.from_physical(phys, p, result.mu_mask)  # every block in the linear encoding
        reward = self.rewards(result, applied, linear)[0]["agent"][0, self.uav]
        info = slot_info(result, p)
        info["uav"] = self.uav
        return self._row(), float(reward), False, bool(result.truncated), info

    def render(self, mode: str | None = None):
        """``rgb_array`` or ``ansi`` of the whole network (see :class:`MecUavParallelEnv`); ``mode`` overrides
        ``render_mode``."""
        return _render(self.core, _check_render_mode(mode) if mode is not None else self.render_mode)
