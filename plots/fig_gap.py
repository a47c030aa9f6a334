"""Ours: each method's cost relative to the optimisation reference (the optimality gap), with 95 % CIs.

    python -m plots.fig_gap EVAL_DIR [--reference optimization] [--ci episodes|seeds] [--out plots/out]

Reads ``summary.csv`` of ``evaluate.py`` (mean cost per slot). Gap = (c_method − c_ref) / c_ref.
If the reference is absent the gap is taken relative to Fairness_All, and the title says so. The CI of
the ratio combines both methods' CIs by the delta method (treated as independent, which overstates it
under the common random numbers of the evaluation): ±(1/c_ref)·sqrt(h_m² + (c_m/c_ref)² h_ref²).
``--ci paired`` uses ``per_slot.csv`` instead: the 95 % CI of the per-episode ratio c_m / c_ref over the
shared evaluation episodes (each method's runs averaged per episode), the bar at its mean minus 1.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from plots import style
from plots.data import DEFAULT_OUT

FALLBACK = "fairness_all"


def cost_gaps(eval_dir, reference: str = "optimization", ci: str = "episodes"):
    """(reference used, {method: (gap, ci95 half-width)}) from summary.csv, gaps as fractions."""
    import pandas as pd

    path = Path(eval_dir) / "summary.csv"
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing: is {eval_dir} an evaluation folder of evaluate.py?")
    table = pd.read_csv(path)
    cost = table[table["metric"] == "cost"].set_index("method")
    if cost.empty:
        raise ValueError(f"{path} has no 'cost' rows")
    if reference not in cost.index:
        if FALLBACK not in cost.index:
            raise ValueError(f"neither {reference} nor {FALLBACK} is in {path}")
        reference = FALLBACK
    c_ref = float(cost.loc[reference, "mean"])
    gaps = {}
    if ci == "paired":
        from plots.data import ci95, read_per_slot

        per_slot = read_per_slot(eval_dir)
        episodes = per_slot.groupby(["method", "eval_seed", "episode"])["cost"].mean()  # runs of a method averaged
        ref_ep = episodes.loc[reference]
    column = {"episodes": "ci95", "seeds": "ci95_seeds", "paired": "ci95"}[ci]
    h_ref = float(cost.loc[reference, column])
    for method in style.sort_methods(cost.index):
        if method == reference:
            continue
        c, h = float(cost.loc[method, "mean"]), float(cost.loc[method, column])
        if ci == "paired":
            ratio = (episodes.loc[method] / ref_ep).dropna().to_numpy()
            mean, half, _ = ci95(ratio)
            gaps[method] = (float(mean) - 1.0, float(half))
        else:
            gaps[method] = ((c - c_ref) / c_ref, float(np.hypot(h, c / c_ref * h_ref) / abs(c_ref)))
    return reference, gaps


def plot_gap(eval_dir, out_dir=DEFAULT_OUT, reference: str = "optimization", ci: str = "episodes",
             name: str = "fig_gap", verbose: bool = True) -> list[Path]:
    """Horizontal bars of the cost gap in % with CI whiskers; prints the gaps."""
    import matplotlib.pyplot as plt

    used, gaps = cost_gaps(eval_dir, reference, ci)
    if verbose:
        for method, (gap, half) in gaps.items():
            print(f"{method}: cost {100 * gap:+.2f} % ± {100 * half:.2f} % relative to {used}")
    methods = list(gaps)
    y = np.arange(len(methods))[::-1]
    with style.context():
        fig, ax = plt.subplots(figsize=(style.COLUMN_IN, 0.45 + 0.22 * max(len(methods), 2)))
        ax.barh(y, [100 * gaps[m][0] for m in methods], xerr=[100 * gaps[m][1] for m in methods],
                color=[style.method_color(m) for m in methods], height=0.65, capsize=2,
                error_kw={"elinewidth": 0.7, "capthick": 0.7})
        ax.axvline(0, color="k", lw=0.7)
        ax.set_yticks(y, [style.method_label(m) for m in methods])
        ax.grid(axis="y", visible=False)
        ax.set_xlabel(f"cost per slot relative to {style.method_label(used)} (%)")
        ci_note = {"episodes": "over episodes", "seeds": "over training runs", "paired": "paired over episodes"}[ci]
        if used == reference:
            ax.set_title(f"gap to {style.method_label(used)}, 95 % CI {ci_note}", fontsize=7)
        else:
            ax.set_title(f"no {reference} in summary.csv: relative to {style.method_label(used)}\n"
                         f"95 % CI {ci_note}", fontsize=7)
        return style.save(fig, out_dir, name)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("eval_dir", type=Path, help="evaluation folder of evaluate.py")
    parser.add_argument("--reference", default="optimization", help="reference method (default optimization)")
    parser.add_argument("--ci", choices=("episodes", "seeds", "paired"), default="episodes",
                        help="CI over episodes (ci95), training runs (ci95_seeds) or paired episodes (per_slot.csv)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    args = parser.parse_args(argv)
    for path in plot_gap(args.eval_dir, args.out, reference=args.reference, ci=args.ci):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
