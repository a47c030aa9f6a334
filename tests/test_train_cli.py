"""train.py and evaluate.py from the command line: clear errors, every output written, resume."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import evaluate  # noqa: E402
import train  # noqa: E402

TINY = ["--set", "scenario.num_slots=4", "--set", "scenario.num_mus=6", "--set", "scenario.max_mus_per_uav=2",
        "--set", "train.num_scenarios=2", "--set", "train.rollout_transitions=12", "--set", "train.batch_size=6",
        "--set", "train.hidden_units=16", "--set", "train.embed_dim=8", "--set", "train.num_heads=2",
        "--set", "train.checkpoint_steps=12", "--set", "eval.episodes=2", "--total-steps", "36", "--no-progress"]


@pytest.mark.parametrize("argv, message", [
    (["--set", "scenario.num_mu=20"], "did you mean 'scenario.num_mus'"),
    (["--set", "objective.eta=1.5"], "objective.eta"),
    (["--set", "nonsense"], "key=value"),
    (["--config", "nopreset"], "no preset named 'nopreset'"),
    (["--alpha", "0.3"], "--alpha only applies to --algo fixed_alpha"),
    (["--set", "train.batch_size=100000"], "train.batch_size"),
])
def test_bad_arguments_exit_nonzero_with_a_clear_message(argv, message, capsys, tmp_path):
    assert train.main(argv + ["--run-dir", str(tmp_path / "r")]) == 2
    assert message in capsys.readouterr().err


def test_unknown_algo_is_refused_by_argparse():
    result = subprocess.run([sys.executable, "train.py", "--algo", "nope"], cwd=ROOT, capture_output=True, text=True)
    assert result.returncode != 0 and "invalid choice" in result.stderr


@pytest.mark.parametrize("algo", ["rmappo", "gmappo", "fairness_w", "fairness_p", "fixed_alpha", "fairness_all", "random"])
def test_tiny_run_of_every_algorithm_writes_all_outputs(algo, tmp_path):
    run = tmp_path / algo
    assert train.main(TINY + ["--algo", algo, "--run-dir", str(run)]) == 0
    assert (run / "config.yaml").exists()
    summary = json.loads((run / "eval" / "summary.json").read_text())
    for key in ("utility", "energy_j", "delay_s", "qos_ul", "qos_dl", "violation_w_ul", "violation_separation"):
        assert key in summary["policy"] and key in summary["fairness_all"]
    assert (run / "eval" / "trace_mu.csv").exists() and (run / "eval" / "trace_uav.csv").exists()
    if algo not in ("fairness_all", "random"):
        assert list((run / "models").glob("*.zip"))
        assert list((run / "checkpoints").glob("checkpoint_*.pt"))
        assert list((run / "tb" / "network").glob("events.out.tfevents.*"))
        assert (run / "history.csv").exists()


def test_untraced_evaluation_and_two_workers(tmp_path):
    """eval.trace_episodes=0 evaluates without traces; --workers 2 writes the same history as --workers 1."""
    histories = []
    for workers in (1, 2):
        run = tmp_path / f"w{workers}"
        assert train.main(TINY + ["--set", "eval.trace_episodes=0", "--workers", str(workers), "--run-dir", str(run)]) == 0
        assert (run / "eval" / "summary.json").exists() and not (run / "eval" / "trace_mu.csv").exists()
        histories.append((run / "history.csv").read_text())
    assert histories[0] == histories[1]
    assert train.main(TINY + ["--workers", "0", "--run-dir", str(tmp_path / "w0")]) == 2


def test_tensorboard_has_agent_and_network_scalars(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run = tmp_path / "tb_run"
    assert train.main(TINY + ["--run-dir", str(run)]) == 0
    network = EventAccumulator(str(run / "tb" / "network"))
    network.Reload()
    assert {"network/utility", "network/energy_j", "network/qos_ul", "network/violation_power"} <= set(network.Tags()["scalars"])
    assert "config" in " ".join(network.Tags()["tensors"])
    agent = EventAccumulator(str(run / "tb" / "w_ul"))
    agent.Reload()
    tags = set(agent.Tags()["scalars"])
    assert {"train/policy_gradient_loss", "train/value_loss", "train/entropy_loss", "train/explained_variance",
            "rollout/ep_rew_mean", "rollout/ep_penalty_mean"} <= tags


def test_resume_refuses_new_settings_and_continues(tmp_path):
    run = tmp_path / "resumed"
    assert train.main(TINY + ["--run-dir", str(run), "--total-steps", "24"]) == 0
    assert train.main(["--resume", str(run), "--seed", "3"]) == 2
    assert train.main(["--resume", str(run), "--total-steps", "36", "--no-progress"]) == 0
    assert (run / "checkpoints" / "checkpoint_000000036.pt").exists()
    assert train.main(TINY + ["--run-dir", str(run)]) == 2  # a finished run is not overwritten


def test_evaluate_runs_and_baselines_with_common_random_numbers(tmp_path):
    run = tmp_path / "r"
    assert train.main(TINY + ["--run-dir", str(run)]) == 0
    out = tmp_path / "ev"
    assert evaluate.main([str(run), "--episodes", "2", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["methods"]) == {"rmappo", "fairness_all", "random"}
    assert (out / "per_slot.csv").exists() and (out / "traces" / "rmappo" / "trace_mu.csv").exists()
    import pandas as pd

    mu = {m: pd.read_csv(out / "traces" / m / "trace_mu.csv") for m in ("rmappo", "fairness_all")}
    for col in ("mu_x_m", "mu_y_m", "task_bits", "uav", "mu"):
        assert mu["rmappo"][col].equals(mu["fairness_all"][col])  # same layouts and tasks for both methods
    out2 = tmp_path / "ev2"
    assert evaluate.main([str(run), "--episodes", "2", "--out", str(out2)]) == 0
    assert json.loads((out2 / "summary.json").read_text()) == summary  # evaluating twice: identical

    # another library's policy beside the run, on the same episodes (the integrations' examples)
    from agents.evaluation import compare_methods, cost_lines, load_run
    from thz_uav.params import ConfigError

    cfg, _ = load_run(run)
    costs = compare_methods(cfg.params, {}, 2, 7, runs=[run], baselines=["fairness_all"])
    assert list(costs) == ["r", "fairness_all"] and all(c.shape == (2,) for c in costs.values())
    assert "+0.00 %" in cost_lines(costs)[0]
    import dataclasses

    other = dataclasses.replace(cfg.params, objective=dataclasses.replace(cfg.params.objective, eta=0.2))
    with pytest.raises(ConfigError, match="objective"):
        compare_methods(other, {}, 2, 7, runs=[run])


def test_ctrl_c_writes_a_checkpoint_and_resume_finishes(tmp_path):
    import signal
    import time

    run = tmp_path / "interrupted"
    argv = [a if a != "36" else "100000" for a in TINY]  # a budget far beyond what runs before the signal
    proc = subprocess.Popen([sys.executable, "train.py", *argv, "--run-dir", str(run)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def under_way():  # a periodic checkpoint after the first episode (24 transitions); history.csv comes at the stop
        steps = [int(p.stem.split("_")[1]) for p in (run / "checkpoints").glob("checkpoint_*.pt")]
        return max(steps, default=0) >= 24

    deadline = time.time() + 120
    while time.time() < deadline and not under_way():
        time.sleep(0.5)
    assert under_way(), "no checkpoint after the first episode within 120 s"
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "continue with: python train.py --resume" in out
    newest = sorted((run / "checkpoints").glob("checkpoint_*.pt"))[-1]
    steps = int(newest.stem.split("_")[1])
    assert 0 < steps < 100000 and (run / "history.csv").exists()
    assert train.main(["--resume", str(run), "--total-steps", str(steps + 24), "--no-progress"]) == 0
    assert (run / "models" / "w_ul.zip").exists()


def test_dynamic_preset_trains_and_logs_the_network_events(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    import pandas as pd

    run = tmp_path / "dyn"
    argv = ["--config", "dynamic", *TINY, "--set", "scenario.max_mus_per_uav=4", "--set", "network.arrival_rate_per_slot=2",
            "--set", "network.mean_lifetime_slots=3", "--run-dir", str(run)]
    assert train.main(argv) == 0
    history = pd.read_csv(run / "history.csv")
    assert {"served_mus", "arrivals", "departures", "handovers", "blocked"} <= set(history.columns)
    assert history["arrivals"].sum() > 0 and history["departures"].sum() > 0
    network = EventAccumulator(str(run / "tb" / "network"))
    network.Reload()
    assert {"network/served_mus", "network/arrivals", "network/handovers", "network/blocked"} <= set(network.Tags()["scalars"])
    uav = pd.read_csv(run / "eval" / "trace_uav.csv")
    assert {"served_mus", "arrivals", "departures", "handovers_in", "handovers_out", "blocked"} <= set(uav.columns)
    summary = json.loads((run / "eval" / "summary.json").read_text())
    assert "served_mus" in json.dumps(summary)
