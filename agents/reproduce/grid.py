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


def _expand(methods: dict) -> dict[str, dict]:
    """grid.yaml's methods, each ``retrain_at_mus: [U, ...]`` expanded into one more method per U,
    ``<label>_at<U>``: the same settings (and the same M) trained with U MUs, ``retrain_seeds`` seeds of it,
    the yardstick of the generalisation loss."""
    out = {}
    for label, spec in methods.items():
        spec = dict(spec or {})
        retrain, retrain_seeds = spec.pop("retrain_at_mus", None) or [], spec.pop("retrain_seeds", None)
        out[label] = spec
        for u in retrain:
            overrides = _method_overrides(label, spec) + [f"scenario.num_mus={int(u)}"]
            out[f"{label}_at{int(u)}"] = {"overrides": overrides, "preset": spec.get("preset", "paper"),
                                          "seeds": retrain_seeds, "retrained": (label, int(u))}
    return out


METHODS: dict[str, dict] = _expand(_DATA["methods"])
"""Every trained method of the grid by label, the retrained ones included (see :func:`_expand`)."""

GRID: list[tuple[str, list[str]]] = [(label, _method_overrides(label, spec)) for label, spec in METHODS.items()]
"""(label, extra overrides) of every trained method; the label doubles as ``train.algo`` when no override
sets it. The pooled-encoder runs get the M of ``serve_up_to_mus`` MUs (27 for U = 80, V = 3), so that one
model serves every U of the generalisation study."""

POOLED: list[str] = [label for label, spec in METHODS.items() if "serve_up_to_mus" in spec]
"""The methods of the generalisation study whose encoder serves any number of MUs up to their M."""

PRESETS: dict[str, str] = {label: spec.get("preset", "paper") for label, spec in METHODS.items()}
"""The preset each method trains on (``paper`` unless its ``preset`` says otherwise)."""

SEEDS: dict[str, int | None] = {label: spec.get("seeds") for label, spec in METHODS.items()}
"""A method's cap on the training seeds (None: the budget's)."""

RETRAINED: dict[str, tuple[str, int]] = {label: spec["retrained"] for label, spec in METHODS.items() if "retrained" in spec}
"""``<label>_at<U>`` -> (the method it retrains, U)."""


def loss_pairs(base_mus: int) -> list[tuple[str, str, int]]:
    """(model, its yardstick at U, U) of every generalisation loss: each retrained method's model (trained at the
    preset's U, ``base_mus``) against itself trained at U; each ``loss_against: X`` method's model against X trained
    at U (``X_at<U>``, and X itself at ``base_mus``)."""
    pairs = [(label, retrained, u) for retrained, (label, u) in RETRAINED.items()]
    for label, spec in METHODS.items():
        against = spec.get("loss_against")
        if against is not None:
            pairs.append((label, against, base_mus))
            pairs += [(label, retrained, u) for retrained, (of, u) in RETRAINED.items() if of == against]
    return pairs
