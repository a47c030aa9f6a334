"""The benchmark scripts run and report what they claim (tiny sizes; no timing is asserted)."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from alpha_credit import time_preset  # noqa: E402
from p11_bench import bench_p11  # noqa: E402
from sim import bench_churn, bench_throughput  # noqa: E402


def test_sim_throughput_reports_every_k():
    results = bench_throughput((1, 2), num_slots=4, block=2, overrides=["scenario.num_slots=3"])
    assert [r["K"] for r in results] == [1, 2]
    for r in results:
        assert r["ms_per_slot"] > 0 and r["scenario_slots_per_s"] == pytest.approx(r["K"] / (r["ms_per_slot"] / 1e3))


def test_churn_bench_compares_the_dynamic_preset_with_its_network_off():
    r = bench_churn(num_scenarios=2, num_slots=4, block=2)
    assert list(r) == ["off", "churn", "full"] and r["off"]["ratio"] == 1.0
    assert r["full"]["K"] == 2 and r["full"]["ratio"] == pytest.approx(r["full"]["ms_per_slot"] / r["off"]["ms_per_slot"])
    for x in r.values():  # the reset shared over the preset's 100 slots
        assert x["reset_ms"] > 0 and x["ms_per_slot_episode"] == pytest.approx(x["ms_per_slot"] + x["reset_ms"] / 100)
    assert r["churn"]["ratio_episode"] == pytest.approx(r["churn"]["ms_per_slot_episode"] / r["off"]["ms_per_slot_episode"])


@pytest.mark.parametrize("delay_model", ["sequential", "parallel"])
def test_p11_bench_compares_the_exact_solver_with_cvxpy(delay_model):
    r = bench_p11(num_instances=3, max_mus=8, delay_model=delay_model)
    assert r["delay_model"] == delay_model and r["cvxpy_n_solves"] == 3 and r["cvxpy_n_fallbacks"] == 0
    assert r["max_budget_use"] <= 1.0 + 1e-12
    assert r["min_rel_gap"] > -1e-6  # the exact solver is never materially worse than CVXPY


def test_train_speed_reports_every_path_and_its_phases():
    from train_speed import REFERENCE, SETUPS, bench_coordinator, matmul_gflops, median_round

    small = ["scenario.num_slots=3", "scenario.num_mus=6", "scenario.max_mus_per_uav=2", "train.rollout_transitions=12",
             "train.batch_size=6", "train.hidden_units=16", "train.embed_dim=8", "train.num_heads=2"]
    assert SETUPS[0][1] == ["train.kernels=fast"] and SETUPS[0][2] == 1  # the fast path is the baseline
    assert ["train.kernels=stacked"] in [overrides for _, overrides, _ in SETUPS]
    runs = [bench_coordinator(2, 2, small + overrides, workers, phases=True) for _, overrides, workers in SETUPS + [REFERENCE]]
    for r in runs:
        ph = r["phases"]
        assert r["steps"] == 2 * 12 and r["transitions_per_s"] > 0
        assert ph["rollout"] > 0 and ph["update"] > 0 and ph["forward"] > 0 and ph["optimiser"] > 0
        assert ph["rollout"] + ph["update"] <= r["seconds"] * 1.01
        assert 0 < ph["act"] < ph["rollout"] and 0 < ph["sim"] < ph["rollout"]
    assert matmul_gflops(repeats=2) > 0
    assert median_round(runs) in runs


def test_reference_bench_times_the_allocations_and_the_planning(capsys):
    import reference

    assert reference.main(["--episodes", "1", "--rounds", "1", "--set", "scenario.num_slots=3"]) == 0
    out = capsys.readouterr().out
    for name in ("orbit (allocations only)", "optimization, mean tasks", "optimization, 4 task draws"):
        assert name in out


def test_alpha_credit_bench_times_its_three_parts():
    t = time_preset("paper", scenarios=2, ticks=3)
    assert list(t) == ["step", "rewards", "flip gain"] and all(v > 0 for v in t.values())
