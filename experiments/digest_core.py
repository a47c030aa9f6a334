"""Digests of everything the simulator core hands out, to check that a refactor changes no bit.

    python experiments/digest_core.py [--slots 250] [--root PATH]     # run before and after, compare

Steps the core of several setups (the paper preset, its random walk, the ``dynamic`` preset in full, with churn only,
with handover only, and a small busy dynamic network that blocks arrivals), K = 8, under random Box(−1, 1) actions,
across episode boundaries, and prints one SHA-256 per setup over every ``SlotResult`` field, the observations and
the core's padded views after each slot. ``--root`` imports ``thz_uav`` from another checkout (e.g. a worktree of the
previous commit), so that both digests come from one command each.
"""
from __future__ import annotations

import argparse
import dataclasses
import hashlib
import sys
from pathlib import Path

import numpy as np

SETUPS = {
    "paper": ("paper", []),
    "paper_walk": ("paper", ["scenario.mobility=random_walk"]),
    "dynamic": ("dynamic", []),
    "dynamic_walk": ("dynamic", ["scenario.mobility=random_walk"]),
    "dynamic_static": ("dynamic", ["scenario.mobility=static"]),
    "churn_only": ("dynamic", ["network.handover=false", "scenario.association=cluster"]),
    "handover_only": ("dynamic", ["network.arrival_rate_per_slot=0", "network.mean_lifetime_slots=0"]),
    "busy": ("dynamic", ["scenario.num_slots=30", "scenario.num_mus=9", "scenario.max_mus_per_uav=5",
                         "network.arrival_rate_per_slot=2", "network.mean_lifetime_slots=4"]),
}


def digest(preset: str, overrides: list[str], slots: int) -> str:
    from benchmarks_sim import _random_actions  # noqa: E402 (the benchmark's actions)
    from thz_uav import views
    from thz_uav.core import SimCore
    from thz_uav.params import load_params

    core = SimCore(load_params(preset, overrides), 8)
    actions = _random_actions(core, np.random.default_rng(0))
    core.reset(seed=3)
    h = hashlib.sha256()

    def feed(x):
        a = np.ascontiguousarray(x)
        h.update(str((a.dtype, a.shape)).encode())
        h.update(a.tobytes())

    for i in range(slots):
        if core.truncated:
            core.reset()
        result = core.step(actions[i % 16])
        for field in dataclasses.fields(result):
            value = getattr(result, field.name)
            if isinstance(value, dict):  # the registered resources' values (none of the five): each by name
                for key in sorted(value):
                    feed(value[key])
                continue
            feed(value if isinstance(value, np.ndarray) else np.asarray(value))
        if not core.truncated:
            for value in views.observe(core).values():
                feed(value)
            for name in ("mu_mask", "slot_mu", "padded_mu_xy_m", "task_bits"):  # the padded views (not the
                # global MU arrays, whose padding is internal)
                feed(getattr(core, name))
    return h.hexdigest()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--slots", type=int, default=250)
    parser.add_argument("--root", type=Path, default=Path(__file__).resolve().parent.parent)
    args = parser.parse_args(argv)
    root = args.root.resolve()
    sys.path[:0] = [str(root)]
    import importlib.util

    spec = importlib.util.spec_from_file_location("benchmarks_sim", root / "benchmarks" / "sim.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["benchmarks_sim"] = module
    spec.loader.exec_module(module)
    for name, (preset, overrides) in SETUPS.items():
        print(f"{name:14s} {digest(preset, overrides, args.slots)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
