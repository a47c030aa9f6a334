"""Fig. 8: network utility over the slots, RMAPPO against the benchmarks.

    python -m plots.fig08_utility EVAL_DIR [--methods rmappo gmappo ...] [--out plots/out]

Reads ``per_slot.csv`` of ``evaluate.py``; each curve is the mean over the evaluated episodes (and the
training runs pooled into the method) with its 95 % CI band. Utility = −Σ_v c_v per slot.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from plots import style
from plots.data import DEFAULT_OUT, per_slot_curves, read_per_slot

METHODS = ("rmappo", "gmappo", "fairness_all", "fairness_w", "fairness_p", "optimization")


def draw_curves(ax, curves, methods) -> None:
    """Mean ± 95 % CI band of each method's per-slot curve (``per_slot_curves`` output)."""
    for method in methods:
        if method not in curves:
            continue
        slots, mean, half, n = curves[method]
        color = style.method_color(method)
        z = 3 if method == "rmappo" else 2
        ax.plot(slots, mean, color=color, ls=style.method_style(method), label=style.method_label(method), zorder=z)
        if n > 1:
            ax.fill_between(slots, mean - half, mean + half, color=color, alpha=style.BAND_ALPHA, lw=0, zorder=1)


def episodes_note(curves) -> str:
    """'n = 4' or 'n = 2–4': episodes (× runs) behind each curve."""
    n = sorted({curves[m][3] for m in curves})
    return f"n = {n[0]}" if len(n) == 1 else f"n = {n[0]}–{n[-1]}"


def plot_utility(eval_dir, out_dir=DEFAULT_OUT, methods=METHODS, metric: str = "utility",
                 name: str = "fig08_utility") -> list[Path]:
    """Utility (or another per-slot ``metric``) over the slots for ``methods`` present in ``per_slot.csv``."""
    import matplotlib.pyplot as plt

    per_slot = read_per_slot(eval_dir)
    curves = per_slot_curves(per_slot, metric, [m for m in methods if m in set(per_slot["method"])])
    if not curves:
        raise ValueError(f"none of {', '.join(methods)} is in {Path(eval_dir) / 'per_slot.csv'}")
    with style.context():
        fig, ax = plt.subplots()
        draw_curves(ax, curves, methods)
        ax.set_xlabel("time slot $n$")
        ax.set_ylabel("utility $-\\Sigma_v c_v$ per slot" if metric == "utility" else metric)
        ax.legend(ncols=3, loc="lower center", bbox_to_anchor=(0.5, 1.0), columnspacing=1.0, handlelength=1.8,
                  title=f"mean ± 95 % CI over episodes ({episodes_note(curves)})", title_fontsize=6.5)
        return style.save(fig, out_dir, name)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("eval_dir", type=Path, help="evaluation folder of evaluate.py")
    parser.add_argument("--methods", nargs="+", default=list(METHODS), help="methods to draw (those present)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    args = parser.parse_args(argv)
    for path in plot_utility(args.eval_dir, args.out, methods=args.methods):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
