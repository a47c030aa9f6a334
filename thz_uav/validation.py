"""Validation of the simulator parameters: every field's sign and plausible range (:data:`PLAUSIBLE`), every
switch's choices, and the fields that constrain each other, each failure a :class:`ConfigError` naming the key and
the fix."""
from __future__ import annotations

import math
from typing import Any

from thz_uav.config_io import ConfigError
from thz_uav.params import Params, ScenarioParams, is_dynamic


def _require(ok: bool, key: str, message: str) -> None:
    if not ok:
        raise ConfigError(f"{key}: {message}")


def max_mus_any_uav(scenario: ScenarioParams) -> int:
    """Most MUs one UAV can be given under the configured placement and association."""
    if scenario.association == "cluster" and scenario.placement == "clusters":
        return math.ceil(scenario.num_mus / scenario.num_uavs)
    return scenario.num_mus


PLAUSIBLE: dict[str, tuple[float, float]] = {
    "scenario.num_uavs": (1, 64), "scenario.num_mus": (1, 10_000), "scenario.max_mus_per_uav": (1, 1024),
    "scenario.num_slots": (1, 100_000), "scenario.slot_s": (1e-3, 3600.0), "scenario.area_side_m": (1.0, 1e5),
    "scenario.altitude_m": (1.0, 1e4), "scenario.cluster_std_m": (0.0, 1e5), "scenario.mu_speed_mps": (0.0, 100.0),
    "scenario.gm_memory": (0.0, 1.0), "scenario.gm_mean_speed_mps": (0.0, 100.0), "scenario.gm_speed_std_mps": (0.0, 100.0),
    "scenario.gm_heading_std_rad": (0.0, 10.0),
    "scenario.task_bits_min": (1.0, 1e13), "scenario.task_bits_max": (1.0, 1e13),
    "channel.bandwidth_ul_hz": (1e3, 1e13), "channel.bandwidth_dl_hz": (1e3, 1e13),
    "channel.noise_dbm_per_hz": (-230.0, -100.0), "channel.gain_ref_db": (-200.0, 60.0),
    "channel.absorption_per_m": (0.0, 10.0), "channel.power_ul_w": (1e-6, 100.0), "channel.power_dl_max_w": (1e-6, 1e3),
    "channel.rate_min_bps": (0.0, 1e13), "channel.rate_floor_bps": (1.0, 1e13),
    "compute.cycles_per_bit_mu": (1e-3, 1e4), "compute.cycles_per_bit_uav": (1e-3, 1e4),
    "compute.cpu_min_hz": (1e3, 1e12), "compute.cpu_mu_max_hz": (1e3, 1e12), "compute.cpu_uav_max_hz": (1e3, 1e13),
    "compute.capacitance_mu": (1e-35, 1e-20), "compute.capacitance_uav": (1e-35, 1e-20),
    "uav.speed_max_mps": (0.1, 200.0), "uav.separation_min_m": (0.0, 1e4), "uav.blade_power_w": (0.0, 1e5),
    "uav.induced_power_w": (0.0, 1e5), "uav.tip_speed_mps": (1.0, 1e3), "uav.induced_velocity_mps": (1e-2, 100.0),
    "uav.fuselage_drag_ratio": (0.0, 10.0), "uav.air_density_kg_per_m3": (1e-2, 10.0), "uav.rotor_solidity": (1e-3, 1.0),
    "uav.rotor_area_m2": (1e-3, 1e3), "uav.fixed_wing_c1": (0.0, 1e3), "uav.fixed_wing_c2": (0.0, 1e8),
    "uav.speed_floor_mps": (1e-3, 100.0), "uav.accel_max_mps2": (0.0, 1e3),
    "reward.cost_scale": (1e-6, 1e9), "reward.zeta_ul": (0.0, 1e9), "reward.zeta_dl": (0.0, 1e9),
    "reward.nu_per_w": (0.0, 1e9), "reward.xi": (0.0, 1e9), "actions.softmax_scale": (1e-3, 100.0), "actions.move_residual_scale": (1e-3, 1.0),
    "network.arrival_rate_per_slot": (0.0, 1e3), "network.mean_lifetime_slots": (0.0, 1e6),
    "network.handover_margin_m": (0.0, 1e5),
}
"""Plausible range of every physical field (SI units, inclusive), wide enough for any study we know of and
narrow enough that nothing overflows: outside it a value is refused unless its key is in
``checks.unbounded``."""


def _lookup(params: Any, key: str) -> Any:
    value = params
    for part in key.split("."):
        value = getattr(value, part)
    return value


def validate(params: Params) -> Params:
    """Check a :class:`Params` before anything runs; return it unchanged or raise :class:`ConfigError`."""
    _check_ranges(params)
    _check_choices(params)
    _check_consistency(params)
    return params


def _check_ranges(params: Params) -> None:
    """Every number positive, non-negative or finite as its field needs, and inside its plausible range."""
    s, ch, c, u, r = params.scenario, params.channel, params.compute, params.uav, params.reward
    positive = {
        "scenario.num_uavs": s.num_uavs, "scenario.num_mus": s.num_mus,
        "scenario.max_mus_per_uav": s.max_mus_per_uav, "scenario.num_slots": s.num_slots,
        "scenario.slot_s": s.slot_s, "scenario.area_side_m": s.area_side_m,
        "scenario.altitude_m": s.altitude_m, "scenario.task_bits_min": s.task_bits_min,
        "scenario.task_bits_max": s.task_bits_max,
        "channel.bandwidth_ul_hz": ch.bandwidth_ul_hz, "channel.bandwidth_dl_hz": ch.bandwidth_dl_hz,
        "channel.power_ul_w": ch.power_ul_w, "channel.power_dl_max_w": ch.power_dl_max_w,
        "channel.rate_min_bps": ch.rate_min_bps, "channel.rate_floor_bps": ch.rate_floor_bps,
        "compute.cycles_per_bit_mu": c.cycles_per_bit_mu, "compute.cycles_per_bit_uav": c.cycles_per_bit_uav,
        "compute.cpu_min_hz": c.cpu_min_hz, "compute.cpu_mu_max_hz": c.cpu_mu_max_hz,
        "compute.cpu_uav_max_hz": c.cpu_uav_max_hz, "compute.capacitance_mu": c.capacitance_mu,
        "compute.capacitance_uav": c.capacitance_uav, "compute.result_ratio": c.result_ratio,
        "uav.speed_max_mps": u.speed_max_mps, "uav.blade_power_w": u.blade_power_w,
        "uav.induced_power_w": u.induced_power_w, "uav.tip_speed_mps": u.tip_speed_mps,
        "uav.induced_velocity_mps": u.induced_velocity_mps, "uav.air_density_kg_per_m3": u.air_density_kg_per_m3,
        "uav.rotor_solidity": u.rotor_solidity, "uav.rotor_area_m2": u.rotor_area_m2,
        "uav.fixed_wing_c1": u.fixed_wing_c1, "uav.fixed_wing_c2": u.fixed_wing_c2,
        "uav.speed_floor_mps": u.speed_floor_mps, "reward.cost_scale": r.cost_scale,
        "actions.softmax_scale": params.actions.softmax_scale,
    }
    for key, value in positive.items():
        _require(math.isfinite(value) and value > 0, key, f"must be positive and finite, got {value}; set {key}=<positive value>")
    non_negative = {
        "scenario.cluster_std_m": s.cluster_std_m, "scenario.mu_speed_mps": s.mu_speed_mps,
        "channel.absorption_per_m": ch.absorption_per_m, "uav.separation_min_m": u.separation_min_m,
        "uav.fuselage_drag_ratio": u.fuselage_drag_ratio, "reward.zeta_ul": r.zeta_ul,
        "reward.zeta_dl": r.zeta_dl, "reward.nu_per_w": r.nu_per_w, "reward.xi": r.xi, "uav.accel_max_mps2": u.accel_max_mps2,
    }
    for key, value in non_negative.items():
        _require(math.isfinite(value) and value >= 0, key, f"must be ≥ 0 and finite, got {value}")
    for key, value in {"channel.noise_dbm_per_hz": ch.noise_dbm_per_hz, "channel.gain_ref_db": ch.gain_ref_db}.items():
        _require(math.isfinite(value), key, f"must be finite, got {value}")
    unknown = [k for k in params.checks.unbounded if k not in PLAUSIBLE]
    _require(not unknown, "checks.unbounded", f"{unknown} have no plausible range; choose from {', '.join(PLAUSIBLE)}")
    for key, (lo, hi) in PLAUSIBLE.items():
        value = _lookup(params, key)
        _require(key in params.checks.unbounded or lo <= value <= hi, key,
                 f"{value:g} is outside its plausible range [{lo:g}, {hi:g}]; if you mean it, also set "
                 f"checks.unbounded=[{key}]")


def _check_choices(params: Params) -> None:
    """Every switch one of its choices."""
    s, c, u, r = params.scenario, params.compute, params.uav, params.reward
    choices = {
        "scenario.placement": (s.placement, ("clusters", "uniform")),
        "scenario.association": (s.association, ("cluster", "nearest")),
        "scenario.mobility": (s.mobility, ("static", "random_walk", "gauss_markov")),
        "compute.delay_model": (c.delay_model, ("sequential", "parallel")),
        "compute.p11_solver": (c.p11_solver, ("exact", "cvxpy")),
        "uav.flight_model": (u.flight_model, ("rotary", "paper")),
        "reward.basis": (r.basis, ("delta", "utility")),
        "reward.credit": (r.credit, ("counterfactual", "shared")),
        "reward.move_credit": (r.move_credit, ("basis", "proxy", "team")),
        "reward.alpha_credit": (r.alpha_credit, ("auto", "per_mu", "slot")),
        "actions.budget": (params.actions.budget, ("softmax", "penalty")),
        "actions.share_weight": (params.actions.share_weight, ("equal", "offload")),
        "actions.alpha": (params.actions.alpha, ("auto", "binary", "box")),
        "actions.allocation": (params.actions.allocation, ("agents", "optimal")),
        "actions.move_frame": (params.actions.move_frame, ("world", "centroid", "orbit", "flight", "cruise")),
        "actions.move_centre": (params.actions.move_centre, ("own", "demand")),
        "observation.centre": (params.observation.centre, ("own", "frame")),
        "network.unserved_cost": (params.network.unserved_cost, ("local", "none")),
    }
    for key, (value, allowed) in choices.items():
        _require(value in allowed, key, f"'{value}' is not one of {', '.join(allowed)}")


def _check_consistency(params: Params) -> None:
    """The fields that constrain each other: MUs per UAV, the task and CPU ranges, η, L_min against the area."""
    s, c, u, o = params.scenario, params.compute, params.uav, params.objective
    _require(s.num_mus >= s.num_uavs, "scenario.num_mus",
             f"U = {s.num_mus} < V = {s.num_uavs}: every UAV needs at least one MU; raise scenario.num_mus or lower scenario.num_uavs")
    _require(s.association != "cluster" or s.placement == "clusters", "scenario.association",
             "'cluster' association needs scenario.placement=clusters; use scenario.association=nearest with uniform placement")
    if is_dynamic(params):  # a UAV holds at most M MUs; the initial U must fit (cluster: each cluster in its UAV)
        n = params.network
        _require(not n.handover or s.association == "nearest", "network.handover",
                 "handover re-associates MUs to the nearest UAV; set scenario.association=nearest (or network.handover=false)")
        fit = max_mus_any_uav(s) if s.association == "cluster" else math.ceil(s.num_mus / s.num_uavs)
        _require(s.max_mus_per_uav >= fit, "scenario.max_mus_per_uav",
                 f"M = {s.max_mus_per_uav} slots per UAV cannot hold the initial scenario.num_mus U = {s.num_mus} MUs on "
                 f"scenario.num_uavs V = {s.num_uavs} UAVs (association '{s.association}'); set scenario.max_mus_per_uav={fit} or more")
        need = s.max_mus_per_uav
    else:
        need = max_mus_any_uav(s)
        _require(s.max_mus_per_uav >= need, "scenario.max_mus_per_uav",
                 f"M = {s.max_mus_per_uav} is smaller than the {need} MUs one UAV can get "
                 f"(scenario.num_mus U = {s.num_mus}, scenario.num_uavs V = {s.num_uavs}, association '{s.association}'); set scenario.max_mus_per_uav={need} or more")
    _require(s.task_bits_min <= s.task_bits_max, "scenario.task_bits_min",
             f"{s.task_bits_min} > scenario.task_bits_max = {s.task_bits_max}; swap them")
    _require(c.cpu_min_hz <= c.cpu_mu_max_hz, "compute.cpu_min_hz",
             f"C_min = {c.cpu_min_hz} Hz exceeds compute.cpu_mu_max_hz = {c.cpu_mu_max_hz} Hz; lower it or raise the maximum")
    _require(need * c.cpu_min_hz <= c.cpu_uav_max_hz, "compute.cpu_uav_max_hz",
             f"a UAV may serve {need} MUs, which need {need} × C_min = {need * c.cpu_min_hz:.4g} Hz > C_v^max = "
             f"{c.cpu_uav_max_hz:.4g} Hz; raise compute.cpu_uav_max_hz to at least {need * c.cpu_min_hz:.4g} or lower compute.cpu_min_hz")
    _require(c.result_ratio <= 1, "compute.result_ratio", f"δ = {c.result_ratio} must lie in (0, 1]")
    _require(math.isfinite(o.eta) and 0.0 <= o.eta <= 1.0, "objective.eta", f"η = {o.eta} must lie in [0, 1]")
    _require(u.separation_min_m * 2 < s.area_side_m, "uav.separation_min_m",
             f"L_min = {u.separation_min_m} m does not fit the {s.area_side_m} m area; lower it")
    from thz_uav.views import alpha_map  # (views imports the core, which imports this module's package)

    _require(params.reward.alpha_credit != "per_mu" or alpha_map(params) == "binary", "reward.alpha_credit",
             "per_mu needs the binary α map, and actions.alpha resolves to box here; set actions.alpha=binary "
             "(or auto under compute.delay_model=sequential), or reward.alpha_credit=auto")
