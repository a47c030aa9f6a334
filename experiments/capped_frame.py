"""Does the `flight` frame sprint after its MUs' centroid moves? Each run's zero move (the frame's own flight with
the run's learned allocation) on a suite scenario's evaluation episodes, with the frame's step as it is ("today"),
capped at v* τ ("capped") and scaled to exactly v* τ ("constant", the `cruise` frame's step), paired per episode,
beside the suite's cached `optimization` cost and flight energy.

    python experiments/capped_frame.py dynamic runs/exp/MUCD_s0 runs/exp/MUCD_s1

The `flight` frame steps onto the circle around the *current* centroid each slot. Where the centroid jumps (an MU
arrives, leaves or hands over) or drifts (the MUs move), that step is longer or shorter than v* τ, so the zero
action flies off the least-power speed. Both variants are no-ops on a still circle, where every step of the frame
is v* τ long. For runs of the `flight` frame; exploratory: it patches `thz_uav.trajectory.economical_step_m` in this
process only. Writes nothing.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from agents.evaluation import load_run, run_episodes  # noqa: E402
from agents.reproduce.suite import SUITE, _episode_means, paired_percent  # noqa: E402
from experiments.zero_move import scenario_runs_cli, zero_move  # noqa: E402
from thz_uav import mobility, trajectory  # noqa: E402

_today = trajectory.economical_step_m


def _capped(rel_centre_m, params):
    v, _ = trajectory.economical_flight(params)
    return mobility.limit_move_m(_today(rel_centre_m, params), v * params.scenario.slot_s)


def _constant(rel_centre_m, params):  # trajectory.cruise_step_m, on the unpatched step
    v, _ = trajectory.economical_flight(params)
    return mobility.scale_move_m(_today(rel_centre_m, params), v * params.scenario.slot_s)


VARIANTS = {"today": _today, "capped": _capped, "constant": _constant}


def main(argv=None) -> int:
    _, args, episodes = scenario_runs_cli(__doc__, argv)
    cached = ROOT / "results" / "suite" / "scenarios" / f"{args.scenario}.json"
    if cached.exists():
        opt = json.loads(cached.read_text())["methods"]["optimization"]
        print(f"{args.scenario}: optimization cost {np.mean(opt['cost']):.4f}, e_fly {np.mean(opt['e_fly_j']):.3f} J, "
              f"delay {np.mean(opt['delay_s']):.4f} s")
    costs = {name: [] for name in VARIANTS}
    for run in args.runs:
        cfg, agents = load_run(run)
        rows = {}
        for name, step in VARIANTS.items():
            trajectory.economical_step_m = step
            try:
                rows[name] = _episode_means(run_episodes(cfg.params, zero_move(agents), episodes, SUITE["eval_seed"]))
            finally:
                trajectory.economical_step_m = _today
            r = rows[name]
            costs[name].append(r["cost"])
            print(f"  {run} zero move, frame {name:6s}: cost {np.mean(r['cost']):.4f}, e_fly {np.mean(r['e_fly_j']):.3f} J, "
                  f"delay {np.mean(r['delay_s']):.4f} s", flush=True)
        for name in ("capped", "constant"):
            d = paired_percent(rows[name]["cost"], rows["today"]["cost"])
            print(f"  {run}: {name} vs today {d[0]:+.3f} % ± {d[1]:.3f}", flush=True)
    for name in ("capped", "constant"):
        d = paired_percent(np.mean(costs[name], axis=0), np.mean(costs["today"], axis=0))
        print(f"{args.scenario}, mean of {len(args.runs)} run(s): {name} vs today {d[0]:+.3f} % ± {d[1]:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
