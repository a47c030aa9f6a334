r"""Optimisation reference: per-slot allocation by block-coordinate descent (BCD) on a given flight.

The yardstick RMAPPO's optimality gap is measured against (SPEC, "Benchmarks ... ours"). Its flight is
planned first and the allocation solved for it slot by slot: by default the flight searched against the
episode's cost (:mod:`thz_uav.trajectory`, ``trajectory="optimized"``); ``orbit`` and ``centroid`` are the
fixed paths of :class:`thz_uav.baselines.BaselinePolicy`. Given the slot's positions the flight energy is
fixed, and each UAV's slot problem is

.. math::
    \min_{\omega_{ul}, \omega_{dl}, p, \alpha, c}\ c_v - \eta E_{fly}
      = \sum_u \eta (E_{loc} + E_{ul} + E_{mec} + E_{dl}) + (1-\eta)(t_{loc} + t_{ul} + t_{mec} + t_{dl})

s.t. Σω_ul ≤ 1, Σω_dl ≤ 1, Σp ≤ P_max, α ∈ [0, 1] and the P1.1 bounds on c (sequential delay model,
energies and delays exactly as :class:`thz_uav.core.SimCore` computes them, rate floor included).

Blocks of one BCD iteration (each an exact minimisation of its block, the others fixed, then accepted
per UAV only if the exact slot cost does not increase, so the cost history is non-increasing):

1. ``w_ul`` | α: :math:`\min \sum_u A_u / R_{ul}(\omega_u)`, A_u = (η p_ul + 1 − η) D_mec,u, Σω ≤ 1.
   Convex (ω log(1 + k/ω) is concave). KKT: with x_u = k_u/ω_u (SNR), A_u R'/R² = λ reads
   ψ(x_u) = λ k_u²/A_u with the universal increasing ψ(x) = x² (ln(1+x) − x/(1+x)) / ln²(1+x), whose
   log-log slope lies in [1, 2]; a joint Newton iteration on (ln x_u, ln λ) (:func:`solve_shares`)
   converges in a handful of steps. MUs with D_mec = 0 get 0; every offloading MU gets ω > 0.
2. ``w_dl`` | p, α: the same solver with A_u = (1 − η + η p_u) δ D_mec,u and the downlink SNR.
   ``power`` | ω_dl, α: per MU f_u(p) = (1 − η + η p) δD_mec / R_dl(ω_u, p); with y = p m_u (SNR) the
   stationarity of f_u(p) + μ p is Q_u(y) = η[(1+y) ln(1+y) − y] + (μ/g_u)(1+y) ln²(1+y) − (1−η) m_u = 0,
   g_u = δD_mec ln2 / (B ω_u). Q_u is strictly increasing in y (dQ/dy = η ln(1+y) + (μ/g)(ln² + 2 ln) > 0)
   and Q_u(0) < 0: for every μ ≥ 0, f_u + μp is unimodal with its unique minimiser at the root, which
   decreases with μ. So Σ_u p_u(μ) is continuous and decreasing, the μ with Σp = P_max (or μ = 0 if the
   unconstrained minimisers fit) gives a Lagrangian minimiser meeting the budget with equality, hence a
   global minimiser of the block (Everett), although f_u is not convex for large p. Joint Newton on
   (ln y_u, ln μ) (:func:`solve_powers`).
3. ``alpha`` | ω, p, c: the cost is linear in α_u (t_ul, t_dl, t_mec, t_loc and all energies are, with
   the rates floored and the frequencies fixed), so α_u ∈ {0, 1} by the sign of its coefficient.
4. ``cpu`` | α: P1.1 by :func:`thz_uav.p11.solve_p11_exact` (the core's own solve).
5. ``alpha_move`` (joint α, ω, p, c): blocks 1-4 alone get stuck at a vertex — once an MU is local it
   has no share (the rate floor makes offloading look hopeless), and J(α) = min over the resources of
   an affine function of α is concave, so single-MU sign steps cannot leave a vertex (the optimum over
   α is a vertex of [0, 1]^M for the same reason). Candidate offloading sets are evaluated with fresh
   resources (equal shares and powers among the offloaders for scoring, c by P1.1; the winner's shares
   then solved by blocks 1-2): the current set, none, and the nested chain S(λ) of the Lagrangian
   relaxation of the CPU budget (MU u offloads at price λ per Hz iff
   min_c D(κ_u + β_v h(c)) + λ (c − C_min) ≤ D ℓ, h(c) = η q_v c² + (1 − η)/c, κ_u its per-bit
   communication cost, ℓ the local one; ranked by the switching price λ_u, see :meth:`_switch_price`).
   The whole chain in the first iteration; sizes within ±2 of the current set's whenever blocks 1-4 have
   converged (if that improves, the BCD goes on). Accepted if the exact cost is lower.

Start: Fairness_All (equal shares and powers, α = 0.5, P1.1), so the result is never worse than it.
Stop: relative decrease of the cost over an iteration < ``tol`` for every UAV, or ``max_iter``.
It is a local method. Against exhaustive search over the 2^M offloading sets (exact inner solves, M = 10,
96 random instances, several η, CPU budgets and absorptions) the gap was < 1e-10 on 93 and at most
1.2e-3 on the other 3.

Geometry: :class:`SimCore` moves the UAVs before it computes the rates, so the reference evaluates the
distances at the position after this slot's centroid move (reconstructed from the observation), not at
the observed position.
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from thz_uav import channel, views
from thz_uav.allocation import _rate, solve_powers, solve_shares
from thz_uav.baselines import BaselinePolicy, _budget_action
from thz_uav.core import BOUND_SHARE, _scale_to_budget, mu_slot_cost, mu_slot_quantities
from thz_uav.mobility import limit_move_m
from thz_uav.p11 import local_cpu_hz, make_p11_solver, solve_p11_exact
from thz_uav.params import Params, validate
from thz_uav.trajectory import FlightPlanner

BLOCKS = ("w_ul", "w_dl", "power", "alpha", "cpu", "alpha_move")
"""Blocks of one BCD iteration, in order (the columns of ``block_history``)."""

# ---------------------------------------------------------------------------------------------
# The slot cost, exactly as the core computes it
# ---------------------------------------------------------------------------------------------

def slot_cost(params: Params, distance_m, task_bits, mask, w_ul, w_dl, p_dl_w, alpha,
              c_local_hz=None, c_mec_hz=None, p11=None) -> np.ndarray:
    r"""MU part of the core's per-UAV cost, c_v − η E_fly, for physical allocations ``[..., M]``.

    Same sanitising, budget scaling, rates, rate floor, P1.1 and formulas as :meth:`SimCore.step`
    (steps 1, 2, 4, 5). ``c_local_hz`` / ``c_mec_hz`` None: solved by P1.1 as the core does (``p11``: a
    :class:`thz_uav.p11.P11Solver`, default the configured one). Returns ``[...]`` (J and s mixed by η).
    """
    ch, c, eta = params.channel, params.compute, params.objective.eta
    mask = np.asarray(mask, dtype=bool)
    shape = mask.shape

    def clean(x, hi):
        x = np.broadcast_to(np.asarray(x, dtype=np.float64), shape)
        return np.where(mask, np.clip(np.nan_to_num(x, nan=0.0, posinf=hi, neginf=0.0), 0.0, hi), 0.0)

    w_ul, _ = _scale_to_budget(clean(w_ul, BOUND_SHARE), 1.0)
    w_dl, _ = _scale_to_budget(clean(w_dl, BOUND_SHARE), 1.0)
    p_dl_w, _ = _scale_to_budget(clean(p_dl_w, BOUND_SHARE * ch.power_dl_max_w), ch.power_dl_max_w)
    alpha = clean(alpha, 1.0)
    task_bits = np.where(mask, np.asarray(task_bits, dtype=np.float64), 0.0)
    distance_m = np.where(mask, np.asarray(distance_m, dtype=np.float64), params.scenario.altitude_m)  # padded: any
    if c_local_hz is None or c_mec_hz is None:
        p11 = make_p11_solver(params) if p11 is None else p11
    q = mu_slot_quantities(params, distance_m, task_bits, mask, w_ul, w_dl, p_dl_w, alpha, p11, c_local_hz, c_mec_hz)
    return mu_slot_cost(eta, q)


# ---------------------------------------------------------------------------------------------
# The reference
# ---------------------------------------------------------------------------------------------

class OptimizationReference:
    """Per-slot BCD allocation on the centroid trajectory, as a fixed policy over every resource.

    Args:
        params: the simulator parameters (sequential delay model).
        tol: stop when the relative cost decrease of an iteration is below ``tol`` for every UAV.
        max_iter: at most this many BCD iterations.
        alpha_move: run block 5 (joint moves of the offloading set); False gives the plain blocks 1-4.
        moves: candidate sets of block 5: ``chain`` (default) and/or ``flips`` (single flips of the current
            set; slower, and no better in our tests).
        trajectory: ``optimized`` (default: the flight searched against the episode cost,
            :mod:`thz_uav.trajectory`), ``orbit`` (circle the centroid at the economical speed after a V_max
            approach, the former reference, ``optimization_orbit``) or ``centroid`` (fly to the centroid and hover,
            the hovering reference); see :mod:`thz_uav.baselines`.
        replan_slots: under ``optimized``, replan every this many slots where MUs move or churn.
        plan_task_samples: under ``optimized``, the planner's cost map is the mean over this many task draws
            (0: at the mean task sizes; :class:`thz_uav.trajectory.FlightPlanner`).
        planner: any flight of your own instead (an object with ``move_m(slot, uav_xy_m [B, 2], mu_xy_m [B, M, 2],
            mask [B, M]) -> (move_m, new_xy_m)``, e.g. :class:`thz_uav.trajectory.FixedFlight`); the reference
            then allocates every slot for that flight.
    """

    def __init__(self, params: Params, tol: float = 1e-6, max_iter: int = 50, alpha_move: bool = True,
                 moves: tuple[str, ...] = ("chain",), trajectory: str = "optimized", replan_slots: int = 20,
                 planner=None, plan_task_samples: int = 4):
        self.params = validate(params)
        if self.params.compute.delay_model != "sequential":
            raise ValueError("the optimisation reference implements the sequential delay model only")
        self.resources = views.RESOURCES
        self.tol, self.max_iter, self.alpha_move = float(tol), int(max_iter), bool(alpha_move)
        self.moves = tuple(moves)
        if not self.moves or any(m not in ("chain", "flips") for m in self.moves):
            raise ValueError(f"moves {moves} must be a non-empty subset of ('chain', 'flips')")
        self.score_share_iter = 0  # Newton steps of the share solver when scoring candidates (0: equal shares)
        self.final_window = 2  # chain sizes within this of the current set's in the convergence checks
        if trajectory not in ("optimized", "orbit", "centroid"):
            raise ValueError(f"trajectory '{trajectory}' is not 'optimized', 'orbit' or 'centroid'")
        self.trajectory = trajectory
        fixed = "orbit" if trajectory == "optimized" else trajectory  # the fair fallback's own path (unused then)
        self._centroid = BaselinePolicy(self.params, resources=("move",), trajectory=fixed)
        self._fair = BaselinePolicy(self.params, allocation="fair", alpha=0.5, trajectory=fixed)
        if planner is None and trajectory == "optimized":
            # the planner's cost map needs f to ~1e-4 of the cost (its bilinear interpolation is coarser than that)
            mapper = OptimizationReference(self.params, tol=1e-4, max_iter=10, trajectory="orbit")
            planner = FlightPlanner(self.params, lambda d, b, m: mapper.solve_slot(d, b, m)["cost"], replan_slots,
                                    plan_task_samples)
        self.planner = planner
        ch, c = self.params.channel, self.params.compute
        self._eta = float(self.params.objective.eta)
        self._c_in = local_cpu_hz(self._eta, c)
        eta, ci = self._eta, self._c_in
        self._local_per_bit = c.cycles_per_bit_mu * (eta * c.capacitance_mu * ci**2 + (1.0 - eta) / ci)

    # ---------------------------------------------------------------- cost of the internal state
    def _cost(self, g, st, c_in=None, c_mec=None):
        """Exact MU part of the cost ``[...]`` of a state (the core's formulas, rate floor included)."""
        p, ch, c, eta = self.params, self.params.channel, self.params.compute, self._eta
        mask, D = g["mask"], g["bits"]
        a = st["alpha"]
        c_in = st["c_in"] if c_in is None else c_in
        c_mec = st["c_mec"] if c_mec is None else c_mec
        r_ul = _rate(st["w_ul"], ch.bandwidth_ul_hz, g["k_ul"])
        r_dl = _rate(st["w_dl"], ch.bandwidth_dl_hz, st["p"] * g["m_dl"])
        d_mec = a * D
        d_in = D - d_mec
        t_ul = np.where(d_mec > 0, d_mec / np.maximum(r_ul, ch.rate_floor_bps), 0.0)
        t_dl = np.where(d_mec > 0, c.result_ratio * d_mec / np.maximum(r_dl, ch.rate_floor_bps), 0.0)
        w_in, w_mec = c.cycles_per_bit_mu * d_in, c.cycles_per_bit_uav * d_mec
        with np.errstate(divide="ignore", invalid="ignore"):
            t_loc = np.where(w_in > 0, w_in / c_in, 0.0)
            t_mec = np.where(w_mec > 0, w_mec / c_mec, 0.0)
        energy = (c.capacitance_mu * c_in**2 * w_in + c.capacitance_uav * c_mec**2 * w_mec
                  + t_ul * ch.power_ul_w + t_dl * st["p"])
        per_mu = eta * energy + (1.0 - eta) * (t_loc + t_ul + t_mec + t_dl)
        return np.where(mask, per_mu, 0.0).sum(axis=-1)

    def _geometry(self, distance_m, task_bits, mask):
        ch = self.params.channel
        mask = np.asarray(mask, dtype=bool)
        d = np.where(mask, np.asarray(distance_m, dtype=np.float64), self.params.scenario.altitude_m)
        gain = channel.path_gain_lin(d, ch.gain_ref_lin, ch.absorption_per_m)
        return {
            "mask": mask, "bits": np.where(mask, np.asarray(task_bits, dtype=np.float64), 0.0),
            "k_ul": np.where(mask, ch.power_ul_w * gain / (ch.bandwidth_ul_hz * ch.noise_w_per_hz), 0.0),
            "m_dl": np.where(mask, gain / (ch.bandwidth_dl_hz * ch.noise_w_per_hz), 0.0),
        }

    # ---------------------------------------------------------------- blocks
    def _block_w_ul(self, g, st):
        ch = self.params.channel
        weight = (self._eta * ch.power_ul_w + 1.0 - self._eta) * st["alpha"] * g["bits"]
        return {**st, "w_ul": solve_shares(np.where(g["mask"], weight, 0.0), g["k_ul"])}

    def _block_w_dl(self, g, st):
        c = self.params.compute
        weight = (1.0 - self._eta + self._eta * st["p"]) * c.result_ratio * st["alpha"] * g["bits"]
        return {**st, "w_dl": solve_shares(np.where(g["mask"], weight, 0.0), st["p"] * g["m_dl"])}

    def _block_power(self, g, st):
        ch, c = self.params.channel, self.params.compute
        bits = np.where(g["mask"], c.result_ratio * st["alpha"] * g["bits"], 0.0)
        p = solve_powers(bits, st["w_dl"], g["m_dl"], ch.bandwidth_dl_hz, self._eta, ch.power_dl_max_w)
        return {**st, "p": p}

    def _offload_per_bit(self, g, st):
        """Per-bit cost of offloading each MU (rates floored, c fixed) and of computing it locally."""
        ch, c, eta = self.params.channel, self.params.compute, self._eta
        r_ul = np.maximum(_rate(st["w_ul"], ch.bandwidth_ul_hz, g["k_ul"]), ch.rate_floor_bps)
        r_dl = np.maximum(_rate(st["w_dl"], ch.bandwidth_dl_hz, st["p"] * g["m_dl"]), ch.rate_floor_bps)
        comm = (eta * ch.power_ul_w + 1.0 - eta) / r_ul + c.result_ratio * (1.0 - eta + eta * st["p"]) / r_dl
        return comm

    def _block_alpha(self, g, st):
        c, eta = self.params.compute, self._eta
        c_mec = np.where(st["c_mec"] > 0, st["c_mec"], c.cpu_min_hz)
        off = self._offload_per_bit(g, st) + c.cycles_per_bit_uav * (
            eta * c.capacitance_uav * c_mec**2 + (1.0 - eta) / c_mec)
        loc = self._local_per_bit
        alpha = np.where(off < loc, 1.0, np.where(off > loc, 0.0, st["alpha"]))
        return {**st, "alpha": np.where(g["mask"] & (g["bits"] > 0), alpha, st["alpha"])}

    def _block_cpu(self, g, st):
        c_in, c_mec = self._p11(g, st["alpha"])
        return {**st, "c_in": c_in, "c_mec": c_mec}

    def _p11(self, g, alpha):
        d_mec = alpha * g["bits"]
        return solve_p11_exact(g["bits"] - d_mec, d_mec, g["mask"], self.params.compute, self._eta)

    def _resources_for(self, g, alpha, share_iter: int = 40, cpu=None):
        """Resources for offloading decisions ``alpha`` ``[..., M]``: ω_ul (block 1), equal power among
        the offloaders, ω_dl (block 2), c (P1.1). ``share_iter`` < 40 stops the share solver early (a
        feasible, nearly optimal allocation: its log-log Newton iteration starts at equal shares)."""
        ch, c = self.params.channel, self.params.compute
        eta, mask, D = self._eta, g["mask"], g["bits"]
        off = mask & (alpha > 0) & (D > 0)
        n_off = off.sum(axis=-1, keepdims=True)
        p = np.where(off, ch.power_dl_max_w / np.maximum(n_off, 1) * (1.0 - 1e-14), 0.0)
        w_ul = solve_shares(np.where(mask, (eta * ch.power_ul_w + 1.0 - eta) * alpha * D, 0.0), g["k_ul"],
                            max_iter=share_iter)
        w_dl = solve_shares(np.where(mask, (1.0 - eta + eta * p) * c.result_ratio * alpha * D, 0.0), p * g["m_dl"],
                            max_iter=share_iter)
        c_in, c_mec = self._p11(g, alpha) if cpu is None else cpu
        return {"w_ul": w_ul, "w_dl": w_dl, "p": p, "alpha": alpha, "c_in": c_in, "c_mec": c_mec}

    def _switch_price(self, g, st):
        r"""Price λ_u (per Hz) of the UAV CPU at which MU u stops offloading in the Lagrangian relaxation.

        Offloading pays at price λ iff min_{c ≥ C_min} D(κ + β_v h(c)) + λ(c − C_min) ≤ D ℓ,
        h(c) = η q_v c² + (1 − η)/c. At the minimiser λ = D β_v ((1−η)/c² − 2 η q_v c), so the switch is
        the root c_s of φ(c) = κ + β_v [h(c) + ((1−η)/c² − 2η q_v c)(c − C_min)] = ℓ on [C_min, c_free]
        (φ decreasing), found by bisection in log c, with c ≤ c_hi = min(c_free, C_v^max − (n − 1) C_min);
        below λ(c_hi) the MU keeps c_hi and the switch is linear in λ. Keys: ln λ_u; ranked first if it pays
        even at C_min, last (least hopeless first) if it does not pay even alone at c_hi and λ = 0.
        κ: the per-bit communication cost with the current resources (the fair ones for MUs without).
        """
        c, eta = self.params.compute, self._eta
        mask, D = g["mask"], g["bits"]
        comm = self._offload_per_bit(g, st)
        # MUs without resources of their own: communication cost at the fair allocation
        comm_fair = self._offload_per_bit(g, self._fair_state(g, with_cpu=False))
        has = (st["w_ul"] > 0) & (st["w_dl"] > 0) & (st["p"] > 0)
        kappa = np.where(has, comm, comm_fair)
        beta, q, cmin = c.cycles_per_bit_uav, c.capacitance_uav, c.cpu_min_hz
        n = mask.sum(axis=-1, keepdims=True)
        c_free = (0.5 * (1.0 - eta) / (eta * q)) ** (1.0 / 3.0) if eta > 0 else np.inf
        c_hi = np.minimum(c_free, c.cpu_uav_max_hz - (n - 1) * cmin)
        c_hi = np.maximum(c_hi, cmin)

        def lam_per_bit(x):
            return beta * ((1.0 - eta) / x**2 - 2.0 * eta * q * x)

        def phi(x):
            return kappa + beta * (eta * q * x**2 + (1.0 - eta) / x) + lam_per_bit(x) * (x - cmin)

        target = self._local_per_bit
        lo = np.full(D.shape, math.log(cmin))
        hi = np.broadcast_to(np.log(c_hi), D.shape).copy()
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            above = phi(np.exp(mid)) > target  # φ decreasing: root is to the right
            lo = np.where(above, mid, lo)
            hi = np.where(above, hi, mid)
        cs = np.exp(0.5 * (lo + hi))
        price = np.log(np.maximum(D * lam_per_bit(cs), 1e-300))
        phi_lo, phi_hi = phi(np.full(D.shape, cmin)), phi(np.broadcast_to(c_hi, D.shape))
        always = phi_lo <= target
        # c capped at c_hi (the whole budget but the others' C_min): for λ below λ(c_hi) the MU keeps c_hi,
        # and offloading pays iff κ + β_v h(c_hi) − ℓ + λ (c_hi − C_min) / D ≤ 0
        gap_hi = kappa + beta * (eta * q * c_hi**2 + (1.0 - eta) / c_hi) - target  # per bit, at λ = 0
        capped = ~always & (phi_hi >= target)
        never = capped & (gap_hi >= 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            capped_price = np.log(np.maximum(-gap_hi * D / np.maximum(c_hi - cmin, 1e-300), 1e-300))
        key = np.where(capped, capped_price, price)
        key = np.where(always, 1e6 + (target - phi_lo) * 1e10, key)
        key = np.where(never, -1e6 - gap_hi * 1e10, key)  # never pays: least hopeless first
        return np.where(mask & (D > 0), key, -np.inf)

    def _fair_state(self, g, with_cpu: bool = True):
        ch = self.params.channel
        mask = g["mask"]
        n = np.maximum(mask.sum(axis=-1, keepdims=True), 1)
        share = np.where(mask, 1.0 / n, 0.0)
        alpha = np.where(mask, 0.5, 0.0)
        st = {"w_ul": share, "w_dl": share, "p": share * ch.power_dl_max_w, "alpha": alpha}
        return self._block_cpu(g, st) if with_cpu else st

    def _block_alpha_move(self, g, st, cost, window: int | None = None):
        """Block 5: the best of the candidate offloading sets (module docstring) with fresh resources.

        Candidates: the current set, the chain of nested sets S(λ) (all sizes, or only sizes within
        ``window`` of the current number of offloaders) and, if ``"flips"`` is in ``self.moves``, the
        single flips of the current set. They are scored with equal shares and powers (feasible points,
        exact costs, P1.1 solved exactly); the winner's shares are then solved exactly and the better of
        both versions is returned with its cost ``[B]``."""
        mask, D = g["mask"], g["bits"]
        M = mask.shape[-1]
        movable = mask & (D > 0)
        n_mov = movable.sum(axis=-1)
        n_max = int(n_mov.max())
        cur = np.where(movable, (st["alpha"] > 0.5).astype(np.float64), 0.0)
        parts = [cur[..., None, :], np.zeros_like(cur)[..., None, :]]
        if "flips" in self.moves:
            slots = np.argsort(~movable, axis=-1, kind="stable")[..., :n_max]  # movable slots first
            eye = np.zeros(mask.shape[:-1] + (n_max, M), dtype=bool)
            np.put_along_axis(eye, slots[..., :, None], True, axis=-1)
            parts.append(np.where(eye & movable[..., None, :], 1.0 - cur[..., None, :], cur[..., None, :]))
        if "chain" in self.moves:
            key = self._switch_price(g, st)
            order = np.argsort(-key, axis=-1)
            rank = np.empty_like(order)
            np.put_along_axis(rank, order, np.arange(M), axis=-1)
            if window is None:
                sizes = np.broadcast_to(np.arange(1, n_max + 1), mask.shape[:-1] + (n_max,))
            else:
                sizes = cur.sum(axis=-1, keepdims=True).astype(np.int64) + np.arange(-window, window + 1)
                sizes = np.clip(sizes, 0, n_mov[..., None])
            parts.append((rank[..., None, :] < sizes[..., :, None]).astype(np.float64))
        cand = np.where(movable[..., None, :], np.concatenate(parts, axis=-2), 0.0)
        gj = {k: np.broadcast_to(v[..., None, :], cand.shape) for k, v in g.items()}
        trial = self._resources_for(gj, cand, share_iter=self.score_share_iter)
        costs = self._cost(gj, trial)
        best = np.argmin(costs, axis=-1)
        pick = {k: np.take_along_axis(v, best[..., None, None], axis=-2)[..., 0, :] for k, v in trial.items()}
        pick_cost = np.take_along_axis(costs, best[..., None], axis=-1)[..., 0]
        exact = self._resources_for(g, pick["alpha"], cpu=(pick["c_in"], pick["c_mec"]))
        exact_cost = self._cost(g, exact)
        better = exact_cost < pick_cost
        pick = {k: np.where(better[..., None], exact[k], pick[k]) for k in pick}
        return pick, np.where(better, exact_cost, pick_cost)

    # ---------------------------------------------------------------- the solve
    def solve_slot(self, distance_m, task_bits, mask) -> dict:
        """BCD allocation of one slot for inputs ``[..., M]`` (distance in m after the move, D_pre in bit).

        Returns physical arrays ``w_ul``, ``w_dl``, ``p_dl_w``, ``alpha``, ``c_local_hz``, ``c_mec_hz``
        ``[..., M]``, ``cost`` ``[...]`` (the MU part of c_v), ``cost_fair`` ``[...]`` (Fairness_All's),
        ``cost_history`` ``[..., iters + 1]`` (after each iteration; index 0 = the Fairness_All start),
        ``block_history`` ``[..., iters · len(BLOCKS) + 1]`` (after each block) and ``iterations``.
        """
        mask = np.asarray(mask, dtype=bool)
        shape = mask.shape
        M = shape[-1]
        g = self._geometry(np.reshape(distance_m, (-1, M)), np.reshape(task_bits, (-1, M)), mask.reshape(-1, M))
        st = self._fair_state(g)
        cost = self._cost(g, st)
        cost_fair = cost.copy()
        history, blocks = [cost], [cost]
        steps = {"w_ul": self._block_w_ul, "w_dl": self._block_w_dl, "power": self._block_power,
                 "alpha": self._block_alpha, "cpu": self._block_cpu}
        iterations = 0
        move_due = self.alpha_move  # block 5 runs in the first iteration and whenever 1-4 have converged
        for _ in range(self.max_iter):
            iterations += 1
            start = cost
            for name in BLOCKS[:-1]:
                new = steps[name](g, st)
                st, cost = _accept(st, cost, new, self._cost(g, new))
                blocks.append(cost)
            rel = (start - cost) / np.where(start > 0, start, 1.0)
            if not move_due and self.alpha_move and np.all(rel < self.tol):
                move_due = True  # converged: check that no move of the offloading set improves
            if move_due:
                before = cost
                window = None if iterations == 1 else self.final_window
                st, cost = _accept(st, cost, *self._block_alpha_move(g, st, cost, window))
                moved = (before - cost) / np.where(before > 0, before, 1.0) >= self.tol
                move_due = False
            else:
                moved = np.zeros_like(rel, dtype=bool)
            blocks.append(cost)
            history.append(cost)
            rel = (start - cost) / np.where(start > 0, start, 1.0)
            if np.all(rel < self.tol) and not np.any(moved):
                break
        out = {"w_ul": st["w_ul"], "w_dl": st["w_dl"], "p_dl_w": st["p"], "alpha": st["alpha"],
               "c_local_hz": st["c_in"], "c_mec_hz": st["c_mec"]}
        out = {k: np.where(mask.reshape(-1, M), v, 0.0).reshape(shape) for k, v in out.items()}
        lead = shape[:-1]
        out.update(cost=cost.reshape(lead), cost_fair=cost_fair.reshape(lead),
                   cost_history=np.stack(history, axis=-1).reshape(lead + (-1,)),
                   block_history=np.stack(blocks, axis=-1).reshape(lead + (-1,)), iterations=iterations)
        return out

    # ---------------------------------------------------------------- policy interface
    def observation_geometry(self, obs: Mapping[str, np.ndarray]):
        """(distance after this slot's centroid move [B, M] in m, D_pre [B, M] in bit, mask [B, M],
        the centroid move action [B, 2]) from raw observation rows."""
        s, u = self.params.scenario, self.params.uav
        area = s.area_side_m
        mask = np.asarray(obs["mu_mask"]) > 0.5
        mus = np.asarray(obs["mus"], dtype=np.float64)
        own = (np.asarray(obs["uav"], dtype=np.float64)[:, views.UAV_OWN_XY] + 1.0) / 2.0 * area
        step_m = u.speed_max_mps * s.slot_s
        if self.planner is not None:
            _, slot, mu_xy, _ = views.row_geometry(obs, self.params)
            moved, _ = self.planner.move_m(slot, own, mu_xy, mask)
            move_action = np.clip(moved / step_m, -1.0, 1.0).astype(np.float32)
        else:
            move_action = self._centroid.predict(obs)[0]
            move_m = limit_move_m(np.clip(move_action.astype(np.float64), -1.0, 1.0) * step_m, step_m)
            moved = np.clip(own + move_m, 0.0, area) - own  # as mobility.move_uavs_m
        rel = mus[..., views.MU_REL_XY] * area - moved[:, None, :]
        distance = np.sqrt(s.altitude_m**2 + np.sum(rel**2, axis=-1))
        bits = mus[..., views.MU_TASK] * s.task_bits_max
        return np.where(mask, distance, s.altitude_m), np.where(mask, bits, 0.0), mask, move_action

    def predict(self, obs: Mapping[str, np.ndarray], state=None, episode_start=None, deterministic: bool = True):
        """Actions ``[B, 4M + 2]`` float32 in Box(−1, 1) for raw observation rows; SB3-compatible signature."""
        distance, bits, mask, move_action = self.observation_geometry(obs)
        sol = self.solve_slot(distance, bits, mask)
        pmax = self.params.channel.power_dl_max_w
        shrink = 1.0 - 1e-9  # float64 rounding margin so that rounding down keeps Σ ≤ budget
        blocks = {"w_ul": _budget_action(sol["w_ul"] * shrink), "w_dl": _budget_action(sol["w_dl"] * shrink),
                  "power": _budget_action(sol["p_dl_w"] / pmax * shrink),
                  "alpha": (2.0 * sol["alpha"] - 1.0).astype(np.float32), "move": move_action}
        actions = np.concatenate([blocks[r] for r in self.resources], axis=-1).astype(np.float32)
        # rows without a clear gain: Fairness_All's own actions (float32 rounding can not make it worse)
        fair = self._fair.predict(obs)[0]
        keep_fair = ~(sol["cost"] < sol["cost_fair"] * (1.0 - 1e-6))
        actions = np.where(keep_fair[:, None], fair, actions)
        return np.clip(actions, -1.0, 1.0), None


def _accept(st, cost, new, new_cost):
    """Per row, the new state where its cost is lower (the cost never increases)."""
    better = new_cost < cost
    return {k: np.where(better[:, None], new[k], st[k]) for k in st}, np.where(better, new_cost, cost)
