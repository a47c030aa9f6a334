"""Ours: the dynamic network. Utility against the MU arrival rate and against the MU speed.

    python -m plots.fig_churn churn.csv [--out plots/out]

churn.csv (``reproduce.py``'s churn study) has the columns ``study`` (``arrival_rate`` or ``mu_speed``),
``value``, ``method``, ``utility_mean``, ``utility_ci95``, ``cost_per_mu_mean`` and ``cost_per_mu_ci95`` (one row
per study point and method). The network holds a different number of MUs at each arrival rate, so the arrival-rate
figure shows the utility per MU in the network (served, or blocked and computing locally) and slot.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from plots import style
from plots.data import DEFAULT_OUT
from plots.fig_generalisation import read_csv_columns

COLUMNS = ("study", "value", "method", "utility_mean", "utility_ci95", "cost_per_mu_mean", "cost_per_mu_ci95")
PANELS = (("arrival_rate", "arrival rate $\\lambda$ [MUs per slot]", "fig_churn_arrivals"),
          ("mu_speed", "MU mean speed (Gauss–Markov) [m/s]", "fig_churn_speed"))


def plot_churn(csv_path, out_dir=DEFAULT_OUT) -> list[Path]:
    """Two figures: utility per MU in the network against λ, and utility per slot against the MU speed (mean ±
    95 % CI over episodes)."""
    import matplotlib.pyplot as plt

    table = read_csv_columns(csv_path, COLUMNS)
    written = []
    for study, xlabel, name in PANELS:
        rows_study = table[table["study"] == study]
        if rows_study.empty:
            continue
        per_mu = study == "arrival_rate"
        with style.context():
            fig, ax = plt.subplots()
            for method in style.sort_methods(rows_study["method"]):
                rows = rows_study[rows_study["method"] == method].sort_values("value")
                mean, ci = ((-rows["cost_per_mu_mean"], rows["cost_per_mu_ci95"]) if per_mu
                            else (rows["utility_mean"], rows["utility_ci95"]))
                ax.errorbar(rows["value"], mean, yerr=ci,
                            color=style.method_color(method), ls=style.method_style(method), marker="o", ms=3,
                            capsize=2, elinewidth=0.7, label=style.method_label(method))
            ax.set_xlabel(xlabel)
            ax.set_ylabel("utility per MU in the network and slot" if per_mu else "utility $-\\Sigma_v c_v$ per slot")
            ax.legend(loc="best", fontsize=6.5, handlelength=1.8)
            written += style.save(fig, out_dir, name)
    if not written:
        raise ValueError(f"{csv_path} has no rows of the studies {', '.join(p[0] for p in PANELS)}")
    return written


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("csv", type=Path, help="CSV with columns " + ", ".join(COLUMNS))
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    args = parser.parse_args(argv)
    for path in plot_churn(args.csv, args.out):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
