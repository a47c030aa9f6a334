"""The evaluation studies of the grid: every run against the baselines, generalisation over U, the
energy–delay trade-off over η, and the dynamic network against the arrival rate and the MU speed.

Every study's ``evaluate.py`` calls go through :class:`Evaluations`: they run in parallel processes, and a call
whose folder already holds exactly that evaluation (the same runs, unretrained; the same baselines, episodes and
overrides; the same reference planner and package version) is not run again, so an interrupted grid resumes its
studies too."""
from __future__ import annotations

import dataclasses
import json
import multiprocessing
import threading
from concurrent.futures import Future, ProcessPoolExecutor
from pathlib import Path

from agents.reproduce.grid import BASELINES, METHODS, POOLED, PRESETS, RETRAINED, loss_pairs, mus_slots_for
from agents.reproduce.jobs import Job


def _serve_up_to(label: str) -> int:
    return int(METHODS[label]["serve_up_to_mus"])


def evaluate(run_dirs: list[Path | str], out: Path, episodes: int, overrides: list[str], baselines=BASELINES,
             paired_with: str | None = None) -> dict:
    """``evaluate.py`` over run folders (or ``NAME=DIR,DIR`` groups) and baselines; its ``summary.json``
    (``paired_with``: also ``paired.csv``, every method's cost difference to that one on the same episodes)."""
    from agents.evaluation import evaluate_runs

    evaluate_runs([str(r) for r in run_dirs], out, episodes=episodes, baselines=baselines, paired_with=paired_with,
                  overrides=overrides)
    return json.loads((out / "summary.json").read_text())


def evaluation_request(run_dirs, episodes: int, overrides, baselines, paired_with) -> dict:
    """What an evaluation folder holds, recorded in its ``summary.json`` under ``request``: the run arguments with
    each folder's :func:`~agents.reproduce.suite.run_digest` (it changes when a run is retrained in place), the
    baselines, episodes and overrides, the reference's planner and the package version."""
    import thz_uav
    from agents.reproduce.suite import PLANNER, run_digest

    runs = []
    for arg in map(str, run_dirs):
        dirs = arg.rpartition("=")[2] if "=" in arg else arg
        runs.append({"arg": arg, "digests": [run_digest(Path(d)) for d in dirs.split(",")]})
    return {"runs": runs, "baselines": list(baselines), "episodes": int(episodes), "overrides": list(overrides),
            "paired_with": paired_with, "planner": PLANNER, "version": thz_uav.__version__}


def cached_evaluation(out: Path, request: dict) -> dict | None:
    """The ``summary.json`` content of ``out`` if the folder holds exactly the evaluation ``request`` asks for
    (every file of it: the per-slot table and the traces too, which a clone lacks), else None."""
    files = ["summary.json", "summary.csv", "per_slot.csv"] + (["paired.csv"] if request["paired_with"] else [])
    if not all((out / f).is_file() for f in files) or not (out / "traces").is_dir():
        return None
    try:
        meta = json.loads((out / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    return meta if meta.get("request") == request else None


def _evaluate_recorded(run_dirs, out: Path, episodes: int, overrides, baselines, paired_with, request: dict) -> dict:
    """:func:`evaluate`, then ``request`` recorded in the folder's ``summary.json`` (what makes it a cache)."""
    meta = evaluate(run_dirs, out, episodes, overrides, baselines, paired_with)
    meta["request"] = request
    (out / "summary.json").write_text(json.dumps(meta, indent=2))
    return meta


class Evaluations:
    """The studies' evaluations, each run in one of ``workers`` processes (``spawn``ed; with one worker, in this
    process) and skipped where its folder already holds it (:func:`cached_evaluation`; ``again``: never skipped).

    Every evaluation is seeded and writes its own folder, so its numbers do not depend on the process it ran in or
    the order. Use it as a context manager; :meth:`submit` returns a future of the ``summary.json`` content."""

    def __init__(self, workers: int = 1, again: bool = False):
        self.workers, self.again = max(1, int(workers)), bool(again)
        self.cached = self.run = 0
        self._pool: ProcessPoolExecutor | None = None
        self._count = threading.Lock()  # the studies submit from their own threads

    def __enter__(self) -> "Evaluations":
        if self.workers > 1:
            self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"))
        return self

    def __exit__(self, *exc) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=exc[0] is not None)
            self._pool = None

    def submit(self, run_dirs, out: Path, episodes: int, overrides, baselines=BASELINES,
               paired_with: str | None = None) -> Future:
        runs, out = [str(r) for r in run_dirs], Path(out)
        args = (runs, out, int(episodes), list(overrides), list(baselines), paired_with)
        request = evaluation_request(runs, episodes, overrides, baselines, paired_with)
        cached = None if self.again else cached_evaluation(out, request)
        with self._count:
            if cached is not None:
                self.cached += 1
            else:
                self.run += 1
        if cached is not None or self._pool is None:
            future: Future = Future()
            future.set_result(cached if cached is not None else _evaluate_recorded(*args, request))
            return future
        return self._pool.submit(_evaluate_recorded, *args, request)


def generalisation(jobs: list[Job], out: Path, episodes: int, num_mus: list[int], base_overrides: list[str],
                   ev: Evaluations | None = None) -> Path:
    """The set-encoder models (and the concat ones where their M allows) at each U, the baselines there, and each
    model's generalisation loss against the same model trained at U (paired); ``generalisation.csv`` and
    ``generalisation_loss.csv``. ``ev``: where the evaluations run (default: one at a time in this process)."""
    from agents.config import load_run_config

    ev = ev or Evaluations()
    scenario = load_run_config("paper", base_overrides).scenario
    pending = []  # (label, U, future): the rows, in the order they are written
    for u in num_mus:
        m = mus_slots_for(u, scenario)
        sets = [f"scenario.num_mus={u}", f"scenario.max_mus_per_uav={m}"]
        groups = {}
        for label in POOLED:  # the pooled runs keep the M they were trained with, enough for up to that many MUs
            pooled_m = mus_slots_for(int(_serve_up_to(label)), scenario)
            if mus_slots_for(u, dataclasses.replace(scenario, max_mus_per_uav=1)) <= pooled_m:
                groups[label] = ([j.run_dir for j in jobs if j.name.startswith(f"{label}__") and j.finished],
                                 [f"scenario.num_mus={u}"])
        if m == scenario.max_mus_per_uav:  # the concat encoder's M is fixed at training time
            groups["rmappo"] = ([j.run_dir for j in jobs if j.name.startswith("rmappo__") and j.finished], sets)
        for label, (dirs, run_sets) in groups.items():
            if dirs:
                pending.append((label, u, ev.submit(dirs, out / f"U{u}_{label}", episodes, run_sets, baselines=[])))
        pending.append((None, u, ev.submit([], out / f"U{u}_baselines", episodes, base_overrides + sets,
                                           baselines=["fairness_all", "optimization"])))
    pairs = []
    for label, against, u in loss_pairs(scenario.num_mus):  # a model against its yardstick trained at U
        model = [str(j.run_dir) for j in jobs if j.name.startswith(f"{label}__") and j.finished]
        trained_u = [str(j.run_dir) for j in jobs if j.name.startswith(f"{against}__") and j.finished]
        if u not in num_mus or not model or not trained_u:
            continue
        folder = out / f"U{u}_{label}_vs_{against}"
        pairs.append((label, against, u, model, trained_u, folder,
                      ev.submit([f"{label}={','.join(model)}", f"{against}={','.join(trained_u)}"], folder, episodes,
                                [f"scenario.num_mus={u}"], baselines=[], paired_with=against)))
    rows = []
    for label, u, future in pending:
        methods = future.result()["methods"]
        for name, body in (methods.items() if label is None else [(label, next(iter(methods.values())))]):
            rows.append({"method": name, "num_mus": u, "utility_mean": body["utility"]["mean"],
                         "utility_ci95": body["utility"]["ci95"], "cost_per_mu": body["cost"]["mean"] / u})
    import pandas as pd

    losses, yardstick_rows = [], set()
    for label, against, u, model, trained_u, folder, future in pairs:
        summary = future.result()
        body = summary["methods"][against]
        if against in RETRAINED and against not in yardstick_rows:  # the retrained model's own row, once
            yardstick_rows.add(against)
            rows.append({"method": f"{RETRAINED[against][0]}_retrained", "num_mus": u,
                         "utility_mean": body["utility"]["mean"], "utility_ci95": body["utility"]["ci95"],
                         "cost_per_mu": body["cost"]["mean"] / u})
        paired = pd.read_csv(folder / "paired.csv").set_index("method").loc[label]
        losses.append({"method": label, "against": against, "num_mus": u, "runs_model": len(model),
                       "runs_trained_at_u": len(trained_u),
                       "utility_model": summary["methods"][label]["utility"]["mean"],
                       "utility_trained_at_u": body["utility"]["mean"],
                       "loss_pct": 100 * paired["rel"], "loss_ci95_pct": 100 * paired["rel_ci95"]})
    if losses:
        pd.DataFrame(losses).to_csv(out / "generalisation_loss.csv", index=False)
    path = out / "generalisation.csv"
    pd.DataFrame(rows).to_csv(path, index=False)
    return path


def tradeoff(out: Path, episodes: int, etas: list[float], base_overrides: list[str],
             ev: Evaluations | None = None) -> Path:
    """Fairness_All and the optimisation reference at each η: ``tradeoff.csv`` (energy and delay per slot)."""
    ev = ev or Evaluations()
    pending = [(eta, ev.submit([], out / f"eta{eta:g}", episodes, base_overrides + [f"objective.eta={eta}"],
                               baselines=["fairness_all", "optimization"])) for eta in etas]
    rows = []
    for eta, future in pending:
        for label, body in future.result()["methods"].items():
            rows.append({"method": label, "eta": eta, "energy_j_mean": body["energy_j"]["mean"],
                         "energy_j_ci95": body["energy_j"]["ci95"], "delay_s_mean": body["delay_s"]["mean"],
                         "delay_s_ci95": body["delay_s"]["ci95"]})
    import pandas as pd

    path = out / "tradeoff.csv"
    pd.DataFrame(rows).to_csv(path, index=False)
    return path


CHURN_TRAINED = [label for label, preset in PRESETS.items() if preset == "dynamic"]
"""Methods trained under the dynamic network (the churn study's learners)."""

CHURN_BASELINES = ["fairness_all", "fairness_all_orbit", "optimization"]

CHURN_REFERENCE = "optimization"
"""The method every other one of the churn study is paired against (``vs_reference_pct`` in ``churn.csv``: the
cost above it per episode over its cost, mean and 95 % CI over the episodes)."""

STATIC_LABELS = {"rmappo_mean": "rmappo_static"}
"""The churn study's name for a pooled method trained on a static network (the others keep their label)."""


def dynamic_overrides() -> list[str]:
    """The dynamic preset's simulator keys (its ``scenario`` and ``network`` sections) as ``key=value``
    overrides, so that a model trained on the paper preset is evaluated in the very same dynamic network."""
    from thz_uav.params import read_preset

    data = read_preset("dynamic")
    return [f"{section}.{key}={str(value).lower() if isinstance(value, bool) else value}"
            for section in ("scenario", "network") for key, value in data[section].items()]


def churn(jobs: list[Job], out: Path, episodes: int, rates: list[float], speeds: list[float],
          base_overrides: list[str] = (), ev: Evaluations | None = None) -> Path:
    """The dynamic network (preset ``dynamic``): the churn-trained set model, the static-trained ones (no churn; the
    pooled methods, whose weights do not depend on M: ``rmappo_mean`` as ``rmappo_static``, ``rmappo_range``), the
    baselines and the optimisation reference, against the arrival rate λ (MU lifetime 100 slots: λ × 100 MUs in the steady state) and against
    the MUs' Gauss–Markov mean speed, on the same episodes; each method's cost is also paired against
    :data:`CHURN_REFERENCE`'s."""
    groups = []
    for label, name in [(label, label) for label in CHURN_TRAINED] + [(label, STATIC_LABELS.get(label, label))
                                                                       for label in POOLED]:
        dirs = [str(j.run_dir) for j in jobs if j.name.startswith(f"{label}__") and j.finished]
        if dirs:
            groups.append(f"{name}={','.join(dirs)}")
    ev = ev or Evaluations()
    base = dynamic_overrides() + list(base_overrides)  # the budget's settings (e.g. fewer slots) win
    pending = [(study, value, ev.submit(groups, out / f"{study}_{value:g}", episodes, base + [f"{key}={value}"],
                                        baselines=CHURN_BASELINES, paired_with=CHURN_REFERENCE))
               for study, key, values in (("arrival_rate", "network.arrival_rate_per_slot", rates),
                                          ("mu_speed", "scenario.gm_mean_speed_mps", speeds))
               for value in values]
    import pandas as pd

    rows = []
    for study, value, future in pending:
        methods = future.result()["methods"]
        paired = pd.read_csv(out / f"{study}_{value:g}" / "paired.csv").set_index("method")
        for label, body in methods.items():
            rows.append({"study": study, "value": value, "method": label, "runs": len(body["runs"]),
                         **{f"{m}_{part}": body[m][part] for m in ("utility", "cost", "served_mus", "blocked", "handovers",
                                                                   "unserved_mus", "cost_per_mu")
                            for part in ("mean", "ci95")},
                         "vs_reference_pct": 100 * paired.loc[label, "rel"],
                         "vs_reference_ci95_pct": 100 * paired.loc[label, "rel_ci95"]})

    path = out / "churn.csv"
    pd.DataFrame(rows).to_csv(path, index=False)
    return path


POWER_ALLOCATIONS = ("reference", "equal over all MUs", "equal over the offloaders")
"""The downlink powers :func:`power_ceiling` compares: the optimisation reference's own, Fairness_P's equal
split P_max / U_v, and the equal split over the MUs that offload (the zero action of RMAPPO's power agent)."""


def power_ceiling(trace_mu_csv: Path) -> dict[str, float]:
    """What a downlink-power allocation can gain at most: the optimisation reference's traced slots re-evaluated
    with its own powers and with each of :data:`POWER_ALLOCATIONS` (α, shares and distances kept, the CPU
    frequencies re-solved by P1.1). Returns the MU cost per network slot under each (the flight energy, the
    same under all, is left out) and ``slots``, the network slots read.

    The reference's powers are the optimum given its α and shares, so the difference to the equal split bounds
    RMAPPO's gain over Fairness_P from the power agent alone."""
    import numpy as np
    import pandas as pd

    from thz_uav import resources as registry
    from thz_uav.core import mu_slot_cost, mu_slot_quantities
    from thz_uav.p11 import make_p11_solver
    from thz_uav.trace import read_params

    params = read_params(Path(trace_mu_csv).parent)
    trace = pd.read_csv(trace_mu_csv)
    groups = [g for _, g in trace.groupby(["episode", "scenario", "slot", "uav"], sort=False)]
    width = max(len(g) for g in groups)

    def padded(column):
        out = np.zeros((len(groups), width))
        for i, g in enumerate(groups):
            out[i, :len(g)] = g[column].to_numpy()
        return out

    bits, alpha = padded("task_bits"), padded("alpha")
    mask = bits > 0
    dist_m = np.where(mask, padded("distance_m"), params.scenario.altitude_m)
    offload = mask & (alpha > 0)
    p_max_w = params.channel.power_dl_max_w
    powers = {
        "reference": padded("p_dl_w"),
        "equal over all MUs": np.where(mask, p_max_w / np.maximum(mask.sum(-1, keepdims=True), 1), 0.0),
        "equal over the offloaders": np.where(offload, p_max_w / np.maximum(offload.sum(-1, keepdims=True), 1), 0.0),
    }
    shares = {key: padded(key) for key in registry.fields(registry.shares())}
    p11 = make_p11_solver(params)
    slots = trace.groupby(["episode", "scenario", "slot"]).ngroups
    result = {"slots": float(slots)}
    for name, p_dl_w in powers.items():
        q = mu_slot_quantities(params, dist_m, bits, mask, p_dl_w=p_dl_w, alpha=alpha, p11_solver=p11, **shares)
        result[name] = float(mu_slot_cost(params.objective.eta, q).sum() / slots)
    return result
