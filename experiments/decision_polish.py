"""What a decision-time local search on α adds to the learned policy: each run on a suite scenario's evaluation
episodes as trained, and with its α improved in every slot by greedy single flips on the simulator's cost model
(:class:`agents.evaluation.DecisionPolish`: the shares, powers and move as the agents chose them), paired per
episode, and polished from all-offload instead of the learned α (what the learned α adds to the search);
each against the suite's cached `optimization` and `optimization_orbit_const` on the same episodes.

    python experiments/decision_polish.py paper runs/suite_paper/paper__s0 runs/suite_paper/paper__s1 ...

Prints each variant's mean cost, flight energy and delay, the seconds each evaluation took, and the paired
differences (per run and for the mean over runs). Writes nothing.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from agents.evaluation import load_run, run_episodes  # noqa: E402
from agents.reproduce.suite import SUITE, _episode_means, paired_percent  # noqa: E402
from zero_move import scenario_runs_cli  # noqa: E402

YARDSTICKS = ("optimization", "optimization_orbit_const")


def offload_all(agents):
    """The same agents, the α agent's action replaced by 1 for every MU slot (all offload): the polish's start
    without the learned α, to tell what the learned α adds to the search."""
    def ones(predict):
        return lambda obs: np.ones_like(predict(obs))
    return [(res, ones(predict) if res == ("alpha",) else predict, *rest) for res, predict, *rest in agents]


def main(argv=None) -> int:
    _, args, episodes = scenario_runs_cli(__doc__, argv)
    cached = json.loads((ROOT / "results" / "suite" / "scenarios" / f"{args.scenario}.json").read_text())
    if cached["episodes"] != episodes or cached["seed"] != SUITE["eval_seed"]:
        raise SystemExit(f"results/suite/scenarios/{args.scenario}.json holds other episodes than budget {args.budget}")
    yardsticks = {name: np.asarray(cached["methods"][name]["cost"]) for name in YARDSTICKS}
    means = {"learned": [], "polished": [], "polished from all-offload": []}
    for run in args.runs:
        cfg, agents = load_run(run)
        variants = (("learned", agents, False), ("polished", agents, True),
                    ("polished from all-offload", offload_all(agents), True))
        for name, variant, polish in variants:
            start = time.process_time()
            r = _episode_means(run_episodes(cfg.params, variant, episodes, SUITE["eval_seed"], alpha_polish=polish))
            seconds = time.process_time() - start
            means[name].append(r["cost"])
            print(f"  {run} {name:8s}: cost {np.mean(r['cost']):.4f}, e_fly {np.mean(r['e_fly_j']):.3f} J, "
                  f"delay {np.mean(r['delay_s']):.4f} s ({seconds:.1f} s CPU for {episodes} episodes)", flush=True)
        for name in ("polished", "polished from all-offload"):
            d = paired_percent(means[name][-1], means["learned"][-1])
            print(f"  {run}: {name} vs learned {d[0]:+.3f} % ± {d[1]:.3f}", flush=True)
    mean = {name: np.mean(v, axis=0) for name, v in means.items()}
    for name in ("polished", "polished from all-offload"):
        d = paired_percent(mean[name], mean["learned"])
        print(f"{args.scenario}, mean of {len(args.runs)} run(s): {name} vs learned {d[0]:+.3f} % ± {d[1]:.3f}")
    for name, cost in mean.items():
        print("  " + name + ": " + ", ".join(f"vs {y} {a:+.3f} % ± {h:.3f}" for y, (a, h) in
                                             ((y, paired_percent(cost, c)) for y, c in yardsticks.items())))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
