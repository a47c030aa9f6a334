"""RLlib (new API stack) on the PettingZoo env: one RLModule per resource type, shared over the UAVs.

    pip install -e ".[rllib]"

    from thz_uav.integrations.rllib import ppo_config, rllib_agents
    algo = ppo_config({"scenario.num_mus": 20}).build_algo()
    algo.train()
    # evaluated like every method of the project, on the same seeded episodes:
    from agents.evaluation import run_episodes
    cost = run_episodes(params, rllib_agents(algo, params), episodes=10, seed=123)["cost"]

RLlib's plain ``ParallelPettingZooEnv(parallel_env())`` fails on the default Dict observations (RLlib has no default
encoder for them) and then on α's ``MultiBinary``; :func:`env_creator` builds the env with ``flat_observations=True``
and ``box_actions=True`` and ``naming="resource"`` (agents ``alpha_0``, ``uplink_1``, …), and :func:`ppo_config`
maps every agent to its resource type's module. ``examples/rllib_ppo.py`` trains and evaluates one.
"""
from __future__ import annotations

import importlib.util
from typing import Any, Mapping, Sequence

import numpy as np

from thz_uav import resources as registry
from thz_uav import views
from thz_uav.envs import parallel_env
from thz_uav.params import Params

ENV_NAME = "thz_uav_mec_uav"
"""The name :func:`register` gives the env in RLlib's registry."""


def _require_rllib():
    if importlib.util.find_spec("ray") is None or importlib.util.find_spec("ray.rllib") is None:
        raise ImportError('thz_uav.integrations.rllib needs RLlib: pip install -e ".[rllib]"')


def agent_type(agent_id: str) -> str:
    """The resource type of a ``naming="resource"`` agent (``alpha_0`` -> ``alpha``): its module's id."""
    return agent_id.rsplit("_", 1)[0]


def policy_mapping(agent_id: str, episode: Any = None, **kwargs) -> str:
    """RLlib's ``policy_mapping_fn``: every UAV's agent of one resource acts with that resource's module."""
    return agent_type(agent_id)


def make_parallel_env(env_config: Mapping[str, Any] | None = None):
    """The PettingZoo env in RLlib's form; ``env_config`` holds :class:`~thz_uav.envs.MecUavParallelEnv`'s keyword
    arguments (``overrides``, ``params``, ``resources``, ``others``, ``max_cycles``)."""
    kwargs = dict(env_config or {})
    for key in ("naming", "flat_observations", "box_actions"):
        if key in kwargs:
            raise ValueError(f"env_config['{key}'] is set by the RLlib helper; leave it out")
    return parallel_env(**kwargs, naming="resource", flat_observations=True, box_actions=True)


def env_creator(env_config: Mapping[str, Any] | None = None):
    """RLlib's env creator: :func:`make_parallel_env` inside RLlib's ``ParallelPettingZooEnv``."""
    _require_rllib()
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    return ParallelPettingZooEnv(make_parallel_env(dict(env_config or {})))


def register(name: str = ENV_NAME) -> str:
    """Register :func:`env_creator` under ``name`` with ``ray.tune``; returns the name."""
    _require_rllib()
    from ray.tune.registry import register_env

    register_env(name, env_creator)
    return name


def module_ids(env_config: Mapping[str, Any] | None = None) -> list[str]:
    """The resource types of the env's agents, in the registry's order: one RLModule each."""
    agents = make_parallel_env(env_config).possible_agents
    return list(dict.fromkeys(agent_type(a) for a in agents))


def ppo_config(overrides: Mapping[str, Any] | None = None, resources: Sequence[str] | None = None, **env_kwargs):
    """A ``PPOConfig`` on the new API stack for the env with these ``overrides`` (dotted keys): one default RLModule
    per resource type, agents mapped by :func:`policy_mapping`, sampling in the driver (``num_env_runners=0``).
    Chain RLlib's own setters on it (``.training(...)``, ``.env_runners(...)``) before ``build_algo()``."""
    _require_rllib()
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    env_config = {**env_kwargs, "overrides": dict(overrides or {})}
    if resources is not None:
        env_config["resources"] = tuple(resources)
    ids = module_ids(env_config)
    return (PPOConfig()
            .environment(register(), env_config=env_config)
            .multi_agent(policies=set(ids), policy_mapping_fn=policy_mapping, policies_to_train=ids)
            .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={i: RLModuleSpec() for i in ids}))
            .env_runners(num_env_runners=0))


def _flat_rows(obs: Mapping[str, np.ndarray], space) -> np.ndarray:
    """Observation rows ``{key: [rows, ...]}`` flattened as :func:`gymnasium.spaces.flatten` does one row."""
    rows = next(iter(obs.values())).shape[0]
    return np.concatenate([np.asarray(obs[k], dtype=np.float32).reshape(rows, -1) for k in space.spaces], axis=1)


def module_predict(module, space):
    """A deterministic :data:`agents.evaluation.Predict` from an RLModule: its inference distribution's mode on
    the flattened rows, clipped to [−1, 1] (where RLlib's action unsquashing clips it in training)."""
    import torch
    from ray.rllib.core.columns import Columns

    dist_cls = module.get_inference_action_dist_cls()

    def predict(obs):
        with torch.no_grad():
            out = module.forward_inference({Columns.OBS: torch.as_tensor(_flat_rows(obs, space))})
            action = dist_cls.from_logits(out[Columns.ACTION_DIST_INPUTS]).to_deterministic().sample()
        return np.clip(action.cpu().numpy().astype(np.float64), -1.0, 1.0)
    return predict


def rllib_agents(algo, params: Params, resources: Sequence[str] | None = None) -> list[tuple]:
    """The trained modules of ``algo`` as the project's evaluation agents ((resources, predict, learned)
    triples, :func:`agents.evaluation.run_episodes`); resources outside ``resources`` (default all) fly and
    allocate as the env's ``others`` do, Fairness_All."""
    from thz_uav.baselines import fairness_all

    learned = views.check_resources(resources) if resources is not None else views.RESOURCES
    space = views.observation_space(params)
    agents = [((r,), module_predict(algo.get_module(registry.get(r).agent_type), space), True) for r in learned]
    fixed = tuple(r for r in views.RESOURCES if r not in learned)
    if fixed:
        policy = fairness_all(params, fixed)
        agents.append((fixed, lambda obs: policy.predict(obs, deterministic=True)[0], False))
    return agents


__all__ = ["ENV_NAME", "agent_type", "policy_mapping", "make_parallel_env", "env_creator", "register", "module_ids",
           "ppo_config", "module_predict", "rllib_agents"]
