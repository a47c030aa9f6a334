"""P1.1 solvers side by side: exact solver (batched and single-UAV) against the CVXPY reference.

Paper preset (``load_params("paper")``), M = 32 padded slots (``--max-mus``), 17 active MUs per UAV (⌈50 / 3⌉, the
most one UAV gets), α ~ U[0, 1], task bits ~ U[1, 3] Gbit; for the ``parallel`` delay model also t_comm ~ U[0, 0.2] s
on the offloading MUs. Run ``python benchmarks/p11_bench.py [--delay-model parallel]``.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

try:
    import thz_uav  # noqa: F401
except ImportError:  # run as a script from the repository: the package sits beside benchmarks/
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from thz_uav.params import load_params
from thz_uav.p11 import CvxpyP11Solver, p11_objective, solve_p11_exact, solve_p11_parallel_exact


def _instances(rng, shape, n_active, scenario):
    """(D_in, D_mec, mask, t_comm) [shape]: n_active MUs per UAV, α ~ U[0, 1], t_comm ~ U[0, 0.2] s."""
    mask = np.zeros(shape, bool)
    mask[..., :n_active] = True
    task = rng.uniform(scenario.task_bits_min, scenario.task_bits_max, shape)
    alpha = rng.uniform(0.0, 1.0, shape)
    t_comm = np.where(mask, rng.uniform(0.0, 0.2, shape), 0.0)
    return np.where(mask, (1 - alpha) * task, 0.0), np.where(mask, alpha * task, 0.0), mask, t_comm


def _best_time(fn, repeats):
    """Smallest wall time of ``repeats`` calls (s): the least disturbed measurement."""
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def bench_p11(num_instances: int = 200, seed: int = 0, max_mus: int = 32, delay_model: str = "sequential") -> dict:
    """Time both solvers on the same ``num_instances`` random UAV problems; return the measurements.

    Keys: ``exact_batch_us_per_uav`` (one call on [num_instances, M], divided), ``exact_single_us``
    (one call per UAV on [M]), ``cvxpy_ms_per_uav`` (fresh CLARABEL solve each, warm_start=False),
    ``ratio_batch`` / ``ratio_single`` (CVXPY time over exact time), ``max_rel_gap`` (max over instances
    of (f_cvxpy − f_exact) / f_exact; > 0 means the exact solver is better), ``min_rel_gap``,
    ``slot_ms`` (exact solver on one [64, 3, M] batch, a simulator slot at K = 64), counters of CVXPY.
    M = ``max_mus`` padded slots (32 by default, whatever the preset's ``scenario.max_mus_per_uav``).
    The CVXPY time includes the exact solve it uses to normalise its objective. ``delay_model``:
    ``sequential`` (:func:`solve_p11_exact`) or ``parallel`` (:func:`solve_p11_parallel_exact`).
    """
    params = load_params("paper")
    compute, eta, scenario = params.compute, params.objective.eta, params.scenario
    M, n_active = int(max_mus), min(17, int(max_mus))
    rng = np.random.default_rng(seed)
    d_in, d_mec, mask, t_comm = _instances(rng, (num_instances, M), n_active, scenario)

    def exact(d_in_, d_mec_, mask_, t_):
        if delay_model == "parallel":
            return solve_p11_parallel_exact(d_in_, d_mec_, mask_, t_, compute, eta)
        return solve_p11_exact(d_in_, d_mec_, mask_, compute, eta)

    exact(d_in, d_mec, mask, t_comm)  # warm-up
    t_batch = _best_time(lambda: exact(d_in, d_mec, mask, t_comm), 20)
    ex_in, ex_mec = exact(d_in, d_mec, mask, t_comm)

    def singles():
        for i in range(num_instances):
            exact(d_in[i], d_mec[i], mask[i], t_comm[i])

    t_single = _best_time(singles, 3)

    t0 = time.perf_counter()
    solver = CvxpyP11Solver(M, compute, eta, delay_model)
    t_build = time.perf_counter() - t0
    solver.solve(d_in[:1], d_mec[:1], mask[:1], t_comm[:1])  # warm-up (first solve compiles the parameter map)
    solver.n_solves = solver.n_fallbacks = solver.n_inaccurate_accepted = 0
    cv_in = np.zeros_like(ex_in)
    cv_mec = np.zeros_like(ex_mec)
    t0 = time.perf_counter()
    for i in range(num_instances):
        cv_in[i], cv_mec[i] = solver.solve(d_in[i], d_mec[i], mask[i], t_comm[i])
    t_cvx = time.perf_counter() - t0

    f_ex = p11_objective(ex_in, ex_mec, d_in, d_mec, mask, compute, eta, t_comm, delay_model)
    f_cv = p11_objective(cv_in, cv_mec, d_in, d_mec, mask, compute, eta, t_comm, delay_model)
    gap = (f_cv - f_ex) / f_ex

    slot = _instances(rng, (64, scenario.num_uavs, M), n_active, scenario)
    t_slot = _best_time(lambda: exact(*slot), 20)

    per_batch = t_batch / num_instances
    per_single = t_single / num_instances
    per_cvx = t_cvx / num_instances
    return {
        "num_instances": num_instances, "M": M, "n_active": n_active, "eta": eta, "delay_model": delay_model,
        "exact_batch_us_per_uav": per_batch * 1e6, "exact_single_us": per_single * 1e6,
        "cvxpy_ms_per_uav": per_cvx * 1e3, "cvxpy_build_ms": t_build * 1e3,
        "ratio_batch": per_cvx / per_batch, "ratio_single": per_cvx / per_single,
        "max_rel_gap": float(gap.max()), "min_rel_gap": float(gap.min()),
        "max_budget_use": float(ex_mec.sum(-1).max() / compute.cpu_uav_max_hz),
        "slot_ms": t_slot * 1e3, "slot_shape": (64, scenario.num_uavs, M),
        "cvxpy_n_solves": solver.n_solves, "cvxpy_n_fallbacks": solver.n_fallbacks,
        "cvxpy_n_inaccurate_accepted": solver.n_inaccurate_accepted,
    }


def print_p11(r: dict) -> None:
    """Print :func:`bench_p11`'s measurements as a small table."""
    print(f"P1.1 solvers, {r['delay_model']} delay model, paper preset (eta = {r['eta']}), M = {r['M']}, "
          f"{r['n_active']} active MUs/UAV, {r['num_instances']} random UAV instances")
    print(f"{'solver':<34} {'time per UAV solve':>20} {'CVXPY / this':>13}")
    print(f"{'exact, batch [' + str(r['num_instances']) + ', M] / ' + str(r['num_instances']):<34} "
          f"{r['exact_batch_us_per_uav']:>17.2f} us {r['ratio_batch']:>12.0f}x")
    print(f"{'exact, single-UAV call [M]':<34} {r['exact_single_us']:>17.1f} us {r['ratio_single']:>12.0f}x")
    print(f"{'cvxpy/CLARABEL, fresh solve':<34} {r['cvxpy_ms_per_uav']:>17.3f} ms {1:>12.0f}x")
    print(f"cvxpy problem build (once): {r['cvxpy_build_ms']:.1f} ms; solves {r['cvxpy_n_solves']}, "
          f"fallbacks {r['cvxpy_n_fallbacks']}, inaccurate accepted {r['cvxpy_n_inaccurate_accepted']}")
    print(f"relative objective gap (f_cvxpy - f_exact) / f_exact: max {r['max_rel_gap']:.3e}, "
          f"min {r['min_rel_gap']:.3e}; max budget use of the exact solution {r['max_budget_use']:.15f}")
    print(f"exact solver, one simulator slot {list(r['slot_shape'])}: {r['slot_ms']:.3f} ms")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--instances", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-mus", type=int, default=32, help="M, padded MU slots per UAV")
    parser.add_argument("--delay-model", choices=("sequential", "parallel"), default="sequential")
    args = parser.parse_args(argv)
    print_p11(bench_p11(num_instances=args.instances, seed=args.seed, max_mus=args.max_mus,
                        delay_model=args.delay_model))


if __name__ == "__main__":
    main()
