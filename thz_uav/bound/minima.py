"""The bound's certified minima: the least flight power and energy a UAV can reach, and each MU's least cost per
bit of the shares, the power and the CPU (see :mod:`thz_uav.bound`)."""
from __future__ import annotations

import math

import numpy as np

from thz_uav.p11.common import local_cpu_hz
from thz_uav.params import Params

FLOAT_MARGIN = 1e-9
"""Relative margin taken off the final bound to cover float64 rounding in its computation."""

_LN2 = math.log(2.0)
_SERIES = 1e-3
"""Below this SNR, ln(1 + x) − x / (1 + x) is evaluated by its series (no cancellation)."""


# ---------------------------------------------------------------------------------------------
# 1. Flight
# ---------------------------------------------------------------------------------------------

def _power_parts_w(speed_mps, u):
    """(non-decreasing part, non-increasing part) of the flight power P(v) in W, P = sum of the two (``[...]``)."""
    v = np.maximum(np.asarray(speed_mps, dtype=np.float64), 0.0)
    if u.flight_model == "rotary":
        ratio = v**2 / (2.0 * u.induced_velocity_mps**2)
        induced = u.induced_power_w * np.sqrt(1.0 / (np.sqrt(1.0 + ratio**2) + ratio))
        blade = u.blade_power_w * (1.0 + 3.0 * v**2 / u.tip_speed_mps**2)
        parasite = 0.5 * u.fuselage_drag_ratio * u.air_density_kg_per_m3 * u.rotor_solidity * u.rotor_area_m2 * v**3
        return blade + parasite, induced
    if u.flight_model == "paper":
        v = np.maximum(v, u.speed_floor_mps)
        return u.fixed_wing_c1 * v**3, u.fixed_wing_c2 / v
    raise ValueError(f"uav.flight_model '{u.flight_model}' is not 'rotary' or 'paper'")


def min_flight_power_lb_w(uav_params, speed_cap_mps: float, points: int = 20_001) -> float:
    r"""A lower bound of :math:`\min_{0 \le v \le \bar v} P(v)` in W, P the flight power of ``uav_params``
    (:func:`thz_uav.energy.flight_energy_j` / τ), by the monotone split P = P_inc + P_dec on a grid of
    ``points`` speeds: :math:`\min_j P_{inc}(v_j) + P_{dec}(v_{j+1})` (valid on every grid), each interval whose
    bound lies below the grid's best value cut into 200 more."""
    cap = max(float(speed_cap_mps), 0.0)
    lo = 0.0
    if uav_params.flight_model == "paper":  # constant below the speed floor
        lo = min(uav_params.speed_floor_mps, cap)
    if cap <= lo:
        return float(np.sum(_power_parts_w(cap, uav_params)))
    grid = np.linspace(lo, cap, points)
    inc, dec = _power_parts_w(grid, uav_params)
    coarse = inc[:-1] + dec[1:]
    # refine every interval whose bound is below the best value on the grid (an upper bound of the minimum); the
    # others already bound the minimum from above it
    todo = np.flatnonzero(coarse < np.min(inc + dec))
    if todo.size == 0:
        return float(coarse.min())
    t = np.linspace(0.0, 1.0, 201)
    fine = grid[todo, None] + (grid[todo + 1] - grid[todo])[:, None] * t
    inc_f, dec_f = _power_parts_w(fine, uav_params)
    coarse[todo] = np.inf
    return float(min(coarse.min(), np.min(inc_f[:, :-1] + dec_f[:, 1:])))


def speed_caps_mps(params: Params) -> np.ndarray:
    """Largest possible speed in each slot ``[N]`` in m/s: V_max, or min(V_max, (n + 1) a_max τ) under an
    acceleration limit (the UAVs start at rest)."""
    s, u = params.scenario, params.uav
    n = np.arange(s.num_slots)
    if u.accel_max_mps2 > 0:
        return np.minimum(u.speed_max_mps, (n + 1) * u.accel_max_mps2 * s.slot_s)
    return np.full(s.num_slots, float(u.speed_max_mps))


def reach_radius_m(params: Params) -> np.ndarray:
    """Radius ``[N]`` in m of the disc around its start a UAV can be in when slot n's rates are computed
    (after n + 1 moves): the cumulative sum of the per-slot displacement caps (speed cap × τ)."""
    return np.cumsum(speed_caps_mps(params) * params.scenario.slot_s)


def flight_energy_lb_j(params: Params) -> np.ndarray:
    """Lower bound ``[N]`` in J of one UAV's flight energy in each slot: τ min_{v ≤ v̄_n} P(v)."""
    caps = speed_caps_mps(params)
    cache = {c: min_flight_power_lb_w(params.uav, c) for c in np.unique(caps)}
    return params.scenario.slot_s * np.array([cache[c] for c in caps])


# ---------------------------------------------------------------------------------------------
# 3. The per-MU subproblems (per bit)
# ---------------------------------------------------------------------------------------------

def _share_phi(weight, snr_full, nu, bandwidth_hz, share):
    r"""φ(ω) = a / R(ω) + ν ω and φ'(ω), R(ω) = ω B log2(1 + k/ω) (k: SNR with the whole band)."""
    x = snr_full / share
    rate = share * bandwidth_hz * np.log1p(x) / _LN2
    small = x < _SERIES
    xs = np.where(small, x, 0.0)
    xl = np.where(small, 1.0, x)
    # R'(ω) = B (ln(1 + x) − x / (1 + x)) / ln 2, by its series for small x
    num = np.where(small, xs * xs * (0.5 + xs * (-2.0 / 3.0 + xs * (0.75 - 0.8 * xs))), np.log1p(xl) - xl / (1.0 + xl))
    drate = bandwidth_hz * num / _LN2
    phi = weight / rate + nu * share
    dphi = -weight * drate / (rate * rate) + nu
    return phi, dphi


def share_min_lb(weight, snr_full, nu, bandwidth_hz: float, share_min: float = 1e-12, iters: int = 24):
    r"""A lower bound of :math:`\min_{0 < \omega \le 1} a / R(\omega) + \nu \omega`, R(ω) = ω B log2(1 + k/ω).

    weight a ``[...]`` ≥ 0 (cost per bit·bit/s), snr_full k ``[...]`` > 0 (SNR with the whole band), nu ν
    ``[...]`` ≥ 0 (price per unit share), broadcast together. Convex in ω (1/R is convex); bisection on the
    sign of φ' in ln ω on [ln share_min, 0], then the tangent certificate of the final bracket
    (:func:`_bracket_certificate`: φ(ω) ≥ φ(y) + φ'(y)(ω − y) at its ends and middle). Returns ``[...]`` ≥ 0.
    """
    a, k, nu = np.broadcast_arrays(np.asarray(weight, dtype=np.float64), np.asarray(snr_full, dtype=np.float64),
                                   np.asarray(nu, dtype=np.float64))
    lo = np.full(a.shape, math.log(share_min))
    hi = np.zeros(a.shape)
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        _, dphi = _share_phi(a, k, nu, bandwidth_hz, np.exp(mid))
        up = dphi > 0
        hi = np.where(up, mid, hi)
        lo = np.where(up, lo, mid)
    return np.maximum(_bracket_certificate(lambda x: _share_phi(a, k, nu, bandwidth_hz, x), np.exp(lo), np.exp(hi),
                                           0.0, 1.0), 0.0)


def _bracket_certificate(f, x_lo, x_hi, lower: float, upper: float):
    r"""A lower bound of min over [lower, upper] of a convex f (``f(x) -> (value, derivative)``) from a bracket
    [x_lo, x_hi] (any points of the domain): the tangents at x_lo (left of it), at x_hi (right of it) and at the
    midpoint (inside), f(x) ≥ f(y) + f'(y)(x − y). Valid whatever the bracket; tight (second order in its
    width) when it holds the minimiser."""
    mid = 0.5 * (x_lo + x_hi)
    f_lo, d_lo = f(x_lo)
    f_hi, d_hi = f(x_hi)
    f_mid, d_mid = f(mid)
    left = f_lo - np.maximum(d_lo, 0.0) * (x_lo - lower)
    right = f_hi + np.minimum(d_hi, 0.0) * (upper - x_hi)
    inside = f_mid - np.abs(d_mid) * 0.5 * (x_hi - x_lo)
    return np.minimum(np.minimum(left, right), inside)


def cpu_min_lb(mu_c, compute, eta: float, iters: int = 30):
    r"""A lower bound of :math:`C(\mu) = \min_{C_{min} \le c \le C_v^{max}} \beta_v (\eta q_v c^2 + (1-\eta)/c) + \mu c`
    per bit, ``mu_c`` ``[...]`` ≥ 0 (price per Hz per bit). Convex: bisection in ln c and the tangent
    certificate, as :func:`share_min_lb`. Returns ``[...]`` ≥ 0."""
    mu = np.asarray(mu_c, dtype=np.float64)
    beta, q, cmin, cmax = compute.cycles_per_bit_uav, compute.capacitance_uav, compute.cpu_min_hz, compute.cpu_uav_max_hz

    def psi(c):
        return beta * (eta * q * c * c + (1.0 - eta) / c) + mu * c, beta * (2.0 * eta * q * c - (1.0 - eta) / (c * c)) + mu

    lo = np.full(mu.shape, math.log(cmin))
    hi = np.full(mu.shape, math.log(cmax))
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        _, d = psi(np.exp(mid))
        up = d > 0
        hi = np.where(up, mid, hi)
        lo = np.where(up, lo, mid)
    return np.maximum(_bracket_certificate(psi, np.exp(lo), np.exp(hi), cmin, cmax), 0.0)


def local_cost_per_bit(params: Params) -> float:
    r"""ℓ = β_u (η q_u c_in*² + (1 − η)/c_in*), the cost per locally computed bit at P1.1's local frequency."""
    c, eta = params.compute, params.objective.eta
    ci = local_cpu_hz(eta, c)
    return float(c.cycles_per_bit_mu * (eta * c.capacitance_mu * ci * ci + (1.0 - eta) / ci))


# ---------------------------------------------------------------------------------------------
# Tables of the per-bit functions, and their rigorous look-ups
