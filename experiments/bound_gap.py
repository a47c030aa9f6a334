"""Each baseline's cost per slot against the provable lower bound (thz_uav.bound), and where the gap comes from.

    python experiments/bound_gap.py [--preset paper] [--set uav.flight_model=paper ...] [--episodes 10] [--seed 20000]

Runs every non-learning method of agents.evaluation.BASELINES and a policy of uniformly random Box(-1, 1) actions
on the same seeded episodes (the loop of agents.evaluation.run_episodes, recording each UAV's path, flight energy
and cost), computes the bound on those episodes, and prints each method's mean cost per slot, its gap above the
bound, (method - bound) / bound (over the episode, the approach slots 0-24 and the rest), and the gap split into
  flight    eta (E_fly - tau P_min) summed over the UAVs: the flight relaxation;
  position  the MU-cost bound at the method's own path minus the bound over the reachable set: the position
            relaxation (what the method's path gives away against the best reachable position, bounded);
  dual      the method's MU cost minus the MU-cost bound at its own path: the duality gap of the allocation
            relaxation plus the method's own distance from the best allocation at its positions.
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import torch

from agents.evaluation import BASELINES, baseline_agents, episode_slots, fixed_predict, run_episodes
from thz_uav import bound, views
from thz_uav.params import is_dynamic, load_params


class UniformActions:
    """Uniformly random Box(-1, 1) actions for every resource (a random-action policy)."""

    def __init__(self, params, seed: int = 0):
        self.size = views.action_space(params, views.RESOURCES).shape[0]
        self.rng = np.random.default_rng(seed)

    def predict(self, obs, deterministic=True):
        rows = next(iter(obs.values())).shape[0]
        return self.rng.uniform(-1.0, 1.0, size=(rows, self.size)).astype(np.float32), None


def method_agents(name: str, params):
    if name == "random_actions":
        return [(views.RESOURCES, fixed_predict(UniformActions(params)))]
    return baseline_agents(name, params)


def run_traced(params, agents, episodes: int, seed: int) -> dict[str, np.ndarray]:
    """run_episodes' loop (:func:`agents.evaluation.episode_slots`), keeping per UAV: cost, flight energy and
    position ``[E, N, V]`` (positions ``[E, N, V, 2]``)."""
    out = {"cost": [], "e_fly_j": [], "uav_xy_m": []}
    for result in episode_slots(params, agents, episodes, seed):
        out["cost"].append(result.cost)
        out["e_fly_j"].append(result.e_fly_j)
        out["uav_xy_m"].append(result.uav_xy_m)
    return {k: np.stack(v, axis=1) for k, v in out.items()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--set", nargs="*", default=[], dest="overrides", metavar="KEY=VALUE")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=20000)
    parser.add_argument("--methods", nargs="*", default=list(BASELINES) + ["random_actions"])
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    params = load_params(args.preset, args.overrides)
    eta, V = params.objective.eta, params.scenario.num_uavs

    t0 = time.perf_counter()
    parts = bound.episode_lower_bound_parts(params, args.episodes, args.seed)
    t_bound = time.perf_counter() - t0
    lb = parts["cost"]
    lb_mu = parts["mu_cost"].sum(axis=1)  # [E, N]
    print(f"preset {args.preset} {' '.join(args.overrides)}: {args.episodes} episodes, seed {args.seed}")
    print(f"bound: {lb.mean():.4f} per slot (flight {eta * V * parts['flight_j'].mean():.4f}, MUs {lb_mu.mean():.4f}); "
          f"computed in {t_bound:.1f} s (tables included)")
    approach = min(25, lb.shape[1])
    print(f"{'method':>20} {'cost/slot':>10} {'gap':>8} {'gap 0-24':>8} {'gap 25-':>8} {'min slot gap':>12} | "
          f"{'flight':>8} {'position':>8} {'dual':>8}")
    for name in args.methods:
        tr = run_traced(params, method_agents(name, params), args.episodes, args.seed)
        cost = tr["cost"].sum(axis=-1)  # [E, N]
        if name == "fairness_all":  # the loop is run_episodes': same costs
            ref = run_episodes(params, baseline_agents(name, params), args.episodes, args.seed)["cost"]
            assert np.allclose(ref, cost, rtol=1e-12, atol=0.0), "run_traced drifted from run_episodes"
        mu_cost = cost - eta * tr["e_fly_j"].sum(axis=-1)
        flight_gap = (eta * tr["e_fly_j"].sum(axis=-1) - eta * V * parts["flight_j"][None]).mean()
        gap = (cost.mean() - lb.mean()) / lb.mean()
        slot_gap = ((cost - lb) / lb).min()
        early = (cost[:, :approach].mean() - lb[:, :approach].mean()) / lb[:, :approach].mean()
        late = (cost[:, approach:].mean() - lb[:, approach:].mean()) / lb[:, approach:].mean() if lb.shape[1] > approach else np.nan
        line = (f"{name:>20} {cost.mean():10.4f} {gap:8.2%} {early:8.2%} {late:8.2%} {slot_gap:12.2%} | "
                f"{flight_gap:8.4f} ")
        if is_dynamic(params):  # no fixed-path diagnostic: the MU part's gap is association, position and dual together
            print(line + f"{'-':>8} {(mu_cost - lb_mu).mean():8.4f}   (MU part: association + position + dual)")
        else:
            t1 = time.perf_counter()
            fixed = bound.episode_lower_bound_parts(params, args.episodes, args.seed,
                                                    positions_xy_m=tr["uav_xy_m"].transpose(0, 2, 1, 3))
            fixed_mu = fixed["mu_cost"].sum(axis=1)
            print(line + f"{(fixed_mu - lb_mu).mean():8.4f} {(mu_cost - fixed_mu).mean():8.4f}   "
                  f"(fixed-path bound {time.perf_counter() - t1:.1f} s)")
        if (cost < lb).any():
            print(f"  BOUND VIOLATED by {name}: {(cost < lb).sum()} slots", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
