"""Fig. 12: utility over the slots with the learned α (RMAPPO) against fixed α = 0.3, 0.5, 0.7.

    python -m plots.fig12_alpha_utility EVAL_DIR [--out plots/out]

Reads ``per_slot.csv``; prints the improvement of RMAPPO over each fixed α as a cost ratio
(c_fixed − c_rmappo) / c_fixed of the mean cost per slot (the paper reports 30.45 / 13.97 / 5.22 %).
"""
from __future__ import annotations

import argparse
from pathlib import Path

from plots import style
from plots.data import DEFAULT_OUT, ci95, per_slot_curves, read_per_slot
from plots.fig08_utility import draw_curves, episodes_note

REFERENCE = "rmappo"


def fixed_alpha_methods(per_slot) -> list[str]:
    return sorted((m for m in set(per_slot["method"]) if m.startswith("fixed_alpha_")),
                  key=lambda m: float(m[len("fixed_alpha_"):]))


def alpha_improvements(per_slot, reference: str = REFERENCE) -> dict[str, dict[str, float]]:
    """Per fixed-α method: mean costs per slot and (c_fixed − c_ref) / c_fixed, over every slot of every
    evaluated episode and run; also the 95 % CI of the ratio over paired episodes (same seed and episode
    index, the runs of a method averaged) when both methods have several."""
    ref = per_slot[per_slot["method"] == reference]
    if ref.empty:
        raise ValueError(f"'{reference}' is not in per_slot.csv")
    ref_cost = float(ref["cost"].mean())
    ref_ep = ref.groupby(["eval_seed", "episode"])["cost"].mean()
    out = {}
    for method in fixed_alpha_methods(per_slot):
        rows = per_slot[per_slot["method"] == method]
        cost = float(rows["cost"].mean())
        paired = (rows.groupby(["eval_seed", "episode"])["cost"].mean().to_frame("fixed")
                  .join(ref_ep.rename("ref"), how="inner"))
        _, half, _ = ci95(((paired["fixed"] - paired["ref"]) / paired["fixed"]).to_numpy())
        out[method] = {"cost_fixed": cost, "cost_reference": ref_cost, "improvement": (cost - ref_cost) / cost,
                       "ci95_paired": float(half), "episodes": len(paired)}
    return out


def plot_alpha_utility(eval_dir, out_dir=DEFAULT_OUT, name: str = "fig12_alpha_utility",
                       verbose: bool = True) -> list[Path]:
    """Utility over the slots of RMAPPO and the fixed-α runs; prints the cost-ratio improvements."""
    import matplotlib.pyplot as plt

    per_slot = read_per_slot(eval_dir)
    fixed = fixed_alpha_methods(per_slot)
    if not fixed:
        raise ValueError(f"no fixed_alpha_* method in {Path(eval_dir) / 'per_slot.csv'}")
    methods = [REFERENCE] + fixed
    curves = per_slot_curves(per_slot, "utility", methods)
    if verbose:
        for method, row in alpha_improvements(per_slot).items():
            print(f"RMAPPO vs {method}: cost {row['cost_reference']:.4g} vs {row['cost_fixed']:.4g} per slot, "
                  f"improvement {100 * row['improvement']:.2f} % (paired ± {100 * row['ci95_paired']:.2f} %, "
                  f"{row['episodes']} episodes)")
    with style.context():
        fig, ax = plt.subplots()
        draw_curves(ax, curves, methods)
        ax.set_xlabel("time slot $n$")
        ax.set_ylabel("utility $-\\Sigma_v c_v$ per slot")
        ax.legend(ncols=3, loc="lower center", bbox_to_anchor=(0.5, 1.0), columnspacing=1.0, handlelength=1.8,
                  title=f"mean ± 95 % CI over episodes ({episodes_note(curves)})", title_fontsize=6.5)
        return style.save(fig, out_dir, name)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("eval_dir", type=Path, help="evaluation folder of evaluate.py (with fixed_alpha_* runs)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    args = parser.parse_args(argv)
    for path in plot_alpha_utility(args.eval_dir, args.out):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
