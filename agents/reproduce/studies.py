"""The evaluation studies of the grid: every run against the baselines, generalisation over U, and the
energy–delay trade-off over η."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from agents.reproduce.grid import _DATA, BASELINES, POOLED, mus_slots_for
from agents.reproduce.jobs import Job


def _serve_up_to(label: str) -> int:
    return int(_DATA["methods"][label]["serve_up_to_mus"])


def evaluate(run_dirs: list[Path], out: Path, episodes: int, overrides: list[str], baselines=BASELINES) -> dict:
    from agents.cli import evaluate as evaluate_cli

    args = [str(r) for r in run_dirs] + ["--episodes", str(episodes), "--out", str(out), "--baselines", *baselines]
    for o in overrides:
        args += ["--set", o]
    if evaluate_cli.main(args) != 0:
        raise RuntimeError(f"evaluation into {out} failed")
    return json.loads((out / "summary.json").read_text())


def generalisation(jobs: list[Job], out: Path, episodes: int, num_mus: list[int], base_overrides: list[str]) -> Path:
    from agents.config import load_run_config

    scenario = load_run_config("paper", base_overrides).scenario
    rows = []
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
            if not dirs:
                continue
            summary = evaluate(dirs, out / f"U{u}_{label}", episodes, run_sets, baselines=[])
            body = next(iter(summary["methods"].values()))
            rows.append({"method": label, "num_mus": u, "utility_mean": body["utility"]["mean"],
                         "utility_ci95": body["utility"]["ci95"], "cost_per_mu": body["cost"]["mean"] / u})
        summary = evaluate([], out / f"U{u}_baselines", episodes, base_overrides + sets,
                           baselines=["fairness_all", "optimization"])
        for label, body in summary["methods"].items():
            rows.append({"method": label, "num_mus": u, "utility_mean": body["utility"]["mean"],
                         "utility_ci95": body["utility"]["ci95"], "cost_per_mu": body["cost"]["mean"] / u})
    import pandas as pd

    path = out / "generalisation.csv"
    pd.DataFrame(rows).to_csv(path, index=False)
    return path


def tradeoff(out: Path, episodes: int, etas: list[float], base_overrides: list[str]) -> Path:
    rows = []
    for eta in etas:
        summary = evaluate([], out / f"eta{eta:g}", episodes, base_overrides + [f"objective.eta={eta}"],
                           baselines=["fairness_all", "optimization"])
        for label, body in summary["methods"].items():
            rows.append({"method": label, "eta": eta, "energy_j_mean": body["energy_j"]["mean"],
                         "energy_j_ci95": body["energy_j"]["ci95"], "delay_s_mean": body["delay_s"]["mean"],
                         "delay_s_ci95": body["delay_s"]["ci95"]})
    import pandas as pd

    path = out / "tradeoff.csv"
    pd.DataFrame(rows).to_csv(path, index=False)
    return path
