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

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from thz_uav import allocation, channel, computation, energy, mobility, network
from thz_uav.p11 import make_p11_solver
from thz_uav.p11.common import local_cpu_hz
from thz_uav.params import Params, effective, is_dynamic, validate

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
    if c_local_hz is None or c_mec_hz is None:  # P1.1 for this slot's split
        c_local_hz, c_mec_hz = p11_solver.solve(bits_local, bits_mec, mask, t_ul + t_dl, check_inputs=False)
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


def _scale_to_budget(amount: np.ndarray, budget: float) -> tuple[np.ndarray, np.ndarray]:
    """Scale ``[..., M]`` amounts so their sum is ≤ budget; return (scaled, excess ``[...]`` ≥ 0)."""
    total = amount.sum(axis=-1)
    excess = np.maximum(total - budget, 0.0)
    factor = np.where(total > budget, budget / np.where(total > budget, total, 1.0), 1.0)  # no overflow for tiny totals
    return amount * factor[..., None], excess


class SimCore:
    """K independent scenarios of the paper's network, stepped together.

    Args:
        params: validated :class:`~thz_uav.params.Params`.
        num_scenarios: K, the batch of independent scenarios (each an episode of N slots).
    """

    def __init__(self, params: Params, num_scenarios: int = 1):
        if num_scenarios < 1:
            raise ValueError(f"num_scenarios must be ≥ 1, got {num_scenarios}")
        self.params = validate(params)
        self.num_scenarios = int(num_scenarios)
        self._p11 = make_p11_solver(self.params)
        self._seed_entropy: int | None = None
        self._episode = -1
        self.slot = 0
        self._reset_done = False
        self._dynamic = is_dynamic(self.params)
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

    def _draw_scenario(self, k: int, rng: np.random.Generator) -> None:
        """Draw scenario k's layout, association, UAV starts and the whole episode's tasks."""
        s, u = self.params.scenario, self.params.uav
        V, U, N, area = s.num_uavs, s.num_mus, s.num_slots, s.area_side_m
        if s.placement == "clusters":
            centres = rng.uniform(0.0, area, size=(V, 2))
            sizes = np.full(V, U // V) + (np.arange(V) < U % V)
            cluster = np.repeat(np.arange(V), sizes)
            mu_xy = np.clip(centres[cluster] + rng.normal(0.0, s.cluster_std_m, size=(U, 2)), 0.0, area)
        else:
            centres = None
            cluster = None
            mu_xy = rng.uniform(0.0, area, size=(U, 2))
        uav_xy = rng.uniform(0.0, area, size=(V, 2))
        for _ in range(10_000):  # rejection sampling of starts that respect L_min (C14)
            if not mobility.too_close(uav_xy, u.separation_min_m).any():
                break
            uav_xy = rng.uniform(0.0, area, size=(V, 2))
        if s.association == "cluster":
            perm = rng.permutation(V)
            assoc = perm[cluster]
            self.cluster_centre_m[k, perm] = centres
        else:
            assoc = np.argmin(np.linalg.norm(mu_xy[:, None, :] - uav_xy[None, :, :], axis=-1), axis=1)
            if centres is not None:
                self.cluster_centre_m[k, : len(centres)] = centres
        self.uav_xy_m[k] = uav_xy
        self.mu_xy_m[k] = mu_xy
        self.mu_uav[k] = assoc
        self._tasks_bits[k] = rng.uniform(s.task_bits_min, s.task_bits_max, size=(N + 1, U))
        if s.mobility == "random_walk":
            self._mu_walk_m[k] = rng.normal(0.0, s.mu_speed_mps * s.slot_s, size=(N + 1, U, 2))

    # ------------------------------------------------------------------ the dynamic network
    def _no_events(self) -> dict[str, np.ndarray]:
        K, V, M = self.shape
        zeros = np.zeros((K, V), dtype=np.int64)
        return {"arrivals": zeros, "departures": zeros, "handovers_in": zeros, "handovers_out": zeros, "blocked": zeros,
                "arrived": np.zeros((K, V, M), dtype=bool), "handover_from": self._no_handover.copy()}

    def _reset_network(self) -> None:
        """Draw each scenario's arrivals, lifetimes, the newcomers' tasks and every MU path; admit the initial U.

        Global MU arrays become ``[K, U_cap]``, U_cap = U + the most arrivals of any scenario; MU u of scenario
        k is present in slot n when it has arrived, was admitted and has not left. A padding MU never arrives.
        """
        s, net = self.params.scenario, self.params.network
        K, V, M = self.shape
        U, N, area = s.num_mus, s.num_slots, s.area_side_m
        drawn = []
        for k in range(K):
            rng = np.random.default_rng(np.random.SeedSequence(self._seed_entropy, spawn_key=(self._episode, k, 1)))
            counts = network.arrival_counts(rng, net.arrival_rate_per_slot, N)
            new = int(counts.sum())
            arrive = np.concatenate([np.zeros(U, dtype=np.int64), np.repeat(np.arange(N), counts)])
            if s.placement == "clusters":  # a newcomer joins a cluster chosen uniformly (its UAV under cluster association)
                cluster = rng.integers(V, size=new)
                new_xy = np.clip(self.cluster_centre_m[k, cluster] + rng.normal(0.0, s.cluster_std_m, size=(new, 2)), 0.0, area)
            else:
                cluster = np.full(new, -1)
                new_xy = rng.uniform(0.0, area, size=(new, 2))
            home = np.concatenate([self.mu_uav[k], cluster]) if s.association == "cluster" else np.full(U + new, -1)
            tasks = np.concatenate([self._tasks_bits[k], rng.uniform(s.task_bits_min, s.task_bits_max, size=(N + 1, new))], axis=1)
            leave = arrive + network.lifetimes_slots(rng, net.mean_lifetime_slots, U + new)
            start = np.concatenate([self.mu_xy_m[k], new_xy])
            if s.mobility == "random_walk":  # the initial U walk as in the static model, the newcomers likewise
                walk = (np.concatenate([self._mu_walk_m[k], rng.normal(0.0, s.mu_speed_mps * s.slot_s, size=(N + 1, new, 2))], axis=1),)
            elif s.mobility == "gauss_markov":
                walk = network.gauss_markov_draws(rng, U + new, N)
            else:
                walk = ()
            drawn.append((arrive, leave, home, tasks, start, walk))
        cap = max(len(d[0]) for d in drawn) + 1  # the last MU of every scenario never arrives: see _refresh_mus
        self.mu_arrive_slot = np.full((K, cap), network.NEVER, dtype=np.int64)
        self.mu_leave_slot = np.full((K, cap), network.NEVER, dtype=np.int64)
        self.mu_home_uav = np.full((K, cap), -1, dtype=np.int64)
        self._tasks_bits = np.zeros((K, N + 1, cap))
        start_xy = np.zeros((K, cap, 2))
        steps = np.zeros((N + 1, K, cap, 2))  # random walk
        mean_heading, noise = np.zeros((K, cap)), np.zeros((N + 1, 2, K, cap))  # Gauss–Markov
        for k, (arrive, leave, home, tasks, start, walk) in enumerate(drawn):
            n = len(arrive)
            self.mu_arrive_slot[k, :n], self.mu_leave_slot[k, :n], self.mu_home_uav[k, :n] = arrive, leave, home
            self._tasks_bits[k, :, :n], start_xy[k, :n] = tasks, start
            if s.mobility == "random_walk":
                steps[:, k, :n] = walk[0]
            elif s.mobility == "gauss_markov":
                mean_heading[k, :n], noise[:, :, k, :n] = walk
        # every scenario's paths at once ([N + 1, K, cap, 2] -> [K, N + 1, cap, 2]); padding MUs never move
        if s.mobility == "random_walk":
            path = network.random_walk_path_m(start_xy, steps, self.mu_arrive_slot, area)
        elif s.mobility == "gauss_markov":
            path = network.gauss_markov_path_m(start_xy, self.mu_arrive_slot, mean_heading, noise, s.slot_s, area,
                                               s.gm_memory, s.gm_mean_speed_mps, s.gm_speed_std_mps, s.gm_heading_std_rad)
        else:
            path = np.broadcast_to(start_xy, (N + 1, K, cap, 2))
        self._mu_path_m = np.ascontiguousarray(path.transpose(1, 0, 2, 3))
        self._mu_walk_m = np.zeros((K, 0, cap, 2))  # the walks are in the paths
        self.mu_xy_m = self._mu_path_m[:, 0].copy()
        self.mu_uav = np.full((K, cap), -1, dtype=np.int64)
        self.mu_slot = np.full((K, cap), -1, dtype=np.int64)
        self.mu_blocked_by = np.full((K, cap), -1, dtype=np.int64)  # the UAV that refused the MU, −1 if none
        self.slot_mu = np.full((K, V, M), -1, dtype=np.int64)
        # the initial U: their cluster's UAV, or under nearest association the nearest UAV with a free slot
        # (V rounds of preferences; validation ensures V M ≥ U, so nobody is blocked at the start)
        self._index_schedule()
        self._unserved_now = None
        kk, uu = self._arriving[0]
        if s.association == "cluster":
            self._admit(kk, uu, self.mu_home_uav[kk, uu])
        else:
            prefs = np.argsort(self._distance_to_uavs_m(kk, uu), axis=-1, kind="stable")
            for r in range(V):
                waiting = self.mu_uav[kk, uu] < 0
                self._admit(kk[waiting], uu[waiting], prefs[waiting, r])
        self._refresh_mus()

    def _index_schedule(self) -> None:
        """The episode's action-independent schedule by slot, derived from the drawn arrays (after a reset or a
        checkpoint load): who arrives and whose lifetime ends (present or not), and the tasks slot by slot."""
        N = self.params.scenario.num_slots
        K, cap = self.mu_arrive_slot.shape
        self._first_mu = np.arange(K)[:, None, None] * cap  # flat index of each scenario's MU 0, for the padded views
        self._tasks_by_slot = np.ascontiguousarray(self._tasks_bits.transpose(1, 0, 2))  # [N + 1, K, U_cap]
        self._arriving = network.by_slot(self.mu_arrive_slot, N)
        self._leaving = [k * cap + u for k, u in network.by_slot(self.mu_leave_slot, N)]

    def _distance_to_uavs_m(self, kk: np.ndarray, uu: np.ndarray) -> np.ndarray:
        """Horizontal distances ``[C, V]`` in m from MUs (kk, uu) to every UAV of their scenario."""
        return network.horizontal_distance_m(self.mu_xy_m[kk, uu][:, None], self.uav_xy_m[kk])[:, 0]

    def _admit(self, kk: np.ndarray, uu: np.ndarray, vv: np.ndarray) -> np.ndarray:
        """Give MUs (kk, uu), absent now, the lowest free slots of UAVs vv in MU order; return the accepted mask."""
        ok, slots = network.admit(self.slot_mu < 0, kk, vv)
        kk, uu, vv, slots = kk[ok], uu[ok], vv[ok], slots[ok]
        self.slot_mu[kk, vv, slots] = uu
        self.mu_uav[kk, uu], self.mu_slot[kk, uu] = vv, slots
        return ok

    def _advance_network(self) -> None:
        """Into slot ``self.slot``: MUs move, leave, hand over, arrive; then the padded views are refreshed."""
        s, net = self.params.scenario, self.params.network
        K, V, _ = self.shape
        n = self.slot
        events = self._no_events()  # fresh per-MU arrays; the per-UAV counts are replaced below, not written into
        self.slot_mu = self.slot_mu.copy()  # earlier SlotResults hold the old one
        self.mu_xy_m = self._mu_path_m[:, n].copy()

        mu = self._leaving[n]  # departures: the MUs whose lifetime ends now (flat indices), if present
        vv = self.mu_uav.take(mu)
        present = vv >= 0
        mu, vv = mu[present], vv[present]
        kk = mu // self.mu_uav.shape[1]
        self.slot_mu[kk, vv, self.mu_slot.take(mu)] = -1
        self.mu_uav.put(mu, -1)
        self.mu_slot.put(mu, -1)
        events["departures"] = network.per_uav_counts(kk, vv, (K, V))

        if net.handover:  # to the nearest UAV past the margin, into its free slots (freed ones count next slot)
            target = network.handover_targets(network.horizontal_distance_m(self.mu_xy_m, self.uav_xy_m),
                                              self.mu_uav, net.handover_margin_m)
            kk, uu = np.nonzero(target != self.mu_uav)
            tv, old_v, old_slot = target[kk, uu], self.mu_uav[kk, uu], self.mu_slot[kk, uu]
            ok, slots = network.admit(self.slot_mu < 0, kk, tv)
            kk, uu, tv, old_v, old_slot, slots = kk[ok], uu[ok], tv[ok], old_v[ok], old_slot[ok], slots[ok]
            self.slot_mu[kk, old_v, old_slot] = -1
            self.slot_mu[kk, tv, slots] = uu
            self.mu_uav[kk, uu], self.mu_slot[kk, uu] = tv, slots
            events["handover_from"][kk, tv, slots] = old_v
            events["handovers_in"] = (events["handover_from"] >= 0).sum(axis=-1)
            events["handovers_out"] = network.per_uav_counts(kk, old_v, (K, V))

        kk, uu = self._arriving[n]  # arrivals, after the handovers of present MUs
        if s.association == "cluster":
            vv = self.mu_home_uav[kk, uu]
        else:
            vv = np.argmin(self._distance_to_uavs_m(kk, uu), axis=-1) if kk.size else np.zeros(0, dtype=np.int64)
        ok = self._admit(kk, uu, vv)
        ka, ua, va = kk[ok], uu[ok], vv[ok]
        events["arrived"][ka, va, self.mu_slot[ka, ua]] = True
        events["arrivals"] = events["arrived"].sum(axis=-1)
        if ka.size < kk.size:
            no = ~ok
            self.mu_blocked_by[kk[no], uu[no]] = vv[no]
            events["blocked"] = network.per_uav_counts(kk[no], vv[no], (K, V))
            self._unserved_now = None  # someone new to price
        self._events = events
        self._refresh_mus()

    def _unserved(self) -> tuple[np.ndarray, np.ndarray]:
        """Blocked MUs still in the network in this slot, per UAV that refused them, and the cost of their
        tasks computed locally at the optimal local frequency ``[K, V]`` (zeros in a static network)."""
        K, V, _ = self.shape
        if not self._dynamic:
            return np.zeros((K, V), dtype=np.int64), np.zeros((K, V))
        p = self.params
        if self._unserved_now is None or self._unserved_now[2] <= self.slot:  # the set changed: find it again
            kk, uu = np.nonzero((self.mu_blocked_by >= 0) & (self.mu_leave_slot > self.slot))
            vv = self.mu_blocked_by[kk, uu]
            # (their refusing UAV's flat index, how many per UAV, the first slot the set changes by a departure, and
            # what each one's tasks cost it computed locally, in every slot [C, N + 1])
            cost = (computation.local_only_cost(p.objective.eta, self._tasks_bits[kk, :, uu], p.compute.cycles_per_bit_mu,
                                                local_cpu_hz(p.objective.eta, p.compute), p.compute.capacitance_mu)
                    if p.network.unserved_cost == "local" else None)
            self._unserved_now = (kk * V + vv, network.per_uav_counts(kk, vv, (K, V)),
                                  self.mu_leave_slot[kk, uu].min(initial=network.NEVER), cost)
        group, counts, _, cost = self._unserved_now
        if cost is not None and group.size:  # summed in MU order, as np.add.at would
            return counts.copy(), np.bincount(group, cost[:, self.slot], minlength=K * V).reshape(K, V)
        return counts.copy(), np.zeros((K, V))

    def _refresh_mus(self) -> None:
        """The mask, padded positions and padded tasks of the current slot from ``slot_mu`` (dynamic network)."""
        self.mu_mask = self.slot_mu >= 0
        # Flat gathers along slot_mu. An empty slot (−1) lands on the last MU of the scenario before (or, in scenario
        # 0, of the last one): a padding MU that never arrives, at (0, 0) with no tasks, so it reads the zeros the
        # padded views want without a mask.
        flat = self._first_mu + self.slot_mu
        xy = np.take(self.mu_xy_m.reshape(-1, 2), flat, axis=0)
        xy.flags.writeable = False
        self._mu_xy_padded = xy
        self._tasks_now = np.take(self._tasks_by_slot[self.slot], flat)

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
        return PhysicalActions(
            w_ul=np.where(mask, clean(actions.w_ul, BOUND_SHARE, (K, V, M)), 0.0),
            w_dl=np.where(mask, clean(actions.w_dl, BOUND_SHARE, (K, V, M)), 0.0),
            p_dl_w=np.where(mask, clean(actions.p_dl_w, BOUND_SHARE * p.channel.power_dl_max_w, (K, V, M)), 0.0),
            alpha=np.where(mask, clean(actions.alpha, 1.0, (K, V, M)), 0.0),
            move_m=move,
        )

    def step(self, actions: PhysicalActions) -> SlotResult:
        """Advance every scenario by one slot under ``actions``; see the module docstring for the order."""
        if not self._reset_done:
            raise RuntimeError("call reset() before step()")
        if self.truncated:
            raise RuntimeError("the episode is over (N slots simulated); call reset()")
        p = self.params
        s, ch, c, u = p.scenario, p.channel, p.compute, p.uav
        mask = self.mu_mask
        a = self._sanitise(actions)

        # 2. budgets (C5, C7, C9): scale back, record the excess
        w_ul, excess_ul = _scale_to_budget(a.w_ul, 1.0)
        w_dl, excess_dl = _scale_to_budget(a.w_dl, 1.0)
        p_dl_w, excess_p = _scale_to_budget(a.p_dl_w, ch.power_dl_max_w)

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
            w_ul, w_dl, p_dl_w = allocation.allocate_given_alpha(p, dist_m, task_bits, mask, a.alpha)
            excess_ul, excess_dl, excess_p = (np.zeros((self.num_scenarios, s.num_uavs)),) * 3
        q = mu_slot_quantities(p, dist_m, task_bits, mask, w_ul, w_dl, p_dl_w, a.alpha, self._p11)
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
            task_bits=task_bits, alpha=a.alpha, w_ul=w_ul, w_dl=w_dl, p_dl_w=p_dl_w,
            c_local_hz=c_local, c_mec_hz=c_mec, rate_ul_bps=rate_ul, rate_dl_bps=rate_dl,
            t_local_s=t_local, t_ul_s=t_ul, t_mec_s=t_mec, t_dl_s=t_dl, delay_s=delay,
            e_local_j=e_local, e_ul_j=e_ul, e_mec_j=e_mec, e_dl_j=e_dl,
            uav_xy_m=self.uav_xy_m.copy(), speed_mps=speed_mps, accel_mps2=accel_mps2, e_fly_j=e_fly, energy_j=energy_j,
            delay_sum_s=delay_sum, cost=cost, excess_w_ul=excess_ul, excess_w_dl=excess_dl,
            excess_power_w=excess_p, too_close=close, truncated=False, unserved=unserved, unserved_cost=unserved_cost,
            **self._events,
        )

        # 6. next slot
        self.slot += 1
        if self._dynamic:
            if not self.truncated:
                self._advance_network()
        elif s.mobility == "random_walk":
            self.mu_xy_m = np.clip(self.mu_xy_m + self._mu_walk_m[:, self.slot], 0.0, s.area_side_m)
            self._mu_xy_padded = self._padded_positions()
        result.truncated = self.truncated
        return result

    # ------------------------------------------------------------------ checkpointing
    def _same_params(self, saved: dict[str, Any]) -> bool:
        """Whether a checkpoint's parameters are ours; a checkpoint older than a key (e.g. the ``network``
        section) matches when that key is at its default, which is what the older code ran with."""
        if saved == dataclasses.asdict(self.params):
            return True
        older = _params_from_checkpoint(saved)
        return older is not None and effective(older) == effective(self.params)

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue bit-identically (arrays copied)."""
        keys = ("uav_xy_m", "mu_xy_m", "mu_uav", "_tasks_bits", "_mu_walk_m", "cluster_centre_m", "slot_mu", "mu_mask",
                "_tasks_padded", "_mu_xy_padded", "_prev_move_m")
        if self._dynamic:  # the whole-episode padded tasks are gathered slot by slot instead
            keys = tuple(k for k in keys if k != "_tasks_padded") + (
                "_tasks_now", "_mu_path_m", "mu_arrive_slot", "mu_leave_slot", "mu_home_uav", "mu_slot", "mu_blocked_by")
        state = {k: getattr(self, k).copy() for k in keys if hasattr(self, k)}
        if self._reset_done:
            state["events"] = {k: v.copy() for k, v in self._events.items()}
        state.update(seed_entropy=self._seed_entropy, episode=self._episode, slot=self.slot, reset_done=self._reset_done,
                     params=dataclasses.asdict(self.params), num_scenarios=self.num_scenarios)
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state["num_scenarios"] != self.num_scenarios or not self._same_params(state["params"]):
            raise ValueError("checkpoint was written for other parameters or another number of scenarios")
        for k, v in state.items():
            if isinstance(v, np.ndarray):
                setattr(self, k, v.copy())
        if "events" in state:
            self._events = {k: v.copy() for k, v in state["events"].items()}
        self._seed_entropy, self._episode = state["seed_entropy"], state["episode"]
        self.slot, self._reset_done = state["slot"], state["reset_done"]
        if self._dynamic and self._reset_done:
            if (self.mu_arrive_slot[:, -1] != network.NEVER).any():  # written before the padding MU: add it
                self._append_padding_mu()
            self._index_schedule()
            self._unserved_now = None

    _PADDING_MU = {"mu_arrive_slot": network.NEVER, "mu_leave_slot": network.NEVER, "mu_home_uav": -1, "mu_uav": -1,
                   "mu_slot": -1, "mu_blocked_by": -1, "mu_xy_m": 0.0, "_tasks_bits": 0.0, "_mu_path_m": 0.0}
    """Each global MU array of the dynamic network and the value it holds for a padding MU."""

    def _append_padding_mu(self) -> None:
        """Give every scenario one more MU, a padding MU that never arrives (at the origin, with no tasks), as the
        last: the padded views read empty slots from it (:meth:`_refresh_mus`)."""
        for name, value in self._PADDING_MU.items():
            a = getattr(self, name)
            axis = 2 if name in ("_tasks_bits", "_mu_path_m") else 1  # [K, N + 1, U, ...] or [K, U, ...]
            pad = np.full(a.shape[:axis] + (1,) + a.shape[axis + 1:], value, dtype=a.dtype)
            setattr(self, name, np.concatenate([a, pad], axis=axis))


def _params_from_checkpoint(saved: dict[str, Any]) -> Params | None:
    """The parameters a checkpoint was written with, keys it predates at their defaults (None if unreadable)."""
    from thz_uav.params import ConfigError, from_dict, with_legacy

    try:
        return from_dict(Params, with_legacy(saved))
    except (ConfigError, TypeError, ValueError):
        return None


def zero_actions(core: SimCore) -> PhysicalActions:
    """All-zero actions for ``core`` (no share, no power, α = 0, hover)."""
    K, V, M = core.shape
    zeros = np.zeros((K, V, M))
    return PhysicalActions(w_ul=zeros, w_dl=zeros, p_dl_w=zeros, alpha=zeros, move_m=np.zeros((K, V, 2)))
