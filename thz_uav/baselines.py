"""Fixed (non-learning) policies in the agents' action interface.

Each policy controls a tuple of resources and answers ``predict(obs_rows) -> (actions, None)`` like an
SB3 model, from the raw (un-normalised) observation rows of :func:`thz_uav.views.observe`; its actions
are Box(−1, 1) blocks that :func:`thz_uav.views.to_physical` maps to physics. So a baseline can stand
in for any learned agent, and Fairness_All is the five of them together.

- ``fair``: equal shares ω = 1 / U_v and equal power P_max / U_v to the UAV's MUs.
- ``random``: shares and powers drawn uniformly on the simplex (Dirichlet(1)) over the UAV's MUs, so
  budgets are met exactly; α uniform in [0, 1]; moves uniform in the V_max disc's square.
- α fixed to a value (``alpha=0.5`` for Fairness_All, 0.3 / 0.5 / 0.7 for the paper's fixed-α runs).
- ``centroid`` trajectory: fly straight to the centroid of the UAV's MUs at V_max and hover there (under
  an acceleration limit a_max, no faster than sqrt(2 a_max d) at distance d, so that it can stop there);
  ``orbit``: fly straight towards the centroid at V_max, then circle it at the flight model's economical
  speed v* (the minimum of the flight power, :func:`thz_uav.energy.economical_speed_mps`: 126 W at
  ≈ 10.2 m/s against 168.5 W hovering, rotary model) on a circle of radius R = v*²/a, a = ``uav.accel_max_mps2``
  (5 m/s² when no limit is set), so the centripetal acceleration is a: each slot the UAV flies the chord
  v* τ of the circle, and its velocity turns by 2 arcsin(v* τ / 2R); ``hover``: stay put.
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from thz_uav.mobility import ORBIT_ACCEL_MPS2, braking_step_m, orbit_geometry, orbit_step_m  # noqa: F401
from thz_uav.params import Params
from thz_uav import resources as registry
from thz_uav.views import MU_REL_XY, check_resources

class BaselinePolicy:
    """A fixed policy over ``resources``.

    Args:
        params: the simulator parameters (for the normalisation of observations and actions).
        resources: the resources it controls (any of :data:`thz_uav.views.RESOURCES`).
        allocation: ``fair`` or ``random`` for ``w_ul``, ``w_dl``, ``power``.
        alpha: the fixed offloaded fraction, or ``None`` for uniform random α.
        trajectory: ``centroid``, ``orbit``, ``hover`` or ``random``.
        seed: seed of the generator used by the random choices.
    """

    def __init__(self, params: Params, resources: Sequence[str] | None = None, allocation: str = "fair",
                 alpha: float | None = 0.5, trajectory: str = "centroid", seed: int | None = 0):
        if allocation not in ("fair", "random"):
            raise ValueError(f"allocation '{allocation}' is not 'fair' or 'random'")
        if trajectory not in ("centroid", "orbit", "hover", "random"):
            raise ValueError(f"trajectory '{trajectory}' is not 'centroid', 'orbit', 'hover' or 'random'")
        if alpha is not None and not 0.0 <= alpha <= 1.0:
            raise ValueError(f"alpha = {alpha} must lie in [0, 1] (or None for random α)")
        self.params = params
        self.resources = check_resources(registry.names() if resources is None else resources)
        self.allocation, self.alpha, self.trajectory = allocation, alpha, trajectory
        self.rng = np.random.default_rng(seed)

    def seed(self, seed: int | None) -> None:
        self.rng = np.random.default_rng(seed)

    def shares(self, mask: np.ndarray) -> np.ndarray:
        """Fractions of a budget per MU slot ``[B, M]`` summing to 1 over present MUs (0 if none)."""
        count = mask.sum(axis=-1, keepdims=True)
        if self.allocation == "fair":
            return np.where(mask, 1.0 / np.maximum(count, 1), 0.0)
        draws = np.where(mask, self.rng.exponential(size=mask.shape), 0.0)  # Dirichlet(1) via exponentials
        total = draws.sum(axis=-1, keepdims=True)
        # 1 − 1e-9 absorbs the float64 rounding of the normalisation, so that rounding down in
        # _budget_action keeps the mapped sum ≤ 1 (a loss of 1e-9 of the budget)
        return draws / np.where(total > 0, total, 1.0) * (1.0 - 1e-9)

    def _move(self, obs: Mapping[str, np.ndarray], mask: np.ndarray) -> np.ndarray:
        """Normalised move ``[B, 2]``: displacement / (V_max τ), norm ≤ 1."""
        s, u = self.params.scenario, self.params.uav
        if self.trajectory == "hover":
            return np.zeros((mask.shape[0], 2))
        if self.trajectory == "random":
            return self.rng.uniform(-1.0, 1.0, size=(mask.shape[0], 2))
        rel_m = np.asarray(obs["mus"], dtype=np.float64)[..., MU_REL_XY] * s.area_side_m
        count = mask.sum(axis=-1)
        centroid_m = np.where(mask[..., None], rel_m, 0.0).sum(axis=1) / np.maximum(count, 1)[:, None]
        step_m = u.speed_max_mps * s.slot_s
        dist_m = np.linalg.norm(centroid_m, axis=-1, keepdims=True)
        if self.trajectory == "orbit":
            move = orbit_step_m(centroid_m, *orbit_geometry(self.params), step_m, s.slot_s, u.accel_max_mps2)
        else:  # straight to the centroid, stopping there
            limit_m = np.minimum(step_m, braking_step_m(dist_m, 0.0, u.accel_max_mps2, s.slot_s))
            move = centroid_m * np.minimum(1.0, limit_m / np.where(dist_m > 0, dist_m, 1.0))
        return np.where(count[:, None] > 0, move / step_m, 0.0)

    def predict(self, obs: Mapping[str, np.ndarray], state=None, episode_start=None, deterministic: bool = True):
        """Actions ``[B, D]`` in Box(−1, 1) for observation rows ``{key: [B, ...]}``; SB3-compatible signature."""
        mask = np.asarray(obs["mu_mask"]) > 0.5
        blocks = []
        for name in self.resources:
            r = registry.get(name)
            if r.budget is not None:
                blocks.append(_budget_action(self.shares(mask)))
            elif r.learned_map == "alpha":
                x = self.rng.uniform(size=mask.shape) if self.alpha is None else np.full(mask.shape, self.alpha)
                blocks.append(2.0 * x - 1.0)
            elif not r.per_mu:
                blocks.append(self._move(obs, mask))
            else:  # a registered per-MU resource: its fair value in the linear map
                blocks.append(np.full(mask.shape, 2.0 * r.fair_value / r.budget_value(self.params) - 1.0))
        return np.concatenate(blocks, axis=-1).astype(np.float32), None


def _budget_action(fraction: np.ndarray) -> np.ndarray:
    """Box(−1, 1) float32 action 2x − 1 of budget fractions x, rounded towards −1.

    The actions are float32; rounding to nearest would map equal shares 1 / U_v back to slightly more
    than 1 / U_v for some U_v (11, 12, 19, ...), so the fair policy would exceed its budget by ~1e-7
    and be penalised. Rounded down, (a + 1) / 2 ≤ x and the budgets hold.
    """
    target = 2.0 * np.asarray(fraction, dtype=np.float64) - 1.0
    action = target.astype(np.float32)
    return np.where(action.astype(np.float64) > target, np.nextafter(action, np.float32(-1.0)), action)


def fairness_all(params: Params, resources: Sequence[str] | None = None) -> BaselinePolicy:
    """Fairness_All: equal shares and power, α = 0.5, straight to the cluster centroid at V_max."""
    return BaselinePolicy(params, resources, allocation="fair", alpha=0.5, trajectory="centroid")


def fairness_all_orbit(params: Params, resources: Sequence[str] | None = None) -> BaselinePolicy:
    """Fairness_All flown economically: equal shares and power, α = 0.5, the ``orbit`` trajectory."""
    return BaselinePolicy(params, resources, allocation="fair", alpha=0.5, trajectory="orbit")


def random_allocation(params: Params, resources: Sequence[str] | None = None, seed: int | None = 0) -> BaselinePolicy:
    """Random allocation (the paper's rate comparison): random shares, powers and α; centroid trajectory."""
    return BaselinePolicy(params, resources, allocation="random", alpha=None, trajectory="centroid", seed=seed)


class FlightPolicy:
    """The ``move`` of any flight planner (:class:`thz_uav.trajectory.FixedFlight`, or one of your own with
    ``move_m(slot, uav_xy_m, mu_xy_m, mask) -> (move_m, new_xy_m)``) as a fixed policy in the linear encoding.

    Reads the UAV's position, the slot and its MUs from the raw observation rows (as the reference does)."""

    def __init__(self, params: Params, planner):
        self.params, self.planner = params, planner
        self.resources = ("move",)

    def predict(self, obs: Mapping[str, np.ndarray], state=None, episode_start=None, deterministic: bool = True):
        from thz_uav.views import row_geometry

        s = self.params.scenario
        step_m = self.params.uav.speed_max_mps * s.slot_s
        own, slot, mu_xy, mask = row_geometry(obs, self.params)
        moved, _ = self.planner.move_m(slot, own, mu_xy, mask)
        return np.clip(moved / step_m, -1.0, 1.0).astype(np.float32), None
