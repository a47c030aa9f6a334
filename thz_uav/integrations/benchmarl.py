"""A BenchMARL task for the PettingZoo env, outside BenchMARL's tree: one group per resource, flat observations, every
action a Box (α read as 1[a > 0]), the global state for centralised critics.

    pip install -e ".[benchmarl]"        # its own venv: BenchMARL pins torchrl<0.12, the examples extra 0.15

    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig
    from thz_uav.integrations.benchmarl import MecUavTask

    task = MecUavTask.PAPER.get_task()                      # or .get_task({"overrides": {"scenario.num_mus": 20}})
    Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(), model_config=MlpConfig.get_from_yaml(),
               critic_model_config=MlpConfig.get_from_yaml(), seed=0, config=ExperimentConfig.get_from_yaml()).run()

The task's config is ``{"preset": <a preset of thz_uav/configs>, "overrides": {dotted key: value}}``; the task's
name picks the default preset (``PAPER``: ``paper``, ``DYNAMIC``: ``dynamic``). ``examples/benchmarl_mappo.py``
trains MAPPO, IPPO or MASAC and evaluates the result on the project's evaluation episodes (:func:`benchmarl_agents`).
"""
from __future__ import annotations

import copy
from typing import Any, Callable, Dict, List, Optional

import numpy as np

try:
    from benchmarl.environments.common import Task, TaskClass
    from torchrl.data import Composite
    from torchrl.envs import EnvBase
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
except ImportError as exc:  # pragma: no cover - depends on the install
    raise ImportError('thz_uav.integrations.benchmarl needs BenchMARL: pip install -e ".[benchmarl]" '
                      '(in its own venv: it pins torchrl<0.12)') from exc

from thz_uav import views
from thz_uav.envs import parallel_env
from thz_uav.params import Params, load_params


def make_parallel_env(config: Dict[str, Any]):
    """The PettingZoo env of a task config, in the form BenchMARL's models take (see the module docstring)."""
    params = load_params(config.get("preset", "paper"), dict(config.get("overrides") or {}))
    return parallel_env(params=params, naming="resource", flat_observations=True, box_actions=True,
                        render_mode="rgb_array")


class MecUavClass(TaskClass):
    """BenchMARL's task class for the env (continuous actions only; every group is one resource, its agents the
    UAVs)."""

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: Optional[int],
                    device) -> Callable[[], EnvBase]:
        if not continuous_actions:
            raise ValueError("the thz_uav task has continuous actions only (α is a Box read as 1[a > 0]); "
                             "use a continuous algorithm setting (BenchMARL's prefer_continuous_actions=True)")
        config = copy.deepcopy(self.config)

        def make() -> EnvBase:
            env = make_parallel_env(config)
            return PettingZooWrapper(env=env, group_map=env.group_map(), use_mask=False, return_state=True,
                                     categorical_actions=False, seed=seed, device=device)
        return make

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env: EnvBase) -> bool:
        return True

    def max_steps(self, env: EnvBase) -> int:
        return int(env.params.scenario.num_slots)  # the wrapped PettingZoo env's, through TorchRL's attribute passing

    def group_map(self, env: EnvBase) -> Dict[str, List[str]]:
        return env.group_map

    def _group_keys(self, env: EnvBase, keep: str) -> Optional[Composite]:
        spec = env.observation_spec.clone()
        for group in self.group_map(env):
            for key in list(spec[group].keys()):
                if key != keep:
                    del spec[group][key]
            if spec[group].is_empty():
                del spec[group]
        if "state" in spec.keys():
            del spec["state"]
        return None if spec.is_empty() else spec

    def observation_spec(self, env: EnvBase) -> Composite:
        return self._group_keys(env, "observation")

    def info_spec(self, env: EnvBase) -> Optional[Composite]:
        return self._group_keys(env, "info")

    def state_spec(self, env: EnvBase) -> Optional[Composite]:
        return Composite({"state": env.observation_spec["state"].clone()})

    def action_mask_spec(self, env: EnvBase) -> Optional[Composite]:
        return None

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec

    @staticmethod
    def env_name() -> str:
        return "thz_uav"


class MecUavTask(Task):
    """The env's tasks: one per preset. ``get_task(config)`` merges ``config`` into the preset's default."""

    PAPER = None
    DYNAMIC = None

    @staticmethod
    def associated_class():
        return MecUavClass

    def get_task(self, config: Optional[Dict[str, Any]] = None) -> TaskClass:
        return MecUavClass(name=self.name, config={"preset": self.name.lower(), "overrides": {}, **(config or {})})


def benchmarl_agents(policy, params: Params) -> list[tuple]:
    """A trained BenchMARL policy (``experiment.policy``) as the project's evaluation agents ((resources, predict,
    learned) triples, :func:`agents.evaluation.run_episodes`): each group's deterministic action on the rows."""
    import torch
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    V = params.scenario.num_uavs
    space = views.observation_space(params)
    groups = views.RESOURCES  # the env's group_map(): one group per resource, named by it
    last: list = [None, None]  # (the rows last acted on, held so that identity cannot be reused; their actions)

    def act(obs) -> dict[str, np.ndarray]:
        if last[0] is not obs:  # one policy call per slot for every group
            rows = next(iter(obs.values())).shape[0]
            flat = np.concatenate([np.asarray(obs[k], dtype=np.float32).reshape(rows, -1) for k in space.spaces], 1)
            flat = torch.as_tensor(flat).reshape(rows // V, V, -1)
            td = TensorDict({g: TensorDict({"observation": flat}, batch_size=[rows // V, V])
                             for g in groups}, batch_size=[rows // V])
            with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
                out = policy(td)
            last[:] = obs, {g: out[g, "action"].reshape(rows, -1).cpu().numpy().astype(np.float64)
                            for g in groups}
        return last[1]

    def predict_for(resource: str):
        return lambda obs: np.clip(act(obs)[resource], -1.0, 1.0)

    return [((r,), predict_for(r), True) for r in views.RESOURCES]


__all__ = ["MecUavTask", "MecUavClass", "make_parallel_env", "benchmarl_agents"]
