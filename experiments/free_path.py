"""Attack the reference's flight family with free-form paths: is there a flight better than the family's best?

    python experiments/free_path.py [--config paper] [--set KEY=VALUE ...] [--episodes 10] [--seed 30000]
        [--iterations 200] [--out runs/attack/free_path.json]

The planner (:class:`thz_uav.trajectory.FlightPlanner`) searches a family (approach at one speed, then a circle).
Here every plan it makes is improved further with no family: the positions x_1..x_n of each UAV are optimised
directly on the planner's own surrogate, Σ_n η τ P(‖x_n − x_{n−1}‖/τ) + f(x_n) (f: the planner's bilinear map of
the reference's MU cost, :class:`thz_uav.trajectory.MuCostMap`), by L-BFGS from the family's path, with the speed,
acceleration and area limits as quadratic penalties. The result is flown through the core's limits
(:func:`thz_uav.trajectory.fly_m`) and scored again on the same surrogate; a row keeps the family's plan unless the
free path scores lower. Every slot is then allocated by the reference's own BCD, as for ``optimization``.

Prints both flights' mean cost per slot and flight energy, and the free path's paired difference from
``optimization`` (mean over episodes, 95 % CI): a negative number is a flight the family misses.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from experiments.attack_reference import fly_all, scenario_parser, write_rows  # noqa: E402
from thz_uav.params import load_params  # noqa: E402
from thz_uav.reference import OptimizationReference  # noqa: E402
from thz_uav.trajectory import FlightPlanner, bilinear_blend, flight_cost, fly_m, rollout  # noqa: E402


def _bilinear_t(grid, origin, step, n, xy):
    """Torch twin of :meth:`MuCostMap._bilinear`: grid [B, n, n], origin [B, 2], xy [n_slots, B, 2] -> [n_slots, B]."""
    idx = torch.clamp((xy - origin) / step, 0.0, n - 1.0)
    i0 = torch.clamp(torch.floor(idx.detach()).long(), max=n - 2)
    return bilinear_blend(grid, i0, idx - i0)


def _power_t(v, u):
    """Flight power [W] in torch for speeds v [m/s] (:func:`thz_uav.energy.flight_energy_j` / τ)."""
    if u.flight_model == "rotary":
        ratio = v**2 / (2.0 * u.induced_velocity_mps**2)
        induced = u.induced_power_w * torch.sqrt(1.0 / (torch.sqrt(1.0 + ratio**2) + ratio))
        blade = u.blade_power_w * (1.0 + 3.0 * v**2 / u.tip_speed_mps**2)
        parasite = 0.5 * u.fuselage_drag_ratio * u.air_density_kg_per_m3 * u.rotor_solidity * u.rotor_area_m2 * v**3
        return blade + induced + parasite
    w = torch.clamp(v, min=u.speed_floor_mps)
    return w * (u.fixed_wing_c1 * w**2 + u.fixed_wing_c2 / w**2)


def free_path_m(path_m, start_xy_m, start_move_m, cost_map, params, iterations: int = 200):
    """Positions ``[B, n, 2]`` optimised from ``path_m`` on the surrogate (penalised limits); see the module doc."""
    s, u = params.scenario, params.uav
    tau, eta = s.slot_s, params.objective.eta
    d = torch.float64
    fine = torch.tensor(cost_map.fine, dtype=d)
    coarse = torch.tensor(cost_map.coarse, dtype=d)
    f_origin = torch.tensor(cost_map.fine_origin, dtype=d)
    zero = torch.zeros(2, dtype=d)
    x0 = torch.tensor(start_xy_m, dtype=d)[:, None, :]
    m0 = torch.tensor(start_move_m, dtype=d)[:, None, :]
    x = torch.tensor(path_m, dtype=d).clone().requires_grad_(True)
    step_max, acc_max = u.speed_max_mps * tau, u.accel_max_mps2 * tau**2
    eps = 1e-6

    def surrogate():
        full = torch.cat([x0, x], dim=1)
        delta = full[:, 1:] - full[:, :-1]  # [B, n, 2]
        dist = torch.sqrt((delta**2).sum(-1) + eps)
        energy = tau * _power_t(dist / tau, u)
        xy = x.transpose(0, 1)  # [n, B, 2]
        rel = (xy - f_origin) / cost_map.fine_step
        inside = ((rel >= 0) & (rel <= cost_map.fine_n - 1)).all(-1)
        f = torch.where(inside, _bilinear_t(fine, f_origin, cost_map.fine_step, cost_map.fine_n, xy),
                        _bilinear_t(coarse, zero, cost_map.coarse_step, cost_map.coarse_n, xy))
        cost = (eta * energy).sum(-1) + f.sum(0)  # [B]
        pen = torch.relu(dist - step_max).pow(2).sum(-1)
        pen = pen + (torch.relu(-x) + torch.relu(x - s.area_side_m)).pow(2).sum((-1, -2))
        if acc_max > 0:
            moves = torch.cat([m0, delta], dim=1)
            change = torch.sqrt(((moves[:, 1:] - moves[:, :-1]) ** 2).sum(-1) + eps)
            pen = pen + torch.relu(change - acc_max).pow(2).sum(-1)
        return cost, pen

    for weight in (1e2, 1e4, 1e6):
        opt = torch.optim.LBFGS([x], lr=1.0, max_iter=iterations, line_search_fn="strong_wolfe",
                                tolerance_grad=1e-9, tolerance_change=1e-12)

        def closure():
            opt.zero_grad()
            cost, pen = surrogate()
            total = (cost + weight * pen).sum()
            total.backward()
            return total

        opt.step(closure)
    return x.detach().numpy()


def fly_path(start_xy_m, start_move_m, path_m, params):
    """Fly the waypoints ``[B, n, 2]`` through the core's limits: (positions [B, n, 2], speeds [B, n])."""
    xy, prev = np.asarray(start_xy_m, dtype=np.float64), np.asarray(start_move_m, dtype=np.float64)
    xs, vs = [], []
    for k in range(path_m.shape[1]):
        xy, prev, v = fly_m(xy, path_m[:, k] - xy, prev, params)
        xs.append(xy)
        vs.append(v)
    return np.stack(xs, axis=1), np.stack(vs, axis=1)


class FreePathPlanner(FlightPlanner):
    """The reference's planner whose every plan is improved free-form (see the module doc)."""

    def __init__(self, params, solve_cost, iterations: int = 200, **kwargs):
        super().__init__(params, solve_cost, **kwargs)
        self.iterations = int(iterations)
        self.gains: list[np.ndarray] = []

    def plan(self, slot, xy_m, prev_move_m, mu_xy_m, mask):
        p, s = self.params, self.params.scenario
        super().plan(slot, xy_m, prev_move_m, mu_xy_m, mask)
        n = s.num_slots - slot
        f = self.flight
        fam_xy, fam_v = rollout(xy_m, prev_move_m, f.centre_m, f.approach_mps, f.circle_mps, f.radius_m, f.direction,
                                n, p)
        fam_cost = flight_cost(fam_xy, fam_v, self.cost_map, p)
        free = free_path_m(fam_xy, xy_m, prev_move_m, self.cost_map, p, self.iterations)
        free_xy, free_v = fly_path(xy_m, prev_move_m, free, p)
        free_cost = flight_cost(free_xy, free_v, self.cost_map, p)
        keep = free_cost < fam_cost
        self.path = np.where(keep[:, None, None], free_xy, fam_xy)
        self.gains.append((fam_cost - np.minimum(free_cost, fam_cost)) / n)

    def request_m(self, slot, xy_m):
        return self.path[:, slot - self.planned_at] - xy_m


def main(argv=None):
    parser = scenario_parser(__doc__)
    parser.add_argument("--iterations", type=int, default=200, help="L-BFGS iterations per penalty weight")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    params = load_params(args.config, args.set)
    mapper = OptimizationReference(params, tol=1e-4, max_iter=10, trajectory="orbit")
    planner = FreePathPlanner(params, lambda d, b, m: mapper.solve_slot(d, b, m)["cost"], args.iterations)
    refs = {"optimization": OptimizationReference(params), "free_path": OptimizationReference(params, planner=planner)}
    rows = fly_all(params, refs, args.episodes, args.seed)
    gains = np.concatenate(planner.gains) if planner.gains else np.zeros(1)
    print(f"{args.config} {' '.join(args.set)}: {args.episodes} episodes, seed {args.seed}; surrogate gain of the "
          f"free path per slot: mean {gains.mean():.4f}, max {gains.max():.4f} over {gains.size} plans")
    for r in rows:
        print(f"{r['flight']:14s} {r['cost']:10.4f} {r['e_fly_j']:9.2f} J {100 * r['vs_optimization']:+8.3f} % ± "
              f"{100 * r['ci95']:.3f} {r['seconds']:7.1f} s")
    write_rows(args, rows, surrogate_gain_per_slot=gains.tolist())


if __name__ == "__main__":
    main()
