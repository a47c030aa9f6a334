"""UAV moves (C15, area bounds) and the separation indicator (C14)."""
from __future__ import annotations

import numpy as np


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
