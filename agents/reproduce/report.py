"""``RESULTS.md``: our numbers beside each of the paper's claims, with 95 % confidence intervals."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from agents.reproduce.grid import BASELINES, BUDGETS
from agents.reproduce.jobs import Job, training_time_text
from agents.reproduce.studies import CHURN_REFERENCE

PAPER_CLAIMS = {
    "utility": "RMAPPO's network utility beats the benchmarks by 2.22 %, 15.55 % and 17.77 %",
    "rates": "MU rates beat fair and random allocation by 3.53 % and 19.74 %",
    "alpha": "optimised α beats fixed α = 0.3, 0.5, 0.7 by 30.45 %, 13.97 % and 5.22 %",
}


def _paired(per_slot, ours: str, other: str, metric: str, higher_is_better: bool):
    """Improvement of ``ours`` over ``other`` per evaluation episode (paired by common random numbers),
    averaged over training runs: mean and 95 % CI in %."""
    from agents.evaluation import mean_ci95

    def per_episode(method):
        df = per_slot[per_slot.method == method]
        return df.groupby(["eval_seed", "episode"])[metric].mean()

    a, b = per_episode(ours), per_episode(other)
    a, b = a.align(b, join="inner")
    if a.empty:
        return None
    if higher_is_better:
        values = 100 * (a.values - b.values) / np.abs(b.values)
    else:  # a cost: improvement is the relative reduction
        values = 100 * (b.values - a.values) / np.abs(b.values)
    return mean_ci95(values)


def _budget_steps(budget: str) -> str:
    steps = [o.split("=", 1)[1] for o in BUDGETS[budget]["overrides"] if o.startswith("train.total_steps=")]
    return f"{int(steps[0]):,}" if steps else "200,000"


def _fmt(result) -> str:
    if result is None:
        return "n/a"
    mean, half = result
    return f"{mean:+.2f} % ± {half:.2f}"


def write_results(out: Path, budget: str, seeds: int, eval_summary: dict, jobs: list[Job], figures: list[Path],
                  command: str, minutes: float) -> Path:
    """``RESULTS.md`` of a grid: every method, the paper's claims beside ours, what lies beyond the paper, the
    studies, the ablation, the figures and the jobs."""
    import pandas as pd

    per_slot = pd.read_csv(out / "eval" / "per_slot.csv")
    methods = eval_summary["methods"]
    lines = (_header_lines(budget, seeds, eval_summary, jobs, command, minutes, methods)
             + _claims_lines(per_slot) + _beyond_lines(out, per_slot, methods) + _convergence_lines(jobs)
             + _study_lines(out) + _ablation_lines() + _figure_and_job_lines(figures, jobs))
    path = out / "RESULTS.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _header_lines(budget, seeds, eval_summary, jobs, command, minutes, methods) -> list[str]:
    """The command, the evaluation, failed jobs and every method's table."""
    lines = [f"# Results ({budget} budget, {seeds} training seed(s))", "",
             f"Produced by `{command}` on a 2-core CPU machine (its last invocation took {minutes:.0f} minutes; "
             f"{training_time_text(jobs)}), "
             f"{_budget_steps(budget)} training steps per run (the paper: 200,000). "
             f"Evaluation: {eval_summary['episodes_per_seed']} episodes × seeds {eval_summary['seeds']}, the same "
             "episodes for every method (common random numbers). ± is a 95 % confidence half-width over "
             "episodes (paired differences for the improvements).", ""]
    failed = [j for j in jobs if not j.status.startswith("done")]
    if failed:
        lines += ["**Failed jobs:** " + ", ".join(f"{j.name} ({j.status})" for j in failed), ""]
    lines += ["## Every method, per slot", "",
              "| method | utility | energy [J] | delay [s] | UL rate [Gbit/s] | UL / DL QoS | violations (ω_ul, ω_dl, p, C14) |",
              "|---|---|---|---|---|---|---|"]
    for label, body in methods.items():
        v = [body[k]["mean"] for k in ("violation_w_ul", "violation_w_dl", "violation_power", "violation_separation")]
        lines.append(f"| {label} | {body['utility']['mean']:.3f} ± {body['utility']['ci95']:.3f}"
                     f"{' (seeds ± ' + format(body['utility']['ci95_seeds'], '.3f') + ')' if len(body['runs']) > 1 else ''}"
                     f" | {body['energy_j']['mean']:.1f} | {body['delay_s']['mean']:.3f} | "
                     f"{body['mean_rate_ul_bps']['mean'] / 1e9:.1f} | {body['qos_ul']['mean']:.2f} / {body['qos_dl']['mean']:.2f} | "
                     + " / ".join(f"{x:.2f}" for x in v) + " |")
    return lines


def _claims_lines(per_slot) -> list[str]:
    """The paper's claims of §V beside RMAPPO's paired improvements."""
    lines: list[str] = []
    lines += ["", "## The paper's claims beside ours", "",
              "| claim (paper §V) | paper | ours: RMAPPO's improvement | agrees? |", "|---|---|---|---|"]

    def row(claim, paper, ours_result, expect_positive=True):
        agrees = "n/a" if ours_result is None else (
            "yes" if (ours_result[0] - ours_result[1] > 0) == expect_positive and ours_result[0] - ours_result[1] > 0
            else ("no (CI spans 0)" if ours_result[0] - ours_result[1] <= 0 <= ours_result[0] + ours_result[1]
                  else "no"))
        lines.append(f"| {claim} | {paper} | {_fmt(ours_result)} | {agrees} |")

    for other in ("gmappo", "fairness_w", "fairness_p", "fairness_all"):
        row(f"utility vs {other}", "one of 2.22 / 15.55 / 17.77 %", _paired(per_slot, "rmappo", other, "cost", False))
    row("mean UL rate vs fair allocation (Fairness_All)", "+3.53 %", _paired(per_slot, "rmappo", "fairness_all", "mean_rate_ul_bps", True))
    row("mean UL rate vs random allocation", "+19.74 %", _paired(per_slot, "rmappo", "random", "mean_rate_ul_bps", True))
    for alpha, claim in (("0.3", "+30.45 %"), ("0.5", "+13.97 %"), ("0.7", "+5.22 %")):
        row(f"utility vs fixed α = {alpha}", claim, _paired(per_slot, "rmappo", f"fixed_alpha_{alpha}", "cost", False))
    return lines


def _beyond_lines(out, per_slot, methods) -> list[str]:
    """RMAPPO against the benchmarks beyond the paper, the gap to the reference and the power agent's ceiling."""
    lines: list[str] = []
    lines += ["", "Beyond the paper's benchmarks (RMAPPO's cost reduction, paired over the same episodes):", "",
              "| against | RMAPPO's cost reduction | RMAPPO ahead? |", "|---|---|---|"]
    for other, what in (("fairness_all_orbit", "Fairness_All flown on the economical orbit"),
                        ("random", "random allocation"), ("rmappo_opt", "the hybrid rmappo_opt (shares and powers solved)"),
                        ("optimization", "the optimisation reference (its flight optimised)"),
                        ("optimization_orbit", "the optimisation reference on the former orbit"),
                        ("optimization_hover", "the hovering optimisation reference")):
        result = _paired(per_slot, "rmappo", other, "cost", False)
        if result is not None:
            ahead = ("yes" if result[0] - result[1] > 0 else "no" if result[0] + result[1] < 0 else "level (CI spans 0)")
            lines.append(f"| {what} | {_fmt(result)} | {ahead} |")
    gap = _paired(per_slot, "optimization", "rmappo", "cost", False)
    if gap is None:
        gap_text = "not evaluated"
    elif gap[0] > 0:
        gap_text = (f"the reference's cost is {gap[0]:.2f} % ± {gap[1]:.2f} below RMAPPO's (the reference flies the "
                    "flight it optimised against the episode's cost, at the flight model's least-power speed where that "
                    "pays)")
    else:
        gap_text = (f"RMAPPO's cost is {-gap[0]:.2f} % ± {gap[1]:.2f} below the reference's")
    lines += ["", "## Beyond the paper", "",
              f"- **Gap to the optimisation reference** (its flight searched against the episode's cost, "
              f"`thz_uav/trajectory.py`; BCD over ω, p, α, c each slot): {gap_text}."]
    trace = out / "eval" / "traces" / "optimization" / "trace_mu.csv"
    if trace.exists() and "optimization" in methods:
        from agents.reproduce.studies import power_ceiling

        costs = power_ceiling(trace)
        total = methods["optimization"]["cost"]["mean"]
        equal, offloaders = (costs[k] - costs["reference"] for k in ("equal over all MUs", "equal over the offloaders"))
        versus = _paired(per_slot, "rmappo", "fairness_p", "cost", False)
        lines.append(
            f"- **What the power agent can gain at most** (`agents.reproduce.studies.power_ceiling` on the reference's "
            f"{costs['slots']:.0f} traced slots: its α and shares kept, its optimal downlink powers replaced, P1.1 "
            f"re-solved): Fairness_P's equal split costs {equal:+.4f} per slot ({100 * equal / total:+.3f} % of the "
            f"reference's cost), the equal split over the offloaders (the zero action of RMAPPO's power agent) "
            f"{offloaders:+.4f} ({100 * offloaders / total:+.3f} %). So no power allocation can put RMAPPO more than "
            f"{100 * equal / total:.2f} % ahead of Fairness_P"
            + (f", against a paired CI of ± {versus[1]:.2f} % between them: that comparison measures how well the "
               "other agents trained, not the power" if versus is not None else "") + ".")
    return lines


def _convergence_lines(jobs) -> list[str]:
    """RMAPPO's per-episode rewards, first 5 against last 5 training episodes."""
    lines: list[str] = []
    import pandas as pd

    hist = []
    for j in jobs:
        if j.name.startswith("rmappo__") and (j.run_dir / "history.csv").exists():
            hist.append(pd.read_csv(j.run_dir / "history.csv"))
    if hist:
        agents = [c.split("/")[0] for c in hist[0].columns if c.endswith("/reward")]
        finals = {a: np.mean([h[f"{a}/reward"].tail(5).mean() for h in hist]) for a in agents}
        firsts = {a: np.mean([h[f"{a}/reward"].head(5).mean() for h in hist]) for a in agents}
        best = max(finals, key=finals.get)
        lines.append("- **Convergence** (RMAPPO's per-episode reward, first 5 → last 5 training episodes, mean over "
                     "seeds): " + ", ".join(f"{a} {firsts[a]:.1f} → {finals[a]:.1f}" for a in agents)
                     + f". Largest final reward: **{best}** (paper: the trajectory agent). Rewards of agents differ "
                     "by their penalties, so this ordering says little about influence on utility.")
    return lines


def _study_lines(out) -> list[str]:
    """The generalisation, its loss and the dynamic-network studies, where they ran."""
    lines: list[str] = []
    import pandas as pd

    gen = out / "generalisation" / "generalisation.csv"
    if gen.exists():
        g = pd.read_csv(gen)
        lines += ["", "**Generalisation** (trained with U = 50, evaluated on other U without retraining; utility per slot):", "",
                  "| method | " + " | ".join(f"U = {u}" for u in sorted(g.num_mus.unique())) + " |",
                  "|---|" + "---|" * g.num_mus.nunique()]
        for label, body in g.groupby("method"):
            cells = {r.num_mus: f"{r.utility_mean:.2f} ± {r.utility_ci95:.2f}" for r in body.itertuples()}
            lines.append(f"| {label} | " + " | ".join(cells.get(u, "—") for u in sorted(g.num_mus.unique())) + " |")
    loss = out / "generalisation" / "generalisation_loss.csv"
    if loss.exists():
        g = pd.read_csv(loss)
        lines += ["", "**Generalisation loss** (a model evaluated at U against the same set encoder trained at U, on "
                  "the same episodes: its cost above the retrained one's, paired 95 % CI; `rmappo_mean` is trained at "
                  "U = 50, `rmappo_range` over U ∈ [20, 80]; our goal ≤ 3 % at every U):", "",
                  "| model | U | its utility | trained at U | loss | runs (model / at U) |", "|---|---|---|---|---|---|"]
        for r in g.sort_values(["method", "num_mus"]).itertuples():
            lines.append(f"| {r.method} | {r.num_mus} | {r.utility_model:.2f} | {r.utility_trained_at_u:.2f} | "
                         f"{r.loss_pct:+.2f} % ± {r.loss_ci95_pct:.2f} | {r.runs_model} / {r.runs_trained_at_u} |")
    churn = out / "churn" / "churn.csv"
    if churn.exists():
        c = pd.read_csv(churn)
        titles = {"arrival_rate": ("the MU arrival rate λ [MUs per slot]", "λ"),
                  "mu_speed": ("the MUs' mean speed [m/s] (Gauss–Markov)", "speed")}
        for study, body in c.groupby("study", sort=False):
            title, symbol = titles.get(study, (study, study))
            values = sorted(body.value.unique())
            lines += ["", f"**Dynamic network** (preset `dynamic`: arrivals, departures, Gauss–Markov MUs, handover) "
                      f"against {title}; utility per slot ± 95 % CI over episodes, in brackets the MUs served + the blocked ones "
                      f"still in the network (each computing locally, at its cost), and the utility per MU in the network:", "",
                      "| method | " + " | ".join(f"{symbol} = {v:g}" for v in values) + " |", "|---|" + "---|" * len(values)]
            for label, rows in body.groupby("method", sort=False):
                cells = {r.value: f"{r.utility_mean:.2f} ± {r.utility_ci95:.2f} ({r.served_mus_mean:.0f} + "
                                  f"{r.unserved_mus_mean:.1f}; {-r.cost_per_mu_mean:.3f} per MU)"
                         for r in rows.itertuples()}
                lines.append(f"| {label} | " + " | ".join(cells.get(v, "—") for v in values) + " |")
            if "vs_reference_pct" in body:
                learned = body[~body.method.isin(BASELINES)]
                lines += ["", f"Cost above `{CHURN_REFERENCE}` against {title}, paired over the same episodes "
                          "(95 % CI; negative: below it):", "",
                          "| method | " + " | ".join(f"{symbol} = {v:g}" for v in values) + " |",
                          "|---|" + "---|" * len(values)]
                for label, rows in learned.groupby("method", sort=False):
                    cells = {r.value: f"{r.vs_reference_pct:+.2f} % ± {r.vs_reference_ci95_pct:.2f}"
                             for r in rows.itertuples()}
                    lines.append(f"| {label} | " + " | ".join(cells.get(v, "—") for v in values) + " |")
    return lines


def _ablation_lines() -> list[str]:
    """The learning experiments' ablation, quoted with its source."""
    lines: list[str] = []
    import pandas as pd

    ablation = Path(__file__).resolve().parents[2] / "experiments" / "ablation.csv"
    if ablation.exists():  # measured by the learning experiments, not by this grid: quoted with their source
        a = pd.read_csv(ablation)
        lines += ["", "## Ablation: from the paper's setting to the orbit residual, lever by lever", "",
                  "From [experiments/EXPERIMENTS.md](../../experiments/EXPERIMENTS.md) (`experiments/ablation.csv`): "
                  "3 training seeds of 200,000 steps a row, the same 10 episodes (evaluation seed 10000), cost above the "
                  "optimisation reference on the orbit (`optimization_orbit`, the yardstick when these rows were "
                  "measured) with its 95 % CI over the episodes (negative: below it). Each row adds its lever to the "
                  "row above, except the last two (variants of HM). The levers since ORB (the move's frame and range, "
                  "the per-MU α credit, the MU count) are measured against `optimization` in the lab notebook.", "",
                  "| row | lever | utility | energy [J] | delay [s] | UL rate [Gbit/s] | "
                  "cost above `optimization_orbit` |",
                  "|---|---|---|---|---|---|---|"]
        for r in a.itertuples():
            rate = "—" if pd.isna(r.ul_rate_gbps) else f"{r.ul_rate_gbps:.1f}"
            lines.append(f"| {r.row} | {r.lever} | {r.utility:.2f} | {r.energy_j:.1f} | {r.delay_s:.2f} | {rate} | "
                         f"{r.gap_pct:+.2f} % ± {r.gap_ci95_pct:.2f} |")
    return lines


def _figure_and_job_lines(figures, jobs) -> list[str]:
    """The figures and every job's status."""
    lines: list[str] = []
    lines += ["", "## Figures", ""]
    for fig in figures:
        if fig.suffix == ".png":
            lines.append(f"![{fig.stem}](figures/{fig.name})")
    lines += ["", "## Runs", "", "| job | status | training seconds (all attempts) |", "|---|---|---|"]
    lines += [f"| {j.name} | {j.status} | " + ("—" if j.training_seconds is None else f"{j.training_seconds:.0f}")
              + " |" for j in jobs]
    return lines
