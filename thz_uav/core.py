"""The simulator core: a batch of K independent scenarios advanced one slot at a time.

Arrays are shaped ``[K, V, M]`` per (scenario, UAV, padded MU slot) and ``[K, V]`` per UAV. MUs live in
global arrays ``[K, U]``; ``slot_mu`` ``[K, V, M]`` maps each UAV's padded slots to MU indices (−1 = padding).
No learning library is imported here. Actions arrive in physical units (:class:`PhysicalActions`);
the views in :mod:`thz_uav.views` map agents' Box(−1, 1) actions to them.

One step (one slot n):
1. sanitise the actions (NaN → 0, negatives → 0, padded slots → 0, α clipped to [0, 1]);
2. scale each budget back when exceeded (Σω ≤ 1 per direction, Σp ≤ P_max, C5, C7, C9), recording the
   excess for the penalties;
3. move the UAVs (speed limit C15, area bounds) and flag pairs closer than L_min (C14);
4. rates at the new positions, transmission delays (with the rate floor), P1.1 for the CPU frequencies;
5. per-MU delays and energies, per-UAV flight energy, energy, delay sum and cost;
6. draw the next slot's tasks (and move MUs under random-walk mobility); truncate after N slots;
7. under a dynamic network (:func:`thz_uav.params.is_dynamic`, :mod:`thz_uav.network`): MUs move, leave, hand
   over and arrive, and each UAV's MU slots are updated for the next slot (an MU keeps its slot while it stays
   with its UAV; a newcomer takes the UAV's lowest free slot).

Randomness: episode e of scenario k draws everything (layout, association, UAV starts, every slot's
tasks, MU walks) at reset from ``SeedSequence(seed, spawn_key=(e, k))``, and the actions never consume
randomness. Two methods evaluated with one seed therefore see identical MU layouts and tasks (common
random numbers), and scenario k is the same whatever K is. The dynamic network draws its arrivals,
lifetimes, the arrivals' tasks and every walk from a second stream, ``SeedSequence(seed, spawn_key=(e, k, 1))``,
so the static draws, and every static trace, are unchanged by it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from thz_uav import allocation, channel, computation, energy, mobility, mu_mobility, resources
from thz_uav.p11 import make_p11_solver
from thz_uav.core_state import CoreState
from thz_uav.params import Params, is_dynamic, num_mus_min_problem, validate
from thz_uav.population import Population

BOUND_SHARE = 1e6
"""Largest share accepted per MU before budget scaling (keeps sums finite for absurd inputs)."""


@dataclass
class PhysicalActions:
    """One slot's decisions in physical units, every array ``[K, V, M]`` except ``move_m``."""

    w_ul: np.ndarray
    """Uplink share ω_ul of B_ul per MU (dimensionless, ≥ 0; Σ over a UAV's MUs should be ≤ 1)."""
    w_dl: np.ndarray
    """Downlink share ω_dl of B_dl per MU."""
    p_dl_w: np.ndarray
    """Downlink power per MU in W (Σ should be ≤ P_max)."""
    alpha: np.ndarray
    """Offloaded fraction α ∈ [0, 1] per MU."""
    move_m: np.ndarray
    """Requested UAV displacement (Δx, Δy) in m, ``[K, V, 2]``."""
    extra: Mapping[str, np.ndarray] = field(default_factory=dict)
    """The values of registered resources beyond the five, by resource name (:mod:`thz_uav.resources`)."""

    def __getitem__(self, resource: str) -> np.ndarray:
        """The value of ``resource`` (by its registry name: ``actions["power"]`` is ``actions.p_dl_w``)."""
        r = resources.get(resource)
        return getattr(self, r.field) if r.field in resources.BUILT_IN_FIELDS else self.extra[resource]

    def values(self) -> dict[str, np.ndarray]:
        """``{resource: value}`` over every registered resource."""
        return {r: self[r] for r in resources.names()}

    def replaced(self, resource: str, value: np.ndarray) -> "PhysicalActions":
        """The same actions with ``resource`` set to ``value``."""
        return PhysicalActions.of({**self.values(), resource: value})

    @classmethod
    def of(cls, values: Mapping[str, np.ndarray]) -> "PhysicalActions":
        """From ``{resource: value}`` over every registered resource."""
        missing = [r for r in resources.REGISTRY if r not in values]
        if missing:
            raise ValueError(f"PhysicalActions.of: no value for {', '.join(missing)}")
        return cls(**{r.field: values[r.name] for r in resources.BUILT_IN},
                   extra={r.name: values[r.name] for r in resources.REGISTRY.values()
                          if r.field not in resources.BUILT_IN_FIELDS})


@dataclass
class SlotResult:
    """Everything computed in one slot. Per MU ``[K, V, M]`` (0 in padded slots), per UAV ``[K, V]``."""

    slot: int
    """Index n of the slot just simulated (0-based)."""
    mu_mask: np.ndarray
    mu_index: np.ndarray
    mu_xy_m: np.ndarray
    distance_m: np.ndarray
    task_bits: np.ndarray
    alpha: np.ndarray
    w_ul: np.ndarray
    w_dl: np.ndarray
    p_dl_w: np.ndarray
    c_local_hz: np.ndarray
    c_mec_hz: np.ndarray
    rate_ul_bps: np.ndarray
    rate_dl_bps: np.ndarray
    t_local_s: np.ndarray
    t_ul_s: np.ndarray
    t_mec_s: np.ndarray
    t_dl_s: np.ndarray
    delay_s: np.ndarray
    e_local_j: np.ndarray
    e_ul_j: np.ndarray
    e_mec_j: np.ndarray
    e_dl_j: np.ndarray
    uav_xy_m: np.ndarray
    speed_mps: np.ndarray
    accel_mps2: np.ndarray
    """|v(n) − v(n−1)| per UAV in m/s² (velocity = displacement / τ; v(−1) = 0 at the episode start)."""
    e_fly_j: np.ndarray
    energy_j: np.ndarray
    delay_sum_s: np.ndarray
    cost: np.ndarray
    """c_v per UAV: η E_v + (1 − η) Σ_u T_u over its served MUs, plus ``unserved_cost``."""
    excess_w_ul: np.ndarray
    excess_w_dl: np.ndarray
    excess_power_w: np.ndarray
    too_close: np.ndarray
    truncated: bool
    arrivals: np.ndarray
    """MUs that joined each UAV at the start of this slot by arrival ``[K, V]`` (int; 0 in a static network)."""
    departures: np.ndarray
    """MUs that left each UAV at the start of this slot (their lifetime ended) ``[K, V]``."""
    handovers_in: np.ndarray
    """MUs handed over to each UAV at the start of this slot ``[K, V]``."""
    handovers_out: np.ndarray
    """MUs handed over from each UAV to another at the start of this slot ``[K, V]``."""
    blocked: np.ndarray
    """Arrivals each UAV refused at the start of this slot because its M slots were full ``[K, V]``."""
    arrived: np.ndarray
    """True where the MU arrived at the start of this slot ``[K, V, M]``."""
    handover_from: np.ndarray
    """The UAV an MU was handed over from at the start of this slot, −1 if none ``[K, V, M]``."""
    unserved: np.ndarray
    """MUs in the network this slot that the UAV refused on arrival (blocked, until they leave) ``[K, V]``."""
    unserved_cost: np.ndarray
    """Their cost, each task computed locally (``network.unserved_cost=local``; else 0), part of ``cost`` ``[K, V]``."""
    extra: Mapping[str, np.ndarray] = field(default_factory=dict)
    """The sanitised values of registered resources beyond the five ``[K, V, M]``, by resource name."""

    def mu_cost(self, eta: float) -> np.ndarray:
        """The MU part of c_v ``[K, V]``: c_v without the flight's η E_fly and the unserved MUs' cost."""
        return self.cost - eta * self.e_fly_j - self.unserved_cost

    @property
    def utility(self) -> np.ndarray:
        """Network utility per scenario, −Σ_v c_v ``[K]`` (larger is better)."""
        return -self.cost.sum(axis=-1)


def mu_slot_quantities(params: Params, distance_m: np.ndarray, task_bits: np.ndarray, mask: np.ndarray,
                       w_ul: np.ndarray, w_dl: np.ndarray, p_dl_w: np.ndarray, alpha: np.ndarray, p11_solver,
                       c_local_hz: np.ndarray | None = None, c_mec_hz: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Every per-MU quantity of one slot ``[..., M]`` from feasible allocations (budgets already met).

    Rates at the given distances, the task split, transmission delays (with the rate floor), the CPU
    frequencies from P1.1 (unless given), computation delays, the task delay and the four energies; 0 in
    padded slots. Shared by :meth:`SimCore.step` and the optimisation reference, so both see one model.
    """
    ch, c = params.channel, params.compute
    gain_lin = channel.path_gain_lin(distance_m, ch.gain_ref_lin, ch.absorption_per_m)  # same both ways
    rate_ul = channel.rate_from_gain_bps(w_ul, ch.bandwidth_ul_hz, np.where(mask, ch.power_ul_w, 0.0), gain_lin,
                                         ch.noise_w_per_hz)
    rate_dl = channel.rate_from_gain_bps(w_dl, ch.bandwidth_dl_hz, p_dl_w, gain_lin, ch.noise_w_per_hz)
    bits_local = computation.local_bits(task_bits, alpha)
    bits_mec = computation.offloaded_bits(task_bits, alpha)
    t_ul = computation.transmit_delay_s(bits_mec, rate_ul, ch.rate_floor_bps)
    t_dl = computation.transmit_delay_s(computation.result_bits(bits_mec, c.result_ratio), rate_dl, ch.rate_floor_bps)
    if c_local_hz is None or c_mec_hz is None:  # P1.1 for this slot's split, for the frequencies not given
        solved_local, solved_mec = p11_solver.solve(bits_local, bits_mec, mask, t_ul + t_dl, check_inputs=False)
        c_local_hz = solved_local if c_local_hz is None else c_local_hz
        c_mec_hz = solved_mec if c_mec_hz is None else c_mec_hz
    t_local = computation.compute_delay_s(bits_local, c.cycles_per_bit_mu, c_local_hz)
    t_mec = computation.compute_delay_s(bits_mec, c.cycles_per_bit_uav, c_mec_hz)
    return {
        "rate_ul_bps": rate_ul, "rate_dl_bps": rate_dl, "c_local_hz": c_local_hz, "c_mec_hz": c_mec_hz,
        "t_local_s": t_local, "t_ul_s": t_ul, "t_mec_s": t_mec, "t_dl_s": t_dl,
        "delay_s": np.where(mask, computation.task_delay_s(t_local, t_ul, t_mec, t_dl, c.delay_model), 0.0),
        "e_local_j": computation.compute_energy_j(bits_local, c.cycles_per_bit_mu, c_local_hz, c.capacitance_mu),
        "e_mec_j": computation.compute_energy_j(bits_mec, c.cycles_per_bit_uav, c_mec_hz, c.capacitance_uav),
        "e_ul_j": computation.transmit_energy_j(t_ul, ch.power_ul_w),
        "e_dl_j": computation.transmit_energy_j(t_dl, p_dl_w),
    }


def mu_slot_cost(eta: float, q: Mapping[str, np.ndarray]) -> np.ndarray:
    """The MU part of c_v ``[...]``, η Σ_u E_u + (1 − η) Σ_u T_u, from :func:`mu_slot_quantities`' output: the one
    formula of the slot's MU cost (the core adds the flight to the energy before weighing it)."""
    energy_j = np.sum(q["e_local_j"] + q["e_ul_j"] + q["e_mec_j"] + q["e_dl_j"], axis=-1)
    return computation.uav_cost(eta, energy_j, q["delay_s"].sum(axis=-1))


def _scale_to_budget(amount: np.ndarray, budget: float) -> tuple[np.ndarray, np.ndarray]:
    """Scale ``[..., M]`` amounts so their sum is ≤ budget; return (scaled, excess ``[...]`` ≥ 0)."""
    total = amount.sum(axis=-1)
    excess = np.maximum(total - budget, 0.0)
    factor = np.where(total > budget, budget / np.where(total > budget, total, 1.0), 1.0)  # no overflow for tiny totals
    return amount * factor[..., None], excess


class SimCore(Population, CoreState):
    """K independent scenarios of the paper's network, stepped together.

    Args:
        params: validated :class:`~thz_uav.params.Params`.
        num_scenarios: K, the batch of independent scenarios (each an episode of N slots).
        num_mus_min: a range of network sizes (a training distribution, static networks only): each episode of
            each scenario draws its number of MUs uniformly from [num_mus_min, scenario.num_mus]; the MU arrays
            keep scenario.num_mus entries, the absent ones outside every UAV's slots. ``None`` (the default):
            always scenario.num_mus, and so is ``num_mus_min = scenario.num_mus``, bit for bit.
    """

    def __init__(self, params: Params, num_scenarios: int = 1, num_mus_min: int | None = None):
        if num_scenarios < 1:
            raise ValueError(f"num_scenarios must be ≥ 1, got {num_scenarios}")
        self.params = validate(params)
        self.num_scenarios = int(num_scenarios)
        problem = num_mus_min_problem(self.params, num_mus_min)
        if problem:
            raise ValueError(f"num_mus_min {problem}")
        self.num_mus_min = num_mus_min
        self._p11 = make_p11_solver(self.params)
        self._seed_entropy: int | None = None
        self._episode = -1
        self.slot = 0
        self._reset_done = False
        self._dynamic = is_dynamic(self.params)
        self._mus_walk = mu_mobility.model(self.params.scenario.mobility).moves_in_static_network
        self._no_handover = np.full(self.shape, -1, dtype=np.int64)  # "handed over from nobody", copied per slot
        self._events = self._no_events()
        self._unserved_now = None  # the dynamic network's blocked MUs still present, cached (see _unserved)

    # ------------------------------------------------------------------ shapes and constants
    @property
    def shape(self) -> tuple[int, int, int]:
        s = self.params.scenario
        return self.num_scenarios, s.num_uavs, s.max_mus_per_uav

    @property
    def episode(self) -> int:
        """Index of the current episode in the seeded sequence (0 after ``reset(seed=...)``)."""
        return self._episode

    @property
    def p11_stats(self) -> dict[str, int]:
        """Counters of the P1.1 solver (CVXPY solves, fallbacks) where it keeps them."""
        return {k: getattr(self._p11, k) for k in ("n_solves", "n_fallbacks", "n_inaccurate_accepted") if hasattr(self._p11, k)}

    # ------------------------------------------------------------------ reset
    def reset(self, seed: int | None = None, episode: int | None = None) -> None:
        """Start a new episode in every scenario.

        ``seed`` restarts the episode sequence at 0 (``episode`` picks another index of it); no seed
        continues with the next episode of the current sequence (fresh OS entropy if never seeded).
        """
        if seed is not None:
            self._seed_entropy = int(seed)
            self._episode = 0 if episode is None else int(episode)
        else:
            if self._seed_entropy is None:
                self._seed_entropy = int(np.random.SeedSequence().entropy % (2**63))
            self._episode = self._episode + 1 if episode is None else int(episode)
        s = self.params.scenario
        K, V, M = self.shape
        U, N = s.num_mus, s.num_slots
        self.uav_xy_m = np.empty((K, V, 2))
        self.mu_xy_m = np.empty((K, U, 2))
        self.mu_uav = np.empty((K, U), dtype=np.int64)
        self._tasks_bits = np.empty((K, N + 1, U))
        self._mu_walk_m = np.zeros((K, N + 1, U, 2))
        self.cluster_centre_m = np.full((K, V, 2), np.nan)
        for k in range(K):
            rng = np.random.default_rng(np.random.SeedSequence(self._seed_entropy, spawn_key=(self._episode, k)))
            self._draw_scenario(k, rng)
        self._prev_move_m = np.zeros((K, V, 2))  # the UAVs start at rest
        self.slot = 0
        self._events = self._no_events()
        if self._dynamic:
            self._reset_network()
        else:
            self.slot_mu = np.full((K, V, M), -1, dtype=np.int64)
            for k in range(K):
                for v in range(V):
                    members = np.flatnonzero(self.mu_uav[k] == v)
                    self.slot_mu[k, v, : members.size] = members
            self.mu_mask = self.slot_mu >= 0
            # per-UAV padded views, gathered once per episode (positions again after each MU move)
            self._tasks_padded = np.where(self.mu_mask[:, None], self._gather(self._tasks_bits.transpose(0, 2, 1))
                                          .transpose(0, 3, 1, 2), 0.0)  # [K, N + 1, V, M]
            self._mu_xy_padded = self._padded_positions()
        self._reset_done = True

    # ------------------------------------------------------------------ padded views of the MUs
    def _gather(self, per_mu: np.ndarray) -> np.ndarray:
        """``[K, U, ...]`` -> ``[K, V, M, ...]`` along ``slot_mu`` (padded slots get MU 0's value; mask them)."""
        K = self.num_scenarios
        idx = np.where(self.mu_mask, self.slot_mu, 0)
        return per_mu[np.arange(K)[:, None, None], idx]

    def _padded_positions(self) -> np.ndarray:
        """MU positions ``[K, V, M, 2]`` in m along ``slot_mu``, 0 in padded slots (read-only: results share it)."""
        xy = np.where(self.mu_mask[..., None], self._gather(self.mu_xy_m), 0.0)
        xy.flags.writeable = False
        return xy

    @property
    def task_bits(self) -> np.ndarray:
        """Current slot's task sizes D_pre ``[K, V, M]`` in bits (0 in padded slots)."""
        if self._dynamic:
            return self._tasks_now
        return self._tasks_padded[:, self.slot]

    @property
    def padded_mu_xy_m(self) -> np.ndarray:
        """MU positions ``[K, V, M, 2]`` in m (0 in padded slots; read-only)."""
        return self._mu_xy_padded

    @property
    def uav_velocity_mps(self) -> np.ndarray:
        """Each UAV's velocity over the last slot ``[K, V, 2]`` in m/s (0 at the episode start)."""
        return self._prev_move_m / self.params.scenario.slot_s

    @property
    def truncated(self) -> bool:
        return self.slot >= self.params.scenario.num_slots

    # ------------------------------------------------------------------ step
    def _sanitise(self, actions: PhysicalActions) -> PhysicalActions:
        K, V, M = self.shape
        p = self.params
        mask = self.mu_mask

        def clean(x, hi, shape):
            x = np.asarray(x, dtype=np.float64)
            if not np.isfinite(x).all():  # the common case skips nan_to_num's extra passes
                x = np.nan_to_num(x, nan=0.0, posinf=hi, neginf=0.0)
            return np.broadcast_to(np.clip(x, 0.0, hi), shape)

        move = np.broadcast_to(np.asarray(actions.move_m, dtype=np.float64), (K, V, 2))
        big_m = 1e3 * p.scenario.area_side_m
        if not np.isfinite(move).all():
            move = np.nan_to_num(move, nan=0.0, posinf=big_m, neginf=-big_m)
        move = np.clip(move, -big_m, big_m)
        values = {"move": move}
        for r in resources.REGISTRY.values():
            if r.per_mu:  # budgeted: any share up to BOUND_SHARE × the budget (then scaled back); else [0, 1]
                hi = BOUND_SHARE * r.budget_value(p) if r.budget is not None else r.budget_value(p)
                values[r.name] = np.where(mask, clean(actions[r.name], hi, (K, V, M)), 0.0)
        return PhysicalActions.of(values)

    def step(self, actions: PhysicalActions) -> SlotResult:
        """Advance every scenario by one slot under ``actions``; see the module docstring for the order."""
        if not self._reset_done:
            raise RuntimeError("call reset() before step()")
        if self.truncated:
            raise RuntimeError("the episode is over (N slots simulated); call reset()")
        p = self.params
        s, u = p.scenario, p.uav
        mask = self.mu_mask
        a = self._sanitise(actions)

        # 2. budgets (C5, C7, C9): scale back, record the excess
        within, excess = {}, {}
        for r in resources.REGISTRY.values():
            if r.budget is not None:
                within[r.field], excess[r.excess_field] = _scale_to_budget(a[r.name], r.budget_value(p))

        # 3. UAV moves (C15, area) and separation (C14)
        move_m = a.move_m
        if u.accel_max_mps2 > 0:
            move_m = mobility.limit_accel_m(move_m, self._prev_move_m, u.accel_max_mps2 * s.slot_s**2)
        old_xy_m = self.uav_xy_m
        self.uav_xy_m, travelled_m = mobility.move_uavs_m(old_xy_m, move_m, u.speed_max_mps * s.slot_s, s.area_side_m)
        flown_m = self.uav_xy_m - old_xy_m
        accel_mps2 = mobility.norm_xy(flown_m - self._prev_move_m) / s.slot_s**2
        self._prev_move_m = flown_m
        speed_mps = travelled_m / s.slot_s
        close = mobility.too_close(self.uav_xy_m, u.separation_min_m)

        # 4. links at the new positions
        mu_xy_m = self._mu_xy_padded
        # padded slots: the distance to the point under the UAV (H), so that every gain stays finite
        dist_m = np.where(mask, channel.distance_m(self.uav_xy_m[:, :, None, :], mu_xy_m, s.altitude_m), s.altitude_m)
        task_bits = self.task_bits
        if p.actions.allocation == "optimal":  # the hybrid: shares and powers solved for this slot's α
            within = dict(zip(within, allocation.allocate_given_alpha(p, dist_m, task_bits, mask, a.alpha)))
            excess = {key: np.zeros((self.num_scenarios, s.num_uavs)) for key in excess}
        extra = dict(a.extra)
        q = mu_slot_quantities(p, dist_m, task_bits, mask, alpha=a.alpha, p11_solver=self._p11,
                               **within, **resources.physics_inputs(p, extra, mask))
        c_local, c_mec, rate_ul, rate_dl = q["c_local_hz"], q["c_mec_hz"], q["rate_ul_bps"], q["rate_dl_bps"]
        t_local, t_ul, t_mec, t_dl, delay = q["t_local_s"], q["t_ul_s"], q["t_mec_s"], q["t_dl_s"], q["delay_s"]
        e_local, e_ul, e_mec, e_dl = q["e_local_j"], q["e_ul_j"], q["e_mec_j"], q["e_dl_j"]
        e_fly = energy.flight_energy_j(speed_mps, u, s.slot_s)
        energy_j = e_fly + np.sum(e_local + e_ul + e_mec + e_dl, axis=-1)
        delay_sum = delay.sum(axis=-1)
        unserved, unserved_cost = self._unserved()
        cost = computation.uav_cost(p.objective.eta, energy_j, delay_sum) + unserved_cost

        result = SlotResult(
            slot=self.slot, mu_mask=mask, mu_index=self.slot_mu, mu_xy_m=mu_xy_m, distance_m=dist_m,
            task_bits=task_bits, alpha=a.alpha, **within,
            c_local_hz=c_local, c_mec_hz=c_mec, rate_ul_bps=rate_ul, rate_dl_bps=rate_dl,
            t_local_s=t_local, t_ul_s=t_ul, t_mec_s=t_mec, t_dl_s=t_dl, delay_s=delay,
            e_local_j=e_local, e_ul_j=e_ul, e_mec_j=e_mec, e_dl_j=e_dl,
            uav_xy_m=self.uav_xy_m.copy(), speed_mps=speed_mps, accel_mps2=accel_mps2, e_fly_j=e_fly, energy_j=energy_j,
            delay_sum_s=delay_sum, cost=cost, **excess, too_close=close, truncated=False, unserved=unserved,
            unserved_cost=unserved_cost, extra=extra, **self._events,
        )

        # 6. next slot
        self.slot += 1
        if self._dynamic:
            if not self.truncated:
                self._advance_network()
        elif self._mus_walk:
            self.mu_xy_m = np.clip(self.mu_xy_m + self._mu_walk_m[:, self.slot], 0.0, s.area_side_m)
            self._mu_xy_padded = self._padded_positions()
        result.truncated = self.truncated
        return result

def zero_actions(core: SimCore) -> PhysicalActions:
    """All-zero actions for ``core`` (no share, no power, α = 0, hover)."""
    K, V, M = core.shape
    return PhysicalActions.of({r.name: np.zeros((K, V, M) if r.per_mu else (K, V, 2))
                               for r in resources.REGISTRY.values()})
