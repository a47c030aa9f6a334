"""Fig. 13: UAV trajectories over the MUs (coloured by serving UAV) and the clusters' centroids.

    python -m plots.fig13_trajectories EVAL_DIR|RUN_DIR|TRACE_DIR [--episode 0] [--method rmappo]

MU positions are those of the first traced slot (static MUs by default); the centroid of a UAV's
cluster is the mean position of the MUs it serves in that slot. The area is 0…area_side_m of the
config.yaml beside the trace.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from plots import style
from plots.data import DEFAULT_OUT, read_trace, select_episode, trace_config

UAV_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf")


def plot_trajectories(source, out_dir=DEFAULT_OUT, episode: int = 0, method: str = "rmappo",
                      name: str = "fig13_trajectories") -> list[Path]:
    """Trajectories (first traced position ○, end ■) over the MUs and their clusters' centroids (X)."""
    import matplotlib.pyplot as plt

    mu, uav, folder = read_trace(source, method)
    mu, uav = select_episode(mu, episode), select_episode(uav, episode)
    area = float(trace_config(folder)["scenario"]["area_side_m"])
    first = mu[mu["slot"] == mu["slot"].min()]
    with style.context():
        fig, ax = plt.subplots(figsize=(style.COLUMN_IN, style.COLUMN_IN * 0.92))
        for v in sorted(uav["uav"].unique()):
            color = UAV_COLORS[int(v) % len(UAV_COLORS)]
            served = first[first["uav"] == v]
            ax.scatter(served["mu_x_m"], served["mu_y_m"], s=6, color=color, alpha=0.55, lw=0, zorder=2)
            path = uav[uav["uav"] == v].sort_values("slot")
            ax.plot(path["x_m"], path["y_m"], color=color, lw=1.1, zorder=3, label=f"UAV {v}")
            # the start: the position before the first move is not traced, so the first slot's one
            ax.plot(path["x_m"].iloc[0], path["y_m"].iloc[0], "o", mfc="white", mec=color, ms=4, zorder=4)
            ax.plot(path["x_m"].iloc[-1], path["y_m"].iloc[-1], "s", color=color, ms=4, zorder=4)
            if not served.empty:
                ax.plot(served["mu_x_m"].mean(), served["mu_y_m"].mean(), "X", mfc=color, mec="k", mew=0.6, ms=7,
                        zorder=5)
        handles, labels = ax.get_legend_handles_labels()
        from matplotlib.lines import Line2D

        handles += [Line2D([], [], ls="", marker="o", mfc="white", mec="k", ms=4),
                    Line2D([], [], ls="", marker="s", color="k", ms=4),
                    Line2D([], [], ls="", marker="X", mfc="white", mec="k", mew=0.6, ms=7),
                    Line2D([], [], ls="", marker="o", color="0.4", ms=2.5, alpha=0.6)]
        labels += ["after slot 0", "end", "cluster centroid", "MU"]
        ax.legend(handles, labels, ncols=4, loc="lower center", bbox_to_anchor=(0.5, 1.0), columnspacing=0.8,
                  handlelength=1.2, handletextpad=0.4)
        ax.set_xlim(0, area)
        ax.set_ylim(0, area)
        ax.set_aspect("equal")
        ax.set_xlabel("$x$ (m)")
        ax.set_ylabel("$y$ (m)")
        ax.text(0.99, 0.01, f"{style.method_label(method)}, episode {episode}, {uav['slot'].nunique()} slots",
                transform=ax.transAxes, ha="right", va="bottom", fontsize=6.5, color="0.3")
        return style.save(fig, out_dir, name)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("source", type=Path, help="evaluation folder, run folder or trace folder")
    parser.add_argument("--episode", type=int, default=0, help="evaluation episode (trace 'scenario', default 0)")
    parser.add_argument("--method", default="rmappo", help="method whose trace to read in an evaluation folder")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    args = parser.parse_args(argv)
    for path in plot_trajectories(args.source, args.out, episode=args.episode, method=args.method):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
