"""Run folders that cannot run code, cannot be clobbered, and never lose work (issue 10, items 1-10).

Each test reproduces one defect of the audit; the marker-file tests fail on the code before the fix (the
payload ran), the others failed with the behaviour the audit describes."""
import io
import json
import os
import pickle
import signal
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import evaluate  # noqa: E402
import reproduce  # noqa: E402
import train  # noqa: E402
from agents.coordinator import latest_checkpoint, read_checkpoint  # noqa: E402
from agents.run_folder import RunLock  # noqa: E402
from agents.safe_io import MAGIC, UnsafeFileError, read_file, to_bytes  # noqa: E402
from test_train_cli import TINY  # noqa: E402

torch.set_num_threads(1)


class _Payload:
    """Unpickling this runs ``touch <marker>``: what a crafted run-folder file would do."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _pickled(marker: Path) -> bytes:
    buffer = io.BytesIO()
    torch.save({"num_timesteps": 1, "models": {}, "x": _Payload(marker)}, buffer)
    return buffer.getvalue()


def _with_valid_header(payload: bytes) -> bytes:
    import hashlib

    return MAGIC + hashlib.sha256(payload).hexdigest().encode() + b"\n" + payload


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("runs") / "done"
    assert train.main(TINY + ["--run-dir", str(run)]) == 0
    return run


def _copy_run(run: Path, to: Path) -> Path:
    import shutil

    shutil.copytree(run, to, ignore=shutil.ignore_patterns(".lock"))
    return to


# ------------------------------------------------------------------ 1-3: security
@pytest.mark.parametrize("header", [False, True])
def test_crafted_checkpoint_is_refused_and_never_runs(tmp_path, finished_run, header):
    run = _copy_run(finished_run, tmp_path / "run")
    marker = tmp_path / "pwned"
    for old in (run / "checkpoints").glob("*.pt"):
        old.unlink()
    payload = _pickled(marker)
    (run / "checkpoints" / "checkpoint_000000001.pt").write_bytes(_with_valid_header(payload) if header else payload)
    with pytest.warns(UserWarning, match="checkpoint_000000001.pt"):
        with pytest.raises(FileNotFoundError, match="no readable checkpoint"):
            latest_checkpoint(run / "checkpoints")
    assert train.main(["--resume", str(run), "--no-progress"]) == 2
    assert not marker.exists()


def test_crafted_normaliser_is_refused_and_never_runs(tmp_path, finished_run, capsys):
    run = _copy_run(finished_run, tmp_path / "run")
    marker = tmp_path / "pwned"
    (run / "models" / "obs_normalizer.pt").write_bytes(_pickled(marker))
    assert evaluate.main([str(run), "--episodes", "1", "--out", str(tmp_path / "ev"), "--baselines"]) != 0
    assert "holds something other than tensors, numpy arrays and plain data; refused" in capsys.readouterr().err
    assert not marker.exists()


def test_crafted_model_zip_never_runs(tmp_path, finished_run, capsys):
    run = _copy_run(finished_run, tmp_path / "run")
    marker = tmp_path / "pwned"
    zpath = run / "models" / "w_ul.zip"
    entries = {}
    with zipfile.ZipFile(zpath) as archive:
        for name in archive.namelist():
            entries[name] = archive.read(name)
    data = json.loads(entries["data"])
    import base64

    # SB3 cloudpickle-loads every ':serialized:' field of 'data' in PPO.load
    data["policy_class"][":serialized:"] = base64.b64encode(pickle.dumps(_Payload(marker))).decode()
    data["lr_schedule"] = {":type:": "<class 'function'>", ":serialized:": base64.b64encode(pickle.dumps(_Payload(marker))).decode()}
    entries["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(zpath, "w") as archive:
        for name, raw in entries.items():
            archive.writestr(name, raw)
    out = tmp_path / "ev"
    assert evaluate.main([str(run), "--episodes", "1", "--out", str(out), "--baselines"]) == 0  # data is ignored
    assert not marker.exists()
    # a crafted policy.pth (the weights themselves) is refused
    entries["policy.pth"] = _pickled(marker)
    with zipfile.ZipFile(zpath, "w") as archive:
        for name, raw in entries.items():
            archive.writestr(name, raw)
    assert evaluate.main([str(run), "--episodes", "1", "--out", str(tmp_path / "ev2"), "--baselines"]) != 0
    assert "policy.pth holds something other than tensors" in capsys.readouterr().err
    assert not marker.exists()


def test_data_files_round_trip_numpy_and_refuse_objects(tmp_path):
    import numpy as np

    state = {"a": np.arange(5, dtype=np.uint32), "b": np.float64(0.1), "c": (1, 2**100, None, "s"),
             "d": [np.zeros((2, 3), dtype=bool)], "rng": np.random.get_state()}
    back = read_file_bytes(to_bytes(state))
    assert back["a"].dtype == np.uint32 and (back["a"] == state["a"]).all()
    assert type(back["b"]) is np.float64 and back["b"] == state["b"]
    assert back["c"] == state["c"] and back["d"][0].dtype == bool
    np.random.set_state(back["rng"])
    with pytest.raises(TypeError, match="cannot be saved as data"):
        to_bytes({"f": object()})


def read_file_bytes(data: bytes):
    from agents.safe_io import from_bytes

    return from_bytes(data)


# ------------------------------------------------------------------ 4-5: integrity, stale temp files
@pytest.mark.parametrize("damage", ["flip", "truncate"])
def test_damaged_newest_checkpoint_is_named_and_skipped(tmp_path, finished_run, damage):
    run = _copy_run(finished_run, tmp_path / "run")
    newest, older = sorted((run / "checkpoints").glob("checkpoint_*.pt"), reverse=True)[:2]
    raw = bytearray(newest.read_bytes())
    if damage == "flip":
        mid = len(raw) // 2
        raw[mid:mid + 64] = bytes(b ^ 0xFF for b in raw[mid:mid + 64])
    else:
        raw = raw[: len(raw) // 2]
    newest.write_bytes(bytes(raw))
    with pytest.raises(UnsafeFileError, match="SHA-256 does not match"):
        read_checkpoint(newest)
    with pytest.warns(UserWarning, match=newest.name):
        assert latest_checkpoint(run / "checkpoints") == older


def test_kill_during_first_checkpoint_write_is_not_a_dead_end(tmp_path):
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    stale = run / "checkpoints" / "checkpoint_000000012.pt.tmp"
    stale.write_bytes(b"half a checkpoint")
    assert train.main(["--resume", str(run), "--no-progress"]) == 2  # nothing to resume: says so
    assert not stale.exists()  # and the leftover is gone
    stale.write_bytes(b"half a checkpoint")
    assert train.main(TINY + ["--run-dir", str(run)]) == 0  # a fresh start in the same folder works
    assert not list((run / "checkpoints").glob("*.tmp"))


def test_failed_checkpoint_write_leaves_no_temp_file(tmp_path, monkeypatch):
    from agents import safe_io
    from agents.coordinator import Coordinator
    from test_coordinator import tiny

    c = Coordinator(tiny())

    def disk_full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(safe_io.os, "fsync", disk_full)
    with pytest.raises(OSError, match="No space"):
        c.save_checkpoint(tmp_path)
    assert not list(tmp_path.iterdir())


# ------------------------------------------------------------------ 6: one writer per folder
def test_second_writer_is_refused_naming_the_holder(tmp_path, capsys):
    run = tmp_path / "run"
    with RunLock(run):
        assert train.main(TINY + ["--run-dir", str(run)]) == 75  # EX_TEMPFAIL: in use, try later
        err = capsys.readouterr().err
        assert "is in use by train.py pid" in err and str(os.getpid()) in err
        assert not (run / "config.yaml").exists()
    assert train.main(TINY + ["--run-dir", str(run)]) == 0  # free again once the holder is gone


def test_lock_of_a_killed_process_does_not_block(tmp_path):
    run = tmp_path / "run"
    code = f"import sys; sys.path.insert(0, {str(ROOT)!r}); from agents.run_folder import RunLock; RunLock({str(run)!r}).acquire(); import os; os._exit(0)"
    subprocess.run([sys.executable, "-c", code], check=True)
    with RunLock(run):  # the dead holder's lock is gone with it
        pass


# ------------------------------------------------------------------ 7: reproduce resumes, never deletes
def test_reproduce_resumes_an_interrupted_job_and_keeps_outdated_ones(tmp_path):
    from test_reproduce import _tiny_jobs

    (job,) = _tiny_jobs(tmp_path, [("j", [])])
    argv = [a for a in job.args]
    assert train.main(argv + ["--set", "train.total_steps=24"]) == 0  # a shorter attempt: outdated settings
    (job.run_dir / "job.json").write_text(json.dumps(["something", "else"]))
    reproduce.run_jobs([job], 1, "local")
    assert job.status == "done"
    assert [p.name for p in tmp_path.glob("j.outdated-*")]  # the other attempt was moved aside, not deleted
    # an interrupted attempt (checkpoint, no evaluation) is resumed
    (job.run_dir / "eval" / "summary.json").unlink()
    reproduce.run_jobs([job], 1, "local")
    assert job.status == "done" and job.resume
    assert "resuming" in job.log.read_text()


# ------------------------------------------------------------------ 8-10: resume keeps its events, its config; SIGTERM
def _scalar_steps(folder: Path, tag: str) -> list[int]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(folder))
    acc.Reload()
    return [e.step for e in acc.Scalars(tag)]


def test_resume_keeps_the_events_logged_at_the_checkpoint_step(tmp_path):
    straight, split = tmp_path / "straight", tmp_path / "split"
    assert train.main(TINY + ["--run-dir", str(straight)]) == 0
    assert train.main(TINY + ["--run-dir", str(split), "--total-steps", "24"]) == 0
    assert train.main(["--resume", str(split), "--total-steps", "36", "--no-progress"]) == 0
    for tag in ("train/value_loss", "rollout/ep_rew_mean"):
        assert _scalar_steps(split / "tb" / "w_ul", tag) == _scalar_steps(straight / "tb" / "w_ul", tag)


def test_resume_refuses_an_edited_config(tmp_path, capsys):
    run = tmp_path / "run"
    assert train.main(TINY + ["--run-dir", str(run), "--total-steps", "24"]) == 0
    text = (run / "config.yaml").read_text()
    (run / "config.yaml").write_text(text.replace("absorption_per_m: ", "absorption_per_m: 0.5 #", 1))
    assert train.main(["--resume", str(run), "--total-steps", "36", "--no-progress"]) == 2
    assert "channel.absorption_per_m" in capsys.readouterr().err
    (run / "config.yaml").write_text(text)
    assert train.main(["--resume", str(run), "--total-steps", "36", "--no-progress"]) == 0


def test_sigterm_writes_a_checkpoint_like_ctrl_c(tmp_path):
    import time

    run = tmp_path / "terminated"
    argv = [a if a != "36" else "100000" for a in TINY]
    proc = subprocess.Popen([sys.executable, "train.py", *argv, "--run-dir", str(run)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and not list((run / "checkpoints").glob("checkpoint_*.pt")):
        time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "SIGTERM: writing a checkpoint" in err and "continue with: python train.py --resume" in out
    assert read_file(sorted((run / "checkpoints").glob("checkpoint_*.pt"))[-1])["num_timesteps"] > 0


def test_legacy_normaliser_of_older_run_folders_still_loads(tmp_path):
    """Run folders of versions before the data format hold a plain torch.save of numpy arrays: read as data."""
    import numpy as np

    from agents.normalize import ObsNormalizer, load_normalizer

    n = ObsNormalizer(4, 3)
    n.update({"uav": np.ones((5, 4)), "mus": np.ones((5, 2, 3)), "mu_mask": np.ones((5, 2))})
    torch.save(n.state_dict(), tmp_path / "obs_normalizer.pt")  # how older versions wrote it
    back = load_normalizer(tmp_path / "obs_normalizer.pt")
    assert np.array_equal(back.uav_rms.mean, n.uav_rms.mean) and back.uav_rms.count == n.uav_rms.count


# ------------------------------------------------------------------ bounded data: no YAML or zip bomb
def _alias_bomb(levels: int = 9) -> str:
    """A ``checks`` section whose ``unbounded`` list nests aliases ``levels`` levels deep, ten to a level: one
    key, 10**levels strings when expanded (the audit's bomb)."""
    lines = ["checks:", "  unbounded:", "  - &a0 channel.gain_ref_db"]
    lines += [f"  - &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, levels + 1)]
    return "\n".join(lines) + "\n"


def _with_bomb(run: Path) -> None:
    """The run's ``config.yaml`` with its ``checks`` section replaced by :func:`_alias_bomb`."""
    text = (run / "config.yaml").read_text()
    assert "checks:\n  unbounded: []\n" in text
    (run / "config.yaml").write_text(text.replace("checks:\n  unbounded: []\n", _alias_bomb()))


@pytest.mark.parametrize("text, message", [
    (_alias_bomb(), "line 3, column 5: anchor '&a0'"),
    ("scenario: {num_mus: 3}\ntrain: *nope\n", "line 2, column 8: alias '*nope'"),
    ("checks:\n  unbounded: " + "[" * 100_000 + "]" * 100_000 + "\n", "nested more than 16 levels deep"),
    ("# " + "x" * (1 << 20) + "\n", "larger than 1024 KiB"),
])
def test_config_files_refuse_aliases_depth_and_size_at_once(tmp_path, text, message):
    import re
    import time

    from thz_uav.params import ConfigError, read_yaml

    path = tmp_path / "config.yaml"
    path.write_text(text)
    start = time.perf_counter()
    with pytest.raises(ConfigError, match=re.escape(message)) as info:
        read_yaml(path)
    assert str(path) in str(info.value) and time.perf_counter() - start < 2


def test_presets_and_overrides_have_no_anchors():
    from agents.config import load_run_config
    from thz_uav.params import ConfigError

    for preset in ("paper", "dynamic"):  # the presets load under the strict rules
        load_run_config(preset, [])
    with pytest.raises(ConfigError, match="checks.unbounded: cannot parse"):
        load_run_config("paper", ["checks.unbounded=[&a x, *a]"])


def test_size_bounds_hold_a_paper_run_and_are_tight_enough(finished_run):
    """The bounds exceed what a run of the paper preset writes (its checkpoint with Adam's moments after an
    update, its normaliser, its policy.pth) and stay within a small multiple of it (a padded file is caught)."""
    from agents.config import load_run_config
    from agents.coordinator import Coordinator
    from agents.run_folder import checkpoint_bound_bytes, normaliser_bound_bytes, weights_bound_bytes

    cfg = load_run_config("paper", [])
    coordinator = Coordinator(cfg)
    state = coordinator.state_dict()
    adam = sum(2 * v.numel() * v.element_size() for m in coordinator.models.values() for v in m.policy.parameters())
    written = len(to_bytes(state)) + adam  # the moments appear after the first update
    assert written < checkpoint_bound_bytes(cfg) < 8 * written
    assert len(to_bytes(coordinator.normalizer.state_dict())) < normaliser_bound_bytes(cfg)
    for name, model in coordinator.models.items():
        buffer = io.BytesIO()
        torch.save(model.policy.state_dict(), buffer)
        assert len(buffer.getvalue()) < weights_bound_bytes(model.policy.state_dict()) < 4 * len(buffer.getvalue()), name
    coordinator.close()
    # a real run's files are read under its own bounds (evaluate and --resume already do so in the tests above)
    with zipfile.ZipFile(finished_run / "models" / "w_ul.zip") as archive:
        assert archive.getinfo("policy.pth").file_size < 1 << 20


_BOMB_DRIVER = """
import resource, sys, time, warnings
sys.path.insert(0, {root!r})
import torch; torch.set_num_threads(1)
import evaluate, train
vm = int(open("/proc/self/status").read().split("VmSize:")[1].split()[0]) * 1024
resource.setrlimit(resource.RLIMIT_AS, (vm + (1 << 30), resource.RLIM_INFINITY))  # a regression: MemoryError
warnings.simplefilter("ignore")
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
for argv in {cases!r}:
    start = time.perf_counter()
    try:
        code = (evaluate.main if argv[0] == "evaluate" else train.main)(argv[1:])
    except MemoryError:
        code = "MemoryError"
    print("CASE", code, round(time.perf_counter() - start, 2), flush=True)
print("GREW_KB", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before)
"""


def test_alias_and_zip_bombs_in_a_run_folder_are_refused_at_once_in_bounded_memory(tmp_path, finished_run):
    """The audit's bombs against ``evaluate.py RUN`` and ``train.py --resume RUN``, in a child process whose
    address space is capped at 1 GiB over what its imports took: each is refused naming the file, within
    seconds, and the child's peak resident memory grows by under 200 MB."""
    runs = {name: _copy_run(finished_run, tmp_path / name) for name in ("yaml_ev", "yaml_re", "zip", "norm", "ckpt")}
    for name in ("yaml_ev", "yaml_re"):
        _with_bomb(runs[name])
    with zipfile.ZipFile(runs["zip"] / "models" / "w_ul.zip") as archive:
        entries = {n: archive.read(n) for n in archive.namelist() if n != "policy.pth"}
    with zipfile.ZipFile(runs["zip"] / "models" / "w_ul.zip", "w", zipfile.ZIP_DEFLATED, compresslevel=1) as archive:
        for name, raw in entries.items():
            archive.writestr(name, raw)
        with archive.open("policy.pth", "w", force_zip64=True) as entry:  # 512 MiB of zeros in 2 MB
            chunk = bytes(1 << 20)
            for _ in range(512):
                entry.write(chunk)
    for path in [runs["norm"] / "models" / "obs_normalizer.pt", runs["ckpt"] / "checkpoints" / "checkpoint_999999999.pt"]:
        with open(path, "wb") as fh:  # 3 GiB, sparse: a data file's header, then zeros
            fh.write(MAGIC)
            fh.truncate(3 << 30)
    for old in (runs["ckpt"] / "checkpoints").glob("checkpoint_0*.pt"):
        old.unlink()
    ev = ["--episodes", "1", "--out", str(tmp_path / "ev")]
    cases = [["evaluate", str(runs["yaml_ev"]), *ev], ["train", "--resume", str(runs["yaml_re"]), "--no-progress"],
             ["evaluate", str(runs["zip"]), *ev], ["evaluate", str(runs["norm"]), *ev],
             ["train", "--resume", str(runs["ckpt"]), "--no-progress"]]
    proc = subprocess.run([sys.executable, "-c", _BOMB_DRIVER.format(root=str(ROOT), cases=cases)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    results = [line.split()[1:] for line in proc.stdout.splitlines() if line.startswith("CASE")]
    assert len(results) == len(cases), proc.stdout + proc.stderr
    for (code, seconds), case in zip(results, cases):
        assert code == "2" and float(seconds) < 15, (case, code, seconds, proc.stderr)
    grew_kb = int(proc.stdout.split("GREW_KB")[1])
    assert grew_kb < 200_000, grew_kb
    err = proc.stderr
    assert err.count("anchor '&a0'") == 2 and str(runs["yaml_ev"] / "config.yaml") in err
    assert f"{runs['zip'] / 'models' / 'w_ul.zip'}: its policy.pth entry is 512.0 MiB, over the" in err
    assert f"{runs['norm'] / 'models' / 'obs_normalizer.pt'} is 3072.0 MiB, over the" in err
    assert "checkpoint_999999999.pt is 3072.0 MiB, over the" in err


# ------------------------------------------------------------------ faults get messages: a full or read-only disk
@pytest.mark.parametrize("target, err", [("checkpoints/checkpoint_000000024.pt", "ENOSPC"),
                                         ("models/w_dl.zip", "ENOSPC"),
                                         ("checkpoints/checkpoint_000000024.pt", "EROFS"),
                                         ("models/obs_normalizer.pt", "EACCES")])
def test_a_full_or_read_only_disk_is_named_and_the_run_resumes(tmp_path, finished_run, monkeypatch, capsys,
                                                                 target, err):
    """A write refused by the file system (patched: the fsync of that file fails as a full, read-only or
    forbidden one would) ends train.py with a message naming the file, the free space and the size needed and
    how to continue; the newest complete checkpoint is intact, and after the fix --resume ends with the
    parameters of an uninterrupted run."""
    import errno

    from agents import safe_io

    real_fsync, code = os.fsync, getattr(errno, err)

    def refuse(fd):
        if os.readlink(f"/proc/self/fd/{fd}").endswith(target + ".tmp"):
            raise OSError(code, os.strerror(code))
        return real_fsync(fd)

    monkeypatch.setattr(safe_io.os, "fsync", refuse)
    run = tmp_path / "run"
    assert train.main(TINY + ["--run-dir", str(run)]) == 1
    msg = capsys.readouterr().err
    assert f"error: cannot write {run / target}: {os.strerror(code)} (" in msg, msg
    assert " MiB free on its file system, " in msg and " MiB needed); " in msg
    assert ("free space there" if err == "ENOSPC" else f"make {(run / target).parent} writable") in msg
    newest = "checkpoint_000000012.pt" if "checkpoint" in target else "checkpoint_000000036.pt"
    assert f"the newest complete checkpoint, {newest}, is intact. Then continue with: python train.py --resume {run}" in msg
    assert "Traceback" not in msg and not list(run.rglob("*.tmp"))
    assert read_checkpoint(run / "checkpoints" / newest)["num_timesteps"] == int(newest[11:20])
    monkeypatch.undo()  # space freed, folder writable again
    assert train.main(["--resume", str(run), "--no-progress"]) == 0
    ours, straight = (read_checkpoint(latest_checkpoint(r / "checkpoints"))["models"] for r in (run, finished_run))
    for name in straight:
        for key, value in straight[name]["policy"].items():
            assert torch.equal(ours[name]["policy"][key], value), (name, key)


def test_write_failures_name_the_folder_when_the_file_is_unknown(tmp_path):
    import errno

    from agents.safe_io import WriteFailed, writing

    with pytest.raises(WriteFailed, match=f"cannot write {tmp_path / 'eval' / 'summary.json'}: No space left"):
        with writing(tmp_path / "eval"):
            (tmp_path / "eval").mkdir()
            raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "eval" / "summary.json"))
    with pytest.raises(WriteFailed, match=f"cannot write {tmp_path}: Read-only file system .* make {tmp_path} writable"):
        with writing(tmp_path):
            raise OSError(errno.EROFS, "Read-only file system")
    with pytest.raises(OSError, match="Bad file descriptor") as info:  # other errors pass unchanged
        with writing(tmp_path):
            raise OSError(errno.EBADF, "Bad file descriptor")
    assert not isinstance(info.value, WriteFailed)


# ------------------------------------------------------------------ a job decides at its start whether it resumes
def test_resume_or_start_starts_resumes_and_refuses_other_settings(tmp_path, finished_run, capsys):
    """``--resume-or-start DIR`` starts in an empty folder, refuses one whose run has other settings, and
    resumes a killed one (here: SIGKILL while writing its second checkpoint) to the parameters of an
    uninterrupted run."""
    run = tmp_path / "run"
    driver = (f"import os, sys; sys.path.insert(0, {str(ROOT)!r}); from agents import safe_io\n"
              "calls = []\n"
              "def fsync(fd):\n    calls.append(fd)\n    if len(calls) == 2: os.kill(os.getpid(), 9)\n"
              "    os.fdatasync(fd)\n"
              "safe_io.os.fsync = fsync\n"
              f"import train; train.main({TINY + ['--resume-or-start', str(run)]!r})\n")
    proc = subprocess.run([sys.executable, "-c", driver], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == -signal.SIGKILL and "resuming" not in proc.stdout  # it started fresh
    assert [p.name for p in (run / "checkpoints").glob("*.pt")] == ["checkpoint_000000012.pt"]
    assert train.main(TINY + ["--set", "seed=1", "--resume-or-start", str(run)]) == 2
    assert "holds a run with other settings: seed (0 there, 1 given)" in capsys.readouterr().err
    assert train.main(TINY + ["--resume-or-start", str(run)]) == 0
    assert f"resuming {run} from checkpoint_000000012.pt at 12 steps" in capsys.readouterr().out
    ours, straight = (read_checkpoint(latest_checkpoint(r / "checkpoints")) for r in (run, finished_run))
    assert ours["num_timesteps"] == straight["num_timesteps"] == 36
    for name, model in straight["models"].items():
        assert all(torch.equal(ours["models"][name]["policy"][k], v) for k, v in model["policy"].items()), name


# ------------------------------------------------------------------ one grid per folder
_HOLD = ("import sys, time; sys.path.insert(0, {root!r}); from agents.run_folder import RunLock\n"
         "held = RunLock({folder!r}, owner={owner!r}, name={name!r}).acquire(); print('held', flush=True); time.sleep(120)")


def _hold(folder: Path, owner: str, name: str) -> subprocess.Popen:
    """Another live process holding a lock on ``folder`` (until killed)."""
    proc = subprocess.Popen([sys.executable, "-c", _HOLD.format(root=str(ROOT), folder=str(folder), owner=owner,
                                                               name=name)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "held"
    return proc


@pytest.mark.parametrize("which", ["runs", "out"])
def test_a_second_grid_on_one_folder_is_refused_naming_the_holder(tmp_path, capsys, which):
    import time

    from agents.cli.reproduce import GRID_LOCK

    runs, out = tmp_path / "runs", tmp_path / "out"
    holder = _hold(runs if which == "runs" else out, "reproduce.py", GRID_LOCK)
    try:
        start = time.perf_counter()
        assert reproduce.main(["--budget", "smoke", "--runs-root", str(runs), "--out", str(out)]) == 75
        assert time.perf_counter() - start < 10
    finally:
        holder.kill()
        holder.wait()
    err = capsys.readouterr().err
    flag = "--runs-root" if which == "runs" else "--out"
    assert f"is in use by reproduce.py pid {holder.pid} on " in err and " since " in err
    assert f"give another {flag}" in err
    assert not (runs / "logs").exists()  # refused before any job


def test_a_job_locked_by_another_process_is_running_elsewhere_not_failed(tmp_path):
    from test_reproduce import _tiny_jobs

    jobs = _tiny_jobs(tmp_path, [("mine", []), ("theirs", ["--set", "seed=1"])])
    holder = _hold(jobs[1].run_dir, "train.py", ".lock")
    try:
        reproduce.run_jobs(jobs, 2, "local")
    finally:
        holder.kill()
        holder.wait()
    assert jobs[0].status == "done"
    assert jobs[1].status == f"running elsewhere (train.py pid {holder.pid} on {os.uname().nodename} since " \
                             f"{jobs[1].status.split(' since ')[1]}" and not jobs[1].finished


# ------------------------------------------------------------------ SIGTERM to the grid
_GRID_DRIVER = """
import sys
sys.path[:0] = [{root!r}, {tests!r}]
import reproduce
from pathlib import Path
from test_reproduce import _tiny_jobs
jobs = _tiny_jobs(Path({folder!r}), [("a", {extra!r}), ("b", {extra!r} + ["--set", "seed=1"])])
reproduce.run_jobs(jobs, 2, "local")
for j in jobs:
    print("STATUS", j.name, j.status, flush=True)
"""


def test_sigterm_to_the_grid_checkpoints_its_jobs_and_the_rerun_resumes_them(tmp_path):
    """SIGTERM to the process running the grid's jobs (reproduce.py's ``run_jobs``, local backend): it is
    forwarded to each running train.py, which writes a checkpoint and stops, no job is reported FAILED; the
    same grid run again resumes each job from its checkpoint to the end."""
    import time

    from test_reproduce import _tiny_jobs

    # 20 rollouts: SIGTERM lands mid-run even when a loaded machine slows the jobs down
    extra = ["--set", "train.total_steps=480", "--set", "train.checkpoint_steps=12"]
    driver = _GRID_DRIVER.format(root=str(ROOT), tests=str(ROOT / "tests"), folder=str(tmp_path), extra=extra)
    proc = subprocess.Popen([sys.executable, "-c", driver], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None and not all(
            list((tmp_path / j / "checkpoints").glob("checkpoint_*.pt")) for j in "ab"):
        time.sleep(0.1)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert "SIGTERM: stopping the grid" in err
    status = dict(line.split(" ", 2)[1:] for line in out.splitlines() if line.startswith("STATUS"))
    assert set(status.values()) == {"stopped at a checkpoint (the same command resumes it)"}, out
    stopped_at = {}
    for j in "ab":
        assert "SIGTERM: writing a checkpoint" in (tmp_path / f"{j}.log").read_text()
        stopped_at[j] = read_file(sorted((tmp_path / j / "checkpoints").glob("checkpoint_*.pt"))[-1])["num_timesteps"]
        assert 0 < stopped_at[j] < 480
    jobs = _tiny_jobs(tmp_path, [("a", extra), ("b", extra + ["--set", "seed=1"])])
    reproduce.run_jobs(jobs, 2, "local")  # the same grid again
    assert [j.status for j in jobs] == ["done", "done"]
    for j in jobs:
        assert f"resuming {j.run_dir} from checkpoint_{stopped_at[j.name]:09d}.pt" in j.log.read_text()
        assert read_checkpoint(latest_checkpoint(j.run_dir / "checkpoints"))["num_timesteps"] == 480
