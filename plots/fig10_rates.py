"""Fig. 10: each MU's achievable uplink and downlink rate, RMAPPO against fair and random allocation.

    python -m plots.fig10_rates EVAL_DIR [--slot N] [--episode 0] [--uav V] [--same-geometry]

Default: each method's own evaluation trace (``traces/rmappo``, ``traces/fairness_all``, ``traces/random``:
the same episodes, so the same MUs, but each method flies its own trajectory). ``--same-geometry``
isolates the allocation instead: the fair (ω = 1/U_v, p = P_max/U_v) and random (Dirichlet(1) shares and
powers) allocations are evaluated with the rate formula on RMAPPO's positions, slot by slot.
Rates are those of one slot (``--slot``) or the mean over the episode's slots. Prints the improvement
(R̄_rmappo − R̄_other) / R̄_other of the mean rate over the drawn MUs (the paper: +3.53 % vs fair,
+19.74 % vs random).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from plots import style
from plots.data import DEFAULT_OUT, read_trace, select_episode

REFERENCE = "rmappo"
TRACE_METHODS = ("fairness_all", "random")
LABELS = {"fair_alloc": "fair allocation", "random_alloc": "random allocation"}


def _select(mu, episode, slot, uav):
    mu = select_episode(mu, episode)
    if slot is not None:
        mu = mu[mu["slot"] == slot]
        if mu.empty:
            raise ValueError(f"slot {slot} is not in the trace")
    if uav is not None:
        mu = mu[mu["uav"] == uav]
        if mu.empty:
            raise ValueError(f"UAV {uav} serves no MU in the selected rows")
    return mu


def _same_geometry(mu, params, seed: int):
    """Rows of ``mu`` with the rates of the fair and random allocations on the same positions: the budget
    fractions are those of the baselines themselves (:meth:`thz_uav.baselines.BaselinePolicy.shares`, per
    slot and UAV over the MUs it serves; random: one Dirichlet(1) draw per resource)."""
    from thz_uav.baselines import BaselinePolicy
    from thz_uav.channel import thz_rate_bps

    ch = params.channel
    link = dict(gain_ref_lin=ch.gain_ref_lin, absorption_per_m=ch.absorption_per_m, noise_w_per_hz=ch.noise_w_per_hz)
    groups = mu.groupby(["scenario", "slot", "uav"]).ngroup().to_numpy()
    position = mu.groupby(groups).cumcount().to_numpy()  # the row's place among its UAV's MUs in that slot
    mask = np.zeros((groups.max() + 1, position.max() + 1), dtype=bool)
    mask[groups, position] = True
    d = mu["distance_m"].to_numpy()
    out = {}
    for name, allocation in (("fair_alloc", "fair"), ("random_alloc", "random")):
        policy = BaselinePolicy(params, ("w_ul", "w_dl", "power"), allocation=allocation, seed=seed)
        w_ul, w_dl, frac_p = (policy.shares(mask)[groups, position] for _ in range(3))
        out[name] = mu.assign(
            rate_ul_bps=thz_rate_bps(w_ul, ch.bandwidth_ul_hz, np.full(len(mu), ch.power_ul_w), d, **link),
            rate_dl_bps=thz_rate_bps(w_dl, ch.bandwidth_dl_hz, frac_p * ch.power_dl_max_w, d, **link))
    return out


def rate_table(eval_dir, episode: int = 0, slot: int | None = None, uav: int | None = None,
               same_geometry: bool = False, seed: int = 0):
    """Per MU (rows, sorted by RMAPPO's mean distance): columns ``(series, 'ul'|'dl')`` in bit/s, the rate
    in ``slot`` or averaged over the slots; series = rmappo and fairness_all / random (or fair_alloc / random_alloc)."""
    import pandas as pd

    ref, _, folder = read_trace(eval_dir, REFERENCE)
    ref = _select(ref, episode, slot, uav)
    if same_geometry:
        from thz_uav.trace import read_params

        series = {REFERENCE: ref, **_same_geometry(ref, read_params(folder), seed)}
    else:
        series = {REFERENCE: ref}
        for method in TRACE_METHODS:
            try:
                other, _, _ = read_trace(eval_dir, method)
            except FileNotFoundError:
                continue
            other = select_episode(other, episode)
            other = other[other["slot"] == slot] if slot is not None else other
            series[method] = other[other["mu"].isin(ref["mu"].unique())]
        if len(series) == 1:
            raise FileNotFoundError(f"no trace of {' or '.join(TRACE_METHODS)} in {eval_dir}; use same_geometry=True")
    columns = {}
    for name, rows in series.items():
        means = rows.groupby("mu")[["rate_ul_bps", "rate_dl_bps"]].mean()
        columns[(name, "ul")], columns[(name, "dl")] = means["rate_ul_bps"], means["rate_dl_bps"]
    table = pd.DataFrame(columns).dropna()
    order = ref.groupby("mu")["distance_m"].mean().reindex(table.index).sort_values().index
    return table.loc[order].assign(distance_m=ref.groupby("mu")["distance_m"].mean().reindex(order))


def series_names(table) -> list[str]:
    """The rate series of a :func:`rate_table` (rmappo first)."""
    return [n for n in dict.fromkeys(c[0] for c in table.columns) if n != "distance_m"]


def rate_improvements(table) -> dict[str, dict[str, float]]:
    """Per compared series: (R̄_rmappo − R̄_other) / R̄_other of the mean over the MUs, uplink, downlink and
    their sum."""
    out = {}
    for name in series_names(table):
        if name == REFERENCE:
            continue
        row = {}
        for link in ("ul", "dl"):
            ours, other = table[(REFERENCE, link)].mean(), table[(name, link)].mean()
            row[link] = float((ours - other) / other)
        ours = table[(REFERENCE, "ul")].mean() + table[(REFERENCE, "dl")].mean()
        other = table[(name, "ul")].mean() + table[(name, "dl")].mean()
        row["ul+dl"] = float((ours - other) / other)
        out[name] = row
    return out


def plot_rates(eval_dir, out_dir=DEFAULT_OUT, episode: int = 0, slot: int | None = None, uav: int | None = None,
               same_geometry: bool = False, seed: int = 0, name: str | None = None, verbose: bool = True) -> list[Path]:
    """Per-MU uplink (top) and downlink (bottom) rates; prints the mean improvements."""
    import matplotlib.pyplot as plt

    table = rate_table(eval_dir, episode, slot, uav, same_geometry, seed)
    improvements = rate_improvements(table)
    where = f"slot {slot}" if slot is not None else "mean over slots"
    if verbose:
        for other, row in improvements.items():
            print(f"RMAPPO vs {LABELS.get(other, other)} ({where}, {len(table)} MUs"
                  f"{', same geometry' if same_geometry else ''}): uplink {100 * row['ul']:+.2f} %, "
                  f"downlink {100 * row['dl']:+.2f} %, UL+DL {100 * row['ul+dl']:+.2f} %")
    series = series_names(table)
    markers = {REFERENCE: "o", "fairness_all": "s", "fair_alloc": "s", "random": "^", "random_alloc": "^"}
    colors = {"fair_alloc": style.method_color("fairness_all"), "random_alloc": style.method_color("random")}
    x = np.arange(len(table))
    with style.context():
        fig, axes = plt.subplots(2, 1, sharex=True, figsize=(style.COLUMN_IN, 3.0))
        for ax, link, title in zip(axes, ("ul", "dl"), ("uplink", "downlink")):
            for s in series:
                label = style.method_label(s) if s not in LABELS else LABELS[s]
                ax.plot(x, table[(s, link)] / 1e9, marker=markers.get(s, "o"), ms=2.8, lw=0.8,
                        color=colors.get(s, style.method_color(s)), label=label)
            ax.set_ylabel(f"{title} rate (Gbit/s)")
        axes[0].legend(ncols=3, loc="lower center", bbox_to_anchor=(0.5, 1.0), columnspacing=1.0)
        if len(table) <= 25:
            axes[1].set_xticks(x, [str(u) for u in table.index], rotation=90, fontsize=6.5)
        axes[1].set_xlabel("MU (sorted by distance to its RMAPPO UAV)" if len(table) <= 25 else
                           "MU rank by distance to its RMAPPO UAV")
        scope = f"UAV {uav}" if uav is not None else "all UAVs"
        fig.suptitle(f"episode {episode}, {scope}, {where}"
                     f"{', allocations on RMAPPO positions' if same_geometry else ''}", fontsize=7, y=1.0)
        fig.align_ylabels(axes)
        default = "fig10_rates_same_geometry" if same_geometry else "fig10_rates"
        return style.save(fig, out_dir, name or default)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("eval_dir", type=Path, help="evaluation folder of evaluate.py (traces of rmappo, "
                                                    "fairness_all, random)")
    parser.add_argument("--episode", type=int, default=0, help="evaluation episode (trace 'scenario', default 0)")
    parser.add_argument("--slot", type=int, help="one slot (default: the mean over the slots)")
    parser.add_argument("--uav", type=int, help="only this UAV's MUs (default: all)")
    parser.add_argument("--same-geometry", action="store_true",
                        help="fair and random allocations evaluated on RMAPPO's positions")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random allocation with --same-geometry")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    args = parser.parse_args(argv)
    for path in plot_rates(args.eval_dir, args.out, args.episode, args.slot, args.uav, args.same_geometry, args.seed):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
