"""UAV flight energy per slot: the rotary-wing model (default) and the paper's printed formula."""
from __future__ import annotations

import numpy as np


def rotary_power_w(speed_mps, blade_power_w=79.86, induced_power_w=88.63, tip_speed_mps=120.0,
                   induced_velocity_mps=4.03, fuselage_drag_ratio=0.6, air_density_kg_per_m3=1.225,
                   rotor_solidity=0.05, rotor_area_m2=0.503):
    r"""Rotary-wing propulsion power (Zeng, Xu & Zhang 2019, eq. 12):

    .. math:: P(v) = P_0\left(1 + \frac{3 v^2}{U_{tip}^2}\right)
              + P_i\left(\sqrt{1 + \frac{v^4}{4 v_0^4}} - \frac{v^2}{2 v_0^2}\right)^{1/2}
              + \tfrac12 d_0 \rho s A v^3

    speed_mps: [...] v ≥ 0 in m/s. Returns [...] in W; P(0) = P_0 + P_i ≈ 168.5 W (hover).
    The induced term is written as v0² / sqrt(...) form-equivalently to avoid cancellation at high v.
    """
    v = np.maximum(np.asarray(speed_mps, dtype=np.float64), 0.0)
    ratio = v**2 / (2.0 * induced_velocity_mps**2)
    # sqrt(1 + r²) − r  ==  1 / (sqrt(1 + r²) + r): stable for large r.
    induced = induced_power_w * np.sqrt(1.0 / (np.sqrt(1.0 + ratio**2) + ratio))
    blade = blade_power_w * (1.0 + 3.0 * v**2 / tip_speed_mps**2)
    parasite = 0.5 * fuselage_drag_ratio * air_density_kg_per_m3 * rotor_solidity * rotor_area_m2 * v**3
    return blade + induced + parasite


def rotary_flight_energy_j(speed_mps, slot_s, **coefficients):
    r"""Rotary-wing flight energy of one slot, :math:`E_{fly} = \tau P(v)` in J (v held over the slot)."""
    return slot_s * rotary_power_w(speed_mps, **coefficients)


def paper_flight_energy_j(speed_mps, slot_s, c1=9.26e-4, c2=2250.0, speed_floor_mps=1.0):
    r"""The paper's printed flight energy :math:`E_{fly} = \tau v (c_1 v^2 + c_2 / v^2)` (Zeng & Zhang 2017,
    fixed-wing), with v floored at ``speed_floor_mps`` so that hovering (v = 0) stays finite. Returns J.
    """
    v = np.maximum(np.asarray(speed_mps, dtype=np.float64), speed_floor_mps)
    return slot_s * v * (c1 * v**2 + c2 / v**2)


def flight_energy_j(speed_mps, uav_params, slot_s):
    """Flight energy of one slot under ``uav_params.flight_model`` (``rotary`` or ``paper``)."""
    u = uav_params
    if u.flight_model == "rotary":
        return rotary_flight_energy_j(
            speed_mps, slot_s, blade_power_w=u.blade_power_w, induced_power_w=u.induced_power_w,
            tip_speed_mps=u.tip_speed_mps, induced_velocity_mps=u.induced_velocity_mps,
            fuselage_drag_ratio=u.fuselage_drag_ratio, air_density_kg_per_m3=u.air_density_kg_per_m3,
            rotor_solidity=u.rotor_solidity, rotor_area_m2=u.rotor_area_m2)
    if u.flight_model == "paper":
        return paper_flight_energy_j(speed_mps, slot_s, u.fixed_wing_c1, u.fixed_wing_c2, u.speed_floor_mps)
    raise ValueError(f"uav.flight_model '{u.flight_model}' is not 'rotary' or 'paper'")


def economical_speed_mps(uav_params, slot_s: float = 1.0) -> float:
    r"""The speed in [0, V_max] that minimises the flight power, :math:`\arg\min_v E_{fly}(v)/\tau`.

    Golden-section search on the (unimodal) power curve after a grid of 201 speeds; ≈ 10.2 m/s for the
    rotary model of the paper preset (126 W against 168.5 W hovering), V_max for the printed model.
    """
    v_max = float(uav_params.speed_max_mps)
    grid = np.linspace(0.0, v_max, 201)
    power = flight_energy_j(grid, uav_params, slot_s)
    i = int(np.argmin(power))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    ratio = (np.sqrt(5.0) - 1.0) / 2.0
    for _ in range(60):
        a, b = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
        if flight_energy_j(a, uav_params, slot_s) <= flight_energy_j(b, uav_params, slot_s):
            hi = b
        else:
            lo = a
    return float(0.5 * (lo + hi))
