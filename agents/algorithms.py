"""Algorithms as lists of agents: which resources each agent controls, and whether it learns.

====================  ===============================================================================
algorithm             agents
====================  ===============================================================================
``rmappo``            five PPO agents: ``w_ul``, ``w_dl``, ``power``, ``alpha``, ``move`` (the paper's)
``rmappo_opt``        hybrid (ours): ``alpha`` and ``move`` learned; shares and powers solved by the core
                      for the slot's α (``actions.allocation=optimal``), the CPU by P1.1
``gmappo``            one PPO agent controlling all five resources, 3 hidden layers (Table II)
``fairness_w``        equal uplink/downlink shares fixed; ``power``, ``alpha``, ``move`` learned
``fairness_p``        equal power fixed; ``w_ul``, ``w_dl``, ``alpha``, ``move`` learned
``fixed_alpha``       α fixed to ``train.fixed_alpha``; ``w_ul``, ``w_dl``, ``power``, ``move`` learned
``fairness_all``      nothing learned: equal shares and power, α = 0.5, centroid trajectory
``random``            nothing learned: random shares, powers and α, centroid trajectory
====================  ===============================================================================

To swap in an agent of your own, build the list yourself: an :class:`AgentSpec` with ``policy`` set to
any object with ``predict(obs_rows) -> (actions, state)`` (see :mod:`thz_uav.baselines`) is stepped in
lockstep with the learned ones. A model trained alone on ``gymnasium.make("thz_uav/MecUavResource-v0",
resource=...)`` plugs in as ``AgentSpec(name, (resource,), policy=model, learned_encoding=True)``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from thz_uav.baselines import BaselinePolicy
from thz_uav.params import Params
from thz_uav import resources as registry

from agents.config import RunConfig


@dataclass(frozen=True)
class AgentSpec:
    """One agent of the coordinator."""

    name: str
    """Name used for logs, checkpoints and ``models/<name>.zip``."""
    resources: tuple[str, ...]
    """The resources it controls, a subset of :data:`thz_uav.views.RESOURCES`."""
    policy: Any = None
    """A fixed policy (``predict(obs_rows)``); ``None`` means a learnable SB3 PPO model."""
    hidden_layers: int = 2
    """Hidden layers of its policy and value networks (learnable agents)."""
    learned_encoding: bool = False
    """A fixed ``policy`` whose actions are in the learned agents' maps (e.g. an SB3 model trained alone on
    ``thz_uav/MecUavResource-v0``), not the ``linear`` encoding of :mod:`thz_uav.baselines`."""

    @property
    def learnable(self) -> bool:
        return self.policy is None


def agent_specs(cfg: RunConfig) -> list[AgentSpec]:
    """The agents of ``cfg.train.algo``."""
    params: Params = cfg.params
    algo, layers = cfg.train.algo, cfg.train.hidden_layers

    def learned(*resources):
        return [AgentSpec(r, (r,), hidden_layers=layers) for r in resources]

    RESOURCES, BUDGETED, SHARES = registry.names(), registry.budgeted(), registry.shares()

    if algo == "rmappo":
        return learned(*RESOURCES)
    if algo == "rmappo_opt":  # the core ignores the placeholder's shares and powers and solves them
        solved = AgentSpec("solved_allocation", BUDGETED, BaselinePolicy(params, BUDGETED))
        return [solved] + learned("alpha", "move")
    if algo == "gmappo":
        return [AgentSpec("gmappo", RESOURCES, hidden_layers=cfg.train.gmappo_hidden_layers)]
    if algo == "fairness_w":
        return [AgentSpec("fair_w", SHARES, BaselinePolicy(params, SHARES))] + learned("power", "alpha", "move")
    if algo == "fairness_p":
        return learned(*SHARES) + [AgentSpec("fair_p", ("power",), BaselinePolicy(params, ("power",)))] + learned("alpha", "move")
    if algo == "fixed_alpha":
        fixed = BaselinePolicy(params, ("alpha",), alpha=cfg.train.fixed_alpha)
        return learned(*BUDGETED) + [AgentSpec("fixed_alpha", ("alpha",), fixed)] + learned("move")
    if algo == "fairness_all":
        return [AgentSpec("fairness_all", RESOURCES, BaselinePolicy(params, RESOURCES))]
    if algo == "random":
        return [AgentSpec("random", RESOURCES, BaselinePolicy(params, RESOURCES, allocation="random", alpha=None,
                                                              seed=cfg.seed))]
    raise ValueError(f"unknown algorithm '{algo}'")
