"""Fig. 6: reward of each learning agent over the training episodes (RMAPPO's five agents, GMAPPO's one).

    python -m plots.fig06_rewards runs/rmappo__s0__* runs/rmappo__s1__* runs/gmappo__s0__* [--cumulative]

Reads ``history.csv`` (``<agent>/reward``: the agent's episode return, summed over the episode's slots and averaged over the UAV rows).
Runs of one algorithm are aligned on the episode index and drawn as mean ± 95 % CI across runs.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from plots import style
from plots.data import DEFAULT_OUT, ci95, run_method


def load_rewards(run_dirs, smooth: int = 1, cumulative: bool = False):
    """{(method, agent): (episodes, [runs, episodes] values)}: each run's per-episode reward, smoothed with a
    trailing moving average of ``smooth`` episodes, or (``cumulative``) summed over the episodes unsmoothed."""
    import pandas as pd

    curves: dict[tuple[str, str], list] = {}
    for run in run_dirs:
        path = Path(run) / "history.csv"
        if not path.exists():
            raise FileNotFoundError(f"{path} is missing: is {run} a finished run folder of train.py?")
        history = pd.read_csv(path).sort_values("episode")
        method = run_method(run)
        for column in history.columns:
            if column.endswith("/reward"):
                series = history.set_index("episode")[column]
                curves.setdefault((method, column[: -len("/reward")]), []).append(series)
    out = {}
    for key, series_list in curves.items():
        table = pd.concat(series_list, axis=1, join="inner")  # episodes every run reached
        values = table.to_numpy().T
        if cumulative:
            values = np.cumsum(values, axis=1)
        elif smooth > 1:
            values = pd.DataFrame(values.T).rolling(smooth, min_periods=1).mean().to_numpy().T
        out[key] = (table.index.to_numpy(), values)
    return out


def plot_rewards(run_dirs, out_dir=DEFAULT_OUT, smooth: int = 10, cumulative: bool = False,
                 name: str | None = None) -> list[Path]:
    """Draw every agent's reward over the training episodes; returns the PNG and PDF paths."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    curves = load_rewards(run_dirs, smooth=smooth, cumulative=cumulative)
    if not curves:
        raise ValueError("no '<agent>/reward' column in the runs' history.csv")
    methods = style.sort_methods(m for m, _ in curves)
    runs = {m: len(v) for (m, _), (_, v) in curves.items()}
    with style.context():
        fig, ax = plt.subplots()
        for method in methods:
            for (m, agent), (episodes, values) in curves.items():
                if m != method:
                    continue
                mean, half, _ = ci95(values, axis=0)
                label = style.agent_label(agent)
                if method not in ("rmappo", agent):
                    label += f" ({style.method_label(method)})"
                color = style.agent_color(agent)
                ax.plot(episodes, mean, color=color, label=label, ls="--" if method == "gmappo" else "-")
                if len(values) > 1:
                    ax.fill_between(episodes, mean - half, mean + half, color=color, alpha=style.BAND_ALPHA, lw=0)
        ax.set_xlabel("training episode")
        what = "cumulative episode reward" if cumulative else "episode reward per UAV"
        ax.set_ylabel(what + (f"\n({smooth}-episode moving mean)" if smooth > 1 and not cumulative else ""))
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        note = ", ".join(f"{style.method_label(m)}: {runs[m]} run{'s' if runs[m] > 1 else ''}" for m in methods)
        if any(n > 1 for n in runs.values()):
            note += "; mean ± 95 % CI across runs"
        ax.legend(ncols=3, loc="lower center", bbox_to_anchor=(0.5, 1.0), columnspacing=0.9, handlelength=1.4,
                  title=note, title_fontsize=6.5)
        return style.save(fig, out_dir, name or ("fig06_rewards_cumulative" if cumulative else "fig06_rewards"))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", type=Path, help="run folders of train.py")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    parser.add_argument("--smooth", type=int, default=10, help="moving-average window in episodes (default 10)")
    parser.add_argument("--cumulative", action="store_true", help="cumulative sum over the episodes")
    args = parser.parse_args(argv)
    for path in plot_rewards(args.runs, args.out, smooth=args.smooth, cumulative=args.cumulative):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
