"""The run configuration: simulator parameters, training hyperparameters, evaluation, one seed.

A preset YAML (``thz_uav/configs/paper.yaml``) holds every section; ``key=value`` overrides use dotted keys
(``train.total_steps=20000``, ``channel.absorption_per_m=0.01``). Hyperparameters default to the
authors' ML-Agents settings (Table II and their trainer file) where they are known.
"""
from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

from thz_uav.params import (LEGACY_PARAMS, ActionParams, ChannelParams, ChecksParams, ComputeParams, ConfigError,
                            NetworkParams, ObjectiveParams, ObservationParams, Params, RewardParams, ScenarioParams,
                            UavParams, apply_overrides, effective, from_dict, num_mus_min_problem, parse_overrides,
                            read_preset, validate, with_legacy)

ALGOS = ("rmappo", "rmappo_opt", "gmappo", "fairness_w", "fairness_p", "fixed_alpha", "fairness_all", "random")
"""Algorithms as agent lists (see :mod:`agents.algorithms`); the last two learn nothing."""


KERNELS = ("fast", "stacked", "reference")
"""Values of ``train.kernels``."""

POLISH_LOSSES = ("polish", "polish_mean")
"""The values of ``train.alpha_loss`` whose target is the polished α (:meth:`thz_uav.rewards.RewardModel.alpha_polish`)."""

ALPHA_LOSSES = ("ppo", "target") + POLISH_LOSSES
"""Values of ``train.alpha_loss``."""


@dataclass(frozen=True)
class TrainParams:
    """PPO and lockstep-coordinator hyperparameters (one transition = one UAV row in one slot)."""

    algo: str = "rmappo"
    """One of :data:`ALGOS`."""
    fixed_alpha: float = 0.5
    """α of the ``fixed_alpha`` algorithm (the paper compares 0.3, 0.5, 0.7)."""
    total_steps: int = 200_000
    """Training budget in transitions, one per UAV row and slot, as in ML-Agents (Table II: max steps)."""
    num_scenarios: int = 8
    """K scenarios simulated side by side; each model's batch has K·V rows."""
    num_mus_min: int | None = None
    """Train over a range of network sizes: each training episode of each scenario draws U uniformly from
    [num_mus_min, scenario.num_mus] (static networks; the M slots are scenario.max_mus_per_uav, so size it for
    scenario.num_mus). Evaluation uses scenario.num_mus. ``None``: every episode has scenario.num_mus MUs."""
    rollout_transitions: int = 2304
    """Transitions per model per PPO update (n_steps = this / (K·V)); 9 full minibatches of 256."""
    batch_size: int = 256
    """Minibatch size (Table II)."""
    n_epochs: int = 3
    """PPO epochs per update."""
    learning_rate: float = 3e-4
    """Initial learning rate (Table II)."""
    lr_schedule: str = "linear"
    """``linear`` decay to 0 over the budget, or ``constant``."""
    clip_range: float = 0.2
    """PPO clipping ε."""
    gae_lambda: float = 0.95
    """GAE λ."""
    gamma: float = 0.99
    """Discount γ."""
    ent_coef: float = 0.01
    """Entropy coefficient."""
    vf_coef: float = 0.5
    """Value-loss coefficient."""
    max_grad_norm: float = 0.5
    """Gradient clipping norm."""
    log_std_init: float = -2.0
    """Initial log standard deviation of the Gaussian policies (SB3's default 0 explores with std 1, which
    with per-MU shares mapped to [0, 1] starts far over budget; −1 and −2 compared in the README)."""
    hidden_units: int = 256
    """Units per hidden layer of the policy and value heads (Table II)."""
    hidden_layers: int = 2
    """Hidden layers of the resource agents (Table II: MAPPO_RS)."""
    gmappo_hidden_layers: int = 3
    """Hidden layers of GMAPPO's single agent (Table II: MAPPO_UAV)."""
    embed_dim: int = 32
    """Per-MU embedding width of the attention encoder."""
    num_heads: int = 4
    """Attention heads."""
    pooling: str = "concat"
    """``concat`` (the paper's Concat(Att_1 … Att_max)) or ``mean`` (permutation-invariant, any number of MUs)."""
    head: str = "per_mu"
    """Actor head of the agents of one per-MU resource (shares, power, α): ``mlp`` (the paper's: two 256-wide
    layers over all the features) or ``per_mu`` (ours: one MLP shared by the MU slots, ``per_mu_hidden``
    wide, on each slot's attention output and the UAV embedding; with ``pooling=mean`` also on the mean of the
    slots' outputs, the critic then reading only the pooled features: the set version, no weight tied to M)."""
    per_mu_hidden: int = 64
    """Width of the two hidden layers of the ``per_mu`` head."""
    alpha_loss: str = "ppo"
    """The α agent's policy loss under the per-MU credit (``reward.alpha_credit`` resolving to ``per_mu``,
    :mod:`agents.mu_credit`): ``ppo``, PPO's clipped surrogate with each MU's exact advantage; ``target``, a
    cross-entropy of each MU's Bernoulli toward the better of its two choices (the sign of its flip gain), weighted
    by the gain's size. The surrogate's gradient on a logit fades as π(1 − π) when the policy is sure, wrong or
    right; the target's does not fade where the policy is sure and wrong. ``polish``, a cross-entropy toward the
    rollout's α improved by greedy single flips to a local optimum of the UAV's cost
    (:meth:`thz_uav.rewards.RewardModel.alpha_polish`): one target for the slot's MUs together, where each MU's own
    better choice (``target``) ignores that the others' choices change with it. ``polish_mean``, the same toward
    the α policy's mode polished with the other agents at their mean actions (the conditions of evaluation), at the
    slot's positions and tasks: one more deterministic forward of the agents per tick."""
    move_decay: float = 0.05
    """Decay of the move agent's mean action after each of its PPO updates (ours; 0: off, as run folders from
    before the key read): its output layer's weights and bias are multiplied by 1 − ``move_decay``, so its mean
    residual shrinks by that factor in every state, and only where the PPO update keeps pushing it back does it
    stay. On the flat minimum of the flight power around v* the update's own noise walks the residual's mean away
    from the frame, and the walk grows with the number of updates (notebook, 2026-12-21); the decay bounds it. It
    acts on a learned agent that moves a UAV and controls nothing else (RMAPPO's move agent), and on no other.
    0.05, the default, is level with 0 or better on every suite scenario measured (notebook, 2026-12-22)."""
    kernels: str = "fast"
    """How the networks compute (the function, parameters and initialisation are the same): ``fast`` (attention
    from one QKV projection and two batched products, the per-MU head's UAV part computed once per row, fused
    Adam), ``stacked`` (``fast``, and the agents of one per-MU architecture computed and trained as one network
    with a model axis, :mod:`agents.stacked`) or ``reference`` (``nn.MultiheadAttention``, SB3's default Adam).
    They agree to float32 rounding, so runs differ bit-wise but not in distribution (see
    benchmarks/train_speed.py and the README)."""
    normalize_obs: bool = True
    """Running mean/std normalisation of observations (per feature; MU features over present MUs only)."""
    normalize_reward: bool = True
    """Scale each agent's rewards by the running std of its discounted return (SB3 ``VecNormalize``)."""
    checkpoint_steps: int = 20_000
    """Transitions between checkpoints (a crash loses at most this much)."""
    keep_checkpoints: int = 2
    """Checkpoints kept on disk (oldest removed)."""


@dataclass(frozen=True)
class EvalParams:
    """Evaluation of trained policies (common random numbers: one seed for every method)."""

    episodes: int = 5
    """Episodes evaluated at the end of training (``evaluate.py`` defaults to 20)."""
    seed: int = 10_000
    """Seed of the evaluation episodes, independent of the training seed, so that every run and baseline
    is evaluated on the same MU layouts and tasks."""
    trace_episodes: int = 1
    """Episodes whose every slot is written to ``trace_*.csv``."""


@dataclass(frozen=True)
class RunConfig:
    """Everything a run needs; ``seed`` is the one source of randomness."""

    seed: int = 0
    """Seeds the simulator's episodes, every model (distinct seeds derived from it) and torch/numpy."""
    scenario: ScenarioParams = field(default_factory=ScenarioParams)
    channel: ChannelParams = field(default_factory=ChannelParams)
    compute: ComputeParams = field(default_factory=ComputeParams)
    uav: UavParams = field(default_factory=UavParams)
    objective: ObjectiveParams = field(default_factory=ObjectiveParams)
    reward: RewardParams = field(default_factory=RewardParams)
    actions: ActionParams = field(default_factory=ActionParams)
    observation: ObservationParams = field(default_factory=ObservationParams)
    network: NetworkParams = field(default_factory=NetworkParams)
    checks: ChecksParams = field(default_factory=ChecksParams)
    train: TrainParams = field(default_factory=TrainParams)
    eval: EvalParams = field(default_factory=EvalParams)

    @property
    def params(self) -> Params:
        """The simulator's part (``actions.allocation=optimal`` under the hybrid ``rmappo_opt``)."""
        actions = self.actions
        if self.train.algo == "rmappo_opt":
            actions = dataclasses.replace(actions, allocation="optimal")
        return Params(scenario=self.scenario, channel=self.channel, compute=self.compute, uav=self.uav,
                      objective=self.objective, reward=self.reward, actions=actions,
                      observation=self.observation, network=self.network, checks=self.checks)

    @property
    def rows(self) -> int:
        """Rows of every model's batch: K scenarios × V UAVs."""
        return self.train.num_scenarios * self.scenario.num_uavs

    @property
    def n_steps(self) -> int:
        """Coordinator ticks per PPO update."""
        return max(1, round(self.train.rollout_transitions / self.rows))

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def core_memory_bytes(params: Params, num_scenarios: int) -> int:
    """What a :class:`thz_uav.core.SimCore` of ``num_scenarios`` allocates, about: its per-episode task sizes
    and MU walks (K × (N + 1) × U × 3 float64, U counting the expected arrivals twice over under churn) and its
    per-slot arrays."""
    s = params.scenario
    mus = s.num_mus + 2 * params.network.arrival_rate_per_slot * s.num_slots
    return int(8 * num_scenarios * ((s.num_slots + 1) * mus * 3 + 64 * s.num_uavs * s.max_mus_per_uav))


def _machine_memory_bytes() -> int | None:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):
        return None


def validate_run(cfg: RunConfig) -> RunConfig:
    """Validate the simulator part (:func:`thz_uav.params.validate`) and the training part."""
    validate(cfg.params)
    t, e = cfg.train, cfg.eval

    def require(ok, key, message):
        if not ok:
            raise ConfigError(f"{key}: {message}")

    require(t.algo in ALGOS, "train.algo", f"'{t.algo}' is not one of {', '.join(ALGOS)}")
    require(t.algo == "rmappo_opt" or cfg.actions.allocation == "agents", "actions.allocation",
            f"'{cfg.actions.allocation}' with train.algo={t.algo}: only the hybrid rmappo_opt has the core solve the "
            "shares and powers (it implies actions.allocation=optimal); set actions.allocation=agents")
    for key in ("total_steps", "num_scenarios", "rollout_transitions", "batch_size", "n_epochs", "hidden_units",
                "hidden_layers", "gmappo_hidden_layers", "per_mu_hidden", "embed_dim", "num_heads", "checkpoint_steps", "keep_checkpoints"):
        value = getattr(t, key)
        require(value >= 1, f"train.{key}", f"must be ≥ 1, got {value}")
    require(t.lr_schedule in ("linear", "constant"), "train.lr_schedule", f"'{t.lr_schedule}' is not 'linear' or 'constant'")
    require(t.pooling in ("concat", "mean"), "train.pooling", f"'{t.pooling}' is not 'concat' or 'mean'")
    require(t.head in ("mlp", "per_mu"), "train.head", f"'{t.head}' is not 'mlp' or 'per_mu'")
    require(t.kernels in KERNELS, "train.kernels", f"'{t.kernels}' is not one of {', '.join(KERNELS)}")
    require(t.alpha_loss in ALPHA_LOSSES, "train.alpha_loss", f"'{t.alpha_loss}' is not one of {', '.join(ALPHA_LOSSES)}")
    if t.alpha_loss != "ppo":
        from thz_uav.views import alpha_credit

        require(alpha_credit(cfg.params) == "per_mu", "train.alpha_loss",
                f"'{t.alpha_loss}' needs the per-MU α credit (reward.alpha_credit=per_mu, or auto under "
                "actions.alpha=binary); set train.alpha_loss=ppo")
    problem = num_mus_min_problem(cfg.params, t.num_mus_min)
    require(problem is None, "train.num_mus_min", problem or "")

    require(t.embed_dim % t.num_heads == 0, "train.embed_dim",
            f"{t.embed_dim} is not divisible by train.num_heads = {t.num_heads}; e.g. set train.embed_dim={t.num_heads * max(1, round(t.embed_dim / t.num_heads))}")
    require(0.0 <= t.fixed_alpha <= 1.0, "train.fixed_alpha", f"α = {t.fixed_alpha} must lie in [0, 1]")
    require(0.0 <= t.move_decay < 1.0, "train.move_decay", f"{t.move_decay} must lie in [0, 1)")
    for key in ("learning_rate", "clip_range", "vf_coef", "max_grad_norm"):
        value = getattr(t, key)
        require(math.isfinite(value) and value > 0, f"train.{key}", f"must be positive, got {value}")
    for key in ("gamma", "gae_lambda"):
        value = getattr(t, key)
        require(0.0 <= value <= 1.0, f"train.{key}", f"must lie in [0, 1], got {value}")
    require(math.isfinite(t.ent_coef) and 0 <= t.ent_coef <= 10, "train.ent_coef", f"must lie in [0, 10], got {t.ent_coef}")
    require(t.learning_rate <= 1.0, "train.learning_rate", f"{t.learning_rate} is far above any PPO learning rate (3e-4 is typical); must be ≤ 1")
    require(math.isfinite(t.log_std_init) and -20.0 <= t.log_std_init <= 5.0, "train.log_std_init",
            f"must lie in [-20, 5] (a log standard deviation; -2 gives std 0.14), got {t.log_std_init}")
    for key, value in (("seed", cfg.seed), ("eval.seed", e.seed)):
        require(0 <= value < 2**63, key, f"must be a non-negative integer (numpy seeds are), got {value}")
    require(t.num_scenarios <= 4096, "train.num_scenarios", f"{t.num_scenarios} scenarios side by side is beyond any "
            "machine's memory for this simulator; at most 4096 (8 is the default)")
    for key, k in (("train.num_scenarios", t.num_scenarios), ("eval.episodes", e.episodes)):
        need, have = core_memory_bytes(cfg.params, k), _machine_memory_bytes()
        require(have is None or need <= have / 2, key,
                f"{k} scenarios of {cfg.scenario.num_slots} slots × {cfg.scenario.num_mus} MUs need about "
                f"{need / 2**30:.1f} GiB for the simulator alone, more than half of this machine's {(have or 0) / 2**30:.1f} GiB; "
                f"lower {key}, scenario.num_slots or scenario.num_mus")
    rollout = cfg.n_steps * cfg.rows
    require(t.batch_size <= rollout, "train.batch_size",
            f"{t.batch_size} exceeds the {rollout} transitions of a rollout (K·V = {cfg.rows} rows × {cfg.n_steps} ticks); "
            f"lower train.batch_size or raise train.rollout_transitions")
    require(e.episodes >= 1, "eval.episodes", f"must be ≥ 1, got {e.episodes}")
    require(0 <= e.trace_episodes <= e.episodes, "eval.trace_episodes", f"must lie in [0, eval.episodes], got {e.trace_episodes}")
    return cfg


def load_run_config(preset: str | Path = "paper", overrides: Mapping[str, Any] | Sequence[str] = ()) -> RunConfig:
    """Load a preset (name or path) with all its sections, apply dotted overrides, validate."""
    cfg = from_dict(RunConfig, read_preset(preset))
    if not isinstance(overrides, Mapping):
        overrides = parse_overrides(list(overrides))
    return validate_run(apply_overrides(cfg, overrides))


LEGACY_DEFAULTS = {
    **LEGACY_PARAMS,
    "actions": {"budget": "penalty", "alpha": "box", "share_weight": "equal", "move_frame": "world",
                **LEGACY_PARAMS["actions"]},
    "reward": {"credit": "shared", "move_credit": "basis", "alpha_credit": "slot"},
    "observation": {"motion": False, "mu_count": False},
    "train": {"head": "mlp", "kernels": "reference", "move_decay": 0.0},
}
"""What a run folder written before a key existed ran with (the paper's maps, rewards and heads), so that
its models are evaluated and resumed as they were trained, not under today's defaults."""


def effective_config(cfg: RunConfig) -> RunConfig:
    """``cfg`` with the simulator keys that cannot act at their defaults (:func:`thz_uav.params.effective`: the
    network section of a static network, the move frame's centre without churn) and ``reward.alpha_credit=auto``
    resolved to what it means for this config (:func:`thz_uav.views.alpha_credit`), so that two configs that train
    the same run compare equal."""
    from thz_uav.views import alpha_credit

    reward = dataclasses.replace(cfg.reward, alpha_credit=alpha_credit(cfg.params))
    params = effective(cfg.params)
    return dataclasses.replace(cfg, network=params.network, actions=params.actions, reward=reward)


def run_config_from_dict(data: Mapping[str, Any]) -> RunConfig:
    """Rebuild a run config from ``config.yaml`` of a run folder (or a checkpoint); sections or keys it
    lacks because it predates them take :data:`LEGACY_DEFAULTS`."""
    return validate_run(from_dict(RunConfig, with_legacy(data, LEGACY_DEFAULTS)))
