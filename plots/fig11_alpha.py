"""Fig. 11: one MU's offloaded fraction α and its distance to the serving UAV over the slots.

    python -m plots.fig11_alpha EVAL_DIR|RUN_DIR|TRACE_DIR [--mu U] [--episode 0] [--method rmappo]
"""
from __future__ import annotations

import argparse
from pathlib import Path

from plots import style
from plots.data import DEFAULT_OUT, read_trace, select_episode


def plot_alpha(source, out_dir=DEFAULT_OUT, mu: int | None = None, episode: int = 0, method: str = "rmappo",
               name: str = "fig11_alpha") -> list[Path]:
    """α (left axis) and UAV-MU distance (right axis) of MU ``mu`` (default: the lowest index traced)."""
    import matplotlib.pyplot as plt

    rows, _, _ = read_trace(source, method)
    rows = select_episode(rows, episode)
    mu = int(rows["mu"].min()) if mu is None else int(mu)
    rows = rows[rows["mu"] == mu].sort_values("slot")
    if rows.empty:
        raise ValueError(f"MU {mu} is not in episode {episode} of the trace")
    with style.context():
        fig, ax = plt.subplots()
        line_a = ax.plot(rows["slot"], rows["alpha"], color=style.agent_color("alpha"), marker="o", ms=2.5,
                         label=r"offloaded fraction $\alpha$")
        ax.set_xlabel("time slot $n$")
        ax.set_ylabel(r"$\alpha$ (offloaded fraction)")
        ax.set_ylim(-0.03, 1.03)
        twin = ax.twinx()
        line_d = twin.plot(rows["slot"], rows["distance_m"], color="k", ls="--", label="UAV–MU distance $d$")
        twin.set_ylabel("distance $d$ (m)")
        twin.grid(False)
        lines = line_a + line_d
        ax.legend(lines, [line.get_label() for line in lines], loc="best")
        uavs = sorted(rows["uav"].unique())
        ax.set_title(f"{style.method_label(method)}, MU {mu} (UAV {', '.join(map(str, uavs))}), episode {episode}",
                     fontsize=7)
        return style.save(fig, out_dir, name)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("source", type=Path, help="evaluation folder, run folder or trace folder")
    parser.add_argument("--mu", type=int, help="global MU index (default: the lowest in the trace)")
    parser.add_argument("--episode", type=int, default=0, help="evaluation episode (trace 'scenario', default 0)")
    parser.add_argument("--method", default="rmappo", help="method whose trace to read in an evaluation folder")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    args = parser.parse_args(argv)
    for path in plot_alpha(args.source, args.out, mu=args.mu, episode=args.episode, method=args.method):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
