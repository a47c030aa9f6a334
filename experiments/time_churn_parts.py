"""The parts of a churn slot, timed in place (issue 11): the network's advance into the next slot (with the padded
views it refreshes), the unserved MUs' cost, and the whole step.

    python experiments/time_churn_parts.py [--root PATH] [--slots 3000]

Steps ``bench_churn``'s churn setup (the ``dynamic`` preset with cluster association and no handover, K = 8,
random actions) and prints the median and lower quartile of each part over the slots. ``--root`` imports
``thz_uav`` from another checkout, to compare commits in one process each.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--root", type=Path, default=Path(__file__).resolve().parent.parent)
    parser.add_argument("--slots", type=int, default=3000)
    args = parser.parse_args(argv)
    root = str(args.root.resolve())
    sys.path[:0] = [root, root + "/benchmarks"]
    from sim import CHURN_ONLY, _random_actions
    from thz_uav.core import SimCore
    from thz_uav.params import load_params

    core = SimCore(load_params("dynamic", CHURN_ONLY), 8)
    actions = _random_actions(core, np.random.default_rng(0))
    times = {"advance": [], "padded views": [], "unserved": [], "step": []}
    for name, key in (("_advance_network", "advance"), ("_refresh_mus", "padded views"), ("_unserved", "unserved")):
        def timed(self, *a, _f=getattr(SimCore, name), _key=key):
            t0 = time.perf_counter()
            out = _f(self, *a)
            times[_key].append(time.perf_counter() - t0)
            return out
        setattr(SimCore, name, timed)
    core.reset(seed=0)
    for i in range(args.slots):
        if core.truncated:
            core.reset()
        t0 = time.perf_counter()
        core.step(actions[i % 16])
        times["step"].append(time.perf_counter() - t0)
    for key, values in times.items():
        us = 1e6 * np.array(values)
        print(f"{key:<13} median {np.median(us):7.1f} us   lower quartile {np.percentile(us, 25):7.1f} us")
    return 0


if __name__ == "__main__":
    sys.exit(main())
