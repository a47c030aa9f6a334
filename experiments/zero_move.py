"""What the learned move is worth: each run on a suite scenario's evaluation episodes, as trained and with its move
agent's action replaced by zero (under the ``flight`` frame: the economical flight exactly, with the run's own
learned allocation), paired per episode.

    python experiments/zero_move.py paper runs/exp/MUCP_s0 runs/exp/MUCP_s1 runs/exp/MUCP_s2

Prints each variant's mean cost and its flight energy, delay and energy per slot, and the paired difference of
the zero move against the learned one (per run and for the mean over runs). Writes nothing.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from agents.evaluation import load_run, run_episodes  # noqa: E402
from agents.reproduce.suite import BUDGETS, SUITE, _episode_means, paired_percent  # noqa: E402


def _zero(predict):
    """``predict``'s actions replaced by zeros of the same shape."""
    return lambda obs: np.zeros_like(predict(obs))


def zero_move(agents):
    """The same agents, the move agent's action set to zero (the frame's own step)."""
    return [(res, _zero(predict) if res == ("move",) else predict, *rest) for res, predict, *rest in agents]


def scenario_runs_cli(doc: str, argv=None) -> tuple[argparse.ArgumentParser, argparse.Namespace, int]:
    """The command line of the per-scenario run scripts (``SCENARIO RUNS... [--budget B]``): its parser, the parsed
    arguments and the budget's evaluation episodes; one torch thread."""
    parser = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("scenario")
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--budget", default="paper")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    return parser, args, BUDGETS[args.budget]["eval_episodes"]


def main(argv=None) -> int:
    parser, args, episodes = scenario_runs_cli(__doc__, argv)
    learned, zeroed = [], []
    for run in args.runs:
        cfg, agents = load_run(run)
        if cfg.params.actions.move_frame not in ("flight", "cruise", "orbit"):
            parser.error(f"{run}: actions.move_frame={cfg.params.actions.move_frame} has no frame step; the zero move "
                         "is the frame's own flight only under the flight, cruise and orbit frames")
        rows = {}
        for name, a in (("learned", agents), ("zero move", zero_move(agents))):
            rows[name] = _episode_means(run_episodes(cfg.params, a, episodes, SUITE["eval_seed"]))
            r = rows[name]
            print(f"  {run} {name:9s}: cost {np.mean(r['cost']):.4f}, e_fly {np.mean(r['e_fly_j']):.3f} J, "
                  f"delay {np.mean(r['delay_s']):.4f} s, energy {np.mean(r['energy_j']):.3f} J", flush=True)
        d = paired_percent(rows["zero move"]["cost"], rows["learned"]["cost"])
        print(f"  {run}: zero move vs learned {d[0]:+.3f} % ± {d[1]:.3f}", flush=True)
        learned.append(rows["learned"]["cost"])
        zeroed.append(rows["zero move"]["cost"])
    d = paired_percent(np.mean(zeroed, axis=0), np.mean(learned, axis=0))
    print(f"{args.scenario}, mean of {len(args.runs)} run(s): zero move vs learned {d[0]:+.3f} % ± {d[1]:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
