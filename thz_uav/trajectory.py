r"""Trajectory optimisation for the optimisation reference: a flight family searched against the episode cost.

For one UAV whose MUs are known, the reference's trajectory problem is

.. math::
    \min_{x_1, \dots, x_N} \sum_{n=1}^{N} \Big[\eta\, \tau P\big(\lVert x_n - x_{n-1}\rVert / \tau\big) + f(x_n)\Big]
    \quad \text{s.t.}\ \lVert x_n - x_{n-1}\rVert \le V_{max}\tau,\ 
    \lVert (x_n - x_{n-1}) - (x_{n-1} - x_{n-2})\rVert \le a_{max}\tau^2\ \text{(if set)},\ x_n \in [0, L]^2,

with P the flight model's power (:func:`thz_uav.energy.flight_energy_j`) and f(x) the MU part of the slot cost
when the reference allocates the slot by its BCD (:meth:`thz_uav.reference.OptimizationReference.solve_slot`) with
the UAV at x. The planner does not know future task draws: f is its mean over a few draws from the task
distribution (the same draws for every episode).

**The flight family** (:func:`family_step_m`): fly straight towards a centre c at the approach speed v_a (under an
acceleration limit, slow down in time to join at v_c), then circle c at radius R and speed v_c: each slot the chord
v_c τ of the circle, so the velocity turns by 2 arcsin(v_c τ / 2R). R ≥ v_c τ / 2 (the chord must fit: at equality
the UAV flies back and forth through c) and R ≥ v_c² / a_max under a limit (the centripetal acceleration). v_c = 0
is hovering at c. It contains every flight the reference is measured against: today's orbit (v_a = V_max, v* on
R = v*²/5 around the centroid, :func:`thz_uav.mobility.orbit_step_m`), hovering at the centroid, and a
constant-speed flight at any speed on a circle of any feasible radius. For the rotary model (Zeng, Xu & Zhang
2019) the power is least near 10 m/s, so the family's optimum flies there; for the printed fixed-wing model (Zeng
& Zhang 2017) the power falls with speed up to V_max, so slowing down is what costs and the optimum circles at
V_max on the smallest radius the constraints allow (the optimal circle of Zeng & Zhang 2017 trades its radius
against the users' rate in the same way).

**The search** (:func:`plan_flights`): every candidate of a grid over (centre ∈ {centroid, argmin f}, v_a, v_c, R,
turning direction) is rolled out through the core's own move limits (:func:`fly_m`, the same calls as
:meth:`thz_uav.core.SimCore.step`) and scored on a bilinear map of f (:class:`MuCostMap`); then a coordinate search
on (v_a, v_c, R) refines each UAV's best candidate (the local improvement). The policy executes the chosen
family member as feedback (:class:`FlightPlanner`), so the path the search scored is the path flown; where MUs
move or the network churns, it replans every ``replan_slots`` slots from the current state.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from thz_uav import channel, energy
from thz_uav.energy import economical_speed_mps
from thz_uav.mobility import braking_step_m, limit_accel_m, move_uavs_m, norm_xy, orbit_geometry, scale_move_m
from thz_uav.params import Params, is_dynamic


# ---------------------------------------------------------------------------------------------
# The family and the core's move limits
# ---------------------------------------------------------------------------------------------

def min_radius_m(circle_speed_mps, params: Params) -> np.ndarray:
    r"""Smallest circle radius for speed v_c: :math:`\max(v_c τ / 2,\ v_c^2 / a_{max})` (the chord fits; the
    centripetal acceleration is within the limit, if one is set). [...] in m/s -> [...] in m."""
    v = np.asarray(circle_speed_mps, dtype=np.float64)
    tau, a_max = params.scenario.slot_s, params.uav.accel_max_mps2
    chord = v * tau / 2.0
    return np.maximum(chord, v**2 / a_max) if a_max > 0 else chord


def family_step_m(rel_centre_m, approach_mps, circle_mps, radius_m, direction, params: Params) -> np.ndarray:
    """Requested displacement ``[..., 2]`` in m of the family member (v_a, v_c, R, direction ±1) for a UAV whose
    centre lies at ``rel_centre_m`` ``[..., 2]`` from it; parameters ``[...]`` (broadcast).

    Farther than one approach step from the circle: straight towards the centre, v_a τ (less under an
    acceleration limit, so that it can slow to v_c by the circle). Otherwise: to the point of the circle whose
    bearing from the centre is the UAV's advanced by 2 arcsin(v_c τ / 2R) in ``direction``.
    """
    s, u = params.scenario, params.uav
    tau = s.slot_s
    rel = np.asarray(rel_centre_m, dtype=np.float64)
    v_a = np.asarray(approach_mps, dtype=np.float64)[..., None]
    v_c = np.asarray(circle_mps, dtype=np.float64)
    radius = np.asarray(radius_m, dtype=np.float64)
    dist = norm_xy(rel)[..., None]
    unit = rel / np.where(dist > 0, dist, 1.0)
    ratio = np.clip(v_c * tau / (2.0 * np.where(radius > 0, radius, 1.0)), 0.0, 1.0)
    turn = np.where(radius > 0, 2.0 * np.arcsin(ratio), 0.0) * np.asarray(direction, dtype=np.float64)
    bearing = np.arctan2(-rel[..., 1], -rel[..., 0]) + turn
    r = radius[..., None]
    on_circle = rel + r * np.stack([np.cos(bearing), np.sin(bearing)], axis=-1)
    gap = dist - r
    step = v_a * tau
    brake = braking_step_m(gap, v_c[..., None], u.accel_max_mps2, tau)
    approach = unit * np.minimum(np.minimum(step, gap), brake)
    return np.where(gap > step, approach, on_circle)


def fly_m(xy_m, request_m, prev_move_m, params: Params):
    """The core's move: acceleration limit (if set), then V_max τ, then the area (as :meth:`SimCore.step`).

    Shapes [..., 2]. Returns (new_xy_m, flown_m [..., 2], speed_mps [...]).
    """
    s, u = params.scenario, params.uav
    move = np.asarray(request_m, dtype=np.float64)
    if u.accel_max_mps2 > 0:
        move = limit_accel_m(move, prev_move_m, u.accel_max_mps2 * s.slot_s**2)
    new_xy, travelled = move_uavs_m(xy_m, move, u.speed_max_mps * s.slot_s, s.area_side_m)
    return new_xy, new_xy - xy_m, travelled / s.slot_s


def economical_step_m(rel_centre_m, params: Params) -> np.ndarray:
    """The economical flight's requested displacement ``[..., 2]`` in m: the family member that approaches and
    circles at the flight model's least-power speed v* (:func:`thz_uav.energy.economical_speed_mps`) on the
    smallest feasible radius (:func:`min_radius_m`), anticlockwise, for a centre at ``rel_centre_m`` from the UAV."""
    v, r = economical_flight(params)
    return family_step_m(rel_centre_m, v, v, r, 1.0, params)


def cruise_step_m(rel_centre_m, params: Params) -> np.ndarray:
    """The cruise flight's requested displacement ``[..., 2]`` in m: :func:`economical_step_m`'s direction, at exactly
    v* τ long. Where the centre is still, the two are the same once the UAV circles (every chord of the economical
    circle is v* τ long). Where it jumps or drifts (MUs that arrive, leave, hand over or move), the economical step
    onto the circle around the *new* centre can be longer than v* τ (a sprint) or shorter (a slow slot), and both fly
    off the least power; the cruise step keeps v* and lets the circle catch up over the next slots."""
    v, _ = economical_flight(params)
    return scale_move_m(economical_step_m(rel_centre_m, params), v * params.scenario.slot_s)


def economical_flight(params: Params) -> tuple[float, float]:
    """(v* in m/s, the smallest radius for v* in m) of :func:`economical_step_m`."""
    return _economical_flight(params.uav, float(params.scenario.slot_s))


@functools.lru_cache(maxsize=64)
def _economical_flight(u, slot_s: float) -> tuple[float, float]:
    v = economical_speed_mps(u, slot_s)
    chord = v * slot_s / 2.0
    return v, max(chord, v**2 / u.accel_max_mps2) if u.accel_max_mps2 > 0 else chord


def centroid_m(mu_xy_m, mask, xy_m) -> np.ndarray:
    """Centroid ``[B, 2]`` of each row's present MUs (``mu_xy_m`` ``[B, M, 2]``, mask ``[B, M]``); a row without MUs:
    its UAV's own position ``xy_m`` (so it flies around where it is)."""
    count = mask.sum(axis=-1)
    centre = np.where(mask[..., None], mu_xy_m, 0.0).sum(axis=1) / np.maximum(count, 1)[:, None]
    return np.where(count[:, None] > 0, centre, xy_m)


class MoveTracker:
    """Each UAV's displacement over the last slot, from the positions a policy sees slot by slot (0 at an episode's
    start, or whenever the slots it sees are not consecutive): what the core's acceleration limit compares with."""

    def __init__(self):
        self.last_xy: np.ndarray | None = None
        self.last_slot = -1

    def prev_move_m(self, slot: int, xy_m: np.ndarray) -> np.ndarray:
        fresh = (slot == 0 or self.last_xy is None or slot != self.last_slot + 1
                 or self.last_xy.shape != xy_m.shape)
        prev = np.zeros_like(xy_m) if fresh else xy_m - self.last_xy
        self.last_xy, self.last_slot = xy_m, slot
        return prev


@dataclass
class Flight:
    """Family members, one per UAV row (arrays ``[B]``, centre ``[B, 2]`` in m)."""

    centre_m: np.ndarray
    approach_mps: np.ndarray
    circle_mps: np.ndarray
    radius_m: np.ndarray
    direction: np.ndarray

    def take(self, rows: np.ndarray) -> "Flight":
        return Flight(*(getattr(self, k)[rows] for k in ("centre_m", "approach_mps", "circle_mps", "radius_m",
                                                         "direction")))


def rollout(start_xy_m, start_move_m, centre_m, approach_mps, circle_mps, radius_m, direction, num_slots: int,
            params: Params):
    """Fly a family member for ``num_slots`` slots through the core's limits.

    Inputs broadcast to ``[..., 2]`` / ``[...]``. Returns (positions ``[..., n, 2]`` after each slot's move,
    speeds ``[..., n]`` in m/s)."""
    xy = np.asarray(start_xy_m, dtype=np.float64)
    prev = np.asarray(start_move_m, dtype=np.float64)
    shape = np.broadcast_shapes(xy.shape, np.shape(centre_m), np.shape(approach_mps) + (2,),
                                np.shape(circle_mps) + (2,), np.shape(radius_m) + (2,), np.shape(direction) + (2,))
    xy, prev = np.broadcast_to(xy, shape), np.broadcast_to(prev, shape)
    centre = np.broadcast_to(np.asarray(centre_m, dtype=np.float64), shape)
    xs, speeds = [], []
    for _ in range(num_slots):
        request = family_step_m(centre - xy, approach_mps, circle_mps, radius_m, direction, params)
        xy, prev, speed = fly_m(xy, request, prev, params)
        xs.append(xy)
        speeds.append(speed)
    return np.stack(xs, axis=-2), np.stack(speeds, axis=-1)


# ---------------------------------------------------------------------------------------------
# The MU cost map
# ---------------------------------------------------------------------------------------------

def bilinear_blend(grid, i0, t):
    """Bilinear interpolation of ``grid`` [B, n, n] in the cells whose lower corners are ``i0`` [..., B, 2] (integer),
    at fractions ``t`` [..., B, 2] of a cell -> [..., B]. Arithmetic and indexing only, so numpy arrays and torch
    tensors both work (``experiments/free_path.py`` differentiates through it)."""
    rows = np.arange(grid.shape[0])
    ix, iy, tx, ty = i0[..., 0], i0[..., 1], t[..., 0], t[..., 1]
    v00, v10 = grid[rows, ix, iy], grid[rows, ix + 1, iy]
    v01, v11 = grid[rows, ix, iy + 1], grid[rows, ix + 1, iy + 1]
    return (1 - tx) * (1 - ty) * v00 + tx * (1 - ty) * v10 + (1 - tx) * ty * v01 + tx * ty * v11


class MuCostMap:
    """f(x) per UAV row on two grids, interpolated bilinearly: a fine one around the MUs' centroid and a coarse
    one over the whole area (used outside the fine one).

    Args:
        solve_cost: ``(distance_m [..., M], task_bits [..., M], mask [..., M]) -> cost [...]``, the MU part of the
            slot cost at those distances (the reference's BCD).
        mu_xy_m: ``[B, M, 2]`` MU positions; mask ``[B, M]``; task_bits ``[B, M]`` (planning task sizes), or
            ``[S, B, M]``: S draws of them, f is then the mean of the S maps (the expected cost over the draws).
        centre_m: ``[B, 2]`` centre of the fine grid.
        params: the simulator parameters (altitude, area).
        fine_half_m, fine_points, coarse_points: the grids (fine: ±half around the centre).
    """

    def __init__(self, solve_cost, mu_xy_m, mask, task_bits, centre_m, params: Params, fine_half_m: float = 80.0,
                 fine_points: int = 17, coarse_points: int = 15):
        s = params.scenario
        self.area = s.area_side_m
        B, M = mask.shape
        fine = np.linspace(-fine_half_m, fine_half_m, fine_points)
        coarse = np.linspace(0.0, self.area, coarse_points)
        self.fine_origin = np.asarray(centre_m, dtype=np.float64) - fine_half_m  # [B, 2]
        self.fine_step, self.fine_n = fine[1] - fine[0], fine_points
        self.coarse_step, self.coarse_n = coarse[1] - coarse[0], coarse_points
        fx, fy = np.meshgrid(fine, fine, indexing="ij")
        cx, cy = np.meshgrid(coarse, coarse, indexing="ij")
        fine_xy = np.asarray(centre_m)[:, None, :] + np.stack([fx.ravel(), fy.ravel()], axis=-1)[None]  # [B, Gf, 2]
        coarse_xy = np.broadcast_to(np.stack([cx.ravel(), cy.ravel()], axis=-1)[None], (B, coarse_points**2, 2))
        points = np.concatenate([fine_xy, coarse_xy], axis=1)  # [B, G, 2]
        bits = np.asarray(task_bits, dtype=np.float64)
        if bits.ndim == 2:
            self.values = self._solve(solve_cost, points, mu_xy_m, mask, bits, s.altitude_m)
        else:
            self.values = np.mean([self._solve(solve_cost, points, mu_xy_m, mask, b, s.altitude_m) for b in bits], axis=0)
        nf = fine_points**2
        self.fine = self.values[:, :nf].reshape(B, fine_points, fine_points)
        self.coarse = self.values[:, nf:].reshape(B, coarse_points, coarse_points)
        self.fine_xy = fine_xy

    @staticmethod
    def _solve(solve_cost, points, mu_xy_m, mask, task_bits, altitude_m):
        B, G, _ = points.shape
        dist = channel.distance_m(points[:, :, None, :], np.asarray(mu_xy_m)[:, None, :, :], altitude_m)  # [B, G, M]
        m = np.broadcast_to(mask[:, None, :], dist.shape)
        dist = np.where(m, dist, altitude_m)
        bits = np.broadcast_to(np.where(mask, task_bits, 0.0)[:, None, :], dist.shape)
        return np.asarray(solve_cost(dist, bits, m), dtype=np.float64).reshape(B, G)

    def best_point_m(self) -> np.ndarray:
        """The fine grid's node of least cost per row, ``[B, 2]``."""
        i = np.argmin(self.fine.reshape(self.fine.shape[0], -1), axis=-1)
        return self.fine_xy[np.arange(self.fine_xy.shape[0]), i]

    @staticmethod
    def _bilinear(grid, origin, step, n, xy):
        """grid [B, n, n]; origin [B, 2] or [2]; xy [..., B, 2] -> [..., B] (clamped to the grid)."""
        idx = np.clip((xy - origin) / step, 0.0, n - 1.0)
        i0 = np.minimum(np.floor(idx).astype(np.int64), n - 2)
        return bilinear_blend(grid, i0, idx - i0)

    def __call__(self, xy_m) -> np.ndarray:
        """f at positions ``[..., B, 2]`` -> ``[..., B]``."""
        xy = np.asarray(xy_m, dtype=np.float64)
        rel = (xy - self.fine_origin) / self.fine_step
        inside = np.all((rel >= 0.0) & (rel <= self.fine_n - 1.0), axis=-1)
        fine = self._bilinear(self.fine, self.fine_origin, self.fine_step, self.fine_n, xy)
        coarse = self._bilinear(self.coarse, np.zeros(2), self.coarse_step, self.coarse_n, xy)
        return np.where(inside, fine, coarse)


# ---------------------------------------------------------------------------------------------
# The search
# ---------------------------------------------------------------------------------------------

def speed_grid_mps(params: Params, points: int = 11) -> np.ndarray:
    """Candidate speeds: 0 to V_max in ``points`` steps, plus the economical speed and today's orbit speed."""
    v_max = params.uav.speed_max_mps
    return np.unique(np.concatenate([np.linspace(0.0, v_max, points),
                                     [economical_speed_mps(params.uav, params.scenario.slot_s),
                                      orbit_geometry(params)[0]]]))


def candidate_flights(params: Params, centres_m: np.ndarray) -> dict[str, np.ndarray]:
    """The search grid: ``{name: [C]}`` with ``centre`` indices into ``centres_m`` ``[B, Z, 2]``.

    Every (v_a > 0, v_c, R, direction, centre) with R in {the smallest feasible radius, today's orbit radius,
    5, 10, 20, 40, 80 m} (kept where feasible for v_c; R = 0 for v_c = 0, hovering), plus today's orbit exactly."""
    speeds = speed_grid_mps(params)
    approach = speeds[speeds > 0]
    v_orbit, r_orbit = orbit_geometry(params)
    rows = []
    for vc in speeds:
        if vc == 0:
            radii = [0.0]
        else:
            r_min = float(min_radius_m(vc, params))
            radii = sorted({r_min, *(r for r in (r_orbit, 5.0, 10.0, 20.0, 40.0, 80.0) if r >= r_min)})
        for r in radii:
            for va in approach:
                for d in (1.0,):  # f is close to isotropic: the turning sense is left to the refinement
                    for z in range(centres_m.shape[1]):
                        rows.append((z, va, vc, r, d))
    rows.append((0, params.uav.speed_max_mps, v_orbit, r_orbit, 1.0))  # today's orbit around the centroid
    a = np.array(rows, dtype=np.float64)
    return {"centre": a[:, 0].astype(np.int64), "approach": a[:, 1], "circle": a[:, 2], "radius": a[:, 3],
            "direction": a[:, 4]}


def flight_cost(xy_m, speed_mps, cost_map: MuCostMap, params: Params) -> np.ndarray:
    """Surrogate episode cost of paths ``[..., B, n, 2]`` with speeds ``[..., B, n]``: Σ_n η E_fly + f. -> [..., B]."""
    eta = params.objective.eta
    e_fly = energy.flight_energy_j(speed_mps, params.uav, params.scenario.slot_s)
    f = cost_map(np.moveaxis(xy_m, -2, 0))  # [n, ..., B]
    return eta * e_fly.sum(axis=-1) + f.sum(axis=0)


def plan_flights(start_xy_m, start_move_m, num_slots: int, cost_map: MuCostMap, centres_m: np.ndarray,
                 params: Params, refine_iter: int = 12, chunk: int = 256) -> tuple[Flight, np.ndarray]:
    """Best family member per UAV row: grid search, then coordinate search on (v_a, v_c, R).

    start_xy_m, start_move_m: ``[B, 2]``; centres_m ``[B, Z, 2]`` candidate centres (index 0: the centroid).
    Returns (the flights, their surrogate costs ``[B]``)."""
    B = start_xy_m.shape[0]
    cand = candidate_flights(params, centres_m)
    C = cand["approach"].size
    rows = np.arange(B)
    best_cost, best_c = np.full(B, np.inf), np.zeros(B, dtype=np.int64)
    for lo in range(0, C, chunk):
        sl = slice(lo, min(lo + chunk, C))
        centre = centres_m[:, cand["centre"][sl]].transpose(1, 0, 2)  # [c, B, 2]
        xy, speed = rollout(start_xy_m, start_move_m, centre, cand["approach"][sl, None], cand["circle"][sl, None],
                            cand["radius"][sl, None], cand["direction"][sl, None], num_slots, params)
        cost = flight_cost(xy, speed, cost_map, params)  # [c, B]
        i = np.argmin(cost, axis=0)
        better = cost[i, rows] < best_cost
        best_cost = np.where(better, cost[i, rows], best_cost)
        best_c = np.where(better, lo + i, best_c)
    flight = Flight(centres_m[rows, cand["centre"][best_c]], cand["approach"][best_c], cand["circle"][best_c],
                    cand["radius"][best_c], cand["direction"][best_c])
    return refine(flight, best_cost, start_xy_m, start_move_m, num_slots, cost_map, params, refine_iter)


def refine(flight: Flight, cost: np.ndarray, start_xy_m, start_move_m, num_slots: int, cost_map: MuCostMap,
           params: Params, iterations: int = 12) -> tuple[Flight, np.ndarray]:
    """Coordinate search on (v_a, v_c, R) per row: try ± a step in each (and the other turning sense), keep a lower
    surrogate cost, halve the steps of rows that did not improve. Feasibility: 0 < v_a ≤ V_max, 0 ≤ v_c ≤ V_max, R ≥ the smallest radius."""
    v_max = params.uav.speed_max_mps
    B = cost.shape[0]
    step_v = np.full(B, 1.0)
    step_r = np.maximum(0.25 * flight.radius_m, 1.0)
    f = Flight(*(np.array(getattr(flight, k), dtype=np.float64) for k in ("centre_m", "approach_mps", "circle_mps",
                                                                          "radius_m", "direction")))
    cost = cost.copy()
    for _ in range(iterations):
        d = f.direction
        trials = [(f.approach_mps, f.circle_mps, f.radius_m, -d)]  # the other turning sense
        for sign in (1.0, -1.0):
            trials.append((np.clip(f.approach_mps + sign * step_v, 0.1, v_max), f.circle_mps, f.radius_m, d))
            vc = np.clip(f.circle_mps + sign * step_v, 0.0, v_max)
            trials.append((f.approach_mps, vc, np.maximum(f.radius_m, min_radius_m(vc, params)), d))
            trials.append((f.approach_mps, f.circle_mps,
                           np.maximum(f.radius_m + sign * step_r, min_radius_m(f.circle_mps, params)), d))
        va, vc, r, dirs = (np.stack([t[j] for t in trials]) for j in range(4))
        xy, speed = rollout(start_xy_m, start_move_m, f.centre_m, va, vc, r, dirs, num_slots, params)
        c = flight_cost(xy, speed, cost_map, params)  # [T, B]
        i = np.argmin(c, axis=0)
        rows = np.arange(B)
        better = c[i, rows] < cost - 1e-12
        f.approach_mps = np.where(better, va[i, rows], f.approach_mps)
        f.circle_mps = np.where(better, vc[i, rows], f.circle_mps)
        f.radius_m = np.where(better, r[i, rows], f.radius_m)
        f.direction = np.where(better, dirs[i, rows], f.direction)
        cost = np.where(better, c[i, rows], cost)
        step_v = np.where(better, step_v, 0.5 * step_v)
        step_r = np.where(better, step_r, 0.5 * step_r)
    return f, cost


# ---------------------------------------------------------------------------------------------
# The policy's trajectory
# ---------------------------------------------------------------------------------------------

PLAN_TASK_SEED = 12345
"""Seed of the planner's task draws (with the slot added): fixed, so that a plan depends on the MU layout only."""


class FlightPlanner:
    """Plans each UAV row's flight at the episode start (and every ``replan_slots`` where MUs move or the network
    churns) and returns its moves slot by slot.

    Args:
        params: the simulator parameters.
        solve_cost: the MU cost of a slot at given distances (see :class:`MuCostMap`).
        replan_slots: replanning period where MUs can move or churn (0: plan once per episode).
        task_samples: the cost map is the mean over this many draws of every MU's task size (0: at the mean task
            size, as before). The slot cost is not linear in the task sizes, so the map at the mean sizes misplaces
            the optimum: it lost 0.08 % to a constant-speed orbit with wide clusters, which 4 draws win back.
    """

    def __init__(self, params: Params, solve_cost, replan_slots: int = 20, task_samples: int = 4):
        if task_samples < 0:
            raise ValueError(f"task_samples must be ≥ 0, got {task_samples}")
        self.params = params
        self.solve_cost = solve_cost
        self.task_samples = int(task_samples)
        s = params.scenario
        moving = s.mobility != "static" or is_dynamic(params)
        self.replan_slots = int(replan_slots) if moving else 0
        self.flight: Flight | None = None
        self.planned_at = -1
        self.tracker = MoveTracker()
        self.last_cost: np.ndarray | None = None
        self.cost_map: MuCostMap | None = None

    def plan(self, slot: int, xy_m, prev_move_m, mu_xy_m, mask) -> None:
        p, s = self.params, self.params.scenario
        count = mask.sum(axis=-1)
        centroid = centroid_m(mu_xy_m, mask, xy_m)
        cost_map = MuCostMap(self.solve_cost, mu_xy_m, mask, self.planning_tasks(slot, mask.shape), centroid, p)
        self.cost_map = cost_map  # the last plan's surrogate, for diagnostics
        best = np.where(count[:, None] > 0, cost_map.best_point_m(), xy_m)
        centres = np.stack([centroid, np.clip(best, 0.0, s.area_side_m)], axis=1)
        self.flight, self.last_cost = plan_flights(xy_m, prev_move_m, s.num_slots - slot, cost_map, centres, p)
        self.planned_at = slot

    def planning_tasks(self, slot: int, shape: tuple[int, ...]) -> np.ndarray:
        """The task sizes the plan of slot ``slot`` is made for: every MU's mean (``task_samples=0``), or
        ``[S, *shape]`` draws from the task distribution, the same for every episode (they depend on the slot only,
        never on the episode's own tasks)."""
        s = self.params.scenario
        if self.task_samples == 0:
            return np.full(shape, 0.5 * (s.task_bits_min + s.task_bits_max))
        rng = np.random.default_rng(PLAN_TASK_SEED + slot)
        return np.stack([rng.uniform(s.task_bits_min, s.task_bits_max, shape) for _ in range(self.task_samples)])

    def move_m(self, slot: int, xy_m, mu_xy_m, mask) -> tuple[np.ndarray, np.ndarray]:
        """(requested move ``[B, 2]`` in m, the position after the core's limits ``[B, 2]``) for slot ``slot`` with
        the UAVs at ``xy_m`` and their MUs at ``mu_xy_m`` ``[B, M, 2]`` (mask ``[B, M]``)."""
        xy_m = np.asarray(xy_m, dtype=np.float64)
        prev = self.tracker.prev_move_m(slot, xy_m)
        due = (self.flight is None or slot == 0 or self.planned_at < 0 or self.flight.centre_m.shape[0] != xy_m.shape[0]
               or (self.replan_slots > 0 and slot - self.planned_at >= self.replan_slots) or slot < self.planned_at)
        if due:
            self.plan(slot, xy_m, prev, mu_xy_m, mask)
        new_xy, _, _ = fly_m(xy_m, self.request_m(slot, xy_m), prev, self.params)
        return new_xy - xy_m, new_xy

    def request_m(self, slot: int, xy_m) -> np.ndarray:
        """The move ``[B, 2]`` the current plan asks for in slot ``slot`` from ``xy_m`` (before the core's limits):
        the planned family member's step. A planner that plans other paths overrides this and :meth:`plan`."""
        f = self.flight
        return family_step_m(f.centre_m - xy_m, f.approach_mps, f.circle_mps, f.radius_m, f.direction, self.params)


class FixedFlight:
    """One family member flown around the current centroid of each UAV's MUs (no search): the flights the
    reference is attacked with (constant speed v on a circle of radius R: ``FixedFlight(p, v, v, R)``).

    ``radius_m=None`` takes the smallest feasible radius for ``circle_mps``."""

    def __init__(self, params: Params, approach_mps: float, circle_mps: float, radius_m: float | None = None,
                 direction: float = 1.0):
        self.params = params
        self.approach, self.circle, self.direction = float(approach_mps), float(circle_mps), float(direction)
        self.radius = float(min_radius_m(circle_mps, params)) if radius_m is None else float(radius_m)
        if self.radius < float(min_radius_m(circle_mps, params)) - 1e-9:
            raise ValueError(f"radius {self.radius} m is below the smallest feasible radius for {circle_mps} m/s")
        self.tracker = MoveTracker()

    def move_m(self, slot: int, xy_m, mu_xy_m, mask):
        xy_m = np.asarray(xy_m, dtype=np.float64)
        prev = self.tracker.prev_move_m(slot, xy_m)
        request = family_step_m(centroid_m(mu_xy_m, mask, xy_m) - xy_m, self.approach, self.circle, self.radius,
                                self.direction, self.params)
        new_xy, _, _ = fly_m(xy_m, request, prev, self.params)
        return new_xy - xy_m, new_xy
