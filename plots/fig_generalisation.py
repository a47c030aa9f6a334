"""Ours: utility against the number of MUs (generalisation of policies trained at one U).

    python -m plots.fig_generalisation RESULTS.csv [--trained-mus 50] [--out plots/out]

RESULTS.csv has the columns ``method, num_mus, utility_mean, utility_ci95`` (one row per method and U).
"""
from __future__ import annotations

import argparse
from pathlib import Path

from plots import style
from plots.data import DEFAULT_OUT

COLUMNS = ("method", "num_mus", "utility_mean", "utility_ci95")


def read_csv_columns(path, columns):
    import pandas as pd

    table = pd.read_csv(path)
    missing = [c for c in columns if c not in table.columns]
    if missing:
        raise ValueError(f"{path} lacks the column(s) {', '.join(missing)} (has {', '.join(table.columns)})")
    return table


def plot_generalisation(csv_path, out_dir=DEFAULT_OUT, trained_mus: int | None = None,
                        name: str = "fig_generalisation") -> list[Path]:
    """Mean utility per slot ± 95 % CI against U for each method; a dotted line marks the training U."""
    import matplotlib.pyplot as plt

    table = read_csv_columns(csv_path, COLUMNS)
    with style.context():
        fig, ax = plt.subplots()
        for method in style.sort_methods(table["method"]):
            rows = table[table["method"] == method].sort_values("num_mus")
            color = style.method_color(method)
            ax.errorbar(rows["num_mus"], rows["utility_mean"], yerr=rows["utility_ci95"], color=color,
                        ls=style.method_style(method), marker="o", ms=3, capsize=2, elinewidth=0.7,
                        label=style.method_label(method))
        if trained_mus is not None:
            ax.axvline(trained_mus, color="0.4", ls=":", lw=0.9)
            ax.text(trained_mus, 0.02, " trained", transform=ax.get_xaxis_transform(), fontsize=6.5, color="0.3")
        ax.set_xlabel("number of MUs $U$")
        ax.set_ylabel("utility $-\\Sigma_v c_v$ per slot")
        ax.legend(ncols=3, loc="lower center", bbox_to_anchor=(0.5, 1.0), columnspacing=1.0, handlelength=1.8)
        return style.save(fig, out_dir, name)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("csv", type=Path, help="CSV with columns " + ", ".join(COLUMNS))
    parser.add_argument("--trained-mus", type=int, help="U the policies were trained with (marked)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    args = parser.parse_args(argv)
    for path in plot_generalisation(args.csv, args.out, trained_mus=args.trained_mus):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
