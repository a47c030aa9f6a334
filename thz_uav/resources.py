"""The registry of controllable resources: one :class:`Resource` entry each, the one place they are named.

Everything that loops over the resources reads this registry: the core's sanitising, budgets and penalties
(:mod:`thz_uav.core`), the agents' action maps and spaces (:mod:`thz_uav.views`), the rewards, the envs, the fixed
policies. The five of the paper are built in. A new resource is one entry plus, for one the slot model does not
already take, its physics: a function from its physical value to the inputs of
:func:`thz_uav.core.mu_slot_quantities` it sets (today, the CPU frequencies that P1.1 would otherwise solve).
:func:`registered` adds entries for the duration of a ``with`` block (``tests/test_resources.py`` adds a sixth agent
for the MUs' CPU frequencies and runs the envs' checkers on it).
"""
from __future__ import annotations

import contextlib
from dataclasses import dataclass
from typing import Callable, Iterator, Mapping

import numpy as np

from thz_uav.params import Params

Physics = Callable[[Params, np.ndarray, np.ndarray], Mapping[str, np.ndarray]]
"""(params, physical value ``[K, V, M]``, MU mask ``[K, V, M]``) -> keyword inputs of
:func:`thz_uav.core.mu_slot_quantities` (``c_local_hz``, ``c_mec_hz``)."""

LEARNED_MAPS = ("budget", "alpha", "move", "linear")
"""How a learned agent's block of a resource is read (:func:`thz_uav.views.encoding`): ``budget`` by
``actions.budget`` (softmax or linear), ``alpha`` by ``actions.alpha`` (binary or linear), ``move`` by
``actions.move_frame``, ``linear`` always linear."""


@dataclass(frozen=True)
class Resource:
    """One controllable resource: its size, physical field, budget, penalty, action maps and agent type."""

    name: str
    per_mu: bool
    """True: one entry per padded MU slot (M); False: the UAV's move (2 entries)."""
    field: str = ""
    """The :class:`~thz_uav.core.PhysicalActions` and :class:`~thz_uav.core.SlotResult` field that carries it
    (a field of neither for a registered resource beyond the five: it travels in their ``extra``)."""
    agent_type: str = ""
    """Its agent type in typed names (``<type>_<n>``, :func:`thz_uav.envs.parallel_env` with ``naming="resource"``)."""
    budget: str | None = None
    """``share`` (Σ ≤ 1), ``power`` (Σ ≤ P_max) or None (no budget)."""
    excess_field: str | None = None
    """The :class:`~thz_uav.core.SlotResult` field holding the budget excess (None: no penalty of its own)."""
    penalty_key: str | None = None
    """The :class:`~thz_uav.params.RewardParams` field weighting that excess."""
    learned_map: str = "linear"
    """How a learned agent's block is read, one of :data:`LEARNED_MAPS`."""
    fair_value: float = 0.5
    """A per-MU resource without a budget: the physical value x ∈ [0, 1] of the fixed policies (Fairness_All) and
    of its idle action in the counterfactual reward (α = 1/2)."""
    physics: Physics | None = None
    """For a resource beyond the five: its effect on the slot (see :data:`Physics`)."""

    def __post_init__(self):
        if self.learned_map not in LEARNED_MAPS:
            raise ValueError(f"resource '{self.name}': learned_map '{self.learned_map}' is not one of "
                             f"{', '.join(LEARNED_MAPS)}")
        if self.budget not in (None, "share", "power"):
            raise ValueError(f"resource '{self.name}': budget '{self.budget}' is not 'share', 'power' or None")
        if not self.name.isidentifier():
            raise ValueError(f"resource name '{self.name}' must be an identifier")

    def size(self, params: Params) -> int:
        return params.scenario.max_mus_per_uav if self.per_mu else 2

    def budget_value(self, params: Params) -> float:
        """Its budget (Σ over a UAV's MUs ≤ this), or the largest value of a per-MU resource without one (1)."""
        return params.channel.power_dl_max_w if self.budget == "power" else 1.0


BUILT_IN: tuple[Resource, ...] = (
    Resource("w_ul", True, "w_ul", "uplink", "share", "excess_w_ul", "zeta_ul", learned_map="budget"),
    Resource("w_dl", True, "w_dl", "downlink", "share", "excess_w_dl", "zeta_dl", learned_map="budget"),
    Resource("power", True, "p_dl_w", "power", "power", "excess_power_w", "nu_per_w", learned_map="budget"),
    Resource("alpha", True, "alpha", "alpha", learned_map="alpha"),
    Resource("move", False, "move_m", "move", None, "too_close", "xi", learned_map="move"),
)
"""The paper's five resources, in the order of a combined action vector."""

REGISTRY: dict[str, Resource] = {r.name: r for r in BUILT_IN}
"""Every resource by name, in the order of a combined action vector."""

BUILT_IN_FIELDS = tuple(r.field for r in BUILT_IN)
"""The fields of :class:`~thz_uav.core.PhysicalActions` (every other resource's value is in its ``extra``)."""


def names() -> tuple[str, ...]:
    """Every registered resource, in the order of a combined action vector."""
    return tuple(REGISTRY)


def budgeted() -> tuple[str, ...]:
    """The resources with a budget (the shares and the power), in registry order."""
    return tuple(r.name for r in REGISTRY.values() if r.budget is not None)


def per_mu() -> tuple[str, ...]:
    """The resources with one entry per MU slot (all but the move), in registry order."""
    return tuple(r.name for r in REGISTRY.values() if r.per_mu)


def shares() -> tuple[str, ...]:
    """The resources whose budget is a share of a band (uplink and downlink)."""
    return tuple(r.name for r in REGISTRY.values() if r.budget == "share")


def fields(resources: tuple[str, ...]) -> tuple[str, ...]:
    """The physical fields of ``resources`` (e.g. ``("power",)`` -> ``("p_dl_w",)``)."""
    return tuple(get(r).field for r in resources)


def get(resource: str) -> Resource:
    """The entry of ``resource``; an unknown name is an error that lists the known ones."""
    if resource not in REGISTRY:
        raise ValueError(f"unknown resource '{resource}'; choose from {', '.join(REGISTRY)}")
    return REGISTRY[resource]


def physics_inputs(params: Params, values: Mapping[str, np.ndarray], mask: np.ndarray) -> dict[str, np.ndarray]:
    """The slot-model inputs set by the registered resources with physics, from their physical ``values``."""
    out: dict[str, np.ndarray] = {}
    for r in REGISTRY.values():
        if r.physics is not None:
            out.update(r.physics(params, np.asarray(values[r.name], dtype=np.float64), mask))
    return out


@contextlib.contextmanager
def registered(*entries: Resource) -> Iterator[None]:
    """Add ``entries`` to the registry inside a ``with`` block (after the five, in the given order)."""
    for r in entries:
        if r.name in REGISTRY:
            raise ValueError(f"resource '{r.name}' is already registered")
        if r.field in BUILT_IN_FIELDS or not r.per_mu:
            raise ValueError(f"resource '{r.name}': a new resource is per MU and has a field of its own "
                             f"(not one of {', '.join(BUILT_IN_FIELDS)})")
    before = dict(REGISTRY)
    REGISTRY.update({r.name: r for r in entries})
    try:
        yield
    finally:
        REGISTRY.clear()
        REGISTRY.update(before)


__all__ = ["Resource", "Physics", "LEARNED_MAPS", "BUILT_IN", "REGISTRY", "BUILT_IN_FIELDS", "names", "budgeted",
           "per_mu", "shares", "fields", "get", "physics_inputs", "registered"]
