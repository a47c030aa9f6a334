"""Evaluation of policies on seeded episodes, with common random numbers across methods.

Episode i of an evaluation with seed s is scenario i of a core reset with ``seed=s``: the MU layout,
association, UAV starts and every slot's tasks depend on (s, i) only, never on the policies, so every
method evaluated with the same seed faces exactly the same episodes.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import torch

from thz_uav import views
from thz_uav.baselines import fairness_all
from thz_uav.core import SimCore
from thz_uav.metrics import METRICS, NETWORK_METRICS, ci95, slot_metrics
from thz_uav.params import ConfigError, Params, effective
from thz_uav.trace import TraceWriter

Predict = Callable[[Mapping[str, np.ndarray]], np.ndarray]
"""Observation rows (raw) -> Box(−1, 1) actions ``[rows, D]``."""


def model_predict(model, normalizer) -> Predict:
    """Deterministic action of an SB3 model fed normalised observations.

    Calls the policy directly rather than ``model.predict``, whose shape check would refuse a number of
    MU slots M other than the training one; a ``pooling=mean`` extractor handles any M, a ``concat`` one
    raises a clear error."""
    def predict(obs):
        norm = normalizer(obs)
        tensors = {k: torch.as_tensor(v) for k, v in norm.items()}
        with torch.no_grad():
            try:
                actions = model.policy._predict(tensors, deterministic=True)
            except RuntimeError as exc:
                trained = model.observation_space["mus"].shape[0]
                raise ValueError(f"this model was trained with M = {trained} MU slots and concat pooling, which "
                                 f"cannot take M = {norm['mus'].shape[1]}; evaluate with scenario.max_mus_per_uav="
                                 f"{trained} or train with train.pooling=mean") from exc
        return np.clip(actions.cpu().numpy(), -1.0, 1.0)
    return predict


def fixed_predict(policy) -> Predict:
    def predict(obs):
        return policy.predict(obs, deterministic=True)[0]
    return predict


def run_episodes(params: Params, agents: Sequence[tuple[tuple[str, ...], Predict]], episodes: int, seed: int,
                 trace_dir: str | Path | None = None, trace_episodes: int = 1) -> dict[str, np.ndarray]:
    """Run ``episodes`` seeded episodes side by side (K = episodes) under the given agents.

    ``agents``: (resources, predict) pairs of fixed policies (their actions in the ``linear`` encoding of
    :mod:`thz_uav.views`) or (resources, predict, learned) triples, covering every resource once; a learned
    agent's actions are read with the configured maps (``actions`` section). Returns per-slot metrics
    ``{name: [episodes, N]}`` (see :data:`thz_uav.metrics.METRICS`) plus ``rate_ul_bps`` / ``rate_dl_bps``
    ``[episodes, N, V, M]`` (NaN in padded slots) for the rate figures.
    """
    core = SimCore(params, num_scenarios=episodes)
    core.reset(seed=seed)
    K, V = core.num_scenarios, params.scenario.num_uavs
    writer = TraceWriter(trace_dir, params, scenarios=list(range(min(trace_episodes, K)))) if trace_dir and trace_episodes > 0 else None
    per_slot: dict[str, list[np.ndarray]] = {k: [] for k in METRICS}
    rates_ul, rates_dl = [], []
    agents = [tuple(a) if len(a) == 3 else (a[0], a[1], False) for a in agents]
    encoding_of = {r: views.encoding(r, params, learned) for resources, _, learned in agents for r in resources}
    with torch.no_grad():
        while not core.truncated:
            obs = views.rows(views.observe(core))
            blocks = {}
            for resources, predict, _ in agents:
                action = np.asarray(predict(obs)).reshape(K, V, -1)
                blocks.update(views.split_action(action, resources, params))
            result = core.step(views.physical_actions(core, blocks, encoding_of))
            for key, value in slot_metrics(result, params).items():
                per_slot.setdefault(key, []).append(value)  # METRICS, and NETWORK_METRICS under churn
            rates_ul.append(np.where(result.mu_mask, result.rate_ul_bps, np.nan))
            rates_dl.append(np.where(result.mu_mask, result.rate_dl_bps, np.nan))
            if writer is not None:
                writer.record(result, episode=0)
    if writer is not None:
        writer.close()
    out = {k: np.stack(v, axis=1) for k, v in per_slot.items()}
    out["rate_ul_bps"] = np.stack(rates_ul, axis=1)
    out["rate_dl_bps"] = np.stack(rates_dl, axis=1)
    return out


def physics(params: Params) -> dict:
    """The sections of ``params`` that define the simulated network (not the agents' maps or rewards; keys that
    cannot act at their defaults, :func:`thz_uav.params.effective`)."""
    d = effective(params).to_dict()
    return {k: v for k, v in d.items() if k not in ("reward", "actions", "observation")}


def run_slots(run_dir: str | Path, episodes: int, seed: int):
    """Step a trained run's agents (deterministic) on ``episodes`` seeded episodes side by side; yield
    ``(params, result)`` after every slot (for diagnostics that look at each slot)."""
    cfg, agents = load_run(run_dir)
    p = cfg.params
    agents = [tuple(a) if len(a) == 3 else (a[0], a[1], False) for a in agents]
    encoding_of = {r: views.encoding(r, p, learned) for res, _, learned in agents for r in res}
    core = SimCore(p, episodes)
    core.reset(seed=seed)
    K, V, _ = core.shape
    with torch.no_grad():
        while not core.truncated:
            obs = views.rows(views.observe(core))
            blocks = {}
            for res, predict, _ in agents:
                blocks.update(views.split_action(np.asarray(predict(obs)).reshape(K, V, -1), res, p))
            yield p, core.step(views.physical_actions(core, blocks, encoding_of))


def method_label(cfg) -> str:
    """Name of a run's method in tables and figures: the algorithm, with α for ``fixed_alpha``."""
    if cfg.train.algo == "fixed_alpha":
        return f"fixed_alpha_{cfg.train.fixed_alpha:g}"
    return cfg.train.algo


def _check_config_is_what_ran(run_dir: Path, cfg) -> None:
    """Refuse a run folder whose ``config.yaml`` was edited after training (the newest checkpoint keeps
    the config it ran with); evaluating under other settings is what ``--set`` is for."""
    from agents.coordinator import newest_verified_checkpoint, read_checkpoint
    from agents.run_folder import check_resume_config, checkpoint_bound_bytes

    if not any((run_dir / "checkpoints").glob("checkpoint_*.pt")):
        return
    bound = checkpoint_bound_bytes(cfg)
    path = newest_verified_checkpoint(run_dir / "checkpoints", bound)
    if path is None:
        return
    check_resume_config(run_dir, read_checkpoint(path, bound)["config"],
                        hint="Its models were trained as the checkpoint says: undo the edit, and evaluate under "
                             "other settings with --set")


def load_run(run_dir: str | Path, overrides: Sequence[str] = ()):
    """A trained run folder's (config, agents): its models for the learned resources and its fixed
    policies for the others. ``overrides`` change the simulator (e.g. ``scenario.num_mus=35``).

    Nothing in the folder is unpickled: the config is YAML, the normaliser a verified data file, and each
    model's weights are read from the ``policy.pth`` of its zip as tensors only (:mod:`agents.safe_io`) into
    a policy built from the config, so a run folder from anyone is safe to evaluate."""
    from agents.algorithms import agent_specs
    from agents.sb3_bridge import build_model
    from agents.safe_io import read_policy_weights
    from agents.config import run_config_from_dict
    from agents.normalize import load_normalizer
    from agents.run_folder import normaliser_bound_bytes, weights_bound_bytes
    from thz_uav.params import apply_overrides, parse_overrides, read_yaml

    run_dir = Path(run_dir)
    if not (run_dir / "config.yaml").exists():
        raise FileNotFoundError(f"{run_dir} has no config.yaml: is it a run folder of train.py?")
    cfg = run_config_from_dict(read_yaml(run_dir / "config.yaml"))
    _check_config_is_what_ran(run_dir, cfg)
    if overrides:
        from agents.config import validate_run

        trained = cfg
        cfg = validate_run(apply_overrides(cfg, parse_overrides(list(overrides))))
        # the same shapes up to the number of MU slots M (which the set version of the encoder does not depend on)
        same_m = dataclasses.replace(trained.params, scenario=dataclasses.replace(
            trained.scenario, max_mus_per_uav=cfg.scenario.max_mus_per_uav))
        for spec in agent_specs(trained):
            if spec.learnable and (views.observation_space(cfg.params) != views.observation_space(same_m)
                                   or views.action_space(cfg.params, spec.resources)
                                   != views.action_space(same_m, spec.resources)):
                raise ConfigError(f"{run_dir}: under {' '.join(overrides)} the agents would observe or act on other "
                                  f"shapes than they were trained on (agent {spec.name}); the models fit only settings "
                                  "with the same number of UAVs (scenario.num_uavs) and the same observation and action "
                                  "maps (and the same MU slots scenario.max_mus_per_uav, unless trained with the set "
                                  "version: train.pooling=mean, train.head=per_mu)")
    m_changed = bool(overrides) and cfg.scenario.max_mus_per_uav != trained.scenario.max_mus_per_uav
    agents = []
    specs = agent_specs(cfg)
    if any(spec.learnable for spec in specs):
        normalizer = load_normalizer(run_dir / "models" / "obs_normalizer.pt", normaliser_bound_bytes(cfg))
    for spec in specs:
        if spec.learnable:
            path = run_dir / "models" / f"{spec.name}.zip"
            if not path.exists():
                raise FileNotFoundError(f"{path} is missing: did the run finish? (python train.py --resume {run_dir})")
            model = build_model(cfg, spec)
            try:
                model.policy.load_state_dict(read_policy_weights(path, weights_bound_bytes(model.policy.state_dict())))
            except RuntimeError as exc:  # shapes or names differ from what the config builds
                if m_changed:
                    raise ConfigError(f"{path}: agent {spec.name} ties its weights to the M = "
                                      f"{trained.scenario.max_mus_per_uav} MU slots it was trained with (concat pooling or "
                                      f"the mlp head), so it cannot act on M = {cfg.scenario.max_mus_per_uav}; evaluate "
                                      f"with scenario.max_mus_per_uav={trained.scenario.max_mus_per_uav}, or train the set "
                                      "version (train.pooling=mean, train.head=per_mu)") from None
                raise ValueError(f"{path} does not fit the policy its run's config.yaml describes: "
                                 f"{str(exc).splitlines()[0]}") from None
            agents.append((spec.resources, model_predict(model, normalizer), True))
        else:
            agents.append((spec.resources, fixed_predict(spec.policy)))
    return cfg, agents


BASELINES = ("fairness_all", "fairness_all_orbit", "random", "optimization", "optimization_orbit",
             "optimization_hover")
"""Non-learning methods: Fairness_All (hovering at the centroid, the paper's) and flown on the economical
orbit; random allocation; the optimisation reference with its optimised flight (the yardstick), on the fixed
economical orbit (the former yardstick) and hovering."""

OPTIMIZATION_TRAJECTORIES = {"optimization": "optimized", "optimization_orbit": "orbit",
                             "optimization_hover": "centroid"}
"""The optimisation reference's methods and their trajectories (:class:`thz_uav.reference.OptimizationReference`)."""


def optimization_agents(params: Params, trajectory: str = "optimized"):
    """Agents of the optimisation reference (:mod:`thz_uav.reference`) for :func:`run_episodes` (``optimized``:
    the flight searched against the episode cost; ``orbit``: the fixed economical orbit; ``centroid``: hovering)."""
    from thz_uav.reference import OptimizationReference

    return [(views.RESOURCES, fixed_predict(OptimizationReference(params, trajectory=trajectory)))]


def baseline_agents(name: str, params: Params, seed: int = 0):
    """Agents of a non-learning method of :data:`BASELINES`."""
    from thz_uav.baselines import fairness_all_orbit, random_allocation

    if name in OPTIMIZATION_TRAJECTORIES:
        return optimization_agents(params, trajectory=OPTIMIZATION_TRAJECTORIES[name])
    if name == "fairness_all":
        return [(views.RESOURCES, fixed_predict(fairness_all(params)))]
    if name == "fairness_all_orbit":
        return [(views.RESOURCES, fixed_predict(fairness_all_orbit(params)))]
    if name == "random":
        return [(views.RESOURCES, fixed_predict(random_allocation(params, seed=seed)))]
    raise ValueError(f"unknown baseline '{name}'; choose from {', '.join(BASELINES)}")


def mean_ci95(values: np.ndarray) -> tuple[float, float]:
    """Mean and half-width of the 95 % Student-t confidence interval of a 1-D sample (0 for n = 1): the
    1-D case of :func:`thz_uav.metrics.ci95`."""
    mean, half, _ = ci95(np.asarray(values, dtype=np.float64).reshape(-1))
    return float(mean), float(half)


def metric_names(per_slot: Mapping[str, np.ndarray]) -> tuple[str, ...]:
    """:data:`~thz_uav.metrics.METRICS`, then the :data:`~thz_uav.metrics.NETWORK_METRICS` that ``per_slot`` holds
    (a dynamic network's)."""
    return METRICS + tuple(k for k in NETWORK_METRICS if k in per_slot)


def summarise(per_slot: Mapping[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """Per metric: mean over slots per episode, then mean and 95 % CI over episodes."""
    out = {}
    for key in metric_names(per_slot):
        mean, half = mean_ci95(np.asarray(per_slot[key]).mean(axis=1))
        out[key] = {"mean": mean, "ci95": half}
    return out


def evaluate_coordinator(coordinator, episodes: int, seed: int, out_dir: str | Path | None = None,
                         trace_episodes: int = 1) -> dict[str, Any]:
    """Evaluate a trained coordinator's agents (deterministic) and Fairness_All on the same episodes.

    Writes ``summary.json`` and, for the learned policy, ``trace_mu.csv`` / ``trace_uav.csv`` into
    ``out_dir``. Returns the summary.
    """
    params = coordinator.params
    coordinator.sync_models()
    agents = []
    for spec in coordinator.specs:
        if spec.learnable:
            agents.append((spec.resources, model_predict(coordinator.models[spec.name], coordinator.normalizer), True))
        else:
            agents.append((spec.resources, fixed_predict(spec.policy), spec.learned_encoding))
    out_dir = Path(out_dir) if out_dir is not None else None
    learned = run_episodes(params, agents, episodes, seed, trace_dir=out_dir, trace_episodes=trace_episodes)
    baseline = run_episodes(params, [(views.RESOURCES, fixed_predict(fairness_all(params)))], episodes, seed)
    summary = {
        "algo": coordinator.cfg.train.algo, "episodes": episodes, "seed": seed,
        "trained_steps": coordinator.num_timesteps,
        "policy": summarise(learned), "fairness_all": summarise(baseline),
    }
    ours, fair = summary["policy"]["cost"]["mean"], summary["fairness_all"]["cost"]["mean"]
    summary["cost_reduction_vs_fairness_all"] = (fair - ours) / fair
    summary["beats_fairness_all"] = bool(ours < fair)
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary
