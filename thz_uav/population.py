"""The MU population of :class:`thz_uav.core.SimCore`: the static draws of a scenario and the dynamic network's
arrivals, departures, mobility and handover (:mod:`thz_uav.network` holds their pure functions).

:class:`Population` is a mixin of the core: its methods read and write the core's MU arrays (``mu_xy_m``,
``mu_uav``, ``slot_mu``, ``mu_mask``, the padded views) and nothing else of it, so the slot physics
(:mod:`thz_uav.core`) and the population can be read, and changed, apart.
"""
from __future__ import annotations

import numpy as np

from thz_uav import computation, mobility, mu_mobility, network
from thz_uav.p11.common import local_cpu_hz


class Population:
    """The MUs of K scenarios: static draws at reset; under a dynamic network their arrivals, lifetimes, paths,
    handovers and admission into the UAVs' slots, slot by slot."""

    def _draw_scenario(self, k: int, rng: np.random.Generator) -> None:
        """Draw scenario k's layout, association, UAV starts and the whole episode's tasks.

        With a range of network sizes (``num_mus_min`` of the core), the scenario first draws its U uniformly from
        [num_mus_min, scenario.num_mus] and its MUs past U are absent: no UAV, no tasks, at the origin."""
        s, u = self.params.scenario, self.params.uav
        V, U, N, area = s.num_uavs, s.num_mus, s.num_slots, s.area_side_m
        if self.num_mus_min is not None and self.num_mus_min < U:
            U = int(rng.integers(self.num_mus_min, U + 1))  # absent past U: see the padding below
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
        self.mu_xy_m[k, :U] = mu_xy
        self.mu_uav[k, :U] = assoc
        self._tasks_bits[k, :, :U] = rng.uniform(s.task_bits_min, s.task_bits_max, size=(N + 1, U))
        steps = mu_mobility.model(s.mobility).reset_steps_m(rng, s, U)
        if steps is not None:
            self._mu_walk_m[k, :, :U] = steps
        if U < s.num_mus:  # the absent MUs of a smaller network
            self.mu_xy_m[k, U:], self.mu_uav[k, U:], self._tasks_bits[k, :, U:] = 0.0, -1, 0.0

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
        moves = mu_mobility.model(s.mobility)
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
            walk = moves.network_draws(rng, s, self._mu_walk_m[k], new)
            drawn.append((arrive, leave, home, tasks, start, walk))
        cap = max(len(d[0]) for d in drawn) + 1  # the last MU of every scenario never arrives: see _refresh_mus
        self.mu_arrive_slot = np.full((K, cap), network.NEVER, dtype=np.int64)
        self.mu_leave_slot = np.full((K, cap), network.NEVER, dtype=np.int64)
        self.mu_home_uav = np.full((K, cap), -1, dtype=np.int64)
        self._tasks_bits = np.zeros((K, N + 1, cap))
        start_xy = np.zeros((K, cap, 2))
        for k, (arrive, leave, home, tasks, start, _) in enumerate(drawn):
            n = len(arrive)
            self.mu_arrive_slot[k, :n], self.mu_leave_slot[k, :n], self.mu_home_uav[k, :n] = arrive, leave, home
            self._tasks_bits[k, :, :n], start_xy[k, :n] = tasks, start
        # every scenario's paths at once ([N + 1, K, cap, 2] -> [K, N + 1, cap, 2]); padding MUs never move
        path = moves.paths_m(s, start_xy, [d[5] for d in drawn], self.mu_arrive_slot)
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
