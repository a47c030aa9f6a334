"""Frozen, documented parameters of the model, presets and ``key=value`` overrides.

Every physical value is in SI units and its unit is in its name (``_m``, ``_hz``, ``_w``, ``_bps``,
``_s``, ``_j``...). Dimensionless values say so in their docstring. Derived quantities are properties,
never stored, so they cannot go stale when a field is overridden.

A preset is a YAML file with one section per dataclass below (``thz_uav/configs/paper.yaml``). Load it with
:func:`load_params`, which applies dotted overrides such as ``channel.absorption_per_m=0.01`` and
validates the result before anything runs. Every error names the field and the fix.
"""
from __future__ import annotations

import importlib.resources
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

# the generic tooling, re-exported: the parameters' users import it from here
from thz_uav.config_io import (ConfigError, _field_types, _unknown_key, apply_overrides, dotted_keys,  # noqa: F401
                               from_dict, parse_overrides, read_yaml, to_dict)

from thz_uav.units import db_to_lin, dbm_per_hz_to_w_per_hz


@dataclass(frozen=True)
class ScenarioParams:
    """Geometry, population and episode of the scenario."""

    num_uavs: int = 3
    """V, number of MEC-UAVs (paper §V)."""
    num_mus: int = 50
    """U, number of mobile users (paper §V)."""
    max_mus_per_uav: int = 20
    """M, padded maximum of MUs per UAV in observations and actions."""
    num_slots: int = 100
    """N, slots per episode (Table II)."""
    slot_s: float = 1.0
    """τ, slot length in seconds, also the flight time per slot."""
    area_side_m: float = 500.0
    """Side of the square service area (the paper's "500 m²" read as 500 m × 500 m)."""
    altitude_m: float = 50.0
    """H, fixed UAV altitude."""
    placement: str = "clusters"
    """MU placement: ``clusters`` (V Gaussian clusters) or ``uniform``."""
    cluster_std_m: float = 60.0
    """σ_c, per-axis standard deviation of a Gaussian MU cluster."""
    association: str = "cluster"
    """``cluster``: each cluster served by one UAV chosen at random; ``nearest``: nearest UAV at reset."""
    mobility: str = "static"
    """MU mobility within an episode: ``static``, ``random_walk`` or ``gauss_markov`` (the Gauss–Markov model of
    the mobility literature, Liang & Haas 1999; see :mod:`thz_uav.network`)."""
    mu_speed_mps: float = 1.0
    """Per-axis standard deviation of the random-walk MU velocity (``mobility=random_walk``)."""
    gm_memory: float = 0.8
    """Gauss–Markov memory a ∈ [0, 1] (dimensionless): 0 is memoryless, 1 straight lines at constant speed."""
    gm_mean_speed_mps: float = 1.5
    """Gauss–Markov mean MU speed (pedestrian)."""
    gm_speed_std_mps: float = 0.5
    """Gauss–Markov standard deviation of the MU speed around its mean."""
    gm_heading_std_rad: float = 0.6
    """Gauss–Markov standard deviation of the heading around the MU's mean heading (drawn per MU)."""
    task_bits_min: float = 1e9
    """Lower end of the per-slot task size D_pre ~ U[min, max], in bits."""
    task_bits_max: float = 3e9
    """Upper end of the per-slot task size D_pre, in bits."""


@dataclass(frozen=True)
class ChannelParams:
    """Sub-THz links (Table II)."""

    bandwidth_ul_hz: float = 0.2e12
    """B_ul, uplink bandwidth of each UAV (orthogonal across UAVs)."""
    bandwidth_dl_hz: float = 0.2e12
    """B_dl, downlink bandwidth of each UAV."""
    noise_dbm_per_hz: float = -175.0
    """σ², noise power spectral density; noise power is ω B σ²."""
    gain_ref_db: float = -40.0
    """g0, channel gain at the 1 m reference distance (Table II's "h0 = −40 dBm")."""
    absorption_per_m: float = 0.005
    """a, molecular absorption coefficient."""
    power_ul_w: float = 0.5
    """p_ul, MU uplink transmit power."""
    power_dl_max_w: float = 5.0
    """P_max, UAV downlink power budget shared by its MUs (C9)."""
    rate_min_bps: float = 0.05e12
    """R_min, uplink and downlink rate floor for QoS (C3, C4)."""
    rate_floor_bps: float = 1e9
    """Delays and energies use max(R, rate_floor): a zero share or power with data to send costs
    D / rate_floor seconds (large, finite) instead of an infinite delay."""

    @property
    def noise_w_per_hz(self) -> float:
        return float(dbm_per_hz_to_w_per_hz(self.noise_dbm_per_hz))

    @property
    def gain_ref_lin(self) -> float:
        return float(db_to_lin(self.gain_ref_db))


@dataclass(frozen=True)
class ComputeParams:
    """Local and MEC computation, and the P1.1 solver."""

    cycles_per_bit_mu: float = 0.2
    """β_u, CPU cycles per bit at an MU."""
    cycles_per_bit_uav: float = 0.2
    """β_v, CPU cycles per bit at a UAV."""
    cpu_min_hz: float = 0.1e9
    """C_u^min, minimum CPU frequency for a task, local and at the UAV (C12, C13)."""
    cpu_mu_max_hz: float = 1e9
    """C_u^max, MU CPU maximum (C13)."""
    cpu_uav_max_hz: float = 20e9
    """C_v^max, UAV CPU budget shared by its MUs (C11)."""
    capacitance_mu: float = 1e-28
    """q_u, effective switched capacitance of an MU (J s² / cycle³ convention: E = q c² cycles)."""
    capacitance_uav: float = 1e-28
    """q_v, effective switched capacitance of a UAV."""
    result_ratio: float = 0.2
    """δ, size of the result over the size of the offloaded data (dimensionless, in (0, 1])."""
    delay_model: str = "sequential"
    """``sequential`` (paper: T = t_loc + t_ul + t_mec + t_dl) or ``parallel`` (T = max(t_loc, t_ul + t_mec + t_dl))."""
    p11_solver: str = "exact"
    """P1.1 solver: ``exact`` (closed form + KKT, for either delay model) or ``cvxpy`` (reference, slow)."""


@dataclass(frozen=True)
class UavParams:
    """UAV kinematics and flight energy."""

    speed_max_mps: float = 20.0
    """V_max, speed limit (C15)."""
    separation_min_m: float = 20.0
    """L_min, minimum UAV separation (C14)."""
    flight_model: str = "rotary"
    """``rotary`` (Zeng, Xu & Zhang 2019, default) or ``paper`` (the printed fixed-wing formula)."""
    blade_power_w: float = 79.86
    """P0, rotary-wing blade profile power in hover."""
    induced_power_w: float = 88.63
    """P_i, rotary-wing induced power in hover."""
    tip_speed_mps: float = 120.0
    """U_tip, rotor blade tip speed."""
    induced_velocity_mps: float = 4.03
    """v0, mean rotor induced velocity in hover."""
    fuselage_drag_ratio: float = 0.6
    """d0, fuselage drag ratio (dimensionless)."""
    air_density_kg_per_m3: float = 1.225
    """ρ, air density."""
    rotor_solidity: float = 0.05
    """s, rotor solidity (dimensionless)."""
    rotor_area_m2: float = 0.503
    """A, rotor disc area."""
    fixed_wing_c1: float = 9.26e-4
    """c1 of the printed model E = τ v (c1 v² + c2 / v²), in kg/m."""
    fixed_wing_c2: float = 2250.0
    """c2 of the printed model, in kg m³/s⁴."""
    speed_floor_mps: float = 1.0
    """Speed floor of the printed model, which is infinite at v = 0."""
    accel_max_mps2: float = 0.0
    """a_max, UAV acceleration limit: |v(n) − v(n−1)| ≤ a_max τ, applied before the speed limit (0: no
    limit). The energy model has no acceleration term; with this limit no path reverses for free."""


@dataclass(frozen=True)
class ObjectiveParams:
    """The objective of P1: c_v = η E_v + (1 − η) Σ_u T_u."""

    eta: float = 0.05
    """η ∈ [0, 1], weight of energy (J) against delay (s)."""


@dataclass(frozen=True)
class RewardParams:
    """Per-agent rewards (paper §IV-B, sign fixed so that lower cost is rewarded)."""

    basis: str = "utility"
    """``utility``: −c_v(n) / cost_scale (default, trains better); ``delta``: c_v(n−1) − c_v(n) (the paper's;
    0 at the first slot)."""
    cost_scale: float = 10.0
    """Divisor of the cost in the ``utility`` basis."""
    zeta_ul: float = 1.0
    """ζ_ul, penalty per unit of uplink share in excess of 1."""
    zeta_dl: float = 1.0
    """ζ_dl, penalty per unit of downlink share in excess of 1."""
    nu_per_w: float = 1.0
    """ν, penalty per watt of downlink power in excess of P_max."""
    xi: float = 1.0
    """ξ, penalty of the trajectory agent when its UAV is closer than L_min to another (C14)."""
    move_credit: str = "basis"
    """Reward of an agent that moves a UAV and controls nothing else: ``basis`` (the shared basis) or
    ``proxy`` (ours): −(η E_fly + c_MU^idle(the UAV where it is) − c_MU^idle(the UAV at its MUs' centroid)) /
    cost_scale, where c_MU^idle is the MU part of the cost under the idle allocations (equal shares and
    powers, α = 1/2) on the same tasks; the other agents' exploration and the task sizes leave its signal,
    and the subtracted term depends on the tasks only, not on any action; or ``team`` (ours): the basis averaged
    over the scenario's UAVs, the same for each, so that no UAV gains by shedding its MUs onto another (which
    per-UAV costs reward under nearest association with handover)."""
    credit: str = "counterfactual"
    """``counterfactual`` (ours, default): an agent of per-MU resources (shares, power, α) is rewarded with
    (c_v with its own resources at their idle action − c_v) / cost_scale, the same slot re-evaluated, which
    removes the other agents' and the tasks' noise from its signal; the trajectory agent (whose moves
    shape later slots) keeps the basis. ``shared``: every agent gets the basis (the paper's)."""
    alpha_credit: str = "auto"
    """How the learned α is credited in the coordinator's PPO update: ``slot`` (one advantage per UAV and slot,
    from its reward, as every agent), ``per_mu`` (ours, binary α only): one advantage per MU, the exact one of MU
    u's choice given the slot and every other choice, (1 − π(α_u)) (c_v with α_u flipped − c_v) / cost_scale (α
    acts on its own slot only, so no critic and no discounting enter it;
    :meth:`thz_uav.rewards.RewardModel.alpha_flip_gain`, :mod:`agents.mu_credit`), or ``auto``: ``per_mu`` under
    the binary α map, ``slot`` under the box one. The agent's reward (and the single-agent env's) is the same
    under each."""


@dataclass(frozen=True)
class ObservationParams:
    """What the agents observe beyond the paper's features (see :mod:`thz_uav.views`)."""

    motion: bool = True
    """Add the centroid of the UAV's MUs relative to it and its velocity of the last slot to the ``uav``
    features (ours; the paper's observation has neither, and under ``uav.accel_max_mps2`` the velocity is
    part of the state)."""

    mu_count: bool = True
    """Add the number of the UAV's MUs over M to the ``uav`` features (ours). The set encoder's masked-mean
    context cannot count its MUs otherwise, and the cost-optimal α depends on that count (the UAV's CPU per MU).
    With the per-MU α credit it is worth 1.1 % in the dynamic network (3 seeds; under the per-UAV credit it was
    worth nothing)."""

    centre: str = "own"
    """The centre in the ``uav`` features under ``motion``: ``own``, the centroid of the UAV's present MUs; or
    ``frame`` (ours), the centre the move frame flies around (:func:`thz_uav.views.frame_offset_m`), which differs
    from the own centroid only under ``actions.move_centre=demand`` while MUs churn, when an MU is blocked or the
    UAV has none. Elsewhere the two are the same observation."""


@dataclass(frozen=True)
class ActionParams:
    """How an agent's Box(−1, 1) action becomes physics (see :mod:`thz_uav.views`)."""

    budget: str = "softmax"
    """Shares and powers: ``softmax`` (ours, default): a masked softmax over the UAV's present MUs with
    logits ``softmax_scale · a``, feasible by construction, the zero action is the equal split and an
    action at −1 gives the MU nothing; ``penalty`` (the paper's): x = (a + 1)/2 of the budget per MU,
    sums over budget scaled back by the core and penalised."""
    softmax_scale: float = 3.0
    """Logit per unit of action in the ``softmax`` map (shares of two MUs differ at most e^{2·scale}-fold)."""
    share_weight: str = "offload"
    """``equal``: the softmax is taken over the present MUs; ``offload``: each MU's weight is also
    multiplied by its α of the slot, so the zero action splits the budget equally among the offloaders
    (all MUs alike when none offloads)."""
    move_frame: str = "cruise"
    """The learned move's axes: ``world`` (Δx, Δy) = a · V_max τ (the paper's), or ``centroid`` (ours): a = (radial,
    tangential) components along and across the direction from the UAV to its MUs' centroid, so flying to the
    MUs and circling them are constant actions (a UAV at the centroid uses the x axis); or ``orbit`` (ours): the
    centroid frame's displacement added to the economical orbit's step
    (:func:`thz_uav.mobility.orbit_step_m`), so the zero action flies the orbit Fairness_All-on-the-orbit and the
    optimisation reference fly, and the move agent starts where the flight power is lowest instead of at hover;
    or ``flight`` (ours): the same residual on the economical flight (:func:`thz_uav.trajectory.economical_step_m`: the
    flight model's least-power speed all the way, no V_max approach, then the tightest circle the chord and the
    acceleration limit allow), the flight the trajectory-optimising reference converges to; or ``cruise`` (ours, the
    default): the same at exactly v* every slot (:func:`thz_uav.trajectory.cruise_step_m`), so that a centroid that jumps or
    drifts (churn, handover, MU mobility) makes the zero action neither sprint nor slow down."""
    move_centre: str = "demand"
    """The centre the ``orbit``, ``flight`` and ``cruise`` frames fly around: ``own``, the centroid of the UAV's present
    MUs; or ``demand`` (ours, the default): where MUs arrive, leave or hand over, that centroid with the MUs refused
    for capacity (blocked, still present) added to the nearest UAV that has a free slot, and for a UAV with nothing
    to serve the centroid of the network's MUs (:func:`thz_uav.views.frame_offset_m`). Where nobody is blocked and
    every UAV has MUs the two are the same, and in a network without churn ``demand`` is ``own``
    (:func:`effective`)."""
    move_residual_scale: float = 0.25
    """Under the ``orbit``, ``flight`` and ``cruise`` frames, the residual's largest displacement as a fraction of V_max τ
    (1: a residual can reach any move; smaller: the frame's step carries the path and the residual trims it; the
    default 0.25 lets the residual move a UAV at most V_max τ / 4 off the frame's step)."""
    allocation: str = "agents"
    """``agents``: the shares and powers are the agents' actions; ``optimal`` (the hybrid ``rmappo_opt``):
    the core solves them each slot for the slot's α and geometry (:func:`thz_uav.allocation.allocate_given_alpha`),
    as P1.1 solves the CPU frequencies, and ignores those actions."""
    alpha: str = "auto"
    """Offloading: ``binary`` α ∈ {0, 1} (a MultiBinary Bernoulli policy for an agent of α alone, a
    threshold at 0 inside a combined Box); ``box`` α = (a + 1)/2 (the paper's); ``auto``: binary under
    the sequential delay model (whose optimal α per MU is 0 or 1), box under the parallel one."""


@dataclass(frozen=True)
class NetworkParams:
    """The dynamic network (ours, beyond the paper; all off in the ``paper`` preset, on in ``dynamic``)."""

    arrival_rate_per_slot: float = 0.0
    """λ, mean of the Poisson number of MUs arriving per slot network-wide (0: no arrivals). Arrivals are
    placed by ``scenario.placement`` and join their cluster's UAV (``association=cluster``) or the nearest
    UAV (``nearest``); one beyond that UAV's M MUs is blocked, counted, and does not retry."""
    mean_lifetime_slots: float = 0.0
    """Mean of each MU's geometric lifetime in slots (0: MUs never leave). λ × this is the steady-state
    population."""
    handover: bool = False
    """Re-associate every slot under ``scenario.association=nearest``: an MU hands over when another UAV
    (with a free slot) is closer than its own by more than ``handover_margin_m``."""
    handover_margin_m: float = 10.0
    """Hysteresis margin of the handover, in metres of horizontal distance."""
    unserved_cost: str = "local"
    """What an MU the network could not serve (a blocked arrival, present until its lifetime ends) costs:
    ``local`` (default): it computes each task itself at its optimal local frequency (α = 0), and that cost
    counts to the UAV that refused it, so that blocking never lowers the objective; ``none``: nothing
    (unserved MUs are free, which a learner exploits by blocking arrivals)."""


LEGACY_PARAMS = {"network": {"unserved_cost": "none"}, "actions": {"move_centre": "own"}}
"""What parameters written before a key existed ran with, where that differs from today's default (the
objective priced unserved MUs at nothing): checkpoints and run folders are resumed and evaluated as they ran."""


def with_legacy(data: Mapping[str, Any], legacy: Mapping[str, Mapping[str, Any]] = LEGACY_PARAMS) -> dict:
    """``data`` (a params or run-config dict read back) with the keys it lacks taken from ``legacy``, section by
    section: what it ran with before those keys existed."""
    data = dict(data)
    for section, keys in legacy.items():
        data[section] = {**keys, **dict(data.get(section) or {})}
    return data


def effective(params: "Params") -> "Params":
    """``params`` with the keys that cannot act at their defaults (the ``network`` section of a static network,
    ``actions.move_centre`` where no MU arrives, leaves or hands over, ``observation.centre`` where the frame's
    centre is the own centroid): two parameter sets that simulate the same thing compare equal (checkpoints,
    cached grid jobs)."""
    if not churns(params):  # the move frame's centre is the own centroid whatever actions.move_centre says
        params = replace(params, actions=replace(params.actions, move_centre=ActionParams().move_centre))
    if not churns(params) or params.actions.move_centre == "own":  # the frame's centre is the own centroid
        params = replace(params, observation=replace(params.observation, centre=ObservationParams().centre))
    if is_dynamic(params):
        return params
    return replace(params, network=NetworkParams())


def churns(params: "Params") -> bool:
    """True when a UAV's set of MUs can change within an episode: MUs arrive, leave or hand over."""
    n = params.network
    return n.arrival_rate_per_slot > 0 or n.mean_lifetime_slots > 0 or n.handover


def is_dynamic(params: "Params") -> bool:
    """True when the MU set or its association can change within an episode, or the MUs move by
    Gauss–Markov: the simulator then updates its MU slots every slot (:mod:`thz_uav.network`)."""
    n = params.network
    return (n.arrival_rate_per_slot > 0 or n.mean_lifetime_slots > 0 or n.handover
            or params.scenario.mobility == "gauss_markov")


def num_mus_min_problem(params: "Params", num_mus_min) -> str | None:
    """What is wrong with a range of network sizes [num_mus_min, scenario.num_mus] for ``params`` (None: nothing)."""
    if num_mus_min is None:
        return None
    U = params.scenario.num_mus
    if isinstance(num_mus_min, bool) or not isinstance(num_mus_min, int) or not 1 <= num_mus_min <= U:
        return (f"must be an integer in [1, scenario.num_mus = {U}] (the largest network, whose M slots the agents "
                f"get), got {num_mus_min!r}")
    if is_dynamic(params):
        return ("draws the size of a static network; this one is dynamic (churn, handover or Gauss–Markov MUs), and "
                "its size follows its arrivals and departures (network.arrival_rate_per_slot): leave it unset")
    return None


@dataclass(frozen=True)
class ChecksParams:
    """Sanity bounds of the configuration (see :data:`PLAUSIBLE`)."""

    unbounded: tuple[str, ...] = ()
    """Keys allowed outside their plausible range (e.g. ``[channel.gain_ref_db]``): an explicit opt-in for a
    study that needs an extreme value; every other field must lie in its range of :data:`PLAUSIBLE`."""


@dataclass(frozen=True)
class Params:
    """Everything the simulator needs; one section per group."""

    scenario: ScenarioParams = field(default_factory=ScenarioParams)
    channel: ChannelParams = field(default_factory=ChannelParams)
    compute: ComputeParams = field(default_factory=ComputeParams)
    uav: UavParams = field(default_factory=UavParams)
    objective: ObjectiveParams = field(default_factory=ObjectiveParams)
    reward: RewardParams = field(default_factory=RewardParams)
    actions: ActionParams = field(default_factory=ActionParams)
    observation: ObservationParams = field(default_factory=ObservationParams)
    network: NetworkParams = field(default_factory=NetworkParams)
    checks: ChecksParams = field(default_factory=ChecksParams)

    def replace(self, **overrides: Any) -> "Params":
        """Copy with dotted overrides, validated: ``p.replace(**{"scenario.num_mus": 20})``."""
        return validate(apply_overrides(self, overrides))

    def to_dict(self) -> dict:
        return to_dict(self)


# Validation lives in thz_uav.validation (it reads the dataclasses above); its names are re-exported here.
from thz_uav.validation import PLAUSIBLE, max_mus_any_uav, validate  # noqa: E402,F401


# ---------------------------------------------------------------------------------------------
# Presets
# ---------------------------------------------------------------------------------------------

CONFIG_DIR = Path(str(importlib.resources.files("thz_uav") / "configs"))
"""Where the shipped presets live: ``thz_uav/configs/``, package data, so that every kind of install (editable,
wheel, sdist) finds them."""


RUN_SECTIONS = ("seed", "train", "eval")
"""Top-level preset sections that belong to the training run, not the simulator (read by ``agents``)."""


def preset_path(name_or_path: str | Path) -> Path:
    """``"paper"`` -> ``thz_uav/configs/paper.yaml``; a path is returned as is (it must exist)."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml"):
        if not path.exists():
            raise ConfigError(f"config file '{path}' does not exist")
        return path
    candidate = CONFIG_DIR / f"{name_or_path}.yaml"
    if not candidate.exists():
        names = sorted(p.stem for p in CONFIG_DIR.glob("*.yaml"))
        raise ConfigError(f"no preset named '{name_or_path}'; available: {', '.join(names)} (or give a .yaml path)")
    return candidate


def read_preset(name_or_path: str | Path, _seen: tuple[Path, ...] = ()) -> dict:
    """A preset's sections as a dict. A preset may start from another one with ``extends: <name or path>``:
    the base's sections are read first and the preset's keys replace theirs, section by section
    (``configs/dynamic.yaml`` extends ``paper``)."""
    path = preset_path(name_or_path)
    if path.resolve() in _seen:
        raise ConfigError(f"{path}: 'extends' loops back to a preset already read ({', '.join(map(str, _seen))})")
    data = read_yaml(path)
    base_name = data.pop("extends", None)
    if base_name is None:
        return data
    if not isinstance(base_name, str):
        raise ConfigError(f"{path}: extends: expected a preset name or path, got {base_name!r}")
    base_ref = Path(base_name)
    if base_ref.suffix in (".yaml", ".yml") and not base_ref.is_absolute():
        base_ref = path.parent / base_ref  # relative to the extending file
    merged = read_preset(base_ref if base_ref.suffix in (".yaml", ".yml") else base_name, _seen + (path.resolve(),))
    for section, body in data.items():
        if isinstance(body, dict) and isinstance(merged.get(section), dict):
            merged[section] = {**merged[section], **body}
        else:
            merged[section] = body
    return merged


def load_params(preset: str | Path = "paper", overrides: Mapping[str, Any] | Sequence[str] = ()) -> Params:
    """Load a preset (name or path), apply overrides (dict or ``key=value`` strings), validate."""
    data = read_preset(preset)
    params = from_dict(Params, {k: v for k, v in data.items() if k in _field_types(Params)})
    unknown = [k for k in data if k not in _field_types(Params) and k not in RUN_SECTIONS]
    if unknown:
        raise _unknown_key(unknown[0], Params)
    if not isinstance(overrides, Mapping):
        overrides = parse_overrides(list(overrides))
    return validate(apply_overrides(params, overrides))
