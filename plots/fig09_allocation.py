"""Fig. 9: resources allocated to each MU of one UAV in one slot, MUs sorted by distance.

    python -m plots.fig09_allocation EVAL_DIR|RUN_DIR|TRACE_DIR [--uav 0] [--slot N] [--episode 0]

Bars: uplink share ω_ul, downlink share ω_dl and downlink power p as a fraction of P_max (left axis);
the UAV-MU distance on the right axis.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from plots import style
from plots.data import DEFAULT_OUT, read_trace, select_episode, trace_config


def allocation_rows(source, uav: int = 0, slot: int | None = None, episode: int = 0, method: str = "rmappo"):
    """(rows of trace_mu.csv for that UAV, slot and episode sorted by distance, slot, P_max in W)."""
    mu, _, folder = read_trace(source, method)
    mu = select_episode(mu, episode)
    slot = int(mu["slot"].max()) if slot is None else int(slot)
    rows = mu[(mu["slot"] == slot) & (mu["uav"] == uav)].sort_values("distance_m")
    if rows.empty:
        raise ValueError(f"UAV {uav} serves no MU in slot {slot} of episode {episode} "
                         f"(UAVs {sorted(map(int, mu['uav'].unique()))}, "
                         f"slots {mu['slot'].min()}–{mu['slot'].max()})")
    return rows, slot, float(trace_config(folder)["channel"]["power_dl_max_w"])


def plot_allocation(source, out_dir=DEFAULT_OUT, uav: int = 0, slot: int | None = None, episode: int = 0,
                    method: str = "rmappo", name: str = "fig09_allocation") -> list[Path]:
    """Grouped bars of ω_ul, ω_dl, p / P_max per MU with the distance on a twin axis."""
    import matplotlib.pyplot as plt

    rows, slot, p_max_w = allocation_rows(source, uav, slot, episode, method)
    x = np.arange(len(rows))
    width = 0.27
    with style.context():
        fig, ax = plt.subplots(figsize=(style.COLUMN_IN, 2.3))
        ax.bar(x - width, rows["w_ul"], width, color=style.agent_color("w_ul"), label=r"$\omega^\mathrm{ul}$")
        ax.bar(x, rows["w_dl"], width, color=style.agent_color("w_dl"), label=r"$\omega^\mathrm{dl}$")
        ax.bar(x + width, rows["p_dl_w"] / p_max_w, width, color=style.agent_color("power"),
               label=r"$p / P_\mathrm{max}$")
        ax.axhline(1.0 / len(rows), color="0.3", ls=":", lw=0.9, label="$1/U_v$")
        ax.set_xlabel("MU index (sorted by distance)")
        ax.set_ylabel("share of the UAV's budget")
        ax.set_xticks(x, [str(u) for u in rows["mu"]], rotation=90 if len(rows) > 10 else 0, fontsize=6.5)
        ax.set_xlim(-0.6, len(rows) - 0.4)
        ax.grid(axis="x", visible=False)
        ax.set_ylim(0, 1.35 * max(rows["w_ul"].max(), rows["w_dl"].max(), (rows["p_dl_w"] / p_max_w).max(), 1e-9))
        twin = ax.twinx()
        twin.plot(x, rows["distance_m"], color="k", marker="o", ms=2.5, lw=0.9, label="$d$")
        twin.set_ylabel("UAV–MU distance $d$ (m)")
        twin.grid(False)
        low = rows["distance_m"].min()
        twin.set_ylim(0, 1.45 * rows["distance_m"].max() if low > 0 else None)
        handles, labels = ax.get_legend_handles_labels()
        order = [1, 2, 3, 0]  # bars first, then the equal-share line
        handles = [handles[i] for i in order] + twin.get_legend_handles_labels()[0]
        labels = [labels[i] for i in order] + twin.get_legend_handles_labels()[1]
        ax.legend(handles, labels, ncols=5, loc="upper left", columnspacing=0.7, handlelength=1.1,
                  handletextpad=0.4)
        ax.set_title(f"{style.method_label(method)}, UAV {uav}, slot {slot}, episode {episode}", fontsize=7)
        return style.save(fig, out_dir, name)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("source", type=Path, help="evaluation folder, run folder or trace folder")
    parser.add_argument("--uav", type=int, default=0, help="UAV index (default 0)")
    parser.add_argument("--slot", type=int, help="slot index (default: the last)")
    parser.add_argument("--episode", type=int, default=0, help="evaluation episode (trace 'scenario', default 0)")
    parser.add_argument("--method", default="rmappo", help="method whose trace to read in an evaluation folder")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    args = parser.parse_args(argv)
    for path in plot_allocation(args.source, args.out, uav=args.uav, slot=args.slot, episode=args.episode,
                                method=args.method):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
