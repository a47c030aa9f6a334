"""The ``train.py`` command's arguments and the run config they give: the train command's interface as a library, so
that the grid's jobs (:mod:`agents.reproduce.jobs`) can ask what configuration an argument list trains without
importing the command."""
from __future__ import annotations

import argparse
from pathlib import Path

from agents.config import ALGOS, RunConfig, load_run_config
from thz_uav.params import ConfigError

def parse_args(argv=None, description: str | None = None) -> argparse.Namespace:
    """The train command's arguments from ``argv`` (default ``sys.argv[1:]``); ``description``: its help text."""
    parser = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", default="paper", help="preset name (thz_uav/configs/) or a YAML file (default: paper)")
    parser.add_argument("--algo", choices=ALGOS, help="algorithm (default: the preset's train.algo, rmappo)")
    parser.add_argument("--alpha", type=float, help="α of --algo fixed_alpha")
    parser.add_argument("--seed", type=int, help="the run's seed (default: the preset's, 0)")
    parser.add_argument("--total-steps", type=int, help="training budget in transitions (default 200000)")
    parser.add_argument("--run-dir", type=Path, help="output folder (default runs/{algo}__s{seed}__{time})")
    parser.add_argument("--resume", type=Path, metavar="DIR", help="continue the run in DIR from its newest checkpoint")
    parser.add_argument("--resume-or-start", type=Path, metavar="DIR",
                        help="resume the run in DIR if it holds a checkpoint (of a run with these settings), else "
                             "start it there: what a job that may be retried runs")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config key, e.g. --set channel.absorption_per_m=0.01 (repeatable)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar (one line per update instead)")
    parser.add_argument("--workers", type=int, default=default_workers(),
                        help="threads for the models' PPO updates; the results do not depend on it (default: the "
                             f"CPUs this process may use, at most 2: {default_workers()}; give 1 per job when "
                             "several runs share the machine)")
    return parser.parse_args(argv)


def default_workers() -> int:
    """The CPUs this process may run on, at most 2: five models keep two busy."""
    from agents.coordinator import available_cpus

    return max(1, min(2, available_cpus()))


def config_from_args(args: argparse.Namespace) -> RunConfig:
    """The validated run config a fresh run with these arguments trains (``--config``, ``--set`` and the
    shorthands)."""
    overrides = list(args.set)
    if args.algo:
        overrides.append(f"train.algo={args.algo}")
    if args.alpha is not None:
        overrides.append(f"train.fixed_alpha={args.alpha}")
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    if args.total_steps is not None:
        overrides.append(f"train.total_steps={args.total_steps}")
    cfg = load_run_config(args.config, overrides)
    if args.alpha is not None and cfg.train.algo != "fixed_alpha":
        raise ConfigError("--alpha only applies to --algo fixed_alpha")
    return cfg


__all__ = ["parse_args", "default_workers", "config_from_args"]
