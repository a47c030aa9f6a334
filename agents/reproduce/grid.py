"""The reproduction grid, read from ``grid.yaml`` beside this module: budgets, trained methods, baselines."""
from __future__ import annotations

import dataclasses
import importlib.resources
from pathlib import Path

from thz_uav.params import ScenarioParams, max_mus_any_uav, read_yaml

GRID_FILE = Path(str(importlib.resources.files("agents.reproduce") / "grid.yaml"))

_DATA = read_yaml(GRID_FILE)

BUDGETS: dict[str, dict] = _DATA["budgets"]
"""Training overrides, default seeds, evaluation episodes and study grids of each budget."""

BASELINES: list[str] = list(_DATA["baselines"])


def mus_slots_for(num_mus: int, scenario: ScenarioParams | None = None) -> int:
    """The MU slots M one UAV needs for ``num_mus`` MUs under the scenario's placement and association
    (never fewer than the scenario's own M)."""
    scenario = scenario or ScenarioParams()
    return max(scenario.max_mus_per_uav, max_mus_any_uav(dataclasses.replace(scenario, num_mus=num_mus)))


def _method_overrides(label: str, spec: dict) -> list[str]:
    extra = list(spec.get("overrides") or [])
    if "serve_up_to_mus" in spec:
        extra.append(f"scenario.max_mus_per_uav={mus_slots_for(int(spec['serve_up_to_mus']))}")
    return extra


GRID: list[tuple[str, list[str]]] = [(label, _method_overrides(label, spec or {}))
                                     for label, spec in _DATA["methods"].items()]
"""(label, extra overrides) of every trained method; the label doubles as ``train.algo`` when no override
sets it. The pooled-encoder runs get the M of ``serve_up_to_mus`` MUs (27 for U = 80, V = 3): the encoder
takes any number of MUs, but the per-MU action heads fix M at training time."""

POOLED: list[str] = [label for label, spec in _DATA["methods"].items() if "serve_up_to_mus" in (spec or {})]
"""The methods of the generalisation study whose encoder serves any number of MUs up to their M."""

PRESETS: dict[str, str] = {label: (spec or {}).get("preset", "paper") for label, spec in _DATA["methods"].items()}
"""The preset each method trains on (``paper`` unless its ``preset`` says otherwise)."""
