r"""A provable lower bound on the network cost of every slot of an episode, from a documented relaxation.

For every method (learned, heuristic, optimisation, random) and every seeded episode that
:func:`agents.evaluation.run_episodes` runs, :func:`episode_lower_bound` returns numbers ``B[e, n]`` with

.. math:: B_{e,n} \le \sum_v c_v(n)\quad\text{(the core's cost of slot n of episode e, whatever the actions)}.

Each step below replaces the problem by one whose optimum can only be lower (a relaxation) or bounds a
minimum from below; nothing is estimated. The cost of UAV v in slot n is (:meth:`thz_uav.core.SimCore.step`)

.. math:: c_v = \eta E_{fly,v} + \sum_{u \in U_v} f_u,\qquad
   f_u = (1-\alpha) D\,\ell + \alpha D\,[\kappa_{ul}(\omega_{ul}) + \kappa_{dl}(\omega_{dl}, p) + \beta_v h_v(c_{mec})]

with D = D_pre the task, ℓ = β_u h_u(c_in*) the local cost per bit at the local frequency P1.1 always
chooses (:func:`thz_uav.p11.local_cpu_hz`, the minimiser of h_u(c) = η q_u c² + (1 − η)/c on
[C_min, C_u^max]), h_v(c) = η q_v c² + (1 − η)/c, and the communication costs per offloaded bit

.. math:: \kappa_{ul} = \frac{\eta p_{ul} + 1 - \eta}{\max(R_{ul}(\omega_{ul}), R_f)},\qquad
   \kappa_{dl} = \frac{\delta(\eta p + 1 - \eta)}{\max(R_{dl}(\omega_{dl}, p), R_f)},\qquad
   R(\omega, p) = \omega B \log_2\!\Big(1 + \frac{p g(d)}{\omega B \sigma^2}\Big),

R_f = ``channel.rate_floor_bps``: exactly the core's delays and energies (the rate floor included; the
core's guards against subnormal shares only lower R, so they only raise the cost). Every feasible point
the core can produce satisfies, per UAV: Σω_ul ≤ 1, Σω_dl ≤ 1, Σp ≤ P_max, 0 ≤ ω ≤ 1, 0 ≤ p ≤ P_max
(sanitising and budget scaling), α ∈ [0, 1], and C_min ≤ c_mec,u for every present MU with
Σ_u c_mec,u ≤ C_v^max (P1.1's constraints C11, C12: an MU that does not offload gets C_min; any solver
whose answer meets them is covered, so the bound does not rely on P1.1 being solved to optimality).

1. **Flight** (both flight models, :func:`thz_uav.energy.flight_energy_j`). The speed of slot n lies in
   [0, v̄_n], v̄_n = V_max, or min(V_max, (n + 1) a_max τ) under an acceleration limit (the UAVs start at
   rest and each slot's displacement grows by at most a_max τ²; clipping to the area only shortens it).
   So E_fly ≥ τ min_{v ≤ v̄_n} P(v). The minimum is bounded from below rigorously by splitting P into a
   non-decreasing and a non-increasing part (rotary: blade + parasite | induced; printed model:
   c1 v³ | c2 / v on v ≥ the speed floor) on a grid v_0 < … < v_J:
   min P ≥ min_j [P_inc(v_j) + P_dec(v_{j+1})] (:func:`min_flight_power_lb_w`). Tight: the slack is the
   extra power of flying anywhere but at the economical speed (hovering pays 168.5 W against 126 W).

2. **Position** (relaxed). After n + 1 moves (the core moves before it computes the rates) UAV v lies in
   the disc of radius r_n around its start, r_n = Σ_{k ≤ n} min(V_max τ, (k + 1) a_max τ²) (or
   (n + 1) V_max τ), inside the area. The area is cut into square cells; the cost bound of a cell uses
   each MU's smallest distance to the cell (the MU terms below are non-decreasing in the distance, because
   the gain g(d) = g_0 / (d² e^{a d}) falls with d and every rate rises with g); the bound is the minimum
   over the cells that meet the disc. Branch and bound: coarse cells first, then the ``refine`` lowest ones
   split into finer cells; an unrefined cell keeps its coarse (valid, looser) value. The flight energy
   and the position are relaxed separately (the path that reaches a cell may cost more flight than the
   minimum): loose where the MUs are far from the start (the first slots).

3. **Allocation** (weak Lagrangian duality). For multipliers λ = (λ_ul, λ_dl, λ_p, λ_c) ≥ 0 of the
   four coupled budgets, at a fixed position, every feasible allocation costs at least

   .. math:: g(\lambda) = \sum_u \min_{\alpha, x_u} [f_u(\alpha, x_u) + \lambda \cdot x_u]
             - \lambda_{ul} - \lambda_{dl} - \lambda_p P_{max} - \lambda_c C^{max}_v,

   x_u = (ω_ul, ω_dl, p, c_mec) in its own box (each ω ≤ 1, p ≤ P_max, C_min ≤ c ≤ C_v^max): valid for
   any λ ≥ 0 without convexity, as long as each inner minimum is bounded from below. For fixed x_u, f_u is
   affine in α, so the inner minimum over α ∈ [0, 1] is at α ∈ {0, 1}:

   .. math:: m_u = D \min\big(\ell + \mu_c C_{min},\ 
             U(d, \mu_{ul}) + W(d, \mu_{dl}, \mu_p) + C(\mu_c)\big),\qquad \mu = \lambda / D,

   (α = 0: no share, no power and c = C_min are the cheapest resources) with the per-bit functions
   U(d, μ) = min_ω κ_ul(ω) + μ ω, W(d, μ_w, μ_p) = min_{ω,p} κ_dl(ω, p) + μ_w ω + μ_p p, and
   C(μ) = min_c β_v h_v(c) + μ c. Each is bounded from below rigorously:

   - min_ω a / max(R(ω), R_f) + μ ω = min(a / R_f, min_{ω ∈ (0, 1]} a / R(ω) + μ ω) (for ω where the
     floor acts the cost is ≥ a / R_f); the second problem is convex (1/R is convex: R is concave and
     positive), bracketed by bisection on the sign of the derivative in ln ω and certified by tangents
     (convexity: φ(ω) ≥ φ(y) + φ'(y)(ω − y)) at the bracket's ends, for the domain outside it, and at its
     middle, for inside: valid whatever the bracket, tight when it holds the minimiser (:func:`share_min_lb`);
   - the downlink is not convex in (ω, p); on each power interval [p_k, p_{k+1}] of a grid of [0, P_max]
     the numerator is ≥ δ(1 − η + η p_k), the rate ≤ R(ω, p_{k+1}) and μ_p p ≥ μ_p p_k, which leaves the
     convex share problem above with SNR p_{k+1} g / (B σ²); W ≥ the minimum over the intervals;
   - C(μ) is convex on [C_min, C_v^max]: the same bisection and tangent certificate (:func:`cpu_min_lb`).

   The per-bit functions are tabulated once per configuration on grids of distance and μ
   (:func:`build_tables`) and looked up rigorously: the distance at the grid point below (they are
   non-decreasing in d), μ by linear interpolation (each is a minimum of functions affine in μ, hence
   concave: a chord lies below; bilinear for W's (μ_w, μ_p), concave jointly), clamped above the last
   grid point (non-decreasing). λ is chosen per UAV and slot by coordinate ascent in λ on g at a
   representative position (the MUs' centroid pulled into the reachable disc); any λ gives a valid bound,
   the ascent only makes it tight. Loose by the duality gap of the 0/1 offloading choice and of the
   downlink's non-convexity (small when the MUs are many: the Shapley–Folkman lemma bounds it by the
   non-convexity of as many MUs as there are coupled budgets, four), by the grid rounding (paper preset:
   finer tables raise the bound by 0.06 %, finer cells by 0.03 %) and by the ascent's stopping point.

4. **Association and the MU set.** Static network (cluster or nearest association at reset): each UAV's
   MUs, their tasks and their positions (random walk included) do not depend on the actions; they are read
   from a core reset with the same seed and episode indices as :func:`agents.evaluation.run_episodes`
   (common random numbers) and stepped with zero actions. Dynamic network: who is present in each slot, where
   and with which task is fixed at reset, but the association (nearest with handover), admission and
   blocking depend on the UAVs' positions; relaxed (:func:`dynamic_network_lb`): each present MU is served by
   the UAV and reachable position best for it alone, or refused where that can happen (paying its local cost
   under ``network.unserved_cost=local``, 0 under ``none``), with the V budgets pooled. Loose.

The delay model must be ``sequential`` (the parallel model's max(·) is not affine in α; refused).
Floating point: every number above is computed in float64 with relative errors of order 1e-15; the final
bound is multiplied by (1 − 1e-9) to cover them (:data:`FLOAT_MARGIN`).

Tightness (``experiments/bound_gap.py``, 10 episodes, seed 20000; experiments/EXPERIMENTS.md): on the paper
preset the optimisation reference is 3.4 % above the bound over the episode, 0.36 % in slots 25-99 and 12.4 %
in slots 0-24. Its gap is mostly flight (1.02 of 1.09 per slot: the approach at V_max, 178 W against the 126 W
the bound allows in every slot, the decoupling of flight and position of steps 1-2; no per-slot bound can
charge it to a slot); the position relaxation gives 0.035 and the duality gap plus the reference's own slack
0.035 (0.26 % of the MU cost). Dynamic preset: 3.8 %, of which 0.45 per slot in the MU part (the relaxed
association). Run time: about 6-9 s of CPU for 20 episodes of 100 slots, plus 1 s of tables per configuration.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from thz_uav import channel
from thz_uav.p11.common import local_cpu_hz
from thz_uav.params import Params, is_dynamic, validate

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
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class BoundTables:
    """Lower bounds of the per-bit functions of step 3 on grids (one configuration)."""

    distance_m: np.ndarray
    """[Nd] increasing UAV-MU distances in m, from (just below) H to beyond the area's diagonal."""
    mu_ul: np.ndarray
    """[Nu] uplink share prices per bit (first 0)."""
    ul: np.ndarray
    """[Nd, Nu] lower bound of U(d, μ_ul) (cost per bit)."""
    mu_w: np.ndarray
    """[Nw] downlink share prices per bit (first 0)."""
    mu_p: np.ndarray
    """[Np] downlink power prices per bit per W (first 0)."""
    dl: np.ndarray
    """[Nd, Nw, Np] lower bound of W(d, μ_w, μ_p)."""
    mu_c: np.ndarray
    """[Nc] CPU prices per bit per Hz (first 0)."""
    cpu: np.ndarray
    """[Nc] lower bound of C(μ_c)."""
    local_per_bit: float
    """ℓ, cost per locally computed bit."""


def _price_grid(scale: float, decades_below: float, decades_above: float, points: int) -> np.ndarray:
    return np.concatenate([[0.0], scale * np.logspace(-decades_below, decades_above, points)])


def _distance_grid_m(params: Params, gain_ratio: float) -> np.ndarray:
    """Distances from H·(1 − 1e-12) on which the channel gain falls by ``gain_ratio`` per step, past the diagonal."""
    s, a = params.scenario, params.channel.absorption_per_m
    d_max = math.sqrt(s.altitude_m**2 + 2.0 * s.area_side_m**2) * (1.0 + 1e-9)
    grid = [s.altitude_m * (1.0 - 1e-12)]
    step = math.log(gain_ratio)
    while grid[-1] < d_max:
        d = grid[-1]
        grid.append(d + step / (2.0 / d + a))
    return np.array(grid)


def build_tables(params: Params, gain_ratio: float = 1.05, price_points: int = 81, power_intervals: int = 32) -> BoundTables:
    """The per-bit lower-bound tables of ``params`` (about a second; cached by :func:`tables_for`).

    ``gain_ratio``: channel-gain ratio between neighbouring distances; ``price_points``: log-spaced prices per
    axis (plus 0); ``power_intervals``: intervals of [0, P_max] for the downlink (geometric from P_max/1000)."""
    ch, c, eta = params.channel, params.compute, params.objective.eta
    d = _distance_grid_m(params, gain_ratio)
    gain = channel.path_gain_lin(d, ch.gain_ref_lin, ch.absorption_per_m)
    k_ul = ch.power_ul_w * gain / (ch.bandwidth_ul_hz * ch.noise_w_per_hz)
    a_ul = eta * ch.power_ul_w + 1.0 - eta
    floor_ul = a_ul / ch.rate_floor_bps
    # natural price scales: the cost per bit at the whole band, right under the UAV
    s_ul = a_ul / (ch.bandwidth_ul_hz * math.log2(1.0 + k_ul[0])) + 1e-300
    mu_ul = _price_grid(s_ul, 3, 7, price_points)
    ul = np.minimum(floor_ul, share_min_lb(a_ul, k_ul[:, None], mu_ul[None, :], ch.bandwidth_ul_hz))

    delta, pmax = c.result_ratio, ch.power_dl_max_w
    p_edges = np.concatenate([[0.0], pmax * np.logspace(-3, 0, power_intervals)])  # [K + 1]
    p_lo, p_hi = p_edges[:-1], p_edges[1:]
    a_dl = delta * (1.0 - eta + eta * p_lo)  # [K]
    m_dl = gain / (ch.bandwidth_dl_hz * ch.noise_w_per_hz)  # SNR per watt with the whole band [Nd]
    s_dl = delta * (1.0 - eta + eta * pmax) / (ch.bandwidth_dl_hz * math.log2(1.0 + pmax * m_dl[0])) + 1e-300
    mu_w = _price_grid(s_dl, 3, 7, price_points)
    mu_p = _price_grid(s_dl / pmax, 3, 7, price_points)
    per_interval = np.minimum(a_dl[None, None, :] / ch.rate_floor_bps,
                              share_min_lb(a_dl[None, None, :], p_hi[None, None, :] * m_dl[:, None, None],
                                           mu_w[None, :, None], ch.bandwidth_dl_hz))  # [Nd, Nw, K]
    dl = np.empty((d.size, mu_w.size, mu_p.size))
    for j, price in enumerate(mu_p):
        dl[:, :, j] = np.min(per_interval + price * p_lo, axis=-1)

    beta, cmax, cmin = c.cycles_per_bit_uav, c.cpu_uav_max_hz, c.cpu_min_hz
    s_c = beta * max(1.0 - eta, 1e-3) / cmax**2
    mu_c = _price_grid(s_c, 3, 3 + 2.0 * math.log10(cmax / cmin), price_points)
    cpu = cpu_min_lb(mu_c, c, eta)
    return BoundTables(distance_m=d, mu_ul=mu_ul, ul=ul, mu_w=mu_w, mu_p=mu_p, dl=dl, mu_c=mu_c, cpu=cpu,
                       local_per_bit=local_cost_per_bit(params))


@functools.lru_cache(maxsize=16)
def tables_for(params: Params) -> BoundTables:
    """:func:`build_tables` at its default resolution, cached per (frozen, hashable) configuration."""
    return build_tables(params)


def distance_index(tables: BoundTables, distance_m) -> np.ndarray:
    """Index of the grid distance at or below each distance (0 below the grid's first point, which is < H)."""
    idx = np.searchsorted(tables.distance_m, np.asarray(distance_m, dtype=np.float64), side="right") - 1
    return np.clip(idx, 0, tables.distance_m.size - 1)


def _chord(grid: np.ndarray, price):
    """(lower index, weight) of linear interpolation on ``grid`` (0, then geometric), clamped at the last point.

    The index is guessed from the geometric spacing and then lowered until grid[index] ≤ price (the chord then
    lies below the concave function; a price past grid[index + 1] is clamped there, which is below it too)."""
    n = grid.size
    price = np.asarray(price, dtype=np.float64)
    with np.errstate(divide="ignore"):
        guess = 1.0 + np.floor(np.log(price / grid[1]) / math.log(grid[2] / grid[1]))
    j = np.clip(np.nan_to_num(guess, nan=0.0, neginf=0.0, posinf=n - 2), 0, n - 2).astype(np.intp)
    while True:
        high = grid[j] > price
        if not high.any():
            break
        j = np.where(high, j - 1, j)
    w = np.clip((price - grid[j]) / (grid[j + 1] - grid[j]), 0.0, 1.0)
    return j, w


def _per_bit_term(tables: BoundTables, which: int, d_idx, mu_ul, mu_w, mu_p, mu_c):
    """One of :func:`per_bit_terms`' three terms (0: uplink, 1: downlink, 2: CPU), the others not computed."""
    if which == 0:
        j, w = _chord(tables.mu_ul, mu_ul)
        return (1.0 - w) * tables.ul[d_idx, j] + w * tables.ul[d_idx, j + 1]
    if which == 1:
        jw, ww = _chord(tables.mu_w, mu_w)
        jp, wp = _chord(tables.mu_p, mu_p)
        t = tables.dl
        return ((1.0 - ww) * ((1.0 - wp) * t[d_idx, jw, jp] + wp * t[d_idx, jw, jp + 1])
                + ww * ((1.0 - wp) * t[d_idx, jw + 1, jp] + wp * t[d_idx, jw + 1, jp + 1]))
    jc, wc = _chord(tables.mu_c, mu_c)
    return (1.0 - wc) * tables.cpu[jc] + wc * tables.cpu[jc + 1]


_TERM_OF = (0, 1, 1, 2)
"""Which per-bit term each multiplier (λ_ul, λ_dl, λ_p, λ_c) moves."""


def per_bit_terms(tables: BoundTables, d_idx, mu_ul, mu_w, mu_p, mu_c):
    """Lower bounds (U, W, C) of the uplink, downlink and CPU per-bit functions, broadcast ``[...]``
    (distance at its grid index below, prices interpolated: the functions are concave in the prices)."""
    return tuple(_per_bit_term(tables, k, d_idx, mu_ul, mu_w, mu_p, mu_c) for k in range(3))


def dual_value(params: Params, tables: BoundTables, task_bits, mask, d_idx, lam, alternative=None,
               budget_copies: float = 1.0) -> np.ndarray:
    r"""g(λ) of step 3 for one UAV's MUs: ``task_bits``, ``mask``, ``d_idx`` ``[..., M]`` (tasks in bits,
    presence, distance grid indices), ``lam`` ``[..., 4]`` = (λ_ul, λ_dl, λ_p in 1/W, λ_c in 1/Hz) ≥ 0.
    Returns ``[...]``: a lower bound of the UAV's MU cost Σ_u f_u at distances ≥ the grid's.

    ``alternative`` ``[..., M]``: a cost an MU may pay instead of being served (the dynamic network's blocked MUs;
    inf: none); ``budget_copies``: how many UAVs' budgets the MUs share (the dynamic network's pooled relaxation)."""
    c, ch = params.compute, params.channel
    lam = np.asarray(lam, dtype=np.float64)
    D = np.where(mask, task_bits, 1.0)
    inv = 1.0 / D
    mu = [lam[..., i, None] * inv for i in range(4)]
    up, down, cpu = per_bit_terms(tables, d_idx, *mu)
    m = D * np.minimum(tables.local_per_bit + mu[3] * c.cpu_min_hz, up + down + cpu)
    if alternative is not None:
        m = np.minimum(m, alternative)
    budget = lam[..., 0] + lam[..., 1] + lam[..., 2] * ch.power_dl_max_w + lam[..., 3] * c.cpu_uav_max_hz
    return np.where(mask, m, 0.0).sum(axis=-1) - budget_copies * budget


# ---------------------------------------------------------------------------------------------
# Multipliers, cells, the front door
# ---------------------------------------------------------------------------------------------

def _initial_multipliers(params: Params, task_bits, mask, distance_m) -> np.ndarray:
    """A starting λ ``[..., 4]`` from equal shares of every budget (marginal values of a resource at an equal split)."""
    ch, c, eta = params.channel, params.compute, params.objective.eta
    n = np.maximum(mask.sum(axis=-1, keepdims=True), 1)
    D = np.where(mask, task_bits, 0.0)
    gain = channel.path_gain_lin(distance_m, ch.gain_ref_lin, ch.absorption_per_m)
    w = 1.0 / n
    r_ul = channel.rate_from_gain_bps(w, ch.bandwidth_ul_hz, ch.power_ul_w, gain, ch.noise_w_per_hz)
    r_dl = channel.rate_from_gain_bps(w, ch.bandwidth_dl_hz, ch.power_dl_max_w / n, gain, ch.noise_w_per_hz)
    per_mu = np.stack([
        D * (eta * ch.power_ul_w + 1.0 - eta) / np.maximum(r_ul, 1.0) / w,
        D * c.result_ratio * (1.0 - eta) / np.maximum(r_dl, 1.0) / w,
        D * c.result_ratio * (1.0 - eta) / np.maximum(r_dl, 1.0) / (ch.power_dl_max_w / n) * 0.2,
        D * c.cycles_per_bit_uav * max(1.0 - eta, 1e-3) / (c.cpu_uav_max_hz / n) ** 2,
    ], axis=-1)
    return np.where(mask[..., None], per_mu, 0.0).sum(axis=-2) / n


_SWEEPS = ((30.0, 15), (4.0, 9), (1.5, 7), (1.15, 5)) * 2 + ((1.05, 5), (1.02, 5))
"""Coordinate-ascent sweeps on ln λ: (largest factor, candidates) per sweep, each coordinate in turn (paper preset:
the bound rises by 0.14 % from one round of the first four to this, and by 0.005 % more with a third round)."""


def ascend_multipliers(params: Params, tables: BoundTables, task_bits, mask, d_idx, lam0, alternative=None,
                       budget_copies: float = 1.0) -> np.ndarray:
    """λ ``[..., 4]`` ≥ 0 that (approximately) maximises the concave g of :func:`dual_value` (``alternative``,
    ``budget_copies``: its keywords), by coordinate ascent in ln λ from ``lam0`` (candidates include 0 and the
    current value, so g never decreases). Only the term a multiplier moves is recomputed per candidate; the
    bound itself is evaluated afterwards with the λ returned, so the ascent affects its tightness only."""
    c, ch = params.compute, params.channel
    lam = np.array(lam0, dtype=np.float64)
    scale = np.where(lam > 0, lam, 1e-300)
    D = np.where(mask, task_bits, 1.0)[..., None, :]  # [..., 1, M]
    inv = 1.0 / D
    d_idx = d_idx[..., None, :]
    alt = None if alternative is None else alternative[..., None, :]
    weights = np.array([1.0, 1.0, ch.power_dl_max_w, c.cpu_uav_max_hz])

    def terms(lam_c):  # [..., C, 4] -> the three per-bit terms [..., C, M]
        mu = [lam_c[..., i, None] * inv for i in range(4)]
        return [_per_bit_term(tables, k, d_idx, *mu) for k in range(3)]

    current = terms(lam[..., None, :])
    for top, count in _SWEEPS:
        factors = np.concatenate([[0.0], np.geomspace(1.0 / top, top, count)])
        for i in range(4):
            base = np.where(lam[..., i] > 0, lam[..., i], scale[..., i])
            cand = np.repeat(lam[..., None, :], factors.size + 1, axis=-2)  # [..., C, 4]
            cand[..., :-1, i] = base[..., None] * factors
            k = _TERM_OF[i]
            mu = [cand[..., j, None] * inv for j in range(4)]
            moved = _per_bit_term(tables, k, d_idx, *mu)
            parts = [moved if j == k else current[j] for j in range(3)]
            m = D * np.minimum(tables.local_per_bit + mu[3] * c.cpu_min_hz, parts[0] + parts[1] + parts[2])
            if alt is not None:
                m = np.minimum(m, alt)
            g = np.where(mask[..., None, :], m, 0.0).sum(axis=-1) - budget_copies * (cand @ weights)
            best = np.argmax(g, axis=-1)
            lam = np.take_along_axis(cand, best[..., None, None], axis=-2)[..., 0, :]
            current[k] = np.take_along_axis(moved, best[..., None, None], axis=-2)
    return lam


def _cell_rectangles(area_m: float, cells: int) -> np.ndarray:
    """[cells², 4] (x0, x1, y0, y1) of the square cells of the area."""
    edges = np.linspace(0.0, area_m, cells + 1)
    x0, y0 = np.meshgrid(edges[:-1], edges[:-1], indexing="ij")
    x1, y1 = np.meshgrid(edges[1:], edges[1:], indexing="ij")
    return np.stack([x0.ravel(), x1.ravel(), y0.ravel(), y1.ravel()], axis=-1)


def _split_cells(parent, split: int) -> np.ndarray:
    """[..., 4] rectangles -> [..., split, split, 4] cells tiling each exactly (the outer edges are the parent's)."""
    t = np.linspace(0.0, 1.0, split + 1)
    xe = parent[..., 0, None] + (parent[..., 1] - parent[..., 0])[..., None] * t
    ye = parent[..., 2, None] + (parent[..., 3] - parent[..., 2])[..., None] * t
    xe[..., -1], ye[..., -1] = parent[..., 1], parent[..., 3]
    x0, x1 = xe[..., :-1, None], xe[..., 1:, None]
    y0, y1 = ye[..., None, :-1], ye[..., None, 1:]
    return np.stack(np.broadcast_arrays(x0, x1, y0, y1), axis=-1)


def _rect_distance_m(rect, xy):
    """Horizontal distance from points ``xy`` [..., 2] to rectangles ``rect`` [..., 4] (0 inside), broadcast."""
    dx = np.maximum(np.maximum(rect[..., 0] - xy[..., 0], xy[..., 0] - rect[..., 1]), 0.0)
    dy = np.maximum(np.maximum(rect[..., 2] - xy[..., 1], xy[..., 1] - rect[..., 3]), 0.0)
    return np.sqrt(dx * dx + dy * dy)


def _term_columns(params: Params, tables: BoundTables, task_bits, mask, lam):
    """Each MU's term m_u of :func:`dual_value` at every grid distance, ``[N, M, Nd]`` (0 for absent MUs), and the
    budget term λ·b ``[N]``: the same numbers as :func:`dual_value`, gathered once per slot instead of per cell."""
    c, ch = params.compute, params.channel
    D = np.where(mask, task_bits, 1.0)
    mu = [lam[:, i, None] / D for i in range(4)]  # [N, M]
    up, down, cpu = per_bit_terms(tables, np.arange(tables.distance_m.size)[:, None, None], *mu)  # [Nd, N, M]
    m = D * np.minimum(tables.local_per_bit + mu[3] * c.cpu_min_hz, up + down + cpu)  # [Nd, N, M]
    m = np.where(mask, m, 0.0)
    budget = lam[:, 0] + lam[:, 1] + lam[:, 2] * ch.power_dl_max_w + lam[:, 3] * c.cpu_uav_max_hz
    return np.ascontiguousarray(m.transpose(1, 2, 0)), budget


def _cells_bound(params, tables, rect, start_xy, radius, mu_xy, columns, static_mus: bool):
    """g(λ) of each cell ``[N, C]`` (inf for cells out of reach): rect [N or 1, C, 4], mu_xy [N, M, 2],
    ``columns`` from :func:`_term_columns`; ``static_mus``: the MUs stand still (distances computed once)."""
    H = params.scenario.altitude_m
    m_col, budget = columns
    N, M, Nd = m_col.shape
    xy = mu_xy[:1] if static_mus and rect.shape[0] == 1 else mu_xy
    h = _rect_distance_m(rect[..., None, :], xy[:, None, :, :])  # [N or 1, C, M]
    d_idx = distance_index(tables, np.sqrt(H * H + h * h))
    flat = (np.arange(N)[:, None, None] * M + np.arange(M)) * Nd + d_idx  # [N, C, M]
    g = m_col.ravel()[flat].sum(axis=-1) - budget[:, None]
    reach = _rect_distance_m(rect, start_xy) <= radius[:, None] * (1.0 + 1e-9) + 1e-9  # float slack on the disc
    return np.where(reach, g, np.inf)


def uav_mu_cost_lb(params: Params, tables: BoundTables, start_xy, mu_xy, task_bits, mask,
                   coarse_cells: int = 25, refine: int = 4, split: int = 4, positions_xy=None, slot_chunk: int = 100):
    """Lower bound ``[N]`` of one UAV's MU cost Σ_u f_u in each slot of an episode (steps 2-3).

    start_xy [2] its start in m; mu_xy [N, M, 2], task_bits [N, M], mask [N, M] its MUs per slot.
    ``positions_xy`` [N, 2]: the bound at these positions instead of over the reachable set (the diagnostic
    "position fixed at a method's path"). Otherwise: branch and bound over ``coarse_cells``² cells, the
    ``refine`` lowest per slot split into ``split``² cells, ``slot_chunk`` slots at a time (memory: slots × cells × M
    floats per array; the result does not depend on it)."""
    s = params.scenario
    N = mask.shape[0]
    radius = reach_radius_m(params)[:N]
    H = s.altitude_m
    if positions_xy is not None:
        rep = np.asarray(positions_xy, dtype=np.float64)
    else:  # the MUs' centroid, pulled into the reachable disc
        cnt = np.maximum(mask.sum(axis=-1, keepdims=True), 1)
        centre = np.where(mask[..., None], mu_xy, 0.0).sum(axis=-2) / cnt
        off = centre - start_xy
        dist = np.linalg.norm(off, axis=-1, keepdims=True)
        rep = np.clip(start_xy + off * np.minimum(1.0, radius[:, None] / np.maximum(dist, 1e-300)), 0.0, s.area_side_m)
    d_rep = channel.distance_m(rep[:, None, :], mu_xy, H)
    d_rep = np.where(mask, d_rep, H)
    lam0 = _initial_multipliers(params, task_bits, mask, d_rep)
    lam = ascend_multipliers(params, tables, task_bits, mask, distance_index(tables, d_rep), lam0)
    if positions_xy is not None:
        return np.maximum(dual_value(params, tables, task_bits, mask, distance_index(tables, d_rep), lam), 0.0)
    m_col, budget = _term_columns(params, tables, task_bits, mask, lam)
    static_mus = bool(np.all(mu_xy == mu_xy[:1]))
    rect = _cell_rectangles(s.area_side_m, coarse_cells)[None]  # [1, C, 4]
    out = np.empty(N)
    for lo in range(0, N, slot_chunk):
        sl = slice(lo, min(lo + slot_chunk, N))
        n = sl.stop - sl.start
        cols = (m_col[sl], budget[sl])
        g1 = _cells_bound(params, tables, rect, start_xy, radius[sl], mu_xy[sl], cols, static_mus)  # [n, C]
        r = min(refine, g1.shape[1])
        best = np.argpartition(g1, r - 1, axis=1)[:, :r]  # [n, r]
        sub = _split_cells(rect[0][best], split).reshape(n, r * split * split, 4)
        g2 = _cells_bound(params, tables, sub, start_xy, radius[sl], mu_xy[sl], cols, static_mus)
        np.put_along_axis(g1, best, np.inf, axis=1)  # refined cells: their children's values instead
        out[sl] = np.minimum(g1.min(axis=1), g2.min(axis=1))
    return np.maximum(out, 0.0)


def check_supported(params: Params) -> Params:
    """Validate ``params`` and refuse what the bound does not cover, with the fix."""
    params = validate(params)
    if params.compute.delay_model != "sequential":
        raise ValueError("the lower bound covers compute.delay_model=sequential only (the parallel model's "
                         "max(t_loc, t_remote) is not affine in α); set compute.delay_model=sequential")
    return params


def dynamic_network_lb(params: Params, tables: BoundTables, core) -> np.ndarray:
    r"""Lower bound ``[E, N]`` of the MU part Σ_v Σ_u f_u + unserved costs of a dynamic network, for a core just
    reset (step 4's relaxation for the dynamic network).

    Who is in the network in slot n (arrived, not yet left), where and with which task does not depend on the
    actions; which UAV serves an MU (nearest with handover), whether an arrival is admitted and where the UAVs
    are, does. Relaxed: every present MU is served by any UAV at that UAV's reachable position nearest to it
    (each MU on its own), or, if it can be refused, pays what a refused MU pays: an arrival after slot 0 is
    blocked and costs its local cost D ℓ (``network.unserved_cost=local``) or 0 (``none``); an MU present at
    slot 0 that finds no free slot is neither served nor charged (0), which can happen only when the slot-0 MUs
    outnumber the slots (V M under nearest association, any cluster's M under cluster association, where the
    initial U are admitted first). The V UAVs' budgets are pooled, with one λ: Σ_u min(m_u, alternative) − V λ·b.
    Loose by the association (MUs split freely over the UAVs and their budgets), the per-MU positions, and the
    free refusals."""
    s, net = params.scenario, params.network
    N, V, M, U = s.num_slots, s.num_uavs, s.max_mus_per_uav, s.num_mus
    arrive, leave = core.mu_arrive_slot, core.mu_leave_slot  # [E, cap]
    n = np.arange(N)[None, :, None]
    present = (arrive[:, None, :] <= n) & (n < leave[:, None, :])  # [E, N, cap]
    xy = core._mu_path_m[:, :N]  # [E, N, cap, 2]
    tasks = core._tasks_bits[:, :N]  # [E, N, cap]
    radius = reach_radius_m(params)[:N]
    gap = np.linalg.norm(xy[:, :, :, None, :] - core.uav_xy_m[:, None, None, :, :], axis=-1) - radius[None, :, None, None]
    h = np.maximum(gap.min(axis=-1), 0.0)  # horizontal distance to the nearest reachable point of any UAV
    d = np.sqrt(s.altitude_m**2 + h * h)
    refusable = arrive >= 1
    at_start = arrive == 0
    if s.association == "cluster":
        home = core.mu_home_uav
        counts = np.stack([((home == v) & at_start).sum(axis=1) for v in range(V)], axis=1)
        full_risk = (counts > M).any(axis=1)
    else:
        full_risk = at_start.sum(axis=1) > V * M
    # at slot 0 an MU that finds no free slot is neither admitted nor charged: it may cost nothing where the slots
    # can run out (cluster association admits the initial U first, into slots that hold them; nearest association
    # fills the UAVs by rounds of preferences, so any of them may be left out)
    first = np.arange(arrive.shape[1])[None, :] < U
    free_start = at_start & full_risk[:, None] & (~first if s.association == "cluster" else True)
    local = tasks * tables.local_per_bit if net.unserved_cost == "local" else np.zeros_like(tasks)
    alternative = np.where(refusable[:, None, :], local, np.inf)  # refused after slot 0: blocked, charged
    alternative = np.where(free_start[:, None, :], 0.0, alternative)
    mask = present & np.isfinite(tasks)
    # only the present MUs, packed to the front (the others count nothing): [E, N, most present]
    order = np.argsort(~mask, axis=-1, kind="stable")[..., :max(int(mask.sum(axis=-1).max()), 1)]
    mask, tasks, d, alternative = (np.take_along_axis(a, order, axis=-1) for a in (mask, tasks, d, alternative))
    d_idx = distance_index(tables, d)
    lam0 = _initial_multipliers(params, tasks, mask, d) / V
    lam = ascend_multipliers(params, tables, tasks, mask, d_idx, lam0, alternative=alternative, budget_copies=V)
    g = dual_value(params, tables, tasks, mask, d_idx, lam, alternative=alternative, budget_copies=V)
    return np.maximum(g, 0.0)


@dataclass
class EpisodeData:
    """What the bound needs of each seeded episode (action-independent in a static network)."""

    start_xy_m: np.ndarray
    """[E, V, 2] UAV starts."""
    mu_xy_m: np.ndarray
    """[E, V, N, M, 2] MU positions per slot (padded slots 0)."""
    task_bits: np.ndarray
    """[E, V, N, M]."""
    mask: np.ndarray
    """[E, V, N, M] bool."""


def episode_data(params: Params, episodes: int, seed: int) -> EpisodeData:
    """The episodes :func:`agents.evaluation.run_episodes` runs (``SimCore(params, episodes).reset(seed=seed)``),
    stepped with zero actions: the MUs, their tasks and positions do not depend on the actions here."""
    from thz_uav.core import SimCore, zero_actions

    core = SimCore(params, num_scenarios=episodes)
    core.reset(seed=seed)
    start = core.uav_xy_m.copy()
    acts = zero_actions(core)
    xy, tasks, mask = [], [], []
    while not core.truncated:
        xy.append(np.array(core.padded_mu_xy_m))
        tasks.append(np.array(core.task_bits))
        mask.append(core.mu_mask.copy())
        core.step(acts)
    return EpisodeData(start, np.stack(xy, axis=2), np.stack(tasks, axis=2), np.stack(mask, axis=2))


def episode_lower_bound_parts(params: Params, episodes: int, seed: int, positions_xy_m=None,
                              tables: BoundTables | None = None, **cells) -> dict:
    """The bound's parts: ``flight_j`` [N] (per UAV), ``mu_cost`` [E, V, N] (static network; [E, 1, N] for the
    dynamic one, whose MUs are not tied to a UAV) and ``cost`` [E, N] (network, with :data:`FLOAT_MARGIN`).
    ``positions_xy_m`` [E, V, N, 2]: MU costs bounded at these UAV positions instead of over the reachable set
    (a diagnostic, not a bound for other paths; static network). ``tables``: :func:`build_tables` at another
    resolution (default :func:`tables_for`); ``cells``: :func:`uav_mu_cost_lb`'s cell keywords."""
    params = check_supported(params)
    tables = tables_for(params) if tables is None else tables
    V = params.scenario.num_uavs
    if is_dynamic(params):
        if positions_xy_m is not None:
            raise ValueError("positions_xy_m: the fixed-path diagnostic covers static networks only")
        from thz_uav.core import SimCore

        core = SimCore(params, num_scenarios=episodes)
        core.reset(seed=seed)
        mu = dynamic_network_lb(params, tables, core)[:, None, :]
    else:
        data = episode_data(params, episodes, seed)
        E = data.mask.shape[0]
        mu = np.empty(data.mask.shape[:3])
        for e in range(E):
            for v in range(V):
                pos = None if positions_xy_m is None else positions_xy_m[e, v]
                mu[e, v] = uav_mu_cost_lb(params, tables, data.start_xy_m[e, v], data.mu_xy_m[e, v],
                                          data.task_bits[e, v], data.mask[e, v], positions_xy=pos, **cells)
    flight = flight_energy_lb_j(params)
    eta = params.objective.eta
    cost = (eta * V * flight[None, :] + mu.sum(axis=1)) * (1.0 - FLOAT_MARGIN)
    return {"flight_j": flight, "mu_cost": mu, "cost": cost}


def episode_lower_bound(params: Params, episodes: int, seed: int) -> np.ndarray:
    """Lower bound ``[episodes, N]`` of the network cost Σ_v c_v of every slot of the episodes that
    ``agents.evaluation.run_episodes(params, ..., episodes, seed)`` runs, for any actions (module docstring)."""
    return episode_lower_bound_parts(params, episodes, seed)["cost"]
