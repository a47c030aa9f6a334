r"""Per-agent rewards (paper §IV-B, sign fixed so that lower cost is rewarded), one object for every view.

An agent controlling a tuple of resources receives, per UAV v and slot n,

- ``reward.credit=shared`` (the paper's): the basis, :math:`c_v(n-1) - c_v(n)` (``reward.basis=delta``,
  0 at an episode's first slot) or :math:`-c_v(n)/s` (``utility``, s = ``reward.cost_scale``);
- ``reward.credit=counterfactual`` (ours, default) for an agent of per-MU resources only (shares, power,
  α): the difference reward :math:`(c_v^{idle}(n) - c_v(n))/s`, where :math:`c_v^{idle}` is the same slot
  (same UAV positions, tasks and every other agent's actions) with this agent's resources at their idle
  action (:func:`thz_uav.views.idle_physical`: the equal split for shares and powers, α = 1/2). These
  resources act on their own slot only, and :math:`c_v^{idle}` does not depend on the agent's action, so
  maximising it is maximising −Σ c_v, with the other agents' and the tasks' noise taken out. An agent that
  moves a UAV keeps the basis: a move shapes every later slot;

an agent of the move alone gets the basis, or with ``reward.move_credit=team`` the basis averaged over the
scenario's UAVs (the same for each), or with ``reward.move_credit=proxy``
:math:`-(η E_{fly} + c_{unserved} + c^{idle}_{MU}(l_v) - c^{idle}_{MU}(\bar l_v))/s` (the MU cost under the idle
allocations where the UAV is, minus the same with the UAV at its MUs' centroid :math:`\bar l_v`: a term of
the tasks only, which takes their noise out; :math:`c_{unserved}` is the cost of the arrivals the UAV blocked,
0 in a static network); every agent then gets minus its penalty :math:`ζ_{ul}(Σω_{ul} − 1)^+`, :math:`ζ_{dl}(Σω_{dl} − 1)^+`, :math:`ν(Σp − P_{max})^+`,
:math:`ξ h_v` for the resources it controls (0 under the feasible softmax map, except the separation).
"""
from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from thz_uav import allocation, views
from thz_uav import resources as registry
from thz_uav.core import SlotResult, _scale_to_budget, mu_slot_cost, mu_slot_quantities
from thz_uav.p11 import make_p11_solver
from thz_uav.params import Params


def _budget_fields() -> tuple[tuple[str, str], ...]:
    """(resource, its PhysicalActions / SlotResult field) of every budgeted resource."""
    return tuple((name, registry.get(name).field) for name in registry.budgeted())


def _encodings(params: Params, encoding_of: Mapping[str, str] | None) -> dict[str, str]:
    """Every resource's block encoding: the learned agents' maps, overridden by ``encoding_of``."""
    return {r: views.encoding(r, params) for r in views.RESOURCES} | dict(encoding_of or {})


def counterfactual_allocations(blocks: Mapping[str, np.ndarray], encoding_of: Mapping[str, str], params: Params,
                               mask: np.ndarray, idle: Sequence[str], actual: SlotResult | None = None) -> dict[str, np.ndarray]:
    """Physical per-MU allocations ``{field: [K, V, M]}`` (α and every budgeted resource's field) of the slot's action
    ``blocks`` with the resources in ``idle`` at their idle action, within budget (scaled as the core does).

    ``actual``: the slot's result; while α is not idle, the other resources are the core's own values from
    it instead of being mapped again (their map depends on α only)."""
    mask = np.asarray(mask, dtype=bool)
    fields = _budget_fields()
    if actual is not None and "alpha" not in idle:
        out = {"alpha": actual.alpha, **{key: getattr(actual, key) for _, key in fields}}
        for name, key in fields:
            if name in idle:
                out[key] = views.idle_physical(name, params, mask, actual.alpha)
        return out
    if "alpha" in idle:
        alpha = views.idle_physical("alpha", params, mask, None)
    else:
        alpha = views.block_to_physical("alpha", blocks["alpha"], encoding_of["alpha"], params)
    alpha = np.where(mask, np.clip(alpha, 0.0, 1.0), 0.0)
    out = {"alpha": alpha}
    for name, key in fields:
        if name in idle:
            value = views.idle_physical(name, params, mask, alpha)
        else:
            value = views.block_to_physical(name, blocks[name], encoding_of[name], params, mask, alpha)
        value = np.where(mask, np.maximum(value, 0.0), 0.0)
        out[key] = _scale_to_budget(value, views.get_resource(name).budget_value(params))[0]
    return out


def extra_values(params: Params, result: SlotResult, idle: Sequence[str]) -> dict[str, np.ndarray]:
    """The registered resources beyond the five: their slot values, those in ``idle`` at their idle action."""
    return {name: (views.idle_physical(name, params, result.mu_mask, result.alpha) if name in idle else value)
            for name, value in result.extra.items()}


def mu_cost(params: Params, result: SlotResult, alloc: Mapping[str, np.ndarray], p11_solver,
            extra: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
    """The MU part of c_v, η Σ_u E_u + (1 − η) Σ_u T_u ``[K, V]``, of ``result``'s slot (its distances after
    the move, its tasks) under the allocations ``alloc`` (fields of :class:`~thz_uav.core.SlotResult`: the
    shares, powers and α), the registered resources' ``extra`` values (default the slot's), and CPU frequencies
    by P1.1 unless such a resource sets them."""
    extra = result.extra if extra is None else extra
    q = mu_slot_quantities(params, result.distance_m, result.task_bits, result.mu_mask, p11_solver=p11_solver,
                           **alloc, **registry.physics_inputs(params, extra, result.mu_mask))
    return mu_slot_cost(params.objective.eta, q)


class RewardModel:
    """Rewards of a set of agents, with the state the ``delta`` basis needs (the previous slot's cost).

    Args:
        params: the simulator parameters (``reward`` and ``actions`` sections).
        agents: ``{name: resources}`` of the agents to reward.
        p11_solver: the P1.1 solver for the counterfactual slots (default: the configured one).
    """

    def __init__(self, params: Params, agents: Mapping[str, Sequence[str]], p11_solver=None):
        self.params = params
        self.agents = {name: views.check_resources(res) for name, res in agents.items()}
        self._p11 = p11_solver if p11_solver is not None else make_p11_solver(params)
        self.prev_cost: np.ndarray | None = None

    def move_proxy(self, result: SlotResult) -> np.ndarray:
        """The ``proxy`` move reward ``[K, V]`` (before the separation penalty), see the module docstring."""
        p = self.params
        mask = result.mu_mask
        every = registry.per_mu()
        idle, idle_extra = counterfactual_allocations({}, {}, p, mask, every), extra_values(p, result, every)
        here = mu_cost(p, result, idle, self._p11, idle_extra)
        count = np.maximum(mask.sum(axis=-1), 1)[..., None]
        centroid = np.where(mask[..., None], result.mu_xy_m, 0.0).sum(axis=2) / count
        rel = result.mu_xy_m - centroid[:, :, None, :]
        dist = np.where(mask, np.sqrt(p.scenario.altitude_m**2 + rel[..., 0]**2 + rel[..., 1]**2), p.scenario.altitude_m)
        q = mu_slot_quantities(p, dist, result.task_bits, mask, p11_solver=self._p11, **idle,
                               **registry.physics_inputs(p, idle_extra, mask))
        there = mu_slot_cost(p.objective.eta, q)
        return -(p.objective.eta * result.e_fly_j + result.unserved_cost + here - there) / p.reward.cost_scale

    def uses_proxy(self, name: str) -> bool:
        """Whether agent ``name`` (the move alone) gets the ``proxy`` move reward."""
        return self.params.reward.move_credit == "proxy" and self.agents[name] == ("move",)

    def uses_team(self, name: str) -> bool:
        """Whether agent ``name`` (the move alone) gets the ``team`` move reward (the basis averaged over UAVs)."""
        return self.params.reward.move_credit == "team" and self.agents[name] == ("move",)

    def uses_counterfactual(self, name: str) -> bool:
        """Whether agent ``name`` is rewarded with its counterfactual gain (per-MU resources only)."""
        return self.params.reward.credit == "counterfactual" and "move" not in self.agents[name]

    def reset(self) -> None:
        """A new episode in every scenario: the ``delta`` basis starts at 0 again."""
        self.prev_cost = None

    def base(self, result: SlotResult) -> np.ndarray:
        """The shared basis ``[K, V]`` of this slot (does not advance the state)."""
        if self.params.reward.basis == "delta":
            return np.zeros_like(result.cost) if self.prev_cost is None else self.prev_cost - result.cost
        return -result.cost / self.params.reward.cost_scale

    def counterfactual_gain(self, result: SlotResult, blocks: Mapping[str, np.ndarray],
                            encoding_of: Mapping[str, str], resources: Sequence[str]) -> np.ndarray:
        """(c_v with ``resources`` idle − c_v) / cost_scale ``[K, V]`` for the slot of ``result``."""
        alloc = counterfactual_allocations(blocks, encoding_of, self.params, result.mu_mask, resources, result)
        if self.params.actions.allocation == "optimal":  # the core solves the shares for the slot's α
            alloc.update(zip((key for _, key in _budget_fields()), allocation.allocate_given_alpha(
                self.params, result.distance_m, result.task_bits, result.mu_mask, alloc["alpha"])))
        idle_cost = mu_cost(self.params, result, alloc, self._p11, extra_values(self.params, result, resources))
        actual = result.mu_cost(self.params.objective.eta)
        return (idle_cost - actual) / self.params.reward.cost_scale

    def uses_mu_credit(self, name: str) -> bool:
        """Whether agent ``name`` (α alone) is updated on one advantage per MU (``reward.alpha_credit``, ``auto``
        resolved: :func:`thz_uav.views.alpha_credit`)."""
        return views.alpha_credit(self.params) == "per_mu" and self.agents[name] == ("alpha",)

    def alpha_flip_gain(self, result: SlotResult, blocks: Mapping[str, np.ndarray],
                        encoding_of: Mapping[str, str], exact_shares: bool = False) -> np.ndarray:
        """(c_v with MU u's α flipped − c_v) / cost_scale ``[K, V, M]`` per MU u of the slot of ``result``, 0 in padded
        slots: Q(α_u) − Q(1 − α_u) of MU u's choice, with Q = −c_v / cost_scale and everything else as it was (the
        positions, the tasks, every other MU's α, the agents' blocks of the shares and powers, mapped again for the
        flipped α as the core maps them, the CPU by P1.1). The M flipped slots are evaluated in one batch. With
        ``exact_shares`` the shares and powers are instead solved for the slot's α and for each flipped α alike
        (:func:`thz_uav.allocation.allocate_given_alpha`), and the gain is the difference of those two costs: the
        flip judged with the shares following it, as the reference's BCD judges it
        (``experiments/alpha_exact_credit.py``).

        Under the binary map the exact advantage of MU u's choice given the rest of the slot is then
        (1 − π(α_u)) times this (α acts on its own slot only), which :mod:`agents.mu_credit` trains on."""
        mask = np.asarray(result.mu_mask, dtype=bool)
        flip = np.eye(mask.shape[-1], dtype=bool)[:, None, None, :] & mask  # [flipped MU, K, V, M]
        alphas = np.where(flip, 1.0 - result.alpha, result.alpha)
        if exact_shares:  # the slot's own α last, judged with the shares solved for it as the flips are
            alphas = np.concatenate([alphas, np.asarray(result.alpha, dtype=np.float64)[None]])
        costs = self._alpha_costs(alphas, mask, result.distance_m, result.task_bits, result.extra, blocks,
                                  encoding_of, exact_shares=exact_shares)
        actual = costs[-1] if exact_shares else result.mu_cost(self.params.objective.eta)
        cost_flipped = costs[:-1] if exact_shares else costs
        gain = (np.moveaxis(cost_flipped, 0, -1) - actual[..., None]) / self.params.reward.cost_scale
        return np.where(mask, gain, 0.0)

    def alpha_polish(self, result: SlotResult, blocks: Mapping[str, np.ndarray], encoding_of: Mapping[str, str],
                     max_flips: int | None = None, alpha: np.ndarray | None = None) -> np.ndarray:
        """The slot's binary α ``[K, V, M]`` improved by greedy single flips: in every UAV, the one MU flip that lowers
        c_v the most (as :meth:`alpha_flip_gain` evaluates flips: everything else as it was), repeated until no flip
        lowers it (by more than 1e-12 relative) or ``max_flips`` flips per UAV (default M). So the result is a local
        optimum of c_v over α, one flip away from none better, that costs at most what the starting α costs; 0 in
        padded slots. The start is ``result``'s α, or ``alpha`` (binary, ``[K, V, M]``) with ``blocks`` the shares
        and powers to judge it with, at ``result``'s positions and tasks. The UAVs are independent given the slot, so
        each round evaluates only those the last one changed."""
        mask = np.asarray(result.mu_mask, dtype=bool)
        K, V, M = mask.shape

        def rows(x):  # [K, V, ...] -> [K·V, 1, ...]: one row per UAV
            x = np.asarray(x)
            return x.reshape(K * V, 1, *x.shape[2:])

        uav = {"mask": rows(mask), "distance_m": rows(result.distance_m), "task_bits": rows(result.task_bits),
               "extra": {name: rows(value) for name, value in result.extra.items()},
               "blocks": {r: rows(block) for r, block in blocks.items()}}
        given = alpha is not None
        alpha = np.where(uav["mask"], rows(alpha if given else result.alpha) > 0.5, False).astype(np.float64)
        if given:
            cost = self._alpha_costs(alpha[None], encoding_of=encoding_of, **uav)[0]  # [K·V, 1]
        else:
            cost = rows(result.mu_cost(self.params.objective.eta))
        active = np.flatnonzero(uav["mask"].any(axis=-1)[:, 0])
        flip = np.eye(M, dtype=bool)[:, None, None, :]  # [flipped MU, 1, 1, M]
        for _ in range(M if max_flips is None else max_flips):
            if active.size == 0:
                break
            pick = {"mask": uav["mask"][active], "distance_m": uav["distance_m"][active],
                    "task_bits": uav["task_bits"][active],
                    "extra": {name: value[active] for name, value in uav["extra"].items()},
                    "blocks": {r: block[active] for r, block in uav["blocks"].items()}}
            candidates = np.where(flip & pick["mask"], 1.0 - alpha[active], alpha[active])  # [M, active, 1, M]
            flipped = self._alpha_costs(candidates, encoding_of=encoding_of, **pick)[:, :, 0]  # [M, active]
            flipped = np.where(pick["mask"][:, 0, :].T, flipped, np.inf)
            best = np.argmin(flipped, axis=0)
            best_cost = flipped[best, np.arange(active.size)]
            better = best_cost < cost[active, 0] - 1e-12 * np.abs(cost[active, 0])
            active, best, best_cost = active[better], best[better], best_cost[better]
            alpha[active, 0, best] = 1.0 - alpha[active, 0, best]
            cost[active, 0] = best_cost
        return alpha.reshape(K, V, M)

    def _alpha_costs(self, alphas: np.ndarray, mask: np.ndarray, distance_m: np.ndarray, task_bits: np.ndarray,
                     extra: Mapping[str, np.ndarray], blocks: Mapping[str, np.ndarray],
                     encoding_of: Mapping[str, str] | None = None, exact_shares: bool = False) -> np.ndarray:
        """c_v ``[C, K, V]`` of a slot (its ``[K, V, M]`` mask, distances after the move, tasks and registered
        resources' values, the agents' action blocks) under each of C binary α's ``alphas`` ``[C, K, V, M]``: the
        shares and powers of ``blocks`` mapped for each α as the core maps them (or solved for it under
        ``actions.allocation=optimal``, or ``exact_shares``), the CPU by P1.1. The C candidates are evaluated in one
        batch."""
        p = self.params
        enc = _encodings(p, encoding_of)
        if enc["alpha"] != "binary":
            raise ValueError("reward.alpha_credit=per_mu needs the binary α map: set actions.alpha=binary "
                             "(or auto under compute.delay_model=sequential), or reward.alpha_credit=slot")
        mask = np.asarray(mask, dtype=bool)
        c = alphas.shape[0]
        alphas = np.asarray(alphas).reshape(-1, *mask.shape[1:])

        def tile(x: np.ndarray) -> np.ndarray:  # [K, ...] -> [C·K, ...], the slot once per candidate
            x = np.asarray(x)
            return np.broadcast_to(x, (c,) + x.shape).reshape(-1, *x.shape[1:])

        mask_t = tile(mask)
        candidates = {r: tile(block) for r, block in blocks.items()}
        candidates["alpha"] = np.where(alphas > 0.5, 1.0, -1.0)  # the binary map reads a > 0
        alloc = counterfactual_allocations(candidates, enc, p, mask_t, ())
        if exact_shares or p.actions.allocation == "optimal":  # the shares solved for each candidate's α
            alloc.update(zip((key for _, key in _budget_fields()), allocation.allocate_given_alpha(
                p, tile(distance_m), tile(task_bits), mask_t, alloc["alpha"])))
        extra = {name: tile(value) for name, value in extra.items()}
        q = mu_slot_quantities(p, tile(distance_m), tile(task_bits), mask_t, p11_solver=self._p11,
                               **alloc, **registry.physics_inputs(p, extra, mask_t))
        return mu_slot_cost(p.objective.eta, q).reshape(c, *mask.shape[:-1])

    def __call__(self, result: SlotResult, blocks: Mapping[str, np.ndarray] | None = None,
                 encoding_of: Mapping[str, str] | None = None) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """(rewards, penalties) ``{name: [K, V]}`` of the slot just simulated, then the state advances
        (call :meth:`reset` after a truncation). ``blocks``: the agents' action blocks of the slot and
        ``encoding_of`` their encodings (both needed by the counterfactual credit)."""
        base = None
        rewards, penalties = {}, {}
        enc = _encodings(self.params, encoding_of)
        for name, resources in self.agents.items():
            if self.uses_counterfactual(name):
                if blocks is None:
                    raise ValueError("the counterfactual credit needs the slot's action blocks")
                gain = self.counterfactual_gain(result, blocks, enc, resources)
            elif self.uses_proxy(name):
                gain = self.move_proxy(result)
            elif self.uses_team(name):
                base = self.base(result) if base is None else base
                gain = np.broadcast_to(base.mean(axis=-1, keepdims=True), base.shape).copy()
            else:
                base = self.base(result) if base is None else base
                gain = base
            penalties[name] = views.penalty(result, resources, self.params)
            rewards[name] = gain - penalties[name]
        self.prev_cost = result.cost
        return rewards, penalties

    def state_dict(self) -> dict[str, Any]:
        return {"prev_cost": None if self.prev_cost is None else self.prev_cost.copy()}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.prev_cost = None if state["prev_cost"] is None else np.array(state["prev_cost"])
