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
    from agents import sb3_bridge

    def predict(obs):
        norm = normalizer(obs)
        tensors = {k: torch.as_tensor(v) for k, v in norm.items()}
        with torch.no_grad():
            try:
                actions = sb3_bridge.deterministic_actions(model, tensors)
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


def _agent_triples(agents) -> list[tuple[tuple[str, ...], Predict, bool]]:
    return [tuple(a) if len(a) == 3 else (a[0], a[1], False) for a in agents]


class DecisionPolish:
    """α improved at decision time: the slot the agents' actions give is simulated on a copy of the core's state,
    its α improved by greedy single flips per UAV (:meth:`thz_uav.rewards.RewardModel.alpha_polish`: the shares,
    powers and the move as the agents chose them, the CPU by P1.1), and the slot then stepped with that α. A
    hybrid of a learned α policy and a local search on the simulator's own cost model, which the learner does not
    use when it acts; evaluation only. Needs a learned α under the binary map."""

    def __init__(self, params: Params, encoding_of: Mapping[str, str]):
        from thz_uav.rewards import RewardModel

        if encoding_of.get("alpha") != "binary":
            raise ConfigError("the decision-time α polish needs a learned α agent under the binary map "
                              "(actions.alpha=binary, or auto under compute.delay_model=sequential)")
        self.encoding_of = dict(encoding_of)
        self.rewards = RewardModel(params, {})

    def __call__(self, core: SimCore, blocks: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """``blocks`` with the α block replaced by the polished α's (its padded slots as they were); the core's
        state is as before the call."""
        state = core.state_dict()
        result = core.step(views.physical_actions(core, blocks, self.encoding_of))
        core.load_state_dict(state)
        alpha = self.rewards.alpha_polish(result, blocks, self.encoding_of)
        mask = np.asarray(result.mu_mask, dtype=bool)
        return {**blocks, "alpha": np.where(mask, alpha, blocks["alpha"])}  # 0/1, the MultiBinary action


def episode_slots(params: Params, agents: Sequence[tuple], episodes: int, seed: int, core: SimCore | None = None,
                  alpha_polish: bool = False):
    """The act→step loop of every evaluation: ``episodes`` seeded episodes side by side (K = episodes) under fixed
    ``agents``, yielding each slot's :class:`~thz_uav.core.SlotResult` (the core is left at the episodes' end).

    ``agents``: (resources, predict) pairs of fixed policies (their actions in the ``linear`` encoding of
    :mod:`thz_uav.views`) or (resources, predict, learned) triples, covering every resource once; a learned
    agent's actions are read with the configured maps (``actions`` section). ``alpha_polish``: the learned α
    improved at decision time in every slot (:class:`DecisionPolish`)."""
    core = core if core is not None else SimCore(params, num_scenarios=episodes)
    core.reset(seed=seed)
    K, V = core.num_scenarios, params.scenario.num_uavs
    agents = _agent_triples(agents)
    encoding_of = {r: views.encoding(r, params, learned) for resources, _, learned in agents for r in resources}
    polish = DecisionPolish(params, encoding_of) if alpha_polish else None
    with torch.no_grad():
        while not core.truncated:
            obs = views.rows(views.observe(core))
            blocks = {}
            for resources, predict, _ in agents:
                action = np.asarray(predict(obs)).reshape(K, V, -1)
                blocks.update(views.split_action(action, resources, params))
            if polish is not None:
                blocks = polish(core, blocks)
            yield core.step(views.physical_actions(core, blocks, encoding_of))


def run_episodes(params: Params, agents: Sequence[tuple[tuple[str, ...], Predict]], episodes: int, seed: int,
                 trace_dir: str | Path | None = None, trace_episodes: int = 1,
                 alpha_polish: bool = False) -> dict[str, np.ndarray]:
    """Run ``episodes`` seeded episodes side by side (K = episodes) under the given agents (see
    :func:`episode_slots`, also for ``alpha_polish``). Returns per-slot metrics ``{name: [episodes, N]}`` (see
    :data:`thz_uav.metrics.METRICS`)
    plus ``rate_ul_bps`` / ``rate_dl_bps`` ``[episodes, N, V, M]`` (NaN in padded slots) for the rate figures.
    """
    writer = (TraceWriter(trace_dir, params, scenarios=list(range(min(trace_episodes, episodes))))
              if trace_dir and trace_episodes > 0 else None)
    per_slot: dict[str, list[np.ndarray]] = {k: [] for k in METRICS}
    rates_ul, rates_dl = [], []
    for result in episode_slots(params, agents, episodes, seed, alpha_polish=alpha_polish):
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


def require_same_physics(run, trained: Params, params: Params, advice: str) -> None:
    """A :class:`ConfigError` naming the differing sections unless ``run`` (trained on ``trained``) simulates the
    network of ``params``."""
    ours, theirs = physics(params), physics(trained)
    if ours != theirs:
        diff = sorted(k for k in ours.keys() | theirs.keys() if ours.get(k) != theirs.get(k))
        raise ConfigError(f"{run} was trained on another network than the methods beside it (sections "
                          f"{', '.join(diff)} differ); {advice}")


def run_slots(run_dir: str | Path, episodes: int, seed: int):
    """Step a trained run's agents (deterministic) on ``episodes`` seeded episodes side by side; yield
    ``(params, result)`` after every slot (for diagnostics that look at each slot)."""
    cfg, agents = load_run(run_dir)
    for result in episode_slots(cfg.params, agents, episodes, seed):
        yield cfg.params, result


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
        # the training sizes' range is not the evaluation's: it may evaluate any U up to the M slots
        cfg = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, num_mus_min=None))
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


def compare_methods(params: Params, methods: Mapping[str, Sequence[tuple]], episodes: int, seed: int,
                    runs: Sequence[str | Path] = (), baselines: Sequence[str] = ()) -> dict[str, np.ndarray]:
    """Each method's per-episode mean cost per slot on the same seeded episodes: ``methods`` (name -> agents, e.g.
    another library's trained policy), trained run folders of ``train.py`` (by folder name; each must simulate the
    same network as ``params``) and non-learning ``baselines`` (:data:`BASELINES`)."""
    table = dict(methods)
    for run in runs:
        cfg, agents = load_run(run)
        require_same_physics(run, cfg.params, params, "train it with the same preset and overrides as the methods it "
                             "is compared with")
        table[Path(run).name] = agents
    table.update({name: baseline_agents(name, params) for name in baselines})
    return {name: run_episodes(params, agents, episodes, seed)["cost"].mean(axis=1) for name, agents in table.items()}


def cost_lines(costs: Mapping[str, np.ndarray]) -> list[str]:
    """One line per method of :func:`compare_methods`: its mean cost per slot ± 95 % CI over the episodes, and the
    paired difference to the first method in %."""
    first = next(iter(costs.values()))
    lines = []
    for name, cost in costs.items():
        mean, half, _ = ci95(cost)
        diff, diff_half, _ = ci95(100.0 * (cost - first) / np.mean(first))
        lines.append(f"  {name:<20} {mean:8.3f} ± {half:.3f}   paired vs the first {diff:+7.2f} % ± {diff_half:.2f}")
    return lines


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


# ---------------------------------------------------------------------------------------------
# Evaluating run folders and baselines into a folder (what ``evaluate.py`` does)
# ---------------------------------------------------------------------------------------------

def collect_methods(runs: Sequence[str], overrides: Sequence[str] = (), baselines: Sequence[str] = (),
                    config: str = "paper", alpha_polish: bool = False):
    """``({method: [(run name, params, agents, alpha_polish)]}, the simulator parameters)`` for run folders
    (``NAME=DIR,DIR`` pools runs under NAME; otherwise runs of one algorithm are pooled under its label) and
    baselines; every run must have the first run's physics. ``alpha_polish``: every run's method also as
    ``<method>+polish``, its α improved at decision time (:class:`DecisionPolish`)."""
    from agents.config import load_run_config
    from thz_uav.params import apply_overrides, parse_overrides, validate

    methods: dict[str, list[tuple[str, Params, Any]]] = {}
    params = None
    for arg in runs:
        name, _, dirs = arg.rpartition("=") if "=" in arg else ("", "", arg)
        for run in dirs.split(","):
            cfg, agents = load_run(Path(run), overrides)
            params = params or cfg.params
            require_same_physics(run, cfg.params, params, "evaluate runs of one preset together (or align them with "
                                 "--set)")
            methods.setdefault(name or method_label(cfg), []).append((str(run), cfg.params, agents, False))
    if alpha_polish:
        if not methods:
            raise ConfigError("--alpha-polish improves trained runs' α: give run folders")
        methods.update({f"{label}+polish": [(run, p, agents, True) for run, p, agents, _ in entries]
                        for label, entries in list(methods.items())})
    if params is None:
        base = load_run_config(config)
        params = validate(apply_overrides(base.params, parse_overrides(list(overrides))))
    for name in baselines:
        methods[name] = [(name, params, baseline_agents(name, params), False)]
    if not methods:
        raise ConfigError("nothing to evaluate: give run folders and/or --baselines")
    return methods, params


def evaluate_runs(runs: Sequence[str], out: str | Path, episodes: int = 20, seeds: Sequence[int] | None = None,
                  baselines: Sequence[str] = ("fairness_all", "random"), paired_with: str | None = None,
                  overrides: Sequence[str] = (), config: str = "paper", trace_episodes: int = 1,
                  alpha_polish: bool = False) -> dict:
    """Evaluate run folders and baselines on the same seeded episodes into ``out`` (``evaluate.py``'s outputs:
    ``summary.csv``/``summary.json``, ``per_slot.csv``, ``traces/``, and with ``paired_with`` ``paired.csv``).
    ``seeds``: evaluation seeds (default the preset's ``eval.seed``); ``alpha_polish``: see :func:`collect_methods`.
    Returns the ``summary.json`` content."""
    from agents.config import load_run_config

    torch.set_num_threads(1)
    if episodes < 1:
        raise ConfigError(f"--episodes must be ≥ 1, got {episodes}")
    if trace_episodes < 0 or trace_episodes > episodes:
        raise ConfigError(f"--trace-episodes must lie in [0, --episodes = {episodes}], got {trace_episodes}")
    methods, _ = collect_methods(runs, overrides, baselines, config, alpha_polish)
    seeds = list(seeds) if seeds else [load_run_config(config).eval.seed]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows, summary = [], {}
    for label, method_runs in methods.items():
        summary[label] = _evaluate_method(label, method_runs, seeds, episodes, out, trace_episodes, rows)
        s = summary[label]
        print(f"{label:<18} utility {s['utility']['mean']:9.3f} ± {s['utility']['ci95']:.3f}"
              f"  energy {s['energy_j']['mean']:8.2f} J  delay {s['delay_s']['mean']:7.3f} s"
              f"  QoS ul/dl {s['qos_ul']['mean']:.2f}/{s['qos_dl']['mean']:.2f}")
    return _write_evaluation(out, rows, summary, seeds, episodes, overrides, paired_with)


def _evaluate_method(label, method_runs, seeds, episodes, out: Path, trace_episodes: int, rows: list) -> dict:
    """One method's summary (means and CIs over episodes and over runs); its per-slot rows are appended to ``rows``."""
    from collections import defaultdict

    per_run_means: dict[str, list[float]] = defaultdict(list)
    pooled: dict[str, list[np.ndarray]] = defaultdict(list)
    for i, (run_name, run_params, agents, alpha_polish) in enumerate(method_runs):
        run_values: dict[str, list[np.ndarray]] = defaultdict(list)
        for j, seed in enumerate(seeds):
            trace_dir = out / "traces" / label if (i == 0 and j == 0 and trace_episodes) else None
            per_slot = run_episodes(run_params, agents, episodes, seed, trace_dir=trace_dir,
                                    trace_episodes=trace_episodes, alpha_polish=alpha_polish)
            names = metric_names(per_slot)
            for key in names:
                episode_means = per_slot[key].mean(axis=1)
                run_values[key].append(episode_means)
                pooled[key].append(episode_means)
            n_episodes, n_slots = per_slot["utility"].shape
            for e in range(n_episodes):
                for n in range(n_slots):
                    rows.append({"method": label, "run": run_name, "eval_seed": seed, "episode": e, "slot": n,
                                 **{k: float(per_slot[k][e, n]) for k in names}})
        for key in run_values:
            per_run_means[key].append(float(np.concatenate(run_values[key]).mean()))
    summary = {"runs": [r[0] for r in method_runs], "episodes": episodes * len(seeds)}
    for key in pooled:
        mean, half = mean_ci95(np.concatenate(pooled[key]))
        _, half_seeds = mean_ci95(np.asarray(per_run_means[key]))
        summary[key] = {"mean": mean, "ci95": half, "ci95_seeds": half_seeds}
    return summary


def _write_evaluation(out: Path, rows, summary, seeds, episodes, overrides, paired_with) -> dict:
    import pandas as pd

    frame = pd.DataFrame(rows)
    frame.to_csv(out / "per_slot.csv", index=False)
    if paired_with:
        paired = paired_differences(frame, paired_with)
        paired.to_csv(out / "paired.csv", index=False)
        print(f"cost minus {paired_with}'s on the same episodes (mean ± 95 % CI over episodes):")
        for r in paired.itertuples():
            print(f"  {r.method:<22} {r.diff:+8.3f} ± {r.ci95:.3f}   ({100 * r.rel:+6.2f} % ± {100 * r.rel_ci95:.2f})")
    flat = [{"method": label, "metric": key, **values} for label, body in summary.items()
            for key, values in body.items() if isinstance(values, dict)]
    pd.DataFrame(flat).to_csv(out / "summary.csv", index=False)
    meta = {"seeds": seeds, "episodes_per_seed": episodes, "overrides": list(overrides), "methods": summary}
    (out / "summary.json").write_text(json.dumps(meta, indent=2))
    print(f"wrote {out / 'summary.csv'}, {out / 'summary.json'}, {out / 'per_slot.csv'}")
    return meta


def paired_differences(frame, reference: str):
    """Per method: cost − the reference's cost per episode (runs averaged), mean and 95 % CI over episodes."""
    import pandas as pd

    if reference not in set(frame["method"]):
        raise ConfigError(f"--paired-with {reference}: no such method; evaluated: {', '.join(sorted(set(frame['method'])))}")
    per_episode = (frame.groupby(["method", "run", "eval_seed", "episode"])["cost"].mean()
                   .groupby(["method", "eval_seed", "episode"]).mean().unstack("method"))
    ref = per_episode[reference]
    out = []
    for method in per_episode.columns:
        diff = (per_episode[method] - ref).to_numpy()
        mean, half = mean_ci95(diff)
        rel_mean, rel_half = mean_ci95(diff / ref.to_numpy())
        out.append({"method": method, "diff": mean, "ci95": half, "rel": rel_mean, "rel_ci95": rel_half,
                    "cost": float(per_episode[method].mean()), "reference_cost": float(ref.mean())})
    return pd.DataFrame(out)
