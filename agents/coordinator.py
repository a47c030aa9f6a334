"""The lockstep coordinator: several agents, one simulator core, one process (paper Algorithm 1).

Each tick, every agent acts for every (scenario, UAV) row, the core advances one slot, each learnable
agent receives its own reward, and every ``n_steps`` ticks each PPO model is trained on its rollout.
A learnable agent is an ordinary SB3 ``PPO`` whose ``env`` is a spaces-only ``VecEnv`` of K·V rows;
everything that touches SB3's internals (buffer writes, update preparation, model state) is in
:mod:`agents.sb3_bridge`. Observations are fresh arrays every tick; models get distinct seeds derived
from the run seed.
"""
from __future__ import annotations

import io
import os
import random
import time
from collections import defaultdict
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
import yaml
from stable_baselines3 import PPO
from stable_baselines3.common.utils import obs_as_tensor, set_random_seed

from thz_uav import views
from thz_uav.core import SimCore
from thz_uav.metrics import slot_metrics
from thz_uav.rewards import RewardModel

from agents import sb3_bridge as sb3
from agents.algorithms import AgentSpec, agent_specs
from agents.config import POLISH_LOSSES, RunConfig, run_config_from_dict, validate_run
from agents.mu_credit import train_with_mu_credit
from agents.normalize import ObsNormalizer, RewardScaler, save_normalizer
from agents.safe_io import UnsafeFileError, read_file, write_bytes, write_file
from agents.stacked import StackedGroup, stackable_groups

CHECKPOINT_VERSION = 2
"""2: the verified data format of :mod:`agents.safe_io` (1 was a plain pickle, refused now)."""


def _derived_seeds(seed: int, count: int) -> list[int]:
    """``count`` distinct 31-bit seeds derived from the run seed."""
    return [int(s.generate_state(1)[0] % (2**31 - 1)) for s in np.random.SeedSequence(seed).spawn(count)]


def _global_rng_state() -> dict[str, Any]:
    """torch, numpy and random global states (SB3 samples actions and minibatches from them)."""
    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}


def _set_global_rng_state(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])


class Coordinator:
    """Steps a list of agents in lockstep against one :class:`~thz_uav.core.SimCore`.

    Args:
        cfg: the run configuration (simulator, training, evaluation, seed).
        specs: the agents; default :func:`agents.algorithms.agent_specs` of ``cfg.train.algo``.
        run_dir: where TensorBoard events and checkpoints go (``None``: nothing is written).
        workers: threads that run the models' PPO updates side by side (each with one torch thread). The
            result does not depend on it, bit for bit; use the cores the run may have to itself.
    """

    def __init__(self, cfg: RunConfig, specs: list[AgentSpec] | None = None, run_dir: str | Path | None = None,
                 _purge_step: int | None = None, workers: int = 1):
        torch.set_num_threads(1)
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be a positive int, got {workers!r}")
        self.workers = workers
        self._pool: ThreadPoolExecutor | None = None
        self.cfg = validate_run(cfg)
        self.params = cfg.params
        self.specs = list(specs) if specs is not None else agent_specs(cfg)
        controlled = [r for spec in self.specs for r in spec.resources]
        if sorted(controlled) != sorted(views.RESOURCES):
            raise ValueError(f"the agents must control each of {views.RESOURCES} exactly once, got {controlled}")
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.rows = cfg.rows
        self.n_steps = cfg.n_steps
        self.core = SimCore(self.params, cfg.train.num_scenarios, num_mus_min=cfg.train.num_mus_min)
        # how each resource's block is read: the configured maps for learned agents, linear for fixed policies
        self.encoding_of = {r: views.encoding(r, self.params, spec.learnable or spec.learned_encoding)
                            for spec in self.specs for r in spec.resources}
        self.rewards = RewardModel(self.params, {s.name: s.resources for s in self.specs if s.learnable})
        self.obs_space = views.observation_space(self.params)
        self.normalizer = ObsNormalizer(self.obs_space["uav"].shape[0], self.obs_space["mus"].shape[1],
                                        enabled=cfg.train.normalize_obs)

        seeds = _derived_seeds(cfg.seed, len(self.specs) + 1)
        self.models: dict[str, PPO] = {}
        for spec, seed in zip(self.specs, seeds):
            if spec.learnable:
                self.models[spec.name] = self._make_model(spec, seed)
            elif callable(getattr(spec.policy, "seed", None)):  # a baseline's own RNG (an SB3 model's .seed is an int)
                spec.policy.seed(seed)
        set_random_seed(seeds[-1])  # global torch/numpy/random state of the run, after the models' own seeding
        # reward.alpha_credit=per_mu: the α agent keeps a per-MU advantage and has its own update (agents.mu_credit)
        self._mu_credit = {name for name in self.models if self.rewards.uses_mu_credit(name)}
        for name in self._mu_credit:
            sb3.use_mu_credit_buffer(self.models[name])
        # train.kernels=stacked: the models of one per-MU architecture computed and trained as one network
        self.groups: list[tuple[list[str], StackedGroup]] = []
        if cfg.train.kernels == "stacked":
            stackable = {name: model for name, model in self.models.items() if name not in self._mu_credit}
            self.groups = [(names, StackedGroup([self.models[n] for n in names])) for names in stackable_groups(stackable)]
        self._stacked = {name for names, _ in self.groups for name in names}
        # train.move_decay: the agents that move a UAV and control nothing else
        self._move_decay = {s.name for s in self.specs if s.learnable and tuple(s.resources) == ("move",)
                            and cfg.train.move_decay > 0}
        self._rng_state = _global_rng_state()  # swapped in while learning, so two coordinators never share it
        self._learning = False

        self.loggers: dict[str, Any] = {}
        if self.run_dir is not None:
            for name in list(self.models) + ["network"]:
                self.loggers[name] = sb3.tensorboard_logger(self.run_dir / "tb" / name, _purge_step)
            if not _purge_step:  # a new run (0: over the events of a killed attempt that left no checkpoint)
                text = "```\n" + yaml.safe_dump(cfg.to_dict(), sort_keys=False) + "\n```"
                sb3.log_text(self.loggers["network"], "config", text)
        for name, model in self.models.items():
            model.set_logger(self.loggers.get(name) or sb3.null_logger())

        self.num_timesteps = 0
        self.rollout_pos = 0
        self.episodes_done = 0
        self.core.reset(seed=cfg.seed)
        self._raw_obs = views.rows(views.observe(self.core))
        self.normalizer.update(self._raw_obs)
        last_obs = self.normalizer(self._raw_obs)
        for model in self.models.values():
            sb3.reset_episode_starts(model, last_obs)
        self.reward_scalers = {name: RewardScaler(self.rows, cfg.train.gamma, enabled=cfg.train.normalize_reward)
                               for name in self.models}
        self._episode_rewards = {s.name: np.zeros(self.rows) for s in self.specs if s.learnable}
        self._episode_penalties = {s.name: np.zeros(self.rows) for s in self.specs if s.learnable}
        self._episode_metrics: dict[str, list[np.ndarray]] = defaultdict(list)
        self._finished: dict[str, list[float]] = defaultdict(list)  # per-episode stats awaiting a log dump
        self.history: list[dict[str, float]] = []  # one row per finished episode batch
        self._stop_requested = False
        self.sim_seconds = 0.0

    # ------------------------------------------------------------------ models
    def _make_model(self, spec: AgentSpec, seed: int) -> PPO:
        return sb3.build_model(self.cfg, spec, seed)

    # ------------------------------------------------------------------ acting
    def act(self, raw_obs: dict[str, np.ndarray], deterministic: bool = False,
            norm_obs: dict[str, np.ndarray] | None = None):
        """Every agent's action for the observation rows: (blocks for the core, per-agent rollout data)."""
        K, V = self.core.num_scenarios, self.params.scenario.num_uavs
        if norm_obs is None and self.models:
            norm_obs = self.normalizer(raw_obs)
        blocks, rollout = {}, {}
        obs_t = obs_as_tensor(norm_obs, "cpu") if self.models else None  # one tensor view for every model
        stacked = {name: sampler for names, group in self.groups for name, sampler in zip(names, group.rollout(obs_t))}
        for spec in self.specs:
            if spec.learnable:
                model = self.models[spec.name]
                if spec.name in stacked:  # sampled here, in the agents' order, as policy(obs) would
                    actions, values, log_probs = stacked[spec.name](deterministic)
                else:
                    actions, values, log_probs = sb3.policy_step(model, obs_t, deterministic)
                actions = actions.cpu().numpy()
                rollout[spec.name] = (actions, values, log_probs)
                applied = np.clip(actions, -1.0, 1.0)
            else:
                applied, _ = spec.policy.predict(raw_obs, deterministic=True)
            applied = np.asarray(applied).reshape(K, V, -1)
            blocks.update(views.split_action(applied, spec.resources, self.params))
        return blocks, rollout

    def tick(self) -> None:
        """One slot of every scenario: act, step the core, store each model's transition."""
        p = self.params
        # the models' _last_obs is this tick's observation, already normalised at the end of the last tick
        last_obs = sb3.last_obs(next(iter(self.models.values()))) if self.models else None
        blocks, rollout = self.act(self._raw_obs, norm_obs=last_obs)
        start = time.perf_counter()
        result = self.core.step(views.physical_actions(self.core, blocks, self.encoding_of))
        self.sim_seconds += time.perf_counter() - start
        rewards, penalties = self.rewards(result, blocks, self.encoding_of)
        for name in self._mu_credit:
            credit = self._alpha_credit(result, blocks, last_obs)
            sb3.store_mu_credit(self.models[name], credit.reshape(self.rows, -1).astype(np.float32))
        for name in rewards:
            rewards[name] = rewards[name].reshape(-1).astype(np.float32)
            self._episode_rewards[name] += rewards[name]
            self._episode_penalties[name] += penalties[name].reshape(-1)
        for key, value in slot_metrics(result, p).items():
            self._episode_metrics[key].append(value)
        truncated = result.truncated
        for name in self.models:
            rewards[name] = self.reward_scalers[name](rewards[name], truncated)

        if truncated:
            terminal_obs = self.normalizer(views.rows(views.observe(self.core)))
            terminal_values = self._stacked_values(terminal_obs)
            for name, model in self.models.items():
                values = terminal_values[name].numpy() if name in terminal_values else sb3.predict_values(model, terminal_obs)
                rewards[name] = rewards[name] + model.gamma * values
            self._end_episode()
            self.core.reset()
            self.rewards.reset()

        self._raw_obs = views.rows(views.observe(self.core))
        self.normalizer.update(self._raw_obs)
        new_obs = self.normalizer(self._raw_obs)
        dones = np.full(self.rows, truncated, dtype=bool)
        for name, model in self.models.items():
            sb3.store_transition(model, rollout[name], rewards[name], new_obs, dones)
        self.num_timesteps += self.rows

    def _alpha_credit(self, result, blocks, norm_obs) -> np.ndarray:
        """The α agent's per-MU credit ``[K, V, M]`` of the slot just stepped: each MU's flip gain, or under a polish
        loss +1 where the polished α keeps the drawn choice and −1 where it flips it (``polish_mean`` polishes the α
        policy's mode under the other agents' mean actions, one deterministic forward that draws no random number)."""
        loss = self.cfg.train.alpha_loss
        if loss not in POLISH_LOSSES:
            return self.rewards.alpha_flip_gain(result, blocks, self.encoding_of)
        if loss == "polish":
            polished = self.rewards.alpha_polish(result, blocks, self.encoding_of)
        else:
            means, _ = self.act(self._raw_obs, deterministic=True, norm_obs=norm_obs)
            polished = self.rewards.alpha_polish(result, means, self.encoding_of, alpha=means["alpha"])
        kept = (polished > 0.5) == (np.asarray(result.alpha) > 0.5)
        return np.where(result.mu_mask, np.where(kept, 1.0, -1.0), 0.0)

    def _end_episode(self) -> None:
        self.episodes_done += 1
        row = {"episode": self.episodes_done, "step": self.num_timesteps + self.rows}
        for name in self._episode_rewards:
            row[f"{name}/reward"] = float(self._episode_rewards[name].mean())
            row[f"{name}/penalty"] = float(self._episode_penalties[name].mean())
            self._finished[f"{name}/ep_rew_mean"].append(row[f"{name}/reward"])
            self._finished[f"{name}/ep_penalty_mean"].append(row[f"{name}/penalty"])
            self._episode_rewards[name][:] = 0.0
            self._episode_penalties[name][:] = 0.0
        for key, values in self._episode_metrics.items():
            row[key] = float(np.mean(values))  # mean over slots and scenarios
            self._finished[f"network/{key}"].append(row[key])
        self._episode_metrics.clear()
        self.history.append(row)
        if "network" in self.loggers:
            logger = self.loggers["network"]
            for key, value in row.items():
                if key not in ("episode", "step") and "/" not in key:
                    logger.record(f"network/{key}", value)
            logger.record("network/episodes", self.episodes_done)
            logger.dump(step=row["step"])

    # ------------------------------------------------------------------ learning
    def _stacked_values(self, obs: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
        """V(obs) per row of every stacked model (one forward per group)."""
        if not self.groups:
            return {}
        obs_t = obs_as_tensor(obs, "cpu")
        return {name: v for names, group in self.groups for name, v in zip(names, group.predict_values(obs_t))}

    def _update(self, total_steps: int) -> None:
        # on this thread, model after model: values, advantages and each epoch's minibatch order (the global
        # numpy RNG draws of sequential SB3 updates, in their order); then the PPO updates, side by side
        last_values = self._stacked_values(sb3.last_obs(next(iter(self.models.values())))) if self.groups else {}
        own_loop = self._stacked | self._mu_credit
        orders = {name: sb3.prepare_update(model, total_steps, last_values.get(name), orders=name in own_loop)
                  for name, model in self.models.items()}
        tasks = [(lambda g=group, ns=names: g.train([orders[n] for n in ns])) for names, group in self.groups]
        loss = self.cfg.train.alpha_loss
        tasks += [(lambda m=self.models[n], o=orders[n]: train_with_mu_credit(m, o, loss=loss))
                  for n in self.models if n in self._mu_credit]
        tasks += [model.train for name, model in self.models.items() if name not in own_loop]
        if self.workers > 1 and len(tasks) > 1:
            if self._pool is None:
                self._pool = ThreadPoolExecutor(min(self.workers, len(tasks)), thread_name_prefix="ppo-update")
            list(self._pool.map(lambda task: task(), tasks))  # re-raises a worker's exception here
        else:
            for task in tasks:
                task()
        for name in self._move_decay:
            sb3.decay_mean_action(self.models[name], self.cfg.train.move_decay)
        for name, model in self.models.items():
            if name in self.loggers:
                for key in ("ep_rew_mean", "ep_penalty_mean"):
                    values = self._finished.pop(f"{name}/{key}", [])
                    if values:
                        model.logger.record(f"rollout/{key}", float(np.mean(values)))
                model.logger.dump(step=self.num_timesteps)
            sb3.finish_update(model)

    @property
    def rollout_steps(self) -> int:
        """Transitions per model per update (n_steps × rows)."""
        return self.n_steps * self.rows

    def target_steps(self, total_steps: int) -> int:
        """Where training ends: ``total_steps`` rounded up to whole rollouts, as SB3's ``learn`` does."""
        return -(-total_steps // self.rollout_steps) * self.rollout_steps

    def request_stop(self) -> None:
        """Ask :meth:`learn` to write a checkpoint and return at the next tick boundary (e.g. on Ctrl-C)."""
        self._stop_requested = True

    def learn(self, total_steps: int | None = None, on_tick: Callable[["Coordinator"], None] | None = None,
              checkpoint_dir: str | Path | None = None) -> bool:
        """Train until ``total_steps`` transitions (default ``cfg.train.total_steps``); True when finished,
        False when stopped early by :meth:`request_stop` (a checkpoint is written first)."""
        total_steps = total_steps or self.cfg.train.total_steps
        target = self.target_steps(total_steps)
        every = self.cfg.train.checkpoint_steps
        for model in self.models.values():
            model.policy.set_training_mode(False)
        _set_global_rng_state(self._rng_state)
        self._learning = True
        try:
            while self.num_timesteps < target:
                self.tick()
                self.rollout_pos += 1
                if self.rollout_pos == self.n_steps:
                    self._update(total_steps)
                    self.rollout_pos = 0
                if on_tick is not None:
                    on_tick(self)
                crossed = self.num_timesteps // every > (self.num_timesteps - self.rows) // every
                if checkpoint_dir is not None and (crossed or self._stop_requested):
                    self.save_checkpoint(checkpoint_dir)
                if self._stop_requested:
                    self._stop_requested = False
                    return False
            return True
        finally:
            self._learning = False
            self._rng_state = _global_rng_state()
            self.sync_models()

    def sync_models(self) -> None:
        """Write the stacked groups' weights and Adam states back into their SB3 models (``train.kernels=stacked``;
        done after :meth:`learn` and before every save and checkpoint; nothing to do otherwise)."""
        for _, group in self.groups:
            group.sync_to_models()

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        self.sync_models()
        models = {name: sb3.model_state(model) for name, model in self.models.items()}
        fixed = {s.name: s.policy.rng.bit_generator.state for s in self.specs
                 if not s.learnable and hasattr(s.policy, "rng")}
        return {
            "version": CHECKPOINT_VERSION, "config": self.cfg.to_dict(), "agents": [s.name for s in self.specs],
            "num_timesteps": self.num_timesteps, "rollout_pos": self.rollout_pos, "episodes_done": self.episodes_done,
            "core": self.core.state_dict(), "normalizer": self.normalizer.state_dict(),
            "prev_cost": self.rewards.state_dict()["prev_cost"],
            "raw_obs": {k: v.copy() for k, v in self._raw_obs.items()},
            "episode_rewards": {k: v.copy() for k, v in self._episode_rewards.items()},
            "episode_penalties": {k: v.copy() for k, v in self._episode_penalties.items()},
            "episode_metrics": {k: [x.copy() for x in v] for k, v in self._episode_metrics.items()},
            "reward_scalers": {k: v.state_dict() for k, v in self.reward_scalers.items()},
            "finished": dict(self._finished), "history": list(self.history), "models": models, "fixed": fixed,
            "rng": _global_rng_state() if self._learning else self._rng_state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("version") != CHECKPOINT_VERSION:
            raise ValueError(f"checkpoint version {state.get('version')} is not {CHECKPOINT_VERSION}")
        if state["agents"] != [s.name for s in self.specs]:
            raise ValueError(f"checkpoint agents {state['agents']} differ from {[s.name for s in self.specs]}")
        self.num_timesteps, self.rollout_pos = state["num_timesteps"], state["rollout_pos"]
        self.episodes_done = state["episodes_done"]
        self.core.load_state_dict(state["core"])
        self.normalizer.load_state_dict(state["normalizer"])
        self.rewards.load_state_dict({"prev_cost": state["prev_cost"]})
        self._raw_obs = state["raw_obs"]
        self._episode_rewards, self._episode_penalties = state["episode_rewards"], state["episode_penalties"]
        self._episode_metrics = defaultdict(list, state["episode_metrics"])
        self._finished = defaultdict(list, state["finished"])
        self.history = list(state["history"])
        for name, scaler_state in state["reward_scalers"].items():
            self.reward_scalers[name].load_state_dict(scaler_state)
        for name, saved in state["models"].items():
            sb3.load_model_state(self.models[name], saved)
        for _, group in self.groups:
            group.load_from_models()
        for spec in self.specs:
            if spec.name in state["fixed"]:
                spec.policy.rng.bit_generator.state = state["fixed"][spec.name]
        self._rng_state = state["rng"]
        if self._learning:
            _set_global_rng_state(self._rng_state)

    def save_checkpoint(self, checkpoint_dir: str | Path) -> Path:
        """Write ``checkpoint_<steps>.pt`` atomically with its SHA-256 (:func:`agents.safe_io.write_file`: temp
        file, fsync, read back, rename; no temp file survives a failure), and keep the newest
        ``train.keep_checkpoints``."""
        folder = Path(checkpoint_dir)
        folder.mkdir(parents=True, exist_ok=True)
        path = write_file(folder / f"checkpoint_{self.num_timesteps:09d}.pt", self.state_dict())
        for old in sorted(folder.glob("checkpoint_*.pt"))[: -self.cfg.train.keep_checkpoints]:
            old.unlink()
        return path

    @classmethod
    def from_checkpoint(cls, path: str | Path, run_dir: str | Path | None = None,
                        specs: list[AgentSpec] | None = None, workers: int = 1,
                        max_bytes: int | None = None) -> "Coordinator":
        """Rebuild a coordinator from a checkpoint file (or the newest valid one in a folder); a file over
        ``max_bytes`` is refused unread."""
        path = latest_checkpoint(path, max_bytes) if Path(path).is_dir() else path
        state = read_checkpoint(path, max_bytes)
        cfg = run_config_from_dict(state["config"])
        # events up to the checkpoint's step were all written before it; drop only those after it
        coordinator = cls(cfg, specs=specs, run_dir=run_dir, _purge_step=state["num_timesteps"] + 1, workers=workers)
        coordinator.load_state_dict(state)
        return coordinator

    # ------------------------------------------------------------------ outputs
    def save_models(self, folder: str | Path) -> list[Path]:
        """``<name>.zip`` per learnable agent (loadable with plain ``PPO.load``) and the normaliser."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        paths = []
        self.sync_models()
        for name, model in self.models.items():
            buffer = io.BytesIO()
            model.save(buffer)  # then written atomically: a full disk leaves the old zip or none, never half of one
            paths.append(write_bytes(folder / f"{name}.zip", buffer.getvalue()))
        save_normalizer(self.normalizer, folder / "obs_normalizer.pt")
        return paths

    def close(self) -> None:
        for logger in self.loggers.values():
            logger.close()
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None


def read_checkpoint(path: str | Path, max_bytes: int | None = None) -> dict[str, Any]:
    """Load a checkpoint written by :meth:`Coordinator.save_checkpoint`: digest verified, data only, no larger
    than ``max_bytes`` (:func:`agents.run_folder.checkpoint_bound_bytes`); raises
    :class:`agents.safe_io.UnsafeFileError` naming the file and the reason otherwise."""
    state = read_file(path, max_bytes)
    if not isinstance(state, dict) or "num_timesteps" not in state or "models" not in state:
        raise UnsafeFileError(f"{path} is not a thz-uav checkpoint")
    if state.get("version") != CHECKPOINT_VERSION:
        raise UnsafeFileError(f"{path} is checkpoint version {state.get('version')}, not {CHECKPOINT_VERSION}")
    return state


def latest_checkpoint(folder: str | Path, max_bytes: int | None = None) -> Path:
    """The newest checkpoint in ``folder`` that verifies (and is no larger than ``max_bytes``); each newer one
    skipped is reported with its reason (a ``UserWarning``), so a damaged file never passes silently."""
    import warnings

    candidates = sorted(Path(folder).glob("checkpoint_*.pt"), reverse=True)
    reasons = []
    for path in candidates:
        try:
            read_checkpoint(path, max_bytes)
        except (UnsafeFileError, OSError) as exc:
            reasons.append(f"{path.name}: {exc}")
            warnings.warn(f"skipping checkpoint {exc}", stacklevel=2)
            continue
        return path
    detail = "; ".join(reasons) if reasons else "none written yet"
    raise FileNotFoundError(f"no readable checkpoint in {folder} ({detail})")


def newest_verified_checkpoint(folder: str | Path, max_bytes: int | None = None) -> Path | None:
    """:func:`latest_checkpoint` without its warnings, or None when the folder holds no verified checkpoint."""
    import warnings

    if not Path(folder).is_dir():
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return latest_checkpoint(folder, max_bytes)
        except FileNotFoundError:
            return None


def available_cpus() -> int:
    """The CPUs this process may run on (its affinity; all of them where affinity is unknown)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def remove_stale_temp_files(folder: str | Path) -> list[Path]:
    """Delete ``checkpoint_*.pt.tmp`` left by a process killed while writing (ours, never complete)."""
    stale = sorted(Path(folder).glob("checkpoint_*.pt.tmp"))
    for path in stale:
        path.unlink(missing_ok=True)
    return stale
