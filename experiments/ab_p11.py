"""A/B of two checkouts' sequential P1.1 solvers on the instances of ``bench_churn``'s three setups (issue 11).

    python experiments/ab_p11.py OLD_ROOT [NEW_ROOT] [--slots 150]     # e.g. a worktree of the previous commit

Records every call of the UAV part (``_uav_cpu_hz``) over ``--slots`` slots of each setup (the ``dynamic`` preset
with its network off, churn only, full; K = 8, random actions) with NEW_ROOT's simulator (default: this checkout),
then solves each call with both solvers: the root evaluations per call (mean and max), the largest difference of
the solutions in units of C_max (both are within the solver's tolerance), and the time per call, the minimum of
15 interleaved rounds (robust to other load on the machine).
"""
from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

import numpy as np


def load_solver(root: Path, name: str):
    """``thz_uav/p11/sequential.py`` of ``root`` as module ``name`` (its own imports resolve to NEW_ROOT's package)."""
    spec = importlib.util.spec_from_file_location(name, root / "thz_uav" / "p11" / "sequential.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def solve_counted(module, calls) -> tuple[list[int], list[np.ndarray]]:
    """Each call's solution and its root evaluations."""
    evaluations, solutions, newton = [], [], module._kkt_newton

    def counted(start, max_iter):
        roots, n = start.roots, [0]

        def counting(*args):
            n[0] += 1
            return roots(*args)

        start.roots = counting
        out = newton(start, max_iter)
        evaluations.append(n[0])
        return out

    module._kkt_newton = counted
    try:
        solutions = [module._uav_cpu_hz(*args) for args in calls]
    finally:
        module._kkt_newton = newton
    return evaluations, solutions


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("old", type=Path)
    parser.add_argument("new", type=Path, nargs="?", default=Path(__file__).resolve().parent.parent)
    parser.add_argument("--slots", type=int, default=150)
    args = parser.parse_args(argv)
    new_root = args.new.resolve()
    sys.path[:0] = [str(new_root / "experiments"), str(new_root), str(new_root / "benchmarks")]
    from diag_churn_p11 import SETUPS, record  # noqa: E402

    solvers = {"old": load_solver(args.old.resolve(), "p11_old"), "new": load_solver(new_root, "p11_new")}
    calls = {name: record(overrides, args.slots) for name, overrides in SETUPS.items()}
    print(f"{'setup':<6} {'calls':>5}  evaluations per call old -> new (max)   max |c_new - c_old| / C_max")
    for name, recorded in calls.items():
        (e0, s0), (e1, s1) = (solve_counted(m, recorded) for m in solvers.values())
        cmax = recorded[0][2].cpu_uav_max_hz
        diff = max(float(np.max(np.abs(a - b))) for a, b in zip(s0, s1)) / cmax
        print(f"{name:<6} {len(recorded):>5}  {np.mean(e0):.2f} ({max(e0)}) -> {np.mean(e1):.2f} ({max(e1)})"
              f"{'':>22}{diff:.1e}")
    best = {}
    for _ in range(15):
        for name, recorded in calls.items():
            for label, module in solvers.items():
                t0 = time.perf_counter()
                for a in recorded:
                    module._uav_cpu_hz(*a)
                best[name, label] = min(best.get((name, label), np.inf), (time.perf_counter() - t0) / len(recorded))
    print("per call (min of 15 rounds): " + ", ".join(
        f"{name} {1e6 * best[name, 'old']:.0f} -> {1e6 * best[name, 'new']:.0f} us" for name in calls))
    print("churn's excess over off: " + ", ".join(
        f"{label} {1e6 * (best['churn', label] - best['off', label]):.0f} us" for label in solvers))
    return 0


if __name__ == "__main__":
    sys.exit(main())
