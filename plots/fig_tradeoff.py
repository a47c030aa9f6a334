"""Ours: energy against delay per slot as the weight η of the objective varies.

    python -m plots.fig_tradeoff RESULTS.csv [--out plots/out]

RESULTS.csv has the columns ``method, eta, energy_j_mean, delay_s_mean`` and optionally
``energy_j_ci95, delay_s_ci95`` (per slot: Σ_v E_v in J and Σ_v Σ_u T_u in s).
"""
from __future__ import annotations

import argparse
from pathlib import Path

from plots import style
from plots.data import DEFAULT_OUT
from plots.fig_generalisation import read_csv_columns

COLUMNS = ("method", "eta", "energy_j_mean", "delay_s_mean")


def plot_tradeoff(csv_path, out_dir=DEFAULT_OUT, annotate: bool = True, name: str = "fig_tradeoff") -> list[Path]:
    """One curve per method through its η points (labelled with η), error bars where CI columns exist."""
    import matplotlib.pyplot as plt

    table = read_csv_columns(csv_path, COLUMNS)
    with style.context():
        fig, ax = plt.subplots()
        for method in style.sort_methods(table["method"]):
            rows = table[table["method"] == method].sort_values("eta")
            color = style.method_color(method)
            ax.errorbar(rows["delay_s_mean"], rows["energy_j_mean"],
                        xerr=rows["delay_s_ci95"] if "delay_s_ci95" in rows else None,
                        yerr=rows["energy_j_ci95"] if "energy_j_ci95" in rows else None,
                        color=color, ls=style.method_style(method), marker="o", ms=3, capsize=1.5,
                        elinewidth=0.6, label=style.method_label(method))
            if annotate:
                for _, row in rows.iterrows():
                    ax.annotate(f"{row['eta']:g}", (row["delay_s_mean"], row["energy_j_mean"]), fontsize=6,
                                xytext=(3, 2), textcoords="offset points", color=color)
        ax.set_xlabel(r"delay per slot $\Sigma_v\Sigma_u T_{u,v}$ (s)")
        ax.set_ylabel(r"energy per slot $\Sigma_v E_v$ (J)")
        ax.set_title(r"points labelled with $\eta$", fontsize=7)
        ax.legend()
        return style.save(fig, out_dir, name)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("csv", type=Path, help="CSV with columns " + ", ".join(COLUMNS) + " [+ *_ci95]")
    parser.add_argument("--no-annotate", action="store_true", help="do not label the points with η")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    args = parser.parse_args(argv)
    for path in plot_tradeoff(args.csv, args.out, annotate=not args.no_annotate):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
