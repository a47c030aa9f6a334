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

from dataclasses import dataclass

import numpy as np

from thz_uav.params import Params, is_dynamic, validate

# the pieces, re-exported: thz_uav.bound.<name> is each one's public address
from thz_uav.bound.minima import (  # noqa: F401
    FLOAT_MARGIN, _LN2, _SERIES, _power_parts_w, min_flight_power_lb_w, speed_caps_mps, reach_radius_m, flight_energy_lb_j, _share_phi, share_min_lb, _bracket_certificate, cpu_min_lb, local_cost_per_bit)
from thz_uav.bound.dual import (  # noqa: F401
    BoundTables, _price_grid, _distance_grid_m, build_tables, tables_for, distance_index, _chord, _per_bit_term, _TERM_OF, per_bit_terms, dual_value, _initial_multipliers, _SWEEPS, ascend_multipliers, _cell_rectangles, _split_cells, _rect_distance_m, _term_columns, _cells_bound, uav_mu_cost_lb)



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
