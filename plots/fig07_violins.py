"""Fig. 7: distribution over the slots of the allocated resources (violin plots), with the budgets.

    python -m plots.fig07_violins EVAL_DIR|RUN_DIR|TRACE_DIR [--method rmappo] [--out plots/out]

Left: uplink and downlink shares per MU (present MUs only) and per UAV (Σω), against Σω ≤ 1.
Right: downlink power per MU and per UAV (Σp) in dBm, against P_max. The values are the ones the
physics used (after the simulator scaled over-budget requests back to the budget).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from plots import style
from plots.data import DEFAULT_OUT, read_trace, trace_config


def _dbm(watts) -> np.ndarray:
    watts = np.asarray(watts, dtype=np.float64)
    return 10.0 * np.log10(watts[watts > 0] * 1e3)


def _violin(ax, data, positions, color):
    keep = [(d, p) for d, p in zip(data, positions) if len(d) > 0]
    if not keep:
        return
    parts = ax.violinplot([d for d, _ in keep], positions=[p for _, p in keep], widths=0.8,
                          showextrema=True, showmedians=True)
    for body in parts["bodies"]:
        body.set_facecolor(color)
        body.set_edgecolor(color)
        body.set_alpha(0.45)
    for key in ("cmaxes", "cmins", "cbars", "cmedians"):
        if key in parts:
            parts[key].set_color(color)
            parts[key].set_linewidth(0.8)


def plot_violins(source, out_dir=DEFAULT_OUT, method: str = "rmappo", name: str = "fig07_violins") -> list[Path]:
    """Violin plots of ω_ul, ω_dl, p per MU and their per-UAV sums over every traced slot."""
    import matplotlib.pyplot as plt

    mu, uav, folder = read_trace(source, method)
    cfg = trace_config(folder)
    p_max_w = float(cfg["channel"]["power_dl_max_w"])
    p_max_dbm = 10.0 * np.log10(p_max_w * 1e3)
    sums = mu.groupby(["episode", "scenario", "slot", "uav"])[["w_ul", "w_dl", "p_dl_w"]].sum()
    zero_power = int((mu["p_dl_w"] <= 0).sum())

    with style.context():
        fig, (ax_w, ax_p) = plt.subplots(1, 2, figsize=(style.COLUMN_IN, 2.3),
                                         gridspec_kw={"width_ratios": [2, 1.15]})
        _violin(ax_w, [mu["w_ul"].to_numpy(), mu["w_dl"].to_numpy()], [0, 1], style.agent_color("w_ul"))
        _violin(ax_w, [sums["w_ul"].to_numpy(), sums["w_dl"].to_numpy()], [2, 3], style.agent_color("move"))
        ax_w.axhline(1.0, color="0.35", lw=0.7, ls="--", zorder=0.5)
        ax_w.text(1.5, 1.01, r"budget $\Sigma\omega \leq 1$", ha="center", va="bottom", fontsize=7)
        ax_w.set_xticks([0, 1, 2, 3], [r"$\omega^\mathrm{ul}$", r"$\omega^\mathrm{dl}$",
                                       r"$\Sigma\omega^\mathrm{ul}$", r"$\Sigma\omega^\mathrm{dl}$"])
        ax_w.set_ylabel("bandwidth share (fraction of $B$)")
        ax_w.set_ylim(0, 1.12)
        ax_w.set_xlim(-0.6, 3.6)
        ax_w.grid(axis="x", visible=False)

        _violin(ax_p, [_dbm(mu["p_dl_w"])], [0], style.agent_color("power"))
        _violin(ax_p, [_dbm(sums["p_dl_w"])], [1], style.agent_color("move"))
        ax_p.axhline(p_max_dbm, color="0.35", lw=0.7, ls="--", zorder=0.5)
        ax_p.set_xticks([0, 1], ["$p$", r"$\Sigma p$"])
        ax_p.set_ylabel("downlink power (dBm)")
        ax_p.set_xlim(-0.6, 1.6)
        low, high = ax_p.get_ylim()
        ax_p.set_ylim(low, max(high, p_max_dbm + 0.16 * (p_max_dbm - low)))
        ax_p.text(0.5, p_max_dbm + 0.02 * (p_max_dbm - low), rf"$P_\mathrm{{max}}$ = {p_max_dbm:.0f} dBm",
                  ha="center", va="bottom", fontsize=7)
        ax_p.grid(axis="x", visible=False)
        n_slots = len(sums)
        note = f"{len(mu)} MU-slots, {n_slots} UAV-slots"
        if zero_power:
            note += f"; {zero_power} MU-slots with p = 0 not shown in dBm"
        budgets = (("excess_w_ul", r"$\omega^\mathrm{ul}$"), ("excess_w_dl", r"$\omega^\mathrm{dl}$"),
                   ("excess_power_w", "$p$"))
        over = [f"{label} {100 * (uav[col] > 0).mean():.0f} %" for col, label in budgets]
        fig.suptitle(f"{style.method_label(method)}: allocated resources ({note})\n"
                     f"over-budget requests (scaled back): {', '.join(over)}", fontsize=6.5)
        return style.save(fig, out_dir, name)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("source", type=Path, help="evaluation folder, run folder or trace folder")
    parser.add_argument("--method", default="rmappo", help="method whose trace to read in an evaluation folder")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    args = parser.parse_args(argv)
    for path in plot_violins(args.source, args.out, method=args.method):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
