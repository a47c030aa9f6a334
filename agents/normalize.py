"""Running mean/std normalisation of the Dict observations, per feature.

Unlike SB3's ``VecNormalize`` (per array entry), the MU features share one statistic per feature,
computed over present MUs only: padded slots do not bias it, and the normalised set stays permutation
equivariant. The mask passes through unchanged and padded rows stay zero.
"""
from __future__ import annotations

import numpy as np
from stable_baselines3.common.running_mean_std import RunningMeanStd


class ObsNormalizer:
    """Normalise ``{"uav": [B, F], "mus": [B, M, F_mu], "mu_mask": [B, M]}`` observations."""

    def __init__(self, uav_features: int, mu_features: int, clip: float = 5.0, epsilon: float = 1e-8,
                 enabled: bool = True):
        self.uav_rms = RunningMeanStd(shape=(uav_features,))
        self.mu_rms = RunningMeanStd(shape=(mu_features,))
        self.clip, self.epsilon, self.enabled = clip, epsilon, enabled

    def update(self, obs: dict[str, np.ndarray]) -> None:
        if not self.enabled:
            return
        self.uav_rms.update(np.asarray(obs["uav"], dtype=np.float64))
        present = np.asarray(obs["mu_mask"]) > 0.5
        if present.any():
            self.mu_rms.update(np.asarray(obs["mus"], dtype=np.float64)[present])

    def __call__(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Normalised copy (float32)."""
        if not self.enabled:
            return {k: np.array(v, dtype=np.float32) for k, v in obs.items()}

        def scale(x, rms):
            return np.clip((x - rms.mean) / np.sqrt(rms.var + self.epsilon), -self.clip, self.clip)

        mask = np.asarray(obs["mu_mask"], dtype=np.float32)
        mus = np.where(mask[..., None] > 0.5, scale(np.asarray(obs["mus"]), self.mu_rms), 0.0)
        return {"uav": scale(np.asarray(obs["uav"]), self.uav_rms).astype(np.float32),
                "mus": mus.astype(np.float32), "mu_mask": mask.copy()}

    def state_dict(self) -> dict:
        return {"uav": (self.uav_rms.mean.copy(), self.uav_rms.var.copy(), self.uav_rms.count),
                "mu": (self.mu_rms.mean.copy(), self.mu_rms.var.copy(), self.mu_rms.count),
                "clip": self.clip, "epsilon": self.epsilon, "enabled": self.enabled}

    def load_state_dict(self, state: dict) -> None:
        for rms, key in ((self.uav_rms, "uav"), (self.mu_rms, "mu")):
            rms.mean, rms.var, rms.count = state[key][0].copy(), state[key][1].copy(), state[key][2]
        self.clip, self.epsilon, self.enabled = state["clip"], state["epsilon"], state["enabled"]


class RewardScaler:
    """Divide rewards by the running standard deviation of the discounted return, per agent (the reward
    half of SB3's ``VecNormalize``, also CleanRL's ``NormalizeReward``): agents whose rewards differ by
    orders of magnitude (budget penalties in W, costs per slot) then train at one learning rate. The
    stored reward is scaled; the terminal bootstrap γ V is added after, in the value's own scale."""

    def __init__(self, rows: int, gamma: float, clip: float = 10.0, epsilon: float = 1e-8, enabled: bool = True):
        self.rms = RunningMeanStd(shape=())
        self.returns = np.zeros(rows)
        self.gamma, self.clip, self.epsilon, self.enabled = gamma, clip, epsilon, enabled

    def __call__(self, rewards: np.ndarray, episode_end: bool) -> np.ndarray:
        if not self.enabled:
            return rewards
        self.returns = self.returns * self.gamma + rewards
        self.rms.update(self.returns)
        scaled = np.clip(rewards / np.sqrt(self.rms.var + self.epsilon), -self.clip, self.clip)
        if episode_end:
            self.returns[:] = 0.0
        return scaled.astype(np.float32)

    def state_dict(self) -> dict:
        return {"mean": self.rms.mean, "var": self.rms.var, "count": self.rms.count, "returns": self.returns.copy()}

    def load_state_dict(self, state: dict) -> None:
        self.rms.mean, self.rms.var, self.rms.count = state["mean"], state["var"], state["count"]
        self.returns = state["returns"].copy()


def save_normalizer(normalizer: ObsNormalizer, path) -> None:
    """Write ``models/obs_normalizer.pt`` in the verified data format of :mod:`agents.safe_io`."""
    from agents.safe_io import write_file

    write_file(path, normalizer.state_dict())


def load_normalizer(path, max_bytes: int | None = None) -> ObsNormalizer:
    """Read ``models/obs_normalizer.pt`` written by :func:`save_normalizer` (verified, data only, refused unread
    when larger than ``max_bytes``)."""
    from pathlib import Path

    from agents.safe_io import MAGIC, UnsafeFileError, read_file, read_legacy_file

    if not Path(path).exists():
        raise FileNotFoundError(f"{path} is missing: did the run finish? (python train.py --resume {Path(path).parent.parent})")
    with open(path, "rb") as fh:
        verified = fh.read(len(MAGIC)) == MAGIC
    # run folders of versions before the data format hold a plain torch.save of numpy arrays: read as data
    state = read_file(path, max_bytes) if verified else read_legacy_file(path, max_bytes)
    try:
        normalizer = ObsNormalizer(state["uav"][0].shape[0], state["mu"][0].shape[0])
        normalizer.load_state_dict(state)
    except (KeyError, IndexError, TypeError, AttributeError) as exc:
        raise UnsafeFileError(f"{path} is not an observation normaliser ({type(exc).__name__}: {exc})") from None
    return normalizer
