"""The scenario suite (agents/reproduce/suite.py, suite.yaml): every scenario is a valid configuration, the jobs
train the default configuration only, and ``reproduce.py --suite`` writes its report, summary and figure."""
import json

import numpy as np
import pytest

from agents.cli import reproduce
from agents.reproduce import suite


def test_the_suite_has_the_scenarios_the_issue_names():
    assert {"paper", "printed_flight", "eta_0.2", "eta_0.01", "v5_u120", "u20", "area_1km", "wide_clusters",
            "uniform_nearest", "pmax_0.05", "heavy_tasks", "gauss_markov", "dynamic", "accel_5"} <= set(suite.SCENARIOS)


@pytest.mark.parametrize("name", list(suite.SCENARIOS))
def test_every_scenario_is_a_valid_configuration(name):
    p = suite.scenario_params(name)
    assert p.scenario.max_mus_per_uav >= 1


def test_derived_mu_slots():
    assert suite.scenario_params("v5_u120").scenario.max_mus_per_uav == 24  # ceil(120 / 5)
    assert suite.scenario_params("uniform_nearest").scenario.max_mus_per_uav == 50  # nearest: any UAV may get all


def test_jobs_train_the_default_configuration(tmp_path):
    jobs = suite.make_suite_jobs("paper", 3, tmp_path, tmp_path / "logs")
    assert len(jobs) == 3 * len(suite.SCENARIOS)
    for job in jobs:
        overrides = [job.args[i + 1] for i, a in enumerate(job.args) if a == "--set"]
        # only the scenario's physics and the seed: no agent, reward or training setting per scenario
        assert all(o.startswith(("scenario.", "uav.", "objective.", "channel.", "seed=")) for o in overrides), overrides
    with pytest.raises(ValueError, match="unknown suite scenario"):
        suite.make_suite_jobs("paper", 1, tmp_path, tmp_path, ["nope"])


def test_constant_speed_flight_keeps_the_orbit_radius_rule():
    p = suite.scenario_params("paper")
    assert suite.constant_speed_flight(p, 10.0).radius == pytest.approx(20.0)  # v² / 5 m/s²
    assert suite.constant_speed_flight(p, 2.0).radius == pytest.approx(1.0)  # the chord binds
    q = suite.scenario_params("accel_5")
    assert suite.constant_speed_flight(q, 20.0).radius == pytest.approx(80.0)


def test_suite_smoke_writes_its_report(tmp_path):
    out = tmp_path / "suite"
    code = reproduce.main(["--suite", "--budget", "smoke", "--evaluate-only", "--scenarios", "paper",
                           "--out", str(out), "--runs-root", str(tmp_path / "runs")])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    (row,) = summary["scenarios"]
    assert row["scenario"] == "paper" and row["best_yardstick"] in suite.FEASIBLE
    cost = row["cost"]
    assert {"optimization", "optimization_orbit", "fairness_all_const", "optimization_orbit_const"} <= set(cost)
    assert cost["optimization"] <= cost["optimization_orbit"] and cost["optimization"] <= cost["optimization_hover"]
    if row["bound"] is not None:
        assert all(c >= row["bound"] for c in cost.values())
    assert (out / "suite.png").stat().st_size > 0
    text = (out / "RESULTS.md").read_text()
    assert "| paper |" in text and "not trained" in text
    # cached: a second call evaluates nothing again and gives the same numbers
    assert reproduce.main(["--suite", "--budget", "smoke", "--evaluate-only", "--scenarios", "paper",
                           "--out", str(out), "--runs-root", str(tmp_path / "runs")]) == 0
    again = json.loads((out / "summary.json").read_text())["scenarios"][0]["cost"]
    assert again == cost
    # cached under an older planner: optimization alone is evaluated again, to the same numbers here
    cached = out / "scenarios" / "paper.json"
    stale = json.loads(cached.read_text())
    stale["optimization_planner"], stale["methods"]["optimization"]["cost"] = "mean task sizes", [0.0]
    stale["methods"]["random"]["cost"] = [1.0]  # a marker: the other methods stay as cached
    cached.write_text(json.dumps(stale))
    assert reproduce.main(["--suite", "--budget", "smoke", "--evaluate-only", "--scenarios", "paper",
                           "--out", str(out), "--runs-root", str(tmp_path / "runs")]) == 0
    redone = json.loads((out / "summary.json").read_text())["scenarios"][0]
    assert redone["cost"]["optimization"] == cost["optimization"] and redone["cost"]["random"] == 1.0
    assert redone["optimization_planner"] == suite.PLANNER


def test_paired_percent():
    a, b = np.array([1.1, 2.2, 3.3]), np.array([1.0, 2.0, 3.0])
    mean, half = suite.paired_percent(a, b)
    assert mean == pytest.approx(100 * np.mean(a - b) / 2.0)
    assert half > 0


def _cached(name, budget="paper", cost=1.0):
    return {"scenario": name, "about": name, "budget": budget, "bound": [0.5], "constant_speeds_mps": {},
            "seconds": {}, "runs": [], "rmappo": None,
            "methods": {m: {"cost": [cost]} for m in ("optimization", "fairness_all")}}


def test_a_run_of_some_scenarios_keeps_the_others_rows(tmp_path):
    """``--scenarios dynamic`` re-evaluates dynamic; the report still has every other cached scenario's row, in the
    suite's order, and none cached under another budget."""
    cache = tmp_path / "scenarios"
    cache.mkdir()
    names = list(suite.SCENARIOS)
    first, last = names[0], names[-1]
    (cache / f"{first}.json").write_text(json.dumps(_cached(first)))
    (cache / f"{names[1]}.json").write_text(json.dumps(_cached(names[1], budget="smoke")))
    fresh = suite.scenario_summary(_cached(last, cost=2.0))
    rows = suite.report_summaries(tmp_path, "paper", [fresh])
    assert [r["scenario"] for r in rows] == [first, last]
    assert rows[1] is fresh and rows[0]["cost"]["optimization"] == 1.0


def test_runs_trained_under_an_earlier_default_are_marked_stale(tmp_path):
    """A row's run whose config.yaml is what its job gives today, finished and the one evaluated, is current; one
    trained under another default (here the per-UAV α credit), replaced or unfinished is stale. A folder that is not
    there (a fresh clone) is judged by the configuration recorded with its evaluation, and is stale without one."""
    import yaml

    from agents.train_args import config_from_args, parse_args

    job = next(j for j in suite.make_suite_jobs("smoke", 1, tmp_path, tmp_path, ["u20"]))
    cfg = config_from_args(parse_args(job.args)).to_dict()
    current, old = tmp_path / "u20__s0", tmp_path / "old" / "u20__s0"
    for folder, alpha_credit in ((current, "auto"), (old, "slot")):
        (folder / "eval").mkdir(parents=True)
        (folder / "config.yaml").write_text(yaml.safe_dump({**cfg, "reward": {**cfg["reward"], "alpha_credit": alpha_credit}}))
        (folder / "eval" / "summary.json").write_text("{}")
    digests = {str(current): suite.run_digest(current)}
    assert suite.stale_runs("u20", "smoke", [str(current)], digests) == []
    assert suite.stale_runs("u20", "smoke", [str(old), str(tmp_path / "missing__s1")]) == ["u20__s0", "missing__s1"]
    recorded = suite.run_configs([str(current), str(old)])
    gone_current, gone_old = str(tmp_path / "clone" / "u20__s0"), str(tmp_path / "clone" / "old" / "u20__s0")
    configs = {gone_current: recorded[str(current)], gone_old: recorded[str(old)]}
    assert suite.stale_runs("u20", "smoke", [gone_current], configs=configs) == []
    assert suite.stale_runs("u20", "smoke", [gone_old], configs=configs) == ["u20__s0"]
    assert suite.stale_runs("u20", "smoke", [gone_current]) == ["u20__s0"]  # nothing recorded: not shown as current
    (current / "eval" / "summary.json").write_text('{"retrained": true}')  # not the run the row's numbers are of
    assert suite.stale_runs("u20", "smoke", [str(current)], digests) == ["u20__s0"]
    (current / "eval" / "summary.json").unlink()  # retraining in place, not finished
    assert suite.stale_runs("u20", "smoke", [str(current)]) == ["u20__s0"]


def test_a_row_without_the_polish_is_judged_stale_too(tmp_path):
    """A row cached before the decision-time polish existed (no ``rmappo_polish``) whose runs were trained under an
    earlier default is marked † in the report, as a polished one is."""
    import yaml

    from agents.train_args import config_from_args, parse_args

    job = next(j for j in suite.make_suite_jobs("smoke", 1, tmp_path, tmp_path, ["u20"]))
    cfg = config_from_args(parse_args(job.args)).to_dict()
    old = {**cfg, "reward": {**cfg["reward"], "alpha_credit": "slot"}}
    gone = str(tmp_path / "clone" / "u20__s0")  # not at hand: judged by the configuration recorded with the row
    episodes = 4
    cost = lambda base: {"cost": [base + 0.01 * i for i in range(episodes)]}  # noqa: E731
    result = {"scenario": "u20", "about": "20 MUs", "budget": "smoke", "bound": [9.0] * episodes,
              "methods": {"optimization": cost(10.0)}, "constant_speeds_mps": {}, "seconds": {"optimization": 1.0},
              "runs": [gone], "rmappo": {**cost(10.02), "seeds_cost": [10.02]},
              "run_configs": {gone: yaml.safe_load(yaml.safe_dump(old))}}
    row = suite.scenario_summary(result)
    assert row["rmappo_stale_runs"] == ["u20__s0"]
    suite.write_suite_results(tmp_path, [row], "smoke", "c", 1.0, [])
    assert "| yes † | — |" in (tmp_path / "RESULTS.md").read_text()
    result["run_configs"] = {gone: cfg}
    assert suite.scenario_summary(result)["rmappo_stale_runs"] == []


def test_a_run_retrained_in_its_folder_is_evaluated_again(tmp_path, monkeypatch):
    """The cache keys a scenario's RMAPPO row on its runs' folders and their content: the same folder retrained
    (a changed default retrains every job in place) is evaluated again; unchanged, it is not."""
    from types import SimpleNamespace

    run = tmp_path / "runs" / "u20__s0"
    (run / "eval").mkdir(parents=True)
    (run / "config.yaml").write_text("seed: 0\n")
    (run / "eval" / "summary.json").write_text('{"old": 1}')
    calls = []
    monkeypatch.setattr(suite, "evaluate_yardsticks", lambda name, budget: {"scenario": name, "methods": {}})
    monkeypatch.setattr(suite, "evaluate_bound", lambda name, budget: [1.0])
    monkeypatch.setattr(suite, "evaluate_runs", lambda name, budget, runs, alpha_polish=False:
                        calls.append((list(runs), alpha_polish)) or {"cost": [1.0]})
    monkeypatch.setattr(suite, "scenario_summary", lambda result: {"best_yardstick": "optimization"})
    job = SimpleNamespace(name="u20__s0", run_dir=run, finished=True)
    out = tmp_path / "out"
    for _ in range(2):
        suite.summaries_for(out, "smoke", [job], ["u20"])
    assert calls == [([run], False), ([run], True)]  # the runs, and the same runs with α polished at decision time
    (run / "eval" / "summary.json").write_text('{"new": 2}')
    suite.summaries_for(out, "smoke", [job], ["u20"])
    assert calls[2:] == [([run], False), ([run], True)]
    cached = out / "scenarios" / "u20.json"  # cached before the polish existed: the polish alone is added
    old = json.loads(cached.read_text())
    del old["rmappo_polish"]
    cached.write_text(json.dumps(old))
    suite.summaries_for(out, "smoke", [job], ["u20"])
    assert calls[4:] == [([run], True)]


def test_the_report_shows_the_polished_runs_beside_the_policy(tmp_path):
    episodes = 4
    cost = lambda base: {"cost": [base + 0.01 * i for i in range(episodes)]}  # noqa: E731
    result = {"scenario": "paper", "about": "the paper preset", "budget": "smoke", "bound": [9.0] * episodes,
              "methods": {"optimization": cost(10.0), "random": cost(14.0)}, "constant_speeds_mps": {},
              "seconds": {"optimization": 1.0}, "runs": [],
              "rmappo": {**cost(10.2), "seeds_cost": [10.2]}, "rmappo_polish": {**cost(10.05), "seeds_cost": [10.05]}}
    row = suite.scenario_summary(result)
    assert row["best_yardstick"] == "optimization"  # the hybrid is not a yardstick
    assert row["rmappo_polish_vs_best"][0] == pytest.approx(0.5, rel=1e-2)
    assert row["rmappo_polish_vs_rmappo"][0] < 0
    suite.write_suite_results(tmp_path, [row], "smoke", "python reproduce.py --suite", 1.0, [])
    text = (tmp_path / "RESULTS.md").read_text()
    assert "| rmappo | rmappo_polish | optimization |" in text and "10.06 (+11.8 %)" in text
    assert "| +2.00 % ± 0.00 | +2.00 % ± 0.00 | no | +0.50 % ± 0.00 | 11.3 % |" in text
    del result["rmappo_polish"]
    suite.write_suite_results(tmp_path, [suite.scenario_summary(result)], "smoke", "c", 1.0, [])
    assert "| no | — | 11.3 % |" in (tmp_path / "RESULTS.md").read_text()


def test_the_report_states_every_rows_training_time_and_a_partial_invocation(tmp_path):
    """A suite run in parts (``--scenarios``) says which rows that invocation wrote, and states the training time
    of every row's jobs, not only of the jobs it ran; ``summary.json`` holds each job's seconds."""
    from agents.reproduce.jobs import JOB_TIME

    episodes = 4
    cost = lambda base: {"cost": [base + 0.01 * i for i in range(episodes)]}  # noqa: E731
    result = {"scenario": "paper", "about": "the paper preset", "budget": "smoke", "bound": [9.0] * episodes,
              "methods": {"optimization": cost(10.0)}, "constant_speeds_mps": {}, "seconds": {"optimization": 1.0},
              "runs": []}
    timed = suite.make_suite_jobs("smoke", 2, tmp_path / "runs", tmp_path / "logs", ["paper", "u20"])
    for job, seconds in zip(timed, (1800.0, 3600.0, 5400.0)):
        job.run_dir.mkdir(parents=True)
        (job.run_dir / JOB_TIME).write_text(json.dumps({"seconds": seconds, "attempts": 1}))
    command = "python reproduce.py --suite --scenarios u20"
    suite.write_suite_results(tmp_path / "out", [suite.scenario_summary(result)], "smoke", command, 2.0, timed[2:],
                              timed)
    text = (tmp_path / "out" / "RESULTS.md").read_text()
    assert "ran 3.0 h of train.py wall time in all, one core each (3 of 4 jobs recorded)" in text
    assert "wrote only the rows of the scenarios it names" in text
    seconds = json.loads((tmp_path / "out" / "summary.json").read_text())["training_seconds"]
    assert seconds == {"paper__s0": 1800.0, "paper__s1": 3600.0, "u20__s0": 5400.0, "u20__s1": None}


def test_the_report_brackets_every_method_and_names_a_loose_bracket(tmp_path):
    """Each method's cost above the best feasible method is tabled, and a scenario whose best feasible method is
    more than 10 % above the bound is named."""
    episodes = 4
    cost = lambda base: {"cost": [base + 0.01 * i for i in range(episodes)]}  # noqa: E731

    def row(name, bound):
        return suite.scenario_summary({
            "scenario": name, "about": name, "budget": "smoke", "bound": [bound] * episodes,
            "methods": {"optimization": cost(10.0), "optimization_orbit": cost(11.0)}, "constant_speeds_mps": {},
            "seconds": {"optimization": 1.0}, "runs": []})

    suite.write_suite_results(tmp_path, [row("paper", 9.9), row("u20", 8.0)], "smoke", "c", 1.0, [])
    text = (tmp_path / "RESULTS.md").read_text()
    table = text.split("## Each method's bracket", 1)[1]
    assert "| paper | — | — | +0.0 % | +10.0 % |" in table
    assert "is 1.2–25.2 % over the 2 scenarios with a bound; wider than 10 %: u20 (25.2 %)" in table
    suite.write_suite_results(tmp_path, [row("paper", 9.9)], "smoke", "c", 1.0, [])
    assert "none is wider than 10 %" in (tmp_path / "RESULTS.md").read_text()


def test_a_clone_without_the_runs_keeps_the_cached_rmappo_row(tmp_path, monkeypatch):
    """``--evaluate-only`` (or any run of the suite) in a checkout without the scenario's run folders leaves its
    cached RMAPPO row, runs and recorded configs as they were, rather than replacing them by nothing."""
    from types import SimpleNamespace

    out = tmp_path / "out"
    (out / "scenarios").mkdir(parents=True)
    cached = {"scenario": "u20", "budget": "smoke", "methods": {}, "bound": [1.0], "optimization_planner": suite.PLANNER,
              "runs": ["runs/suite_smoke/u20__s0"], "run_digests": {"runs/suite_smoke/u20__s0": "d"},
              "rmappo": {"cost": [2.0]}, "rmappo_polish": {"cost": [1.5]},
              "run_configs": {"runs/suite_smoke/u20__s0": {"seed": 0}}}
    (out / "scenarios" / "u20.json").write_text(json.dumps(cached))
    monkeypatch.setattr(suite, "evaluate_runs", lambda *a, **k: pytest.fail("no run to evaluate"))
    monkeypatch.setattr(suite, "scenario_summary", lambda result: {"best_yardstick": "optimization"})
    job = SimpleNamespace(name="u20__s0", run_dir=tmp_path / "runs" / "u20__s0", finished=False)
    suite.summaries_for(out, "smoke", [job], ["u20"])
    assert json.loads((out / "scenarios" / "u20.json").read_text()) == cached
