"""Simulator benchmark: slot throughput for K = 1, 8, 64, the dynamic network's cost, and the exact P1.1
solver against CVXPY.

    python benchmarks/sim.py [--slots 300] [--instances 200] [--cvxpy-slots 20] [--only throughput|churn|p11]

Everything is measured side by side in one run on the paper preset and printed as tables: the slot
throughput under the sequential delay model (the default) and under the parallel one (exact P1.1 for
K = 1, 8, 64, and CVXPY P1.1 at K = 8), the dynamic preset with its churn on and off (K = 8), then both
delay models' P1.1 solvers against CVXPY.
Throughput counts scenario-slots per second (K scenarios advanced by one slot = K scenario-slots),
for ``core.step`` alone and for ``core.step`` plus the agents' observations (what a training tick needs),
from the median time per slot over blocks of slots, the K values taken in turn (robust to other load on
a shared machine, which then falls on every K alike).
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


def _random_actions(core: SimCore, rng: np.random.Generator, count: int = 16):
    """``count`` random Box(−1, 1) action sets of the paper's linear map, in physical units."""
    params = core.params
    K, V, _ = core.shape
    size = views.action_space(params, views.RESOURCES).shape[0]
    linear = views.encodings(views.RESOURCES, params, learned=False)
    return [views.to_physical(views.split_action(rng.uniform(-1, 1, (K, V, size)), views.RESOURCES, params),
                              params, encoding_of=linear) for _ in range(count)]


def _interleaved(cores: list[SimCore], actions: list, num_slots: int, block: int, seed: int) -> list[dict[str, float]]:
    """Median seconds per slot of ``step`` and of ``step`` + ``observe`` for each core, measured in turn.

    Blocks of ``block`` timed slots are taken core after core (each after one untimed slot that brings
    that core's arrays back into the caches), so that load from other work on a shared machine falls on all
    of them alike; each figure is the median over blocks.
    """
    samples = {(i, obs): [] for i in range(len(cores)) for obs in (False, True)}
    for core in cores:
        core.reset(seed=seed)
    for start in range(0, num_slots, block):
        for i, core in enumerate(cores):
            for with_obs in (False, True):
                for done in range(start, start + block + 1):
                    if done == start + 1:  # the first slot of a block warms the caches up, untimed
                        t0 = time.perf_counter()
                    if core.truncated:
                        core.reset()
                    core.step(actions[i][done % 16])
                    if with_obs:
                        views.observe(core)
                samples[i, with_obs].append((time.perf_counter() - t0) / block)
    results = []
    for i, core in enumerate(cores):
        step, step_obs = float(np.median(samples[i, False])), float(np.median(samples[i, True]))
        K = core.num_scenarios
        results.append({"K": K, "ms_per_slot": 1e3 * step, "ms_per_slot_obs": 1e3 * step_obs,
                        "scenario_slots_per_s": K / step, "scenario_slots_per_s_obs": K / step_obs})
    return results


def bench_throughput(scenario_counts=(1, 8, 64), num_slots: int = 300, seed: int = 0,
                     block: int = 10, overrides=(), preset: str = "paper") -> list[dict[str, float]]:
    """Scenario-slots/s of ``step`` and of ``step`` + ``observe`` for each K, with random Box(−1, 1) actions,
    the K values measured interleaved (:func:`_interleaved`). ``overrides``: ``key=value`` settings on top of
    the preset.
    """
    params = load_params(preset, list(overrides))
    rng = np.random.default_rng(seed)
    cores = [SimCore(params, K) for K in scenario_counts]
    return _interleaved(cores, [_random_actions(core, rng) for core in cores], num_slots, block, seed)


CHURN_OFF = ["network.arrival_rate_per_slot=0", "network.mean_lifetime_slots=0", "network.handover=false",
             "scenario.mobility=static", "scenario.association=cluster"]
"""The dynamic preset with its network static (same U, M, area; cluster association): the reference of
:func:`bench_churn`."""

CHURN_ONLY = ["network.handover=false", "scenario.association=cluster"]
"""The dynamic preset's arrivals, departures and Gauss–Markov walks under the reference's cluster association:
the same geometry as :data:`CHURN_OFF`, so that the difference is the churn alone."""


def bench_churn(num_scenarios: int = 8, num_slots: int = 300, seed: int = 0, block: int = 10,
                resets: int = 9) -> dict[str, dict]:
    """The slot cost of the dynamic network, K scenarios each, measured interleaved: ``off`` (:data:`CHURN_OFF`),
    ``churn`` (:data:`CHURN_ONLY`) and ``full`` (the ``dynamic`` preset: also nearest association and
    handover, a different geometry, whose P1.1 instances differ too). Ratios are against ``off``.

    Besides the slot (the median per slot, without the episode resets), the median of ``resets`` resets, taken in
    turn (``reset_ms``: the episode's draws, and the MU paths under churn), and the slot cost with the reset
    shared over the episode's N slots (``ms_per_slot_episode``, ``ratio_episode``)."""
    rng = np.random.default_rng(seed)
    setups = {"off": CHURN_OFF, "churn": CHURN_ONLY, "full": []}
    cores = [SimCore(load_params("dynamic", overrides), num_scenarios) for overrides in setups.values()]
    results = dict(zip(setups, _interleaved(cores, [_random_actions(core, rng) for core in cores], num_slots, block, seed)))
    times = {name: [] for name in setups}
    for _ in range(resets):
        for name, core in zip(setups, cores):
            t0 = time.perf_counter()
            core.reset()
            times[name].append(time.perf_counter() - t0)
    for (name, r), core in zip(results.items(), cores):
        r["reset_ms"] = 1e3 * float(np.median(times[name]))
        r["ms_per_slot_episode"] = r["ms_per_slot"] + r["reset_ms"] / core.params.scenario.num_slots
    for r in results.values():
        r["ratio"] = r["ms_per_slot"] / results["off"]["ms_per_slot"]
        r["ratio_obs"] = r["ms_per_slot_obs"] / results["off"]["ms_per_slot_obs"]
        r["ratio_episode"] = r["ms_per_slot_episode"] / results["off"]["ms_per_slot_episode"]
    return results


def print_throughput(results: list[dict[str, float]]) -> None:
    print(f"{'K':>4} {'ms/slot':>9} {'ms/slot+obs':>12} {'scen-slots/s':>13} {'+obs':>10} {'vs K=1':>8}")
    base = results[0]["scenario_slots_per_s"]
    for r in results:
        print(f"{r['K']:>4} {r['ms_per_slot']:>9.3f} {r['ms_per_slot_obs']:>12.3f} {r['scenario_slots_per_s']:>13.0f} "
              f"{r['scenario_slots_per_s_obs']:>10.0f} {r['scenario_slots_per_s'] / base:>7.1f}x")


def print_churn(churn: dict[str, dict]) -> None:
    print("Dynamic network, K = 8: the dynamic preset with its network off, with churn only (arrivals, departures,")
    print("Gauss–Markov; cluster association as off), and in full (+ nearest association and handover)")
    print(f"  {'':<6} {'ms/slot':>8} {'vs off':>7} {'+obs':>8} {'vs off':>7} {'reset ms':>9} {'+reset/N':>9} {'vs off':>7}")
    for name, r in churn.items():
        print(f"  {name:<6} {r['ms_per_slot']:8.3f} {r['ratio']:6.2f}x {r['ms_per_slot_obs']:8.3f} {r['ratio_obs']:6.2f}x "
              f"{r['reset_ms']:9.2f} {r['ms_per_slot_episode']:9.3f} {r['ratio_episode']:6.2f}x")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--slots", type=int, default=300, help="slots timed per K")
    parser.add_argument("--instances", type=int, default=200, help="random P1.1 instances for the solver comparison")
    parser.add_argument("--cvxpy-slots", type=int, default=20, help="slots timed with CVXPY P1.1 (parallel model, K = 8)")
    parser.add_argument("--only", choices=["throughput", "churn", "p11"], help="one part of the benchmark")
    args = parser.parse_args(argv)

    if args.only in (None, "throughput"):
        s = load_params("paper").scenario
        print(f"Slot throughput, paper preset (V = {s.num_uavs}, U = {s.num_mus}, M = {s.max_mus_per_uav}), random actions")
        print_throughput(bench_throughput((1, 8, 64), args.slots))
        print()
        parallel = ["compute.delay_model=parallel"]
        print("Slot throughput, parallel delay model, exact P1.1")
        print_throughput(bench_throughput((1, 8, 64), args.slots, overrides=parallel))
        slow = bench_throughput((8,), args.cvxpy_slots, block=2, overrides=parallel + ["compute.p11_solver=cvxpy"])[0]
        print(f"   8 {slow['ms_per_slot']:>9.3f}   (CVXPY P1.1, {args.cvxpy_slots} slots)")
        print()
    if args.only in (None, "churn"):
        print_churn(bench_churn(8, args.slots))
        print()
    if args.only in (None, "p11"):
        from p11_bench import bench_p11, print_p11  # noqa: E402  (same folder)

        print_p11(bench_p11(num_instances=args.instances))
        print()
        print_p11(bench_p11(num_instances=args.instances, delay_model="parallel"))


if __name__ == "__main__":
    main()
