r"""The dynamic network (ours, beyond the paper): MU arrivals, departures, mobility and handover.

Pure, vectorised functions; :class:`thz_uav.core.SimCore` uses them when :func:`thz_uav.params.is_dynamic`
holds (``configs/dynamic.yaml``). The model, as ``../shared/SPEC.md`` settles it:

- **Arrivals**: a Poisson number of MUs per slot network-wide (rate λ), placed by the scenario's placement;
  the episode starts with U MUs. **Departures**: each MU leaves after a geometric lifetime (mean L slots),
  so the steady state holds about λ L MUs.
- **Capacity**: a UAV holds at most M MUs. An arrival beyond that is blocked and counted; it does not retry.
- **Mobility**: static, random walk, or Gauss–Markov (:func:`gauss_markov_path_m`).
- **Handover** (``association=nearest``): an MU moves to another UAV when that UAV is closer than its own by
  more than a hysteresis margin, and has a free slot. Slots are independent (a task is drawn, offloaded
  and finished within its slot), so nothing is in flight across a handover: the MU's next task is served by
  its new UAV.

Every random draw (arrival times, places, lifetimes, tasks, walks) depends on the seed and the episode
only, never on actions: two policies see the same arrival process. Which arrivals are blocked and who
hands over can depend on where the UAVs fly (nearest association), as it must.
"""
from __future__ import annotations

import numpy as np

from thz_uav.mobility import norm_xy

NEVER = np.iinfo(np.int64).max // 2
"""Slot index standing for "never" (an MU that never leaves, a padding MU that never arrives)."""


# ---------------------------------------------------------------------------------------------
# The action-independent processes, drawn at reset
# ---------------------------------------------------------------------------------------------

def arrival_counts(rng: np.random.Generator, rate_per_slot: float, num_slots: int) -> np.ndarray:
    """MUs arriving at the start of each slot ``[N]`` (int): 0 at slot 0 (the initial U are the episode's
    start), Poisson(λ) at slots 1 … N − 1."""
    counts = np.zeros(num_slots, dtype=np.int64)
    if rate_per_slot > 0 and num_slots > 1:
        counts[1:] = rng.poisson(rate_per_slot, size=num_slots - 1)
    return counts


def lifetimes_slots(rng: np.random.Generator, mean_lifetime_slots: float, size: int) -> np.ndarray:
    """Each MU's lifetime in slots ``[size]`` (int ≥ 1): geometric with mean ``mean_lifetime_slots``, i.e.
    it leaves after each slot with probability 1/mean; :data:`NEVER` when the mean is 0 (MUs never leave)."""
    if mean_lifetime_slots <= 0:
        return np.full(size, NEVER, dtype=np.int64)
    return rng.geometric(min(1.0, 1.0 / mean_lifetime_slots), size=size).astype(np.int64)


def random_walk_path_m(start_xy_m, steps_m, arrive_slot, area_side_m) -> np.ndarray:
    """Positions ``[N + 1, ..., 2]`` of random-walking MUs: ``x(n) = clip(x(n − 1) + steps(n))`` from the slot
    after each MU's arrival on (before it, the MU waits at its start), clipped to the area.

    start_xy_m ``[..., 2]``, steps_m ``[N + 1, ..., 2]`` in m, arrive_slot ``[...]`` (any batch shape).
    """
    path = np.empty_like(np.asarray(steps_m, dtype=np.float64))
    xy = np.asarray(start_xy_m, dtype=np.float64).copy()
    path[0] = xy
    for n in range(1, path.shape[0]):
        moving = (n > arrive_slot)[..., None]
        xy = np.where(moving, np.clip(xy + steps_m[n], 0.0, area_side_m), xy)
        path[n] = xy
    return path


def reflect_m(x_m, side_m) -> tuple[np.ndarray, np.ndarray]:
    """Fold coordinates back into [0, side] by reflection at the walls; return (folded, flipped), flipped
    True where an odd number of reflections reversed the direction of travel along that axis."""
    x = np.asarray(x_m, dtype=np.float64)
    folded = x.copy()
    return folded, _fold(folded, side_m)


def _fold(x, side_m) -> np.ndarray:
    """:func:`reflect_m` in place on the float64 array x; returns ``flipped``."""
    flipped = np.zeros(x.shape, dtype=bool)
    out = (x < 0.0) | (x > side_m)
    if out.any():  # most coordinates lie inside: fold only the others
        period = 2.0 * side_m
        y = np.mod(x[out], period)
        flipped[out] = y > side_m
        x[out] = np.where(y > side_m, period - y, y)
    return flipped


def gauss_markov_draws(rng: np.random.Generator, num_mus: int, num_slots: int) -> tuple[np.ndarray, np.ndarray]:
    """The random inputs of :func:`gauss_markov_path_m` for ``num_mus`` MUs: (mean heading ``[U]`` uniform in
    [0, 2π), standard normals ``[N + 1, 2, U]`` for speed and heading)."""
    return rng.uniform(0.0, 2.0 * np.pi, size=num_mus), rng.standard_normal(size=(num_slots + 1, 2, num_mus))


def ar1(first, drift, noise, memory: float) -> np.ndarray:
    """The AR(1) recursion ``y(0) = first``, ``y(n) = memory · y(n − 1) + drift + noise(n)`` along axis 0.
    first ``[...]``, drift scalar or ``[...]``, noise ``[N + 1, ...]`` (noise(0) unused); returns ``[N + 1, ...]``.
    One vectorised step per slot (faster than a filter for the few hundred slots of an episode)."""
    noise = np.asarray(noise, dtype=np.float64)
    y = np.empty(noise.shape)
    y[0] = first
    np.add(drift, noise[1:], out=y[1:])  # the inputs drift + noise(n), then the recursion over them in place
    for n in range(1, y.shape[0]):
        y[n] += memory * y[n - 1]
    return y


def gauss_markov_path_m(start_xy_m, arrive_slot, mean_heading_rad, noise, slot_s: float, area_side_m: float,
                        memory: float, mean_speed_mps: float, speed_std_mps: float, heading_std_rad: float) -> np.ndarray:
    r"""Positions ``[N + 1, ..., 2]`` of MUs under the Gauss–Markov model (Liang & Haas 1999; Camp et al. 2002).

    Speed and heading follow
    :math:`s_n = a s_{n-1} + (1 - a)\bar s + \sqrt{1 - a^2}\,\sigma_s w_n` and
    :math:`\theta_n = a \theta_{n-1} + (1 - a)\bar\theta + \sqrt{1 - a^2}\,\sigma_\theta w'_n` from
    :math:`s_0 = \bar s`, :math:`\theta_0 = \bar\theta`, with memory a, mean speed :math:`\bar s`, a mean heading
    :math:`\bar\theta` per MU, and standard normals w, w' (``noise[n, 0]``, ``noise[n, 1]``;
    :func:`gauss_markov_draws`). In slot n an MU moves :math:`\max(s_{n-1}, 0)\,\tau(\cos\theta_{n-1},
    \sin\theta_{n-1})`, from the slot after its arrival on. The walls reflect it: the free path is folded back
    into the area, which mirrors the direction of travel at each wall (and with it the heading process, whose
    noise is symmetric).

    start_xy_m ``[..., 2]``, arrive_slot and mean_heading_rad ``[...]``, noise ``[N + 1, 2, ...]`` (any batch
    shape, e.g. scenarios × MUs). Vectorised over MUs; the speed and heading recursions take one step per slot.
    """
    start = np.asarray(start_xy_m, dtype=np.float64)
    noise = np.asarray(noise, dtype=np.float64)
    scale = np.sqrt(max(0.0, 1.0 - memory * memory))
    mean_heading = np.asarray(mean_heading_rad, dtype=np.float64)
    speed = ar1(np.full(start.shape[:-1], float(mean_speed_mps)), (1 - memory) * mean_speed_mps,
                scale * speed_std_mps * noise[:, 0], memory)
    heading = ar1(mean_heading, (1 - memory) * mean_heading, scale * heading_std_rad * noise[:, 1], memory)
    slots = np.arange(1, noise.shape[0]).reshape((-1,) + (1,) * start[..., 0].ndim)
    step = np.where(slots > np.asarray(arrive_slot), np.maximum(speed[:-1], 0.0) * slot_s, 0.0)  # [N, ...]
    path = np.empty(noise.shape[:1] + start.shape)  # the free path, then folded into the area in place
    path[0] = start
    for axis, trig in enumerate((np.cos, np.sin)):
        moves = trig(heading[:-1])
        moves *= step
        np.add(start[..., axis], np.cumsum(moves, axis=0, out=moves), out=path[1:, ..., axis])
    _fold(path, area_side_m)
    return path


# ---------------------------------------------------------------------------------------------
# Association and admission, every slot
# ---------------------------------------------------------------------------------------------

def horizontal_distance_m(mu_xy_m, uav_xy_m) -> np.ndarray:
    """Horizontal MU–UAV distances: mu ``[K, U, 2]``, uav ``[K, V, 2]`` -> ``[K, U, V]`` in m."""
    return norm_xy(np.asarray(mu_xy_m, dtype=np.float64)[:, :, None, :] - np.asarray(uav_xy_m, dtype=np.float64)[:, None, :, :])


def handover_targets(dist_m, current_uav, margin_m) -> np.ndarray:
    """The UAV each MU should be served by ``[K, U]``: the nearest one if it is closer than the MU's current
    UAV by more than ``margin_m``, else the current one (hysteresis). dist_m ``[K, U, V]`` in m; current_uav
    ``[K, U]`` (−1 for an absent MU, which keeps −1)."""
    nearest = np.argmin(dist_m, axis=-1)
    present = current_uav >= 0
    own = np.take_along_axis(dist_m, np.where(present, current_uav, 0)[..., None], axis=-1)[..., 0]
    best = np.take_along_axis(dist_m, nearest[..., None], axis=-1)[..., 0]
    switch = present & (best < own - margin_m)
    return np.where(switch, nearest, current_uav)


def admit(free, cand_k, cand_v) -> tuple[np.ndarray, np.ndarray]:
    """Give candidates free MU slots, first come first served.

    free: ``[K, V, M]`` bool, the slots available; cand_k, cand_v ``[C]``: each candidate's scenario and the
    UAV it asks for, in priority order (earlier candidates of one UAV are served first). Returns
    (accepted ``[C]`` bool, slot ``[C]`` int, the lowest free slot index given to each accepted candidate, −1
    for a refused one). A UAV with f free slots accepts its first f candidates.
    """
    cand_k = np.asarray(cand_k, dtype=np.int64)
    cand_v = np.asarray(cand_v, dtype=np.int64)
    count = cand_k.size
    if count == 0:
        return np.zeros(0, dtype=bool), np.zeros(0, dtype=np.int64)
    K, V, M = free.shape
    group = cand_k * V + cand_v
    if count <= _PAIRWISE_MAX:  # the usual handful per slot
        rows = free.reshape(K * V, M)[group]
        if len(set(group.tolist())) == count:  # one candidate per UAV: its lowest free slot, if any
            slot = rows.argmax(axis=-1)
            ok = rows[np.arange(count), slot]
            return ok, np.where(ok, slot, -1)
        rank = ((group[:, None] == group[None, :]) & _EARLIER[:count, :count]).sum(axis=-1)  # among its UAV's
        return _nth_free(rows, rank)
    order = np.argsort(group, kind="stable")  # by UAV, priority kept within a UAV
    sorted_group = group[order]
    rank = np.arange(count) - np.searchsorted(sorted_group, sorted_group, side="left")
    ok_sorted, slot_sorted = _nth_free(free.reshape(K * V, M)[sorted_group], rank)
    accepted = np.empty(count, dtype=bool)
    slot = np.empty(count, dtype=np.int64)
    accepted[order] = ok_sorted
    slot[order] = slot_sorted
    return accepted, slot


_PAIRWISE_MAX = 64
"""Up to this many candidates, :func:`admit` ranks them by a pairwise comparison instead of a sort."""

_EARLIER = np.tril(np.ones((_PAIRWISE_MAX, _PAIRWISE_MAX), dtype=bool), -1)
"""``_EARLIER[i, j]``: candidate j comes before candidate i."""


def _nth_free(rows, rank) -> tuple[np.ndarray, np.ndarray]:
    """For rows ``[C, M]`` of free-slot flags and ranks ``[C]``: whether row c has more than rank[c] free slots, and
    the index of its (rank[c] + 1)-th free slot (−1 where it has not)."""
    free_before = rows.cumsum(axis=-1)  # free slots up to each index
    ok = rank < free_before[:, -1]
    # the first index where the running count exceeds the rank
    return ok, np.where(ok, (free_before <= rank[:, None]).sum(axis=-1), -1)


def by_slot(slot_of, num_slots: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """The (scenario, MU) indices whose ``slot_of`` ``[K, U]`` is n, for n = 0 … N − 1, each in row-major order
    (as ``np.nonzero(slot_of == n)`` gives them): an episode's arrivals or ends of lifetimes, indexed once."""
    flat = np.asarray(slot_of).ravel()
    order = np.argsort(flat, kind="stable")
    bounds = np.searchsorted(flat[order], np.arange(num_slots + 1))
    U = np.asarray(slot_of).shape[1]
    return [divmod(order[bounds[n]:bounds[n + 1]], U) for n in range(num_slots)]


def per_uav_counts(cand_k, cand_v, shape) -> np.ndarray:
    """Number of events per (scenario, UAV) ``[K, V]`` (int) from the events' scenario and UAV indices."""
    K, V = shape
    return np.bincount(np.asarray(cand_k) * V + np.asarray(cand_v), minlength=K * V).reshape(K, V)
