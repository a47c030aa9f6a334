"""What the per-MU α credit costs per tick: the core's step, the agents' rewards and ``RewardModel.alpha_flip_gain``,
timed interleaved (each tick runs all three in turn), so load from other work falls on all of them alike.

    python benchmarks/alpha_credit.py [--ticks 40] [--scenarios 8]

Prints the median milliseconds per tick of each part on the paper preset (M = 20) and the dynamic one (M = 24), and
the flip gain against the step and the rewards.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from thz_uav import views  # noqa: E402
from thz_uav.core import SimCore  # noqa: E402
from thz_uav.params import load_params  # noqa: E402
from thz_uav.rewards import RewardModel  # noqa: E402


def time_preset(preset: str, scenarios: int, ticks: int) -> dict[str, float]:
    """Median ms per tick of the step, the four per-MU agents' rewards and the flip gain, random actions."""
    p = load_params(preset)
    core = SimCore(p, scenarios)
    core.reset(seed=1)
    rng = np.random.default_rng(0)
    model = RewardModel(p, {r: (r,) for r in ("w_ul", "w_dl", "power", "alpha")})
    shape = (scenarios, p.scenario.num_uavs)
    parts: dict[str, list[float]] = {"step": [], "rewards": [], "flip gain": []}
    for _ in range(ticks):
        blocks = {r: rng.uniform(-1, 1, size=shape + (views.resource_size(r, p),)) for r in views.RESOURCES}
        t0 = time.perf_counter()
        result = core.step(views.physical_actions(core, blocks))
        t1 = time.perf_counter()
        model(result, blocks)
        t2 = time.perf_counter()
        model.alpha_flip_gain(result, blocks, {})
        t3 = time.perf_counter()
        for key, dt in zip(parts, (t1 - t0, t2 - t1, t3 - t2)):
            parts[key].append(1e3 * dt)
        if result.truncated:
            core.reset()
            model.reset()
    return {key: float(np.median(v)) for key, v in parts.items()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--ticks", type=int, default=40)
    parser.add_argument("--scenarios", type=int, default=8)
    args = parser.parse_args(argv)
    print(f"{'preset':<10} {'M':>3} {'step ms':>8} {'rewards ms':>11} {'flip gain ms':>13} {'gain/step':>10}")
    for preset in ("paper", "dynamic"):
        t = time_preset(preset, args.scenarios, args.ticks)
        m = load_params(preset).scenario.max_mus_per_uav
        print(f"{preset:<10} {m:>3} {t['step']:>8.2f} {t['rewards']:>11.2f} {t['flip gain']:>13.2f} "
              f"{t['flip gain'] / t['step']:>9.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
