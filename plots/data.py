"""Readers shared by the figure scripts: run folders, evaluation folders, traces, confidence intervals."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from thz_uav.metrics import ci95  # noqa: F401 - the one CI helper, re-exported for the figures

DEFAULT_OUT = Path("plots/out")


def read_yaml(path) -> dict:
    """A run folder's YAML file under the strict rules of :func:`thz_uav.config_io.read_yaml` (bounded data)."""
    from thz_uav.config_io import read_yaml as strict

    return strict(path)


def run_method(run_dir) -> str:
    """A run folder's method label, as ``evaluate.py`` writes it (``fixed_alpha_0.3`` for fixed α)."""
    cfg = read_yaml(Path(run_dir) / "config.yaml")
    train = cfg.get("train", {})
    algo = train.get("algo", "rmappo")
    if algo == "fixed_alpha":
        return f"fixed_alpha_{float(train.get('fixed_alpha', 0.5)):g}"
    return algo


def trace_dir(path, method: str = "rmappo") -> Path:
    """The folder holding ``trace_mu.csv`` for ``path``: a trace folder itself, an evaluation folder of
    ``evaluate.py`` (``traces/<method>/``) or a run folder of ``train.py`` (``eval/``)."""
    path = Path(path)
    for candidate in (path, path / "traces" / method, path / "eval"):
        if (candidate / "trace_mu.csv").exists():
            return candidate
    raise FileNotFoundError(f"no trace_mu.csv in {path}, {path / 'traces' / method} or {path / 'eval'}")


def read_trace(path, method: str = "rmappo"):
    """(mu_df, uav_df, folder) of :func:`trace_dir`."""
    import pandas as pd

    folder = trace_dir(path, method)
    mu = pd.read_csv(folder / "trace_mu.csv")
    uav = pd.read_csv(folder / "trace_uav.csv")
    return mu, uav, folder


def trace_config(folder) -> dict:
    """The config beside a trace (the trace's own ``config.yaml`` or the run folder's one above ``eval/``)."""
    folder = Path(folder)
    for candidate in (folder / "config.yaml", folder.parent / "config.yaml"):
        if candidate.exists():
            cfg = read_yaml(candidate)
            if "scenario" in cfg:
                return cfg
    raise FileNotFoundError(f"no config.yaml with a scenario section beside {folder}")


def select_episode(df, episode: int):
    """Rows of evaluation episode ``episode`` (the trace's ``scenario`` column; ``episode`` is the reset count)."""
    rows = df[df["scenario"] == episode]
    if rows.empty:
        held = sorted(map(int, df["scenario"].unique()))
        raise ValueError(f"episode {episode} is not in the trace (it holds the episodes {held}; evaluate.py "
                         "traces --trace-episodes of them)")
    return rows


def read_per_slot(eval_dir):
    import pandas as pd

    path = Path(eval_dir) / "per_slot.csv"
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing: is {eval_dir} an evaluation folder of evaluate.py?")
    return pd.read_csv(path)


def per_slot_curves(per_slot, metric: str, methods=None) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, int]]:
    """Per method: (slots, mean, 95 % CI half-width, n curves) of ``metric`` over the slots, one curve per
    (run, evaluation seed, episode)."""
    out = {}
    available = list(dict.fromkeys(per_slot["method"]))
    for method in (methods if methods is not None else available):
        rows = per_slot[per_slot["method"] == method]
        if rows.empty:
            continue
        table = rows.pivot_table(index=["run", "eval_seed", "episode"], columns="slot", values=metric)
        mean, half, _ = ci95(table.to_numpy(), axis=0)
        out[method] = (table.columns.to_numpy(), mean, half, len(table))
    return out
