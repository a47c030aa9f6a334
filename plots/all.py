"""Draw every figure there is data for.

    python -m plots.all --runs runs/rmappo__s* runs/gmappo__s0__* --eval runs/eval__2026... \\
        [--generalisation gen.csv] [--tradeoff tradeoff.csv] [--churn churn.csv] [--out plots/out]

Figures whose inputs are missing are skipped with the reason printed.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from plots.data import DEFAULT_OUT, run_method, trace_dir


def _trace_source(run_dirs, eval_dir):
    """Where to read RMAPPO's trace: the evaluation folder, else the first rmappo run folder's eval/."""
    candidates = ([eval_dir] if eval_dir is not None else []) + [r for r in run_dirs if run_method(r) == "rmappo"]
    for candidate in candidates:
        try:
            return trace_dir(candidate, "rmappo")
        except FileNotFoundError:
            continue
    raise FileNotFoundError("no RMAPPO trace (an evaluation folder with traces/rmappo or an rmappo run folder)")


def make_all(run_dirs=(), eval_dir=None, out_dir=DEFAULT_OUT, generalisation_csv=None, tradeoff_csv=None,
             verbose: bool = True, churn_csv=None) -> list[Path]:
    """Draw each figure whose inputs exist; returns the written files (PNG and PDF)."""
    from plots.fig06_rewards import plot_rewards
    from plots.fig07_violins import plot_violins
    from plots.fig08_utility import plot_utility
    from plots.fig09_allocation import plot_allocation
    from plots.fig10_rates import plot_rates
    from plots.fig11_alpha import plot_alpha
    from plots.fig12_alpha_utility import plot_alpha_utility
    from plots.fig13_trajectories import plot_trajectories
    from plots.fig_alpha_reference import alpha_pairs, plot_alpha_reference
    from plots.fig_churn import plot_churn
    from plots.fig_gap import plot_gap
    from plots.fig_generalisation import plot_generalisation
    from plots.fig_tradeoff import plot_tradeoff

    run_dirs = [Path(r) for r in run_dirs]
    eval_dir = Path(eval_dir) if eval_dir is not None else None
    trained = [r for r in run_dirs if (r / "history.csv").exists()]

    def need_eval():
        if eval_dir is None:
            raise FileNotFoundError("no evaluation folder given")
        return eval_dir

    def need_csv(path, what):
        if path is None or not Path(path).exists():
            raise FileNotFoundError(f"no {what} CSV given" if path is None else f"{path} does not exist")
        return path

    def need_runs():
        """Fig. 6 shows RMAPPO's five agents and GMAPPO's (the paper's encoder: concat pooling)."""
        from thz_uav.params import read_yaml

        runs = [r for r in trained if run_method(r) in ("rmappo", "gmappo")
                and read_yaml(r / "config.yaml").get("train", {}).get("pooling", "concat") == "concat"]
        if not runs:
            raise FileNotFoundError("no RMAPPO or GMAPPO run folder with history.csv given")
        return runs

    def need_rmappo_run():
        """The learned α per MU against the reference's: the first RMAPPO run (the paper preset's encoder)."""
        from thz_uav.params import read_yaml

        for r in trained:
            cfg = read_yaml(r / "config.yaml")
            if run_method(r) == "rmappo" and cfg.get("train", {}).get("pooling", "concat") == "concat" \
                    and (r / "models").is_dir():
                return r
        raise FileNotFoundError("no finished RMAPPO run folder (concat encoder) given")

    jobs = {
        "fig06_rewards": lambda: plot_rewards(need_runs(), out_dir),
        "fig06_rewards_cumulative": lambda: plot_rewards(need_runs(), out_dir, cumulative=True),
        "fig07_violins": lambda: plot_violins(_trace_source(run_dirs, eval_dir), out_dir),
        "fig08_utility": lambda: plot_utility(need_eval(), out_dir),
        "fig09_allocation": lambda: plot_allocation(_trace_source(run_dirs, eval_dir), out_dir),
        "fig10_rates": lambda: plot_rates(need_eval(), out_dir, verbose=verbose),
        "fig10_rates_same_geometry": lambda: plot_rates(need_eval(), out_dir, same_geometry=True, verbose=verbose),
        "fig11_alpha": lambda: plot_alpha(_trace_source(run_dirs, eval_dir), out_dir),
        "fig12_alpha_utility": lambda: plot_alpha_utility(need_eval(), out_dir, verbose=verbose),
        "fig13_trajectories": lambda: plot_trajectories(_trace_source(run_dirs, eval_dir), out_dir),
        "fig_gap": lambda: plot_gap(need_eval(), out_dir, verbose=verbose),
        "fig_generalisation": lambda: plot_generalisation(need_csv(generalisation_csv, "generalisation"), out_dir),
        "fig_tradeoff": lambda: plot_tradeoff(need_csv(tradeoff_csv, "trade-off"), out_dir),
        "fig_churn": lambda: plot_churn(need_csv(churn_csv, "churn"), out_dir),
        "fig_alpha_reference": lambda: plot_alpha_reference(alpha_pairs(need_rmappo_run(), episodes=3), out_dir),
    }
    written: list[Path] = []
    for name, job in jobs.items():
        try:
            paths = job()
        except (FileNotFoundError, ValueError) as exc:
            print(f"skipped {name}: {exc}")
            continue
        written += paths
        if verbose:
            print(f"wrote {', '.join(str(p) for p in paths)}")
    return written


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", nargs="*", type=Path, default=[], help="run folders of train.py")
    parser.add_argument("--eval", type=Path, help="evaluation folder of evaluate.py")
    parser.add_argument("--generalisation", type=Path, help="CSV: method, num_mus, utility_mean, utility_ci95")
    parser.add_argument("--tradeoff", type=Path, help="CSV: method, eta, energy_j_mean, delay_s_mean [+ *_ci95]")
    parser.add_argument("--churn", type=Path, help="CSV of reproduce.py's churn study (study, value, method, utility_*)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    args = parser.parse_args(argv)
    written = make_all(args.runs, args.eval, args.out, args.generalisation, args.tradeoff, churn_csv=args.churn)
    print(f"{len(written)} files in {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
