"""Everything the coordinator needs of SB3's internals, in one place (SB3 is pinned in setup.cfg to the release the
determinism tests ran with, :data:`SB3_TESTED`; another release warns once at import).

The lockstep coordinator (:mod:`agents.coordinator`) fills each model's rollout buffer exactly as
``OnPolicyAlgorithm.collect_rollouts`` would, then calls ``PPO.train``:

- the buffer stores ``_last_episode_starts`` (whether ``_last_obs`` began an episode), not the dones;
- truncation (the N-slot limit) bootstraps, r ← r + γ V(terminal obs); termination never happens here;
- the raw Gaussian action is stored, the clipped one is applied.

This module builds the models on a spaces-only ``VecEnv`` (:func:`build_model`), writes transitions
(:func:`store_transition`), prepares and runs updates (:func:`prepare_update`, ``PPO.train``) and saves and
restores a model's training state (:func:`model_state`, :func:`load_model_state`). The loop is covered by
determinism, resume and hand-checked bootstrapping tests.
"""
from __future__ import annotations

import itertools
from typing import Any, Callable

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import DictRolloutBuffer
from stable_baselines3.common.utils import obs_as_tensor
from stable_baselines3.common.vec_env import VecEnv

from thz_uav import views

from agents.algorithms import AgentSpec
from agents.attention import MuAttentionExtractor
from agents.policies import per_mu_policy_class
from agents.config import RunConfig

SB3_TESTED = "2.9"
"""The SB3 minor release whose internals this bridge was written and tested against (setup.cfg: ``~=2.9.2``)."""


def _check_sb3_version(version: str) -> str | None:
    """A warning text when ``version`` is not the tested minor release, else None."""
    if ".".join(version.split(".")[:2]) == SB3_TESTED:
        return None
    return (f"stable-baselines3 {version} is installed, but agents/sb3_bridge.py was tested with {SB3_TESTED}.x; "
            f"training may fail or differ: pip install 'stable-baselines3~={SB3_TESTED}.2'")


def _warn_untested_sb3() -> None:
    import warnings

    import stable_baselines3

    message = _check_sb3_version(stable_baselines3.__version__)
    if message:
        warnings.warn(message, RuntimeWarning, stacklevel=3)


_warn_untested_sb3()


class SpacesOnlyVecEnv(VecEnv):
    """A ``VecEnv`` that only carries spaces and the number of rows; the coordinator does the stepping."""

    def __init__(self, num_envs: int, observation_space, action_space):
        super().__init__(num_envs, observation_space, action_space)

    def _refuse(self, *args, **kwargs):
        raise RuntimeError("this VecEnv is stepped by agents.coordinator.Coordinator, not by model.learn()")

    reset = step_async = step_wait = _refuse

    def close(self) -> None:
        pass

    def get_attr(self, attr_name, indices=None):
        return [None] * self.num_envs

    def set_attr(self, attr_name, value, indices=None) -> None:
        pass

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        return [None] * self.num_envs

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * self.num_envs


class PredrawnRolloutBuffer(DictRolloutBuffer):
    """SB3's ``DictRolloutBuffer`` whose minibatch orders can be drawn ahead of ``PPO.train``.

    SB3 draws each epoch's permutation from the global numpy RNG when ``train`` iterates ``get``. The
    coordinator draws them with :meth:`draw` on its own thread, model after model, in exactly the order the
    sequential updates would, so the models can then train on worker threads with the same result, bit for
    bit, whatever the number of workers. ``get`` serves the drawn epochs first, then behaves as SB3's.
    """

    def reset(self) -> None:
        super().reset()
        self._drawn: list = []

    def draw(self, batch_size: int, epochs: int) -> None:
        for _ in range(epochs):
            epoch = DictRolloutBuffer.get(self, batch_size)
            first = next(epoch)  # SB3 draws the permutation (and flattens the buffer once) on the first batch
            self._drawn.append(itertools.chain([first], epoch))

    def draw_orders(self, epochs: int) -> np.ndarray:
        """The epochs' minibatch orders ``[epochs, N]`` as :meth:`draw` draws them (the same global numpy RNG
        calls), and the buffer flattened as SB3's ``get`` flattens it, for a loop that reads the rows itself."""
        orders = []
        for _ in range(epochs):
            orders.append(np.random.permutation(self.buffer_size * self.n_envs))
            if not self.generator_ready:
                for key, obs in self.observations.items():
                    self.observations[key] = self.swap_and_flatten(obs)
                for name in ("actions", "values", "log_probs", "advantages", "returns"):
                    self.__dict__[name] = self.swap_and_flatten(self.__dict__[name])
                self.generator_ready = True
        return np.stack(orders)

    def get(self, batch_size: int | None = None):
        if self._drawn:
            yield from self._drawn.pop(0)
        else:
            yield from super().get(batch_size)


class MuCreditBuffer(PredrawnRolloutBuffer):
    """:class:`PredrawnRolloutBuffer` that also keeps one number per MU slot and transition, ``mu_credit``
    ``[n_steps, n_envs, M]`` (the α agent's flip gains under ``reward.alpha_credit=per_mu``, :mod:`agents.mu_credit`);
    written with :func:`store_mu_credit` before the tick's transition, saved and restored with the buffer."""

    def reset(self) -> None:
        super().reset()
        self.mu_credit = np.zeros((self.buffer_size, self.n_envs, self.obs_shape["mu_mask"][0]), dtype=np.float32)


def use_mu_credit_buffer(model: PPO) -> None:
    """Give ``model`` a :class:`MuCreditBuffer` (before its first transition)."""
    old = model.rollout_buffer
    model.rollout_buffer = MuCreditBuffer(old.buffer_size, old.observation_space, old.action_space, device=old.device,
                                          gamma=old.gamma, gae_lambda=old.gae_lambda, n_envs=old.n_envs)


def store_mu_credit(model: PPO, credit: np.ndarray) -> None:
    """The tick's per-MU numbers ``[n_envs, M]`` at the position its transition will take (call before
    :func:`store_transition`)."""
    model.rollout_buffer.mu_credit[model.rollout_buffer.pos] = credit


def build_model(cfg: RunConfig, spec: AgentSpec, seed: int | None = None) -> PPO:
    """The SB3 PPO model of one learnable agent, on a spaces-only VecEnv of the run's K·V rows. With
    ``seed=None`` it leaves the global RNGs alone (for loading weights into it)."""
    t, params = cfg.train, cfg.params
    obs_space = views.observation_space(params)
    action_space = views.action_space(params, spec.resources)
    env = SpacesOnlyVecEnv(cfg.rows, obs_space, action_space)
    hidden = [t.hidden_units] * spec.hidden_layers
    lr = t.learning_rate
    schedule: Callable[[float], float] | float = (lambda progress: lr * progress) if t.lr_schedule == "linear" else lr
    per_mu = t.head == "per_mu" and len(spec.resources) == 1 and views.get_resource(spec.resources[0]).per_mu
    policy = per_mu_policy_class() if per_mu else "MultiInputPolicy"
    policy_kwargs = dict(
        net_arch=dict(pi=[t.per_mu_hidden] * 2 if per_mu else hidden, vf=hidden), log_std_init=t.log_std_init,
        features_extractor_class=MuAttentionExtractor,
        features_extractor_kwargs=dict(embed_dim=t.embed_dim, num_heads=t.num_heads, pooling=t.pooling,
                                       kernels="fast" if t.kernels == "stacked" else t.kernels))
    if per_mu and t.pooling == "mean":  # the set version of the per-MU head
        policy_kwargs["features_extractor_kwargs"]["keep_slots"] = True
    # SB3's own Adam default is eps=1e-5, single-tensor; fused is the same update. Under ``stacked`` each model is
    # built as under ``fast`` (the stacked group computes the per-MU ones, agents.stacked)
    if t.kernels in ("fast", "stacked"):
        policy_kwargs["optimizer_kwargs"] = dict(eps=1e-5, fused=True)
    model = PPO(policy, env, learning_rate=schedule, n_steps=cfg.n_steps, batch_size=t.batch_size,
                n_epochs=t.n_epochs, gamma=t.gamma, gae_lambda=t.gae_lambda, clip_range=t.clip_range,
                ent_coef=t.ent_coef, vf_coef=t.vf_coef, max_grad_norm=t.max_grad_norm,
                policy_kwargs=policy_kwargs, seed=seed, device="cpu", verbose=0)
    # swapped in after construction, so that saved models name no class of ours (plain PPO.load works)
    model.rollout_buffer = PredrawnRolloutBuffer(cfg.n_steps, obs_space, action_space, device=model.device,
                                                 gamma=model.gamma, gae_lambda=model.gae_lambda, n_envs=cfg.rows)
    return model


def predict_values(model: PPO, obs: dict[str, np.ndarray]) -> np.ndarray:
    """V(obs) per row, float32 (no gradients)."""
    with torch.no_grad():
        return model.policy.predict_values(obs_as_tensor(obs, model.device)).cpu().numpy().reshape(-1).astype(np.float32)


def reset_episode_starts(model: PPO, obs: dict[str, np.ndarray]) -> None:
    """The model's next transition starts an episode at ``obs`` (every row)."""
    model._last_obs = obs
    model._last_episode_starts = np.ones(len(next(iter(obs.values()))), dtype=bool)


def last_obs(model: PPO) -> dict[str, np.ndarray]:
    """The observation the model acts on this tick (normalised, stored at the end of the last one)."""
    return model._last_obs


def store_transition(model: PPO, rollout, rewards: np.ndarray, new_obs: dict[str, np.ndarray],
                     dones: np.ndarray) -> None:
    """One tick's transition into the buffer, as ``collect_rollouts`` stores it; ``rollout`` is the
    (raw actions, values, log-probs) of the policy's forward on ``last_obs(model)``."""
    actions, values, log_probs = rollout
    model.rollout_buffer.add(model._last_obs, actions, rewards, model._last_episode_starts, values, log_probs)
    model._last_obs = new_obs
    model._last_episode_starts = dones
    model.num_timesteps += len(rewards)


def prepare_update(model: PPO, total_steps: int, last_values: torch.Tensor | None = None,
                   orders: bool = False) -> np.ndarray | None:
    """GAE on the finished rollout, the learning-rate progress, and the epochs' minibatch orders (drawn here,
    on the caller's thread: see :class:`PredrawnRolloutBuffer`). ``last_values``: V of the last observation
    where the caller computed it (default: the model's policy); ``orders``: return the orders ``[epochs, N]``
    (for :meth:`agents.stacked.StackedGroup.train`) instead of preparing ``PPO.train``'s minibatches."""
    if last_values is None:
        with torch.no_grad():
            last_values = model.policy.predict_values(obs_as_tensor(model._last_obs, model.device))
    model.rollout_buffer.compute_returns_and_advantage(last_values=last_values, dones=model._last_episode_starts)
    model._update_current_progress_remaining(model.num_timesteps, total_steps)
    if orders:
        return model.rollout_buffer.draw_orders(model.n_epochs)
    model.rollout_buffer.draw(model.batch_size, model.n_epochs)
    return None


def progress_remaining(model: PPO) -> float:
    """The training progress left (1 → 0) that SB3's learning-rate and clip-range schedules read."""
    return model._current_progress_remaining


def count_updates(model: PPO, epochs: int) -> int:
    """Add ``epochs`` to the model's update counter (``PPO.train`` adds one per epoch); the new count."""
    model._n_updates += epochs
    return model._n_updates


def record_update(model: PPO, losses: dict[str, float], approx_kl: float, clip_fraction: float, loss: float,
                  clip_range: float, std: float | None = None) -> None:
    """The ``train/*`` scalars ``PPO.train`` records, from an update loop of the project's own (``losses``: the mean
    ``policy_gradient_loss``, ``value_loss`` and ``entropy_loss`` over the minibatches); counts the epochs."""
    from stable_baselines3.common.utils import explained_variance

    n_updates = count_updates(model, model.n_epochs)
    buf, record = model.rollout_buffer, model.logger.record
    record("train/learning_rate", model.lr_schedule(progress_remaining(model)))
    for key in ("entropy_loss", "policy_gradient_loss", "value_loss"):
        record(f"train/{key}", losses[key])
    record("train/approx_kl", approx_kl)
    record("train/clip_fraction", clip_fraction)
    record("train/loss", loss)
    record("train/explained_variance", explained_variance(buf.values.flatten(), buf.returns.flatten()))
    if std is not None:
        record("train/std", std)
    record("train/n_updates", n_updates, exclude="tensorboard")
    record("train/clip_range", clip_range)


def decay_mean_action(model: PPO, decay: float) -> None:
    """Multiply the output layer of the model's Gaussian mean (``action_net``) by 1 − ``decay``: its mean action
    shrinks by that factor in every state (``train.move_decay``)."""
    with torch.no_grad():
        for parameter in model.policy.action_net.parameters():
            parameter.mul_(1.0 - decay)


def finish_update(model: PPO) -> None:
    model.rollout_buffer.reset()
    model.policy.set_training_mode(False)


def model_state(model: PPO) -> dict[str, Any]:
    """Everything of one model that a bit-identical resume needs (tensors, arrays, numbers)."""
    buffer = {k: (v.copy() if isinstance(v, np.ndarray) else {kk: vv.copy() for kk, vv in v.items()})
              for k, v in vars(model.rollout_buffer).items()
              if isinstance(v, np.ndarray) or (isinstance(v, dict) and v and all(isinstance(x, np.ndarray) for x in v.values()))}
    buffer.update(pos=model.rollout_buffer.pos, full=model.rollout_buffer.full,
                  generator_ready=model.rollout_buffer.generator_ready)
    return {
        "policy": model.policy.state_dict(), "optimizer": model.policy.optimizer.state_dict(),
        "num_timesteps": model.num_timesteps, "n_updates": model._n_updates,
        "progress_remaining": model._current_progress_remaining,
        "last_obs": {k: v.copy() for k, v in model._last_obs.items()},
        "last_episode_starts": model._last_episode_starts.copy(), "buffer": buffer,
    }


def load_model_state(model: PPO, saved: dict[str, Any]) -> None:
    model.policy.load_state_dict(saved["policy"])
    model.policy.optimizer.load_state_dict(saved["optimizer"])
    model.num_timesteps, model._n_updates = saved["num_timesteps"], saved["n_updates"]
    model._current_progress_remaining = saved["progress_remaining"]
    model._last_obs, model._last_episode_starts = saved["last_obs"], saved["last_episode_starts"]
    for key, value in saved["buffer"].items():
        setattr(model.rollout_buffer, key, value)


# ---------------------------------------------------------------------------------------------
# Logging and acting: the SB3 calls the coordinator and the evaluation make
# ---------------------------------------------------------------------------------------------

def tensorboard_logger(folder, purge_step: int | None):
    """An SB3 ``Logger`` writing TensorBoard events into ``folder``; on resume (``purge_step``) the events written
    after the checkpoint's step are dropped (TensorBoard hides step >= purge_step)."""
    from stable_baselines3.common.logger import Logger, TensorBoardOutputFormat
    from torch.utils.tensorboard import SummaryWriter

    fmt = TensorBoardOutputFormat(str(folder))
    if purge_step is not None:
        fmt.writer.close()
        fmt.writer = SummaryWriter(log_dir=str(folder), purge_step=purge_step)
    return Logger(str(folder), [fmt])


def null_logger():
    """An SB3 ``Logger`` that writes nothing (models of a coordinator without a run folder)."""
    from stable_baselines3.common.logger import Logger

    return Logger(None, [])


def log_text(logger, tag: str, text: str, step: int = 0) -> None:
    """A text entry in the TensorBoard writer of a :func:`tensorboard_logger`."""
    logger.output_formats[0].writer.add_text(tag, text, step)


def policy_step(model: PPO, obs: dict[str, torch.Tensor], deterministic: bool):
    """(actions, values, log-probabilities) of the model's policy for a batch of (normalised) observation tensors,
    without gradients: what ``collect_rollouts`` computes."""
    with torch.no_grad():
        return model.policy(obs, deterministic=deterministic)


def deterministic_actions(model: PPO, obs: dict[str, torch.Tensor]) -> torch.Tensor:
    """The policy's deterministic actions for observation tensors (``policy._predict``: unlike ``model.predict``
    it accepts a number of MU slots other than the training one, which a set-encoder policy can act on)."""
    return model.policy._predict(obs, deterministic=True)
