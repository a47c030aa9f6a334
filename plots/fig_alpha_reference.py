"""Ours: the learned offloading decision per MU against the optimisation reference's, on the same slots.

    python -m plots.fig_alpha_reference RUN_DIR [--episodes 3] [--seed 10000] [--out results/figures]

The trained policy acts on seeded evaluation episodes; on every slot (the learned UAV positions after the
move, the same tasks) the optimisation reference solves the allocation. Left: the share of MUs that
offload against their distance to the UAV, learned and reference. Right: agreement of the two decisions
per distance bin, with the overall agreement rate in the title.
"""
from __future__ import annotations

import argparse
from pathlib import Path


import numpy as np

from plots import style
from plots.data import DEFAULT_OUT


def alpha_pairs(run_dir, episodes: int = 3, seed: int = 10_000) -> dict[str, np.ndarray]:
    """Per present MU-slot: ``distance_m``, ``alpha`` (learned), ``alpha_ref`` (the reference's on that slot)."""
    import torch

    from agents.evaluation import run_slots
    from thz_uav.reference import OptimizationReference

    torch.set_num_threads(1)
    out = {"distance_m": [], "alpha": [], "alpha_ref": []}
    ref = None
    for p, r in run_slots(run_dir, episodes, seed):
        ref = ref or OptimizationReference(p)
        sol = ref.solve_slot(r.distance_m, r.task_bits, r.mu_mask)
        m = r.mu_mask
        out["distance_m"].append(r.distance_m[m])
        out["alpha"].append(r.alpha[m])
        out["alpha_ref"].append(sol["alpha"][m])
    return {k: np.concatenate(v) for k, v in out.items()}


def plot_alpha_reference(pairs, out_dir=DEFAULT_OUT, name: str = "fig_alpha_reference", label: str = "RMAPPO"):
    import matplotlib.pyplot as plt

    d, a, ar = pairs["distance_m"], pairs["alpha"] > 0.5, pairs["alpha_ref"] > 0.5
    edges = np.quantile(d, np.linspace(0, 1, 11))
    centre = 0.5 * (edges[1:] + edges[:-1])
    which = np.clip(np.searchsorted(edges, d, side="right") - 1, 0, len(centre) - 1)
    share_l = np.array([a[which == i].mean() for i in range(len(centre))])
    share_r = np.array([ar[which == i].mean() for i in range(len(centre))])
    agree = np.array([(a == ar)[which == i].mean() for i in range(len(centre))])
    with style.context():
        fig, (ax, ax2) = plt.subplots(1, 2, figsize=(8.0, 3.2))
        ax.plot(centre, share_r, "k--o", ms=3, label="optimisation reference")
        ax.plot(centre, share_l, "-o", ms=3, color=style.agent_color("alpha"), label=label)
        ax.set_xlabel("UAV–MU distance $d$ (m)")
        ax.set_ylabel("share of MUs offloading ($\\alpha = 1$)")
        ax.set_ylim(-0.03, 1.03)
        ax.legend()
        ax2.bar(centre, agree, width=0.8 * np.diff(edges), color=style.agent_color("alpha"))
        ax2.set_xlabel("UAV–MU distance $d$ (m)")
        ax2.set_ylabel("agreement with the reference")
        ax2.set_ylim(0, 1.03)
        ax2.set_title(f"overall agreement {np.mean(a == ar):.1%} over {a.size} MU-slots", fontsize=9)
        return style.save(fig, out_dir, name)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path)
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--seed", type=int, default=10_000)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    for path in plot_alpha_reference(alpha_pairs(args.run, args.episodes, args.seed), args.out):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
