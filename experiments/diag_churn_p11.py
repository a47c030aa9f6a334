"""Why churn costs more per slot: P1.1's multiplier iterations on the loads churn creates (issue 11).

    python experiments/diag_churn_p11.py [--slots 200]

Steps ``bench_churn``'s three setups (the ``dynamic`` preset with its network off, churn only, full; K = 8,
random actions) and records every call of the sequential P1.1 solver's UAV part. Then, for each setup:
- the root evaluations of the whole call (the loop runs until its slowest row has converged), mean and max;
- each row's own iteration count (re-solved alone), with the mean active MUs and budget per MU (in units of
  the unconstrained optimum c_free) of the rows that needed 3, 4, 5, ... evaluations;
- the solver's time per call on the recorded instances, the minimum of 15 interleaved rounds (robust to load).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "benchmarks")]

import thz_uav.p11.sequential as sq  # noqa: E402
from sim import CHURN_OFF, CHURN_ONLY, _random_actions  # noqa: E402
from thz_uav.core import SimCore  # noqa: E402
from thz_uav.params import load_params  # noqa: E402

SETUPS = {"off": CHURN_OFF, "churn": CHURN_ONLY, "full": []}


def record(overrides: list[str], slots: int) -> list[tuple]:
    """The arguments of every ``_uav_cpu_hz`` call over ``slots`` slots of one setup."""
    calls, solve = [], sq._uav_cpu_hz

    def spy(*args):
        calls.append(args)
        return solve(*args)

    sq._uav_cpu_hz = spy
    try:
        core = SimCore(load_params("dynamic", overrides), 8)
        actions = _random_actions(core, np.random.default_rng(0))
        core.reset(seed=0)
        for i in range(slots):
            if core.truncated:
                core.reset()
            core.step(actions[i % 16])
    finally:
        sq._uav_cpu_hz = solve
    return calls


def iterations(calls: list[tuple]) -> tuple[list[int], np.ndarray]:
    """Root evaluations per call, and per binding row (evaluations alone, active MUs, budget per MU / c_free)."""
    per_call, per_row, start = [], [], sq._kkt_start

    def counted(st):
        n, roots = [0], st.roots

        def roots_counted(rho, warm, ratio):
            n[0] += 1
            return roots(rho, warm, ratio)

        st.roots = roots_counted
        return n

    def spy_start(d_mec, a, cr, na, compute, eta, c_free, tol):
        st = start(d_mec, a, cr, na, compute, eta, c_free, tol)
        for r in range(a.shape[0]):
            one = start(d_mec[r:r + 1], a[r:r + 1], cr[r:r + 1], na[r:r + 1], compute, eta, c_free, tol)
            n = counted(one)
            sq._kkt_newton(one, 100)
            per_row.append((n[0], int(na[r]), float(cr[r] / (na[r] * c_free))))
        per_call.append(counted(st))
        return st

    sq._kkt_start = spy_start
    try:
        for args in calls:
            sq._uav_cpu_hz(*args)
    finally:
        sq._kkt_start = start
    return [n[0] for n in per_call], np.array(per_row)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--slots", type=int, default=200)
    args = parser.parse_args(argv)
    calls = {name: record(overrides, args.slots) for name, overrides in SETUPS.items()}
    for name, recorded in calls.items():
        evals, rows = iterations(recorded)
        print(f"{name}: {len(recorded)} calls, root evaluations per call {np.mean(evals):.2f} (max {max(evals)})")
        for k in np.unique(rows[:, 0]).astype(int):
            sel = rows[rows[:, 0] == k]
            print(f"  rows needing {k}: {len(sel):5d}  active MUs {sel[:, 1].mean():5.1f}  budget per MU / c_free "
                  f"{sel[:, 2].mean():.3f}")
    best = {name: np.inf for name in calls}
    for _ in range(15):
        for name, recorded in calls.items():
            t0 = time.perf_counter()
            for a in recorded:
                sq._uav_cpu_hz(*a)
            best[name] = min(best[name], (time.perf_counter() - t0) / len(recorded))
    print("P1.1 per call (min of 15 rounds): " + ", ".join(f"{n} {1e6 * t:.0f} us ({t / best['off']:.2f}x)"
                                                         for n, t in best.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
