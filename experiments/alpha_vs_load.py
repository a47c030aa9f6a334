"""Does a trained run's α follow its UAV's load, its MUs' tasks and distances? The share of offloading MUs,
learned against the optimisation reference's on the same slots, binned by the number of MUs the UAV serves, by
task size (quartiles) and by the MU's distance.

    python experiments/alpha_vs_load.py runs/suite_paper/uniform_nearest__s0 [--episodes 2] [--seed 40000]

For every slot of the evaluation episodes the learned policy acts and the core steps; on the same slot (the
learned positions, the same tasks) the reference solves the allocation. Printed per bin of n (MUs of the UAV):
UAV-slots, the learned offloading share, the reference's, and the MU cost per MU under the learned and the
reference allocation; then the offloading shares and the agreement per task quartile and per distance bin.
Writes nothing.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from agents.evaluation import run_slots  # noqa: E402
from thz_uav.reference import OptimizationReference, slot_cost  # noqa: E402


def alpha_against_reference(run: Path, episodes: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The run's slots with the reference solved on each: per UAV-slot (MUs n, offloading MUs learned and
    reference, MU cost learned and reference), and per MU-slot (task bits, distance, α learned and reference)."""
    ref, rows, per_mu = None, [], []
    for p, r in run_slots(run, episodes, seed):
        ref = ref or OptimizationReference(p)
        m = r.mu_mask
        sol = ref.solve_slot(r.distance_m, r.task_bits, m)
        learned = slot_cost(p, r.distance_m, r.task_bits, m, r.w_ul, r.w_dl, r.p_dl_w, r.alpha)  # [K, V]
        rows.append(np.stack([m.sum(-1).ravel(), np.where(m, r.alpha > 0.5, 0).sum(-1).ravel(),
                              np.where(m, sol["alpha"] > 0.5, 0).sum(-1).ravel(), learned.ravel(),
                              sol["cost"].ravel()], axis=1))
        per_mu.append(np.stack([r.task_bits[m], r.distance_m[m], r.alpha[m] > 0.5, sol["alpha"][m] > 0.5], axis=1))
    return np.concatenate(rows), np.concatenate(per_mu)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path)
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--seed", type=int, default=40000)
    parser.add_argument("--bins", type=int, nargs="+", default=[0, 6, 11, 16, 21, 26, 36, 51, 1025],
                        help="bin edges of n (MUs per UAV), left-closed")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    data, mu = alpha_against_reference(args.run, args.episodes, args.seed)
    print(f"{args.run}: {args.episodes} episodes, seed {args.seed}; {len(data)} UAV-slots")
    print(f"{'MUs n':>9} {'UAV-slots':>10} {'offload learned':>16} {'reference':>10} {'cost/MU learned':>16} {'reference':>10}")
    edges = args.bins
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (data[:, 0] >= lo) & (data[:, 0] < hi) & (data[:, 0] > 0)
        if not sel.any():
            continue
        d = data[sel]
        mus = d[:, 0].sum()
        print(f"{f'{lo}-{hi - 1}':>9} {int(sel.sum()):>10} {d[:, 1].sum() / mus:>16.3f} {d[:, 2].sum() / mus:>10.3f} "
              f"{d[:, 3].sum() / mus:>16.4f} {d[:, 4].sum() / mus:>10.4f}")
    task, dist, learned, reference = mu.T
    print(f"{'':>17} {'MU-slots':>9} {'offload learned':>16} {'reference':>10} {'agreement':>10}")
    q = np.quantile(task, [0.0, 0.25, 0.5, 0.75, 1.0])
    bins = [(f"task {lo / 1e9:.2f}-{hi / 1e9:.2f} Gbit", (task >= lo) & (task <= hi)) for lo, hi in zip(q[:-1], q[1:])]
    d_edges = [0, 60, 100, 150, 200, 300, np.inf]
    bins += [(f"distance {lo:.0f}-{hi:.0f} m", (dist >= lo) & (dist < hi)) for lo, hi in zip(d_edges[:-1], d_edges[1:])]
    for label, sel in bins:
        if sel.any():
            print(f"{label:>17} {int(sel.sum()):>9} {learned[sel].mean():>16.3f} {reference[sel].mean():>10.3f} "
                  f"{(learned[sel] == reference[sel]).mean():>10.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
