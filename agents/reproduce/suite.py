"""The scenario suite of ``reproduce.py --suite``: the default RMAPPO trained on every scenario of ``suite.yaml``,
evaluated against the paper's baselines, the constant-speed yardsticks, the old and new optimisation references and
the lower bound, on the same episodes per scenario; ``results/suite/RESULTS.md``, ``summary.json`` and a figure."""
from __future__ import annotations

import importlib.resources
import json
import math
import time
from pathlib import Path

import numpy as np

from agents.reproduce.jobs import Job, training_time_text
from thz_uav import resources as registry
from thz_uav import views
from thz_uav.metrics import ci95
from thz_uav.params import Params, load_params, max_mus_any_uav, read_yaml

SUITE_FILE = Path(str(importlib.resources.files("agents.reproduce") / "suite.yaml"))
SUITE = read_yaml(SUITE_FILE)
SCENARIOS: dict[str, dict] = SUITE["scenarios"]
BUDGETS: dict[str, dict] = SUITE["budgets"]


def scenario_overrides(name: str, budget: str = "paper") -> tuple[str, list[str]]:
    """(preset, the scenario's simulator overrides, with M derived where it says so and the budget's own)."""
    spec = SCENARIOS[name]
    preset, overrides = spec.get("preset", "paper"), list(spec.get("overrides") or [])
    sim = [o for o in BUDGETS[budget]["overrides"] if not o.startswith(("train.", "eval."))]
    if spec.get("max_mus_per_uav") == "derived":
        scenario = load_params(preset, overrides + ["scenario.max_mus_per_uav=1024"]).scenario  # M: any that fits
        overrides.append(f"scenario.max_mus_per_uav={max(1, max_mus_any_uav(scenario))}")
    return preset, overrides + sim


def scenario_params(name: str, budget: str = "paper") -> Params:
    preset, overrides = scenario_overrides(name, budget)
    return load_params(preset, overrides)


def make_suite_jobs(budget: str, seeds: int, runs_root: Path, logs: Path, scenarios: list[str] | None = None) -> list[Job]:
    """One default-RMAPPO training job per scenario and seed: ``<scenario>__s<seed>`` under ``runs_root``."""
    unknown = sorted(set(scenarios or ()) - set(SCENARIOS))
    if unknown:
        raise ValueError(f"unknown suite scenario(s) {', '.join(unknown)}; the suite has {', '.join(SCENARIOS)}")
    jobs = []
    for name in SCENARIOS:
        if scenarios is not None and name not in scenarios:
            continue
        preset, overrides = scenario_overrides(name)
        train = BUDGETS[budget]["overrides"]
        for seed in range(seeds):
            job = f"{name}__s{seed}"
            args = ["--run-dir", str(runs_root / job), "--no-progress", "--config", preset]
            for o in overrides + train + [f"seed={seed}"]:
                args += ["--set", o]
            jobs.append(Job(job, args, runs_root / job, logs / f"{job}.log"))
    return jobs


# ---------------------------------------------------------------------------------------------
# The constant-speed yardsticks
# ---------------------------------------------------------------------------------------------

def constant_speed_flight(params: Params, speed_mps: float):
    """Today's orbit rule at one constant speed v: approach and circle the centroid at v, on the orbit's radius
    for v (v² / a, a = the acceleration limit or 5 m/s²; at least the chord)."""
    from thz_uav.mobility import ORBIT_ACCEL_MPS2
    from thz_uav.trajectory import FixedFlight, min_radius_m

    a = params.uav.accel_max_mps2 if params.uav.accel_max_mps2 > 0 else ORBIT_ACCEL_MPS2
    radius = max(speed_mps**2 / a, float(min_radius_m(speed_mps, params)))
    return FixedFlight(params, speed_mps, speed_mps, radius)


def constant_speed_agents(method: str, params: Params, speed_mps: float):
    """Agents of ``method`` (``fairness_all`` or ``optimization_orbit``) flown at one constant speed."""
    from agents.evaluation import fixed_predict
    from thz_uav.baselines import BaselinePolicy, FlightPolicy
    from thz_uav.reference import OptimizationReference

    flight = constant_speed_flight(params, speed_mps)
    if method == "fairness_all":
        allocated = registry.per_mu()
        return [(allocated, fixed_predict(BaselinePolicy(params, allocated))),
                (("move",), fixed_predict(FlightPolicy(params, flight)))]
    if method == "optimization_orbit":
        return [(views.RESOURCES, fixed_predict(OptimizationReference(params, trajectory="orbit", planner=flight)))]
    raise ValueError(f"no constant-speed variant of '{method}'")


def best_constant_speed(method: str, params: Params, episodes: int, seed: int) -> tuple[float, dict[float, float]]:
    """The speed of the grid {2, 4, ..., V_max} ∪ {v*} with the least mean cost on the tuning episodes."""
    from agents.evaluation import run_episodes
    from thz_uav.energy import economical_speed_mps

    v_max = params.uav.speed_max_mps
    grid = np.unique(np.concatenate([np.arange(2.0, v_max + 1e-9, 2.0), [v_max],
                                     [economical_speed_mps(params.uav, params.scenario.slot_s)]]))
    costs = {float(v): float(run_episodes(params, constant_speed_agents(method, params, v), episodes, seed)["cost"].mean())
             for v in grid}
    return min(costs, key=costs.get), costs


# ---------------------------------------------------------------------------------------------
# Evaluation of one scenario
# ---------------------------------------------------------------------------------------------

def _episode_means(per_slot: dict) -> dict[str, list[float]]:
    return {k: np.asarray(per_slot[k]).mean(axis=1).tolist() for k in ("cost", "e_fly_j", "delay_s", "energy_j")}


def evaluate_yardsticks(name: str, budget: str) -> dict:
    """Every non-learning method's per-episode means on the scenario's evaluation episodes (and the seconds each
    took, and the constant speeds chosen on the tuning episodes)."""
    from agents.evaluation import run_episodes

    params = scenario_params(name, budget)
    b = BUDGETS[budget]
    episodes, seed = b["eval_episodes"], SUITE["eval_seed"]
    tune = b.get("tune_episodes", SUITE["tune_episodes"])
    methods, seconds, speeds = {}, {}, {}
    for method in SUITE["baselines"]:
        methods[method], seconds[method] = evaluate_method(name, budget, method)
    for method in SUITE["constant_speed"]:
        speed, _ = best_constant_speed(method, params, tune, SUITE["tune_seed"])
        label = f"{method}_const"
        t0 = time.perf_counter()
        methods[label] = _episode_means(run_episodes(params, constant_speed_agents(method, params, speed), episodes, seed))
        seconds[label], speeds[label] = time.perf_counter() - t0, speed
    return {"scenario": name, "about": SCENARIOS[name].get("about", ""), "episodes": episodes, "seed": seed,
            "methods": methods, "seconds": seconds, "constant_speeds_mps": speeds}


def evaluate_method(name: str, budget: str, method: str) -> tuple[dict[str, list[float]], float]:
    """One baseline's per-episode means on the scenario's evaluation episodes, and the seconds it took."""
    from agents.evaluation import baseline_agents, run_episodes

    params = scenario_params(name, budget)
    b = BUDGETS[budget]
    t0 = time.perf_counter()
    means = _episode_means(run_episodes(params, baseline_agents(method, params), b["eval_episodes"], SUITE["eval_seed"]))
    return means, time.perf_counter() - t0


def evaluate_runs(name: str, budget: str, run_dirs: list[Path], alpha_polish: bool = False) -> dict | None:
    """The trained runs' per-episode means on the scenario's evaluation episodes, averaged over the runs (and each
    run's mean cost), or None without runs. ``alpha_polish``: with the learned α improved at decision time
    (:class:`agents.evaluation.DecisionPolish`)."""
    from agents.evaluation import load_run, run_episodes

    b = BUDGETS[budget]
    runs = []
    for run_dir in run_dirs:
        cfg, agents = load_run(run_dir)
        runs.append(_episode_means(run_episodes(cfg.params, agents, b["eval_episodes"], SUITE["eval_seed"],
                                                alpha_polish=alpha_polish)))
    if not runs:
        return None
    out = {k: np.mean([r[k] for r in runs], axis=0).tolist() for k in runs[0]}
    out["seeds_cost"] = [float(np.mean(r["cost"])) for r in runs]
    return out


def evaluate_bound(name: str, budget: str) -> list[float] | None:
    """The lower bound's per-episode mean cost per slot (:mod:`thz_uav.bound`), or None where it is not built."""
    try:
        from thz_uav.bound import episode_lower_bound
    except ImportError:
        return None
    b = BUDGETS[budget]
    bound = episode_lower_bound(scenario_params(name, budget), b["eval_episodes"], SUITE["eval_seed"])
    return np.asarray(bound).mean(axis=1).tolist()


# ---------------------------------------------------------------------------------------------
# The report
# ---------------------------------------------------------------------------------------------

PLANNER = "4 task draws"
"""How ``optimization`` plans its flight (:class:`thz_uav.trajectory.FlightPlanner`); a scenario cached under another
planner has that method alone evaluated again."""

FEASIBLE = ("optimization", "optimization_orbit", "optimization_hover", "optimization_orbit_const", "fairness_all",
            "fairness_all_orbit", "fairness_all_const", "random")
"""The non-learning methods (every one a feasible policy): the yardsticks RMAPPO is measured against."""


def paired_percent(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Mean and 95 % half-width of (a − b) / mean(b) over paired episodes, in %."""
    b = np.asarray(b)
    mean, half, _ = ci95((np.asarray(a) - b) / np.mean(b))
    return 100.0 * float(mean), 100.0 * float(half)


def stale_runs(scenario: str, budget: str, runs: list[str], digests: dict | None = None,
               configs: dict | None = None) -> list[str]:
    """The names of the ``runs`` (folders of the scenario's suite jobs) that the row's numbers no longer stand for:
    the run's configuration is not what the job gives today (trained under an earlier default), its run is not
    finished (retraining in place), or it is not the run that was evaluated (its :func:`run_digest` is not the cached
    one in ``digests``). A folder that is present is judged by its ``config.yaml``; one that is not (a fresh clone)
    by the configuration recorded when it was evaluated (``configs``), and is stale where none was recorded."""
    stale = []
    for run in map(Path, runs):
        if "__s" not in run.name:
            continue
        seed = int(run.name.rsplit("__s", 1)[1])
        job = next((j for j in make_suite_jobs(budget, seed + 1, run.parent, run.parent, [scenario])
                    if j.run_dir == run), None)
        if job is None:  # not a folder of this scenario's jobs
            stale.append(run.name)
            continue
        if not (run / "config.yaml").exists():
            if not job.gives((configs or {}).get(str(run))):
                stale.append(run.name)
            continue
        replaced = digests is not None and str(run) in digests and digests[str(run)] != run_digest(run)
        if not job.same_config or not (run / "eval" / "summary.json").exists() or replaced:
            stale.append(run.name)
    return stale


def run_configs(runs: list[str]) -> dict[str, dict]:
    """Each run folder's ``config.yaml`` as data, recorded with its evaluation so that a clone without the folders
    can still tell whether the row was trained under today's defaults (:func:`stale_runs`)."""
    return {run: read_yaml(Path(run) / "config.yaml") for run in runs}


def scenario_summary(result: dict) -> dict:
    """Means, brackets (above the bound; above the best feasible method) and RMAPPO against the best yardstick."""
    m = dict(result["methods"])
    for learned in ("rmappo", "rmappo_polish"):
        if result.get(learned):
            m[learned] = result[learned]
    bound = result.get("bound")
    means = {k: float(np.mean(v["cost"])) for k, v in m.items()}
    feasible = {k: v for k, v in means.items() if k in FEASIBLE}
    best = min(feasible, key=feasible.get)
    lb = None if bound is None else float(np.mean(bound))
    out = {"scenario": result["scenario"], "about": result["about"], "cost": means, "best_yardstick": best,
           "bound": lb, "constant_speeds_mps": result["constant_speeds_mps"], "seconds": result["seconds"],
           "above_bound_pct": {k: 100.0 * (v / lb - 1.0) for k, v in means.items()} if lb else None,
           "above_best_pct": {k: 100.0 * (v / feasible[best] - 1.0) for k, v in means.items()},
           "runs": result.get("runs", []), "optimization_planner": result.get("optimization_planner", PLANNER)}
    if "rmappo" in m:
        out["rmappo_vs_best"] = paired_percent(m["rmappo"]["cost"], m[best]["cost"])
        out["rmappo_vs_optimization"] = paired_percent(m["rmappo"]["cost"], m["optimization"]["cost"])
        out["rmappo_seed_costs"] = m["rmappo"]["seeds_cost"]
        out["rmappo_stale_runs"] = stale_runs(result["scenario"], result.get("budget", "paper"), out["runs"],
                                              result.get("run_digests"), result.get("run_configs"))
    if "rmappo_polish" in m:
        out["rmappo_polish_vs_best"] = paired_percent(m["rmappo_polish"]["cost"], m[best]["cost"])
        out["rmappo_polish_vs_rmappo"] = paired_percent(m["rmappo_polish"]["cost"], m["rmappo"]["cost"])
    return out


def write_suite_results(out: Path, summaries: list[dict], budget: str, command: str, minutes: float,
                        jobs: list[Job], timed: list[Job] | None = None) -> Path:
    """``RESULTS.md``, ``summary.json`` and ``suite.png`` into ``out``: ``jobs`` this invocation ran (the
    unfinished ones are named), ``timed`` the jobs of every row (their training time is stated; ``jobs`` when
    not given)."""
    timed = jobs if timed is None else timed
    out.mkdir(parents=True, exist_ok=True)
    seconds = [j.training_seconds for j in timed]
    (out / "summary.json").write_text(json.dumps({
        "budget": budget, "command": command, "minutes": minutes,
        "training_seconds": {j.name: t for j, t in zip(timed, seconds)}, "scenarios": summaries}, indent=2))
    figure = plot_suite(summaries, out / "suite.png")
    lines = _report_lines(summaries, budget, command, minutes, jobs, figure, timed)
    path = out / "RESULTS.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _cell(s: dict, method: str) -> str:
    if method not in s["cost"]:
        return "—"
    text = f"{s['cost'][method]:.2f}"
    if s["above_bound_pct"]:
        text += f" ({s['above_bound_pct'][method]:+.1f} %)"
    return f"**{text}**" if method == s["best_yardstick"] else text


def _report_lines(summaries, budget, command, minutes, jobs, figure, timed) -> list[str]:
    cols = ["rmappo", "rmappo_polish", "optimization", "optimization_orbit", "optimization_orbit_const",
            "optimization_hover", "fairness_all", "fairness_all_const", "fairness_all_orbit", "random"]
    lines = ["# The scenario suite", "", f"`{command}` (its last invocation took {minutes:.0f} min; "
             f"{training_time_text(timed)}). Budget `{budget}`; every scenario's methods "
             "face the same evaluation episodes (common random numbers). Cost per slot (lower is better); in brackets "
             "each method's cost above the lower bound (`thz_uav/bound.py`). Bold: the best non-learning method "
             "(the yardstick)." + (" That invocation wrote only the rows of the scenarios it names; the other rows are "
                                   "as earlier invocations left them (`python reproduce.py --suite` runs them all)."
                                   if "--scenarios" in command else ""), "",
             "RMAPPO: the default configuration, unchanged on every scenario; its training seeds per scenario are the "
             "runs in `summary.json` (" + ", ".join(sorted({str(len(s.get('runs', []))) for s in summaries})) + " here), "
             "each evaluated on the same episodes and averaged per episode. `rmappo_polish`: the same runs with their "
             "learned α improved in every slot by greedy single flips on the simulator's cost model (a decision-time "
             "local search, `evaluate.py --alpha-polish`; the shares, powers and flight as learned): a hybrid, not the "
             "policy alone; — where the runs were not at hand when it was added (it is evaluated whenever they are).",
             "",
             f"![suite]({Path(figure).name})", "",
             "| scenario | bound | " + " | ".join(cols) + " |", "|---|---|" + "---|" * len(cols)]
    for s in summaries:
        lb = "—" if s["bound"] is None else f"{s['bound']:.2f}"
        lines.append(f"| {s['scenario']} | {lb} | " + " | ".join(_cell(s, c) for c in cols) + " |")
    lines += _bracket_lines(summaries, cols)
    lines += ["", "## RMAPPO against the best yardstick", "",
              "| scenario | best yardstick | RMAPPO vs it (paired, 95 % CI) | RMAPPO vs `optimization` | within +1 %? | "
              "rmappo_polish vs it | best yardstick above the bound |", "|---|---|---|---|---|---|---|"]
    for s in summaries:
        gap = s["above_bound_pct"][s["best_yardstick"]] if s["above_bound_pct"] else None
        gap_text = "—" if gap is None else f"{gap:.1f} %"
        if "rmappo_vs_best" in s:
            mean, half = s["rmappo_vs_best"]
            m2, h2 = s["rmappo_vs_optimization"]
            ok = ("yes" if m2 + h2 <= 1.0 else "no") + (" †" if s.get("rmappo_stale_runs") else "")
            polish = "{:+.2f} % ± {:.2f}".format(*s["rmappo_polish_vs_best"]) if "rmappo_polish_vs_best" in s else "—"
            lines.append(f"| {s['scenario']} | {s['best_yardstick']} | {mean:+.2f} % ± {half:.2f} | {m2:+.2f} % ± {h2:.2f} "
                         f"| {ok} | {polish} | {gap_text} |")
        else:
            lines.append(f"| {s['scenario']} | {s['best_yardstick']} | not trained | — | — | — | {gap_text} |")
    stale = [f"{s['scenario']} ({', '.join(s['rmappo_stale_runs'])})" for s in summaries if s.get("rmappo_stale_runs")]
    if stale:
        lines += ["", "† RMAPPO's numbers stand for runs trained under an earlier default (their configuration is not "
                  "what the suite's jobs give today, or was not recorded) or since replaced; `reproduce.py --suite` "
                  "retrains and "
                  "re-evaluates them: " + "; ".join(stale) + "."]
    lines += ["", "Constant-speed yardsticks (`*_const`): the orbit rule at one speed for approach and circle, the speed "
              "chosen on separate tuning episodes:", ""]
    for s in summaries:
        speeds = ", ".join(f"{k} {v:.1f} m/s" for k, v in s["constant_speeds_mps"].items())
        lines.append(f"- {s['scenario']}: {speeds}; `optimization` (its flight planned on "
                     f"{s.get('optimization_planner', PLANNER)}) solved its episodes in "
                     f"{s['seconds'].get('optimization', float('nan')):.0f} s")
    failed = [j for j in jobs if not j.finished]
    if failed:
        lines += ["", "**Jobs not finished:** " + ", ".join(f"{j.name} ({j.status})" for j in failed)]
    return lines


BRACKET_LOOSE_PCT = 10.0
"""A scenario whose best feasible method is more than this above the bound is named as loosely bracketed."""


def _bracket_lines(summaries: list[dict], cols: list[str]) -> list[str]:
    """Each method's cost above the best feasible method per scenario, and how tight each scenario's bracket of the
    optimum is (the best feasible method above the bound)."""
    lines = ["", "## Each method's bracket", "",
             "Above the best feasible method (the bold yardstick; a negative number is a method below it). With the "
             "table above, each method's cost lies this far above the best we can fly, and that far above a cost no "
             "method can reach.", "", "| scenario | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    for s in summaries:
        cells = ["—" if c not in s["above_best_pct"] else f"{s['above_best_pct'][c]:+.1f} %" for c in cols]
        lines.append(f"| {s['scenario']} | " + " | ".join(cells) + " |")
    gaps = {s["scenario"]: s["above_bound_pct"][s["best_yardstick"]] for s in summaries if s["above_bound_pct"]}
    if gaps:
        loose = [f"{name} ({gap:.1f} %)" for name, gap in gaps.items() if gap > BRACKET_LOOSE_PCT]
        lines += ["", f"The optimum's bracket (best feasible above the bound) is {min(gaps.values()):.1f}–"
                  f"{max(gaps.values()):.1f} % over the {len(gaps)} scenarios with a bound; "
                  + ("none is wider than 10 %." if not loose else
                     "wider than 10 %: " + ", ".join(loose) + ". The bound relaxes the flight to its least power in "
                     "every slot, each UAV to anywhere it can reach, and the budgets to their Lagrangian dual "
                     "(`thz_uav/bound.py`); which of these is loose there is not measured by this report.")]
    return lines


def plot_suite(summaries: list[dict], path: Path) -> Path:
    """One figure: every method's cost above the bound per scenario (or above the best yardstick without one)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = ["rmappo", "rmappo_polish", "optimization", "optimization_orbit", "optimization_hover",
               "fairness_all_const", "fairness_all"]
    names = [s["scenario"] for s in summaries]
    key = "above_bound_pct" if all(s["above_bound_pct"] for s in summaries) else "above_best_pct"
    fig, ax = plt.subplots(figsize=(max(6.0, 0.9 * len(names)), 4.0))
    width = 0.8 / len(methods)
    for i, m in enumerate(methods):
        vals = [s[key].get(m, math.nan) for s in summaries]
        ax.bar(np.arange(len(names)) + (i - len(methods) / 2 + 0.5) * width, vals, width, label=m)
    ax.set_xticks(np.arange(len(names)), names, rotation=35, ha="right")
    ax.set_ylabel("cost above the lower bound [%]" if key == "above_bound_pct" else "cost above the best yardstick [%]")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.legend(fontsize=7, ncol=3)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def run_digest(run: Path) -> str:
    """SHA-256 of a finished run's ``config.yaml`` and ``eval/summary.json``: it changes when the run is retrained in
    the same folder (e.g. after a default changed), so its cached evaluation is redone."""
    import hashlib

    h = hashlib.sha256()
    for part in (run / "config.yaml", run / "eval" / "summary.json"):
        h.update(part.read_bytes() if part.exists() else b"")
    return h.hexdigest()


def summaries_for(out: Path, budget: str, jobs: list[Job], scenarios: list[str]) -> list[dict]:
    """Evaluate every scenario, caching each part in ``out/scenarios/<name>.json``: the yardsticks once, the bound
    once it is built, the runs whenever the set of finished runs changed."""
    cache = out / "scenarios"
    cache.mkdir(parents=True, exist_ok=True)
    summaries = []
    for name in scenarios:
        runs = [str(j.run_dir) for j in jobs if j.name.startswith(f"{name}__") and j.finished]
        path = cache / f"{name}.json"
        result = json.loads(path.read_text()) if path.exists() else None
        if result is None or result.get("budget") != budget:
            result = {**evaluate_yardsticks(name, budget), "budget": budget, "bound": None, "runs": [], "rmappo": None}
        if result.get("optimization_planner", PLANNER) != PLANNER:  # cached under an older planner: redo it alone
            result["methods"]["optimization"], result["seconds"]["optimization"] = evaluate_method(name, budget,
                                                                                                  "optimization")
        result["optimization_planner"] = PLANNER
        if result.get("bound") is None:
            result["bound"] = evaluate_bound(name, budget)
        if runs:  # with no run at hand (a clone, --evaluate-only) the cached row stays, judged by its recorded configs
            digests = {run: run_digest(Path(run)) for run in runs}
            if result.get("runs") != runs or result.get("run_digests") != digests:  # other runs, or retrained in place
                result["rmappo"], result["runs"] = evaluate_runs(name, budget, [Path(r) for r in runs]), runs
                result["run_digests"] = digests
                result.pop("rmappo_polish", None)
            if result.get("rmappo_polish") is None:  # the same runs with α polished at decision time
                result["rmappo_polish"] = evaluate_runs(name, budget, [Path(r) for r in runs], alpha_polish=True)
            result["run_configs"] = run_configs(runs)  # the runs are here: what they were trained under, recorded
        path.write_text(json.dumps(result))
        summary = scenario_summary(result)
        summaries.append(summary)
        print(f"  suite: {name}: best yardstick {summary['best_yardstick']}", flush=True)
    return summaries


def report_summaries(out: Path, budget: str, evaluated: list[dict]) -> list[dict]:
    """The report's rows, in the suite's order: the scenarios just evaluated, and every other scenario of the suite
    as cached in ``out/scenarios/`` under ``budget`` (a run of some scenarios leaves the others' rows as they were)."""
    fresh = {s["scenario"]: s for s in evaluated}
    rows = []
    for name in SCENARIOS:
        if name in fresh:
            rows.append(fresh[name])
            continue
        path = out / "scenarios" / f"{name}.json"
        cached = json.loads(path.read_text()) if path.exists() else None
        if cached is not None and cached.get("budget") == budget:
            rows.append(scenario_summary(cached))
    return rows


__all__ = ["SCENARIOS", "BUDGETS", "scenario_overrides", "scenario_params", "make_suite_jobs", "evaluate_yardsticks", "evaluate_runs", "evaluate_bound",
           "scenario_summary", "stale_runs", "run_configs", "write_suite_results", "summaries_for", "report_summaries", "best_constant_speed"]
