"""UAV moves (C15, area bounds) and the separation indicator (C14)."""
from __future__ import annotations

import functools

import numpy as np

from thz_uav.energy import economical_speed_mps

ORBIT_ACCEL_MPS2 = 5.0
"""Centripetal acceleration of the economical orbit when ``uav.accel_max_mps2`` sets no limit."""


def norm_xy(xy) -> np.ndarray:
    """Euclidean norm of [..., 2] vectors -> [...] (component by component, faster than a length-2 reduction)."""
    xy = np.asarray(xy, dtype=np.float64)
    return np.sqrt(xy[..., 0] * xy[..., 0] + xy[..., 1] * xy[..., 1])


def limit_move_m(move_m, max_step_m):
    r"""Scale each displacement down to at most ``max_step_m`` = V_max τ (C15), keeping its direction.

    move_m: [..., 2] requested (Δx, Δy) in m. Returns [..., 2] with ‖·‖ ≤ max_step_m.
    """
    move_m = np.asarray(move_m, dtype=np.float64)
    norm_m = norm_xy(move_m)[..., None]
    scale = np.where(norm_m > max_step_m, max_step_m / np.where(norm_m > 0, norm_m, 1.0), 1.0)
    return move_m * scale


def scale_move_m(move_m, length_m):
    """Scale each non-zero displacement ``[..., 2]`` to exactly ``length_m``, keeping its direction (a zero one
    stays zero)."""
    move_m = np.asarray(move_m, dtype=np.float64)
    norm_m = norm_xy(move_m)[..., None]
    return np.where(norm_m > 0, move_m * length_m / np.where(norm_m > 0, norm_m, 1.0), move_m)


def limit_accel_m(move_m, prev_move_m, max_change_m):
    r"""Limit the change of displacement between slots, :math:`\lVert\Delta_n - \Delta_{n-1}\rVert \le a_{max} τ^2`.

    With slots of length τ, Δ/τ is the velocity, so this is the acceleration limit
    :math:`\lVert v(n) - v(n-1)\rVert \le a_{max} τ`. move_m, prev_move_m: [..., 2] in m;
    max_change_m = a_max τ² in m. Returns [..., 2]: prev + the change scaled down to at most max_change_m.
    """
    move_m = np.asarray(move_m, dtype=np.float64)
    change_m = move_m - prev_move_m
    return prev_move_m + limit_move_m(change_m, max_change_m)


def move_uavs_m(uav_xy_m, move_m, max_step_m, area_side_m):
    """New positions: the move limited to V_max τ, then clipped to the square [0, area]². Shapes [..., 2].

    Returns (new_xy_m, travelled_m), travelled_m [...] the distance actually flown (≤ max_step_m).
    """
    new_xy_m = np.clip(np.asarray(uav_xy_m, dtype=np.float64) + limit_move_m(move_m, max_step_m), 0.0, area_side_m)
    travelled_m = norm_xy(new_xy_m - uav_xy_m)
    return new_xy_m, travelled_m


def pairwise_distance_m(uav_xy_m):
    """Horizontal distances between UAVs: [..., V, 2] -> [..., V, V] in m (UAVs share the altitude)."""
    uav_xy_m = np.asarray(uav_xy_m, dtype=np.float64)
    delta = uav_xy_m[..., :, None, :] - uav_xy_m[..., None, :, :]
    return norm_xy(delta)


def too_close(uav_xy_m, separation_min_m):
    r"""C14 indicator :math:`h_v = 1` if another UAV is closer than L_min: [..., V, 2] -> [..., V] bool."""
    dist_m = pairwise_distance_m(uav_xy_m)
    num_uavs = dist_m.shape[-1]
    off_diagonal = ~np.eye(num_uavs, dtype=bool)
    return np.any((dist_m < separation_min_m) & off_diagonal, axis=-1)


def orbit_geometry(params) -> tuple[float, float]:
    """(speed v* in m/s, radius R in m) of the economical orbit around the MUs' centroid: the flight model's
    economical speed on a circle of radius v*²/a, a = ``uav.accel_max_mps2`` (:data:`ORBIT_ACCEL_MPS2` when no
    limit is set), at least half a slot's chord. Cached per UAV model and slot (the speed is a search, and the
    orbit move map asks every tick)."""
    return _orbit_geometry(params.uav, float(params.scenario.slot_s))


@functools.lru_cache(maxsize=64)
def _orbit_geometry(u, slot_s: float) -> tuple[float, float]:
    speed = economical_speed_mps(u, slot_s)
    accel = u.accel_max_mps2 if u.accel_max_mps2 > 0 else ORBIT_ACCEL_MPS2
    return speed, max(speed**2 / accel, speed * slot_s / 2.0)


def braking_step_m(distance_m, end_speed_mps: float, accel_max_mps2: float, slot_s: float) -> np.ndarray:
    """Longest step from which a UAV can still slow to ``end_speed_mps`` within ``distance_m`` under an
    acceleration limit (v ≤ sqrt(v_end² + 2 a d)); unlimited (inf) when ``accel_max_mps2`` is 0."""
    if accel_max_mps2 <= 0:
        return np.full(np.shape(distance_m), np.inf)
    return slot_s * np.sqrt(end_speed_mps**2 + 2.0 * accel_max_mps2 * np.maximum(distance_m, 0.0))


def orbit_step_m(centroid_rel_m, speed_mps: float, radius_m: float, max_step_m: float, slot_s: float,
                 accel_max_mps2: float = 0.0) -> np.ndarray:
    r"""The economical orbit's displacement ``[..., 2]`` in m for a UAV whose MUs' centroid lies at
    ``centroid_rel_m`` ``[..., 2]`` from it: straight towards the circle of radius R around the centroid (at most
    ``max_step_m``, slowing to the orbit speed under an acceleration limit) while farther than one step from it,
    then the chord v* τ along the circle (the velocity turns by 2 arcsin(v* τ / 2R) per slot)."""
    rel = np.asarray(centroid_rel_m, dtype=np.float64)
    dist = np.linalg.norm(rel, axis=-1, keepdims=True)
    unit = rel / np.where(dist > 0, dist, 1.0)
    turn = 2.0 * np.arcsin(min(1.0, speed_mps * slot_s / (2.0 * radius_m)))
    angle = np.arctan2(-rel[..., 1], -rel[..., 0]) + turn  # the UAV's bearing from the centroid, advanced
    on_circle = rel + radius_m * np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    gap = dist - radius_m
    approach = unit * np.minimum(np.minimum(max_step_m, gap), braking_step_m(gap, speed_mps, accel_max_mps2, slot_s))
    move = np.where(gap > max_step_m, approach, on_circle)
    norm = np.linalg.norm(move, axis=-1, keepdims=True)
    return move * np.minimum(1.0, max_step_m / np.where(norm > 0, norm, 1.0))
