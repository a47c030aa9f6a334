"""The grid's studies' evaluations (agents.reproduce.studies.Evaluations): the same numbers in parallel processes as
in this one, and an evaluation its folder already holds is not run again unless something it depends on changed."""
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from agents.reproduce.studies import Evaluations, cached_evaluation, evaluation_request  # noqa: E402

TINY = ["scenario.num_slots=4", "scenario.num_mus=10"]
BASELINES = ["fairness_all", "random"]


def _submit(ev, out, overrides=TINY, baselines=BASELINES):
    return ev.submit([], out, 2, overrides, baselines=baselines).result()


def test_parallel_evaluations_give_the_numbers_of_one_process(tmp_path):
    with Evaluations(1) as ev:
        one = [_submit(ev, tmp_path / "one" / str(eta), TINY + [f"objective.eta={eta}"]) for eta in (0.05, 0.5)]
    with Evaluations(2) as ev:
        futures = [ev.submit([], tmp_path / "two" / str(eta), 2, TINY + [f"objective.eta={eta}"], baselines=BASELINES)
                   for eta in (0.05, 0.5)]
        two = [f.result() for f in futures]
    assert ev.run == 2 and ev.cached == 0
    assert [m["methods"] for m in one] == [m["methods"] for m in two]
    for eta in (0.05, 0.5):
        assert ((tmp_path / "one" / str(eta) / "per_slot.csv").read_text()
                == (tmp_path / "two" / str(eta) / "per_slot.csv").read_text())


def test_an_evaluation_its_folder_holds_is_not_run_again(tmp_path):
    out = tmp_path / "eval"
    with Evaluations() as ev:
        first = _submit(ev, out)
        stamp = (out / "per_slot.csv").stat().st_mtime_ns
        again = _submit(ev, out)
    assert (ev.run, ev.cached) == (1, 1)
    assert again == first and (out / "per_slot.csv").stat().st_mtime_ns == stamp
    assert first["request"]["baselines"] == BASELINES and first["request"]["episodes"] == 2
    with Evaluations() as ev:  # other overrides, other baselines: run again
        _submit(ev, out, TINY + ["objective.eta=0.5"])
        _submit(ev, out, TINY + ["objective.eta=0.5"], ["fairness_all"])
    assert (ev.run, ev.cached) == (2, 0)
    with Evaluations(again=True) as ev:  # --re-evaluate
        _submit(ev, out, TINY + ["objective.eta=0.5"], ["fairness_all"])
    assert (ev.run, ev.cached) == (1, 0)
    import shutil

    for generated in ("per_slot.csv", "traces"):  # a clone: the summaries are committed, these are not
        path = out / generated
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink()
        with Evaluations() as ev:
            _submit(ev, out, TINY + ["objective.eta=0.5"], ["fairness_all"])
        assert (ev.run, ev.cached) == (1, 0) and path.exists()


def test_a_run_retrained_in_place_is_evaluated_again(tmp_path):
    """The request holds each run folder's digest (its config.yaml and eval/summary.json), so a folder retrained
    under a new default no longer matches a cached evaluation of it."""
    run = tmp_path / "rmappo__s0"
    (run / "eval").mkdir(parents=True)
    (run / "config.yaml").write_text("seed: 0\n")
    (run / "eval" / "summary.json").write_text("{}")
    request = evaluation_request([run, f"pool={run},{run}"], 20, [], [], None)
    assert [len(r["digests"]) for r in request["runs"]] == [1, 2]
    out = tmp_path / "eval"
    out.mkdir()
    for name in ("summary.csv", "per_slot.csv"):
        (out / name).write_text("")
    (out / "traces").mkdir()
    (out / "summary.json").write_text(json.dumps({"methods": {}, "request": request}))
    assert cached_evaluation(out, request) is not None
    assert cached_evaluation(out, {**request, "paired_with": "rmappo"}) is None  # no paired.csv, another request
    (run / "eval" / "summary.json").write_text('{"retrained": true}')
    assert cached_evaluation(out, evaluation_request([run, f"pool={run},{run}"], 20, [], [], None)) is None


def test_a_failed_evaluation_is_raised_from_its_future(tmp_path):
    with pytest.raises(Exception, match="unknown baseline"):
        with Evaluations(2) as ev:
            ev.submit([], tmp_path / "bad", 2, TINY, baselines=["no_such_baseline"]).result()
