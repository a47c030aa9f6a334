"""Bad input gets a clear error naming the field before any work (issue 10, items 11-16), a fuzz test of the
config surface, and a kill test: a run killed anywhere ends with the parameters of an uninterrupted one."""
import math
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import evaluate  # noqa: E402
import train  # noqa: E402
from agents.config import RunConfig, load_run_config  # noqa: E402
from test_train_cli import TINY  # noqa: E402
from thz_uav.params import ConfigError, dotted_keys  # noqa: E402


# ------------------------------------------------------------------ 11-13: values
@pytest.mark.parametrize("override, key", [
    ("train.ent_coef=inf", "train.ent_coef"), ("train.log_std_init=nan", "train.log_std_init"),
    ("train.log_std_init=1e6", "train.log_std_init"), ("train.learning_rate=1e6", "train.learning_rate"),
    ("seed=-1", "seed"), ("eval.seed=-1", "eval.seed"), ("scenario.num_slots=1000000000000", "scenario.num_slots"),
    ("train.num_scenarios=200000", "train.num_scenarios"), ("scenario.area_side_m=1e300", "scenario.area_side_m"),
    ("channel.gain_ref_db=1e6", "channel.gain_ref_db"), ("checks.unbounded=[nope.key]", "checks.unbounded"),
    ("train.num_mus_min=0", "train.num_mus_min"), ("train.num_mus_min=51", "train.num_mus_min"),
])
def test_bad_values_are_refused_before_any_work(override, key, capsys, tmp_path):
    start = time.perf_counter()
    assert train.main(["--set", override, "--run-dir", str(tmp_path / "r")]) == 2
    assert capsys.readouterr().err.startswith(f"error: {key}")
    assert time.perf_counter() - start < 30 and not (tmp_path / "r" / "config.yaml").exists()


def test_negative_seed_flag_and_unwritable_run_dir(capsys, tmp_path):
    assert train.main(["--seed", "-1", "--run-dir", str(tmp_path / "r")]) == 2
    assert "seed" in capsys.readouterr().err
    (tmp_path / "file").write_text("not a folder")
    assert train.main(TINY + ["--run-dir", str(tmp_path / "file")]) == 2
    assert "cannot write a run folder there" in capsys.readouterr().err


def test_explicit_opt_in_allows_an_extreme_value():
    cfg = load_run_config("paper", ["checks.unbounded=[channel.gain_ref_db]", "channel.gain_ref_db=80"])
    assert cfg.channel.gain_ref_db == 80


@pytest.mark.parametrize("text, message", [
    ("scenario:\n\tnum_mus: 3\n", "line 2"), ("scenario: {num_mus: [3\n", "invalid YAML"),
    (b"\xff\xfe\x00\x01binary", "not a text file in UTF-8"),
    ("scenario: !!python/object/apply:os.system ['touch {marker}']\n", "could not determine a constructor"),
    ("scenario:\n  num_mus: 3\n  num_mus: 4\n", "key 'num_mus' is given twice"),
    ("scenario: &s {num_mus: 3}\nchannel: *s\n", "line 1, column 11: anchor '&s': anchors and aliases are refused"),
])
def test_bad_yaml_files_are_refused_cleanly(text, message, capsys, tmp_path):
    path = tmp_path / "bad.yaml"
    marker = tmp_path / "pwned"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text.replace("{marker}", str(marker)))
    assert train.main(["--config", str(path), "--run-dir", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert message in err and str(path) in err
    assert not marker.exists()


# ------------------------------------------------------------------ 15: non-finite actions
def test_envs_refuse_non_finite_actions():
    import gymnasium as gym

    import thz_uav  # noqa: F401
    from thz_uav.envs import parallel_env

    env = gym.make("thz_uav/MecUav-v0")
    env.reset(seed=0)
    action = env.action_space.sample()
    action[2] = np.nan
    with pytest.raises(ValueError, match=r"action has a non-finite entry \(nan at index \(2,\)\)"):
        env.step(action)
    penv = parallel_env()
    penv.reset(seed=0)
    actions = {a: penv.action_space(a).sample() for a in penv.agents}
    name = penv.agents[1]
    actions[name] = np.full_like(actions[name], np.inf, dtype=np.float64)
    with pytest.raises(ValueError, match=f"actions\\['{name}'\\] has a non-finite entry"):
        penv.step(actions)


# ------------------------------------------------------------------ 16: evaluate.py
@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("runs") / "r"
    assert train.main(TINY + ["--run-dir", str(run)]) == 0
    return run


def test_evaluate_refuses_what_the_models_cannot_serve(tiny_run, capsys, tmp_path):
    out = str(tmp_path / "ev")
    assert evaluate.main([str(tiny_run), "--set", "scenario.num_uavs=4", "--episodes", "1", "--out", out]) == 2
    assert "other shapes than they were trained on" in capsys.readouterr().err
    assert evaluate.main([str(tiny_run), "--episodes", "0", "--out", out]) == 2
    assert "--episodes must be ≥ 1" in capsys.readouterr().err


def test_evaluate_names_a_missing_normaliser_and_an_edited_config(tiny_run, capsys, tmp_path):
    import shutil

    run = tmp_path / "copy"
    shutil.copytree(tiny_run, run, ignore=shutil.ignore_patterns(".lock"))
    text = (run / "config.yaml").read_text()
    (run / "config.yaml").write_text(text.replace("absorption_per_m: ", "absorption_per_m: 0.05 #", 1))
    assert evaluate.main([str(run), "--episodes", "1", "--out", str(tmp_path / "ev")]) == 2
    assert "channel.absorption_per_m" in capsys.readouterr().err
    (run / "config.yaml").write_text(text)
    (run / "models" / "obs_normalizer.pt").unlink()
    assert evaluate.main([str(run), "--episodes", "1", "--out", str(tmp_path / "ev")]) == 2
    assert "did the run finish?" in capsys.readouterr().err


# ------------------------------------------------------------------ fuzz of the config surface
KEYS = [k for k in dotted_keys(RunConfig)]
VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(min_value=-2**70, max_value=2**70),
    st.sampled_from(["nan", "inf", "-inf", "1e308", "-1e308", "5e-324", "0", "-1", "true", "[1, 2]", "{a: 1}",
                     "''", "none", "rmappo", "softmax", "[channel.gain_ref_db]"]),
    st.text(max_size=8), st.booleans())


@settings(max_examples=300, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(key=st.sampled_from(KEYS), value=VALUES)
def test_fuzzed_config_is_valid_or_a_config_error_naming_the_key(key, value):
    """Every outcome: a ConfigError naming the key, or a config whose simulator steps cleanly (finite)."""
    from thz_uav import views
    from thz_uav.core import SimCore, zero_actions

    override = f"{key}={value}"
    start = time.perf_counter()
    try:
        cfg = load_run_config("paper", [override])
    except ConfigError as exc:
        assert key in str(exc) or key.split(".")[-1] in str(exc), (override, str(exc))
        return
    params = cfg.params
    if params.scenario.num_slots * params.scenario.num_mus > 2_000_000:
        return  # valid but too large to step here in bounded time
    core = SimCore(params, 1)
    core.reset(seed=0)
    result = core.step(zero_actions(core))
    obs = views.observe(core)
    assert all(np.isfinite(v).all() for v in obs.values()), override
    assert np.isfinite(result.cost).all(), override
    assert time.perf_counter() - start < 30


# ------------------------------------------------------------------ kill test
KILL_TINY = [a if a != "36" else "60" for a in TINY]  # 5 rollouts of 12, checkpoints every 12 steps


def _final_parameters(run: Path) -> dict[str, torch.Tensor]:
    from agents.coordinator import latest_checkpoint, read_checkpoint

    state = read_checkpoint(latest_checkpoint(run / "checkpoints"))
    assert state["num_timesteps"] == 60
    return {f"{n}.{k}": v for n, m in state["models"].items() for k, v in m["policy"].items()}


def _finish(run: Path) -> None:
    """What a user does after a crash: --resume when a checkpoint survived, else start over in the folder."""
    import warnings

    from agents.coordinator import latest_checkpoint

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            latest_checkpoint(run / "checkpoints")
        argv = ["--resume", str(run), "--no-progress"]
    except FileNotFoundError:
        argv = KILL_TINY + ["--run-dir", str(run)]
    assert train.main(argv) == 0


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    run = tmp_path_factory.mktemp("kill") / "straight"
    assert train.main(KILL_TINY + ["--run-dir", str(run)]) == 0
    return _final_parameters(run)


def _assert_same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k


def test_killed_during_the_first_checkpoint_write_ends_like_an_uninterrupted_run(tmp_path, uninterrupted):
    run = tmp_path / "killed_in_write"
    driver = (f"import os, sys; sys.path.insert(0, {str(ROOT)!r}); from agents import safe_io\n"
              "safe_io.os.fsync = lambda fd: os.kill(os.getpid(), 9)  # SIGKILL after the temp file's bytes\n"
              f"import train; train.main({KILL_TINY + ['--run-dir', str(run)]!r})\n")
    proc = subprocess.run([sys.executable, "-c", driver], cwd=ROOT, capture_output=True)
    assert proc.returncode == -signal.SIGKILL
    assert list((run / "checkpoints").glob("*.tmp")) and not list((run / "checkpoints").glob("*.pt"))
    _finish(run)
    _assert_same(_final_parameters(run), uninterrupted)


@pytest.mark.parametrize("trial", range(3))
def test_killed_at_a_random_point_ends_like_an_uninterrupted_run(tmp_path, uninterrupted, trial):
    run = tmp_path / f"killed_{trial}"
    rng = random.Random(trial)
    proc = subprocess.Popen([sys.executable, "train.py", *KILL_TINY, "--run-dir", str(run)], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and not (run / "config.yaml").exists():
        time.sleep(0.05)  # training is about to start
    time.sleep(rng.uniform(0.0, 3.0))
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    _finish(run)
    _assert_same(_final_parameters(run), uninterrupted)


def test_only_the_set_encoder_acts_on_another_number_of_mu_slots(tiny_run, capsys, tmp_path):
    # the tiny run: concat encoder, per-MU head; its critic reads all M slots, so another M is refused
    assert evaluate.main([str(tiny_run), "--set", "scenario.max_mus_per_uav=5", "--episodes", "1",
                          "--out", str(tmp_path / "concat")]) == 2
    assert "ties its weights to the M = 2 MU slots" in capsys.readouterr().err
    pooled = tmp_path / "set"
    assert train.main(TINY + ["--set", "train.pooling=mean", "--run-dir", str(pooled)]) == 0
    assert evaluate.main([str(pooled), "--set", "scenario.max_mus_per_uav=5", "--set", "scenario.num_mus=9",
                          "--episodes", "1", "--baselines", "--out", str(tmp_path / "set_ev")]) == 0


def test_a_model_trained_over_a_range_of_sizes_evaluates_below_its_range(capsys, tmp_path):
    run = tmp_path / "range"
    assert train.main(TINY + ["--set", "train.pooling=mean", "--set", "train.num_mus_min=4", "--run-dir", str(run)]) == 0
    # scenario.num_mus=3 is below train.num_mus_min=4: the range is the training's, not the evaluation's
    assert evaluate.main([str(run), "--set", "scenario.num_mus=3", "--episodes", "1", "--baselines",
                          "--out", str(tmp_path / "ev")]) == 0, capsys.readouterr().err
