"""Checkpointing of :class:`thz_uav.core.SimCore`: its state as plain arrays and numbers, and the migration of
checkpoints written by older code (parameters they predate at their defaults, the dynamic network's padding MU)."""
from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from thz_uav import network
from thz_uav.params import Params, effective


class CoreState:
    """The core's ``state_dict`` / ``load_state_dict`` (a mixin of :class:`thz_uav.core.SimCore`)."""

    def _same_params(self, saved: dict[str, Any]) -> bool:
        """Whether a checkpoint's parameters are ours; a checkpoint older than a key (e.g. the ``network``
        section) matches when that key is at its default, which is what the older code ran with."""
        if saved == dataclasses.asdict(self.params):
            return True
        older = _params_from_checkpoint(saved)
        return older is not None and effective(older) == effective(self.params)

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue bit-identically (arrays copied)."""
        keys = ("uav_xy_m", "mu_xy_m", "mu_uav", "_tasks_bits", "_mu_walk_m", "cluster_centre_m", "slot_mu", "mu_mask",
                "_tasks_padded", "_mu_xy_padded", "_prev_move_m")
        if self._dynamic:  # the whole-episode padded tasks are gathered slot by slot instead
            keys = tuple(k for k in keys if k != "_tasks_padded") + (
                "_tasks_now", "_mu_path_m", "mu_arrive_slot", "mu_leave_slot", "mu_home_uav", "mu_slot", "mu_blocked_by")
        state = {k: getattr(self, k).copy() for k in keys if hasattr(self, k)}
        if self._reset_done:
            state["events"] = {k: v.copy() for k, v in self._events.items()}
        state.update(seed_entropy=self._seed_entropy, episode=self._episode, slot=self.slot, reset_done=self._reset_done,
                     params=dataclasses.asdict(self.params), num_scenarios=self.num_scenarios)
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state["num_scenarios"] != self.num_scenarios or not self._same_params(state["params"]):
            raise ValueError("checkpoint was written for other parameters or another number of scenarios")
        for k, v in state.items():
            if isinstance(v, np.ndarray):
                setattr(self, k, v.copy())
        if "events" in state:
            self._events = {k: v.copy() for k, v in state["events"].items()}
        self._seed_entropy, self._episode = state["seed_entropy"], state["episode"]
        self.slot, self._reset_done = state["slot"], state["reset_done"]
        if self._dynamic and self._reset_done:
            if (self.mu_arrive_slot[:, -1] != network.NEVER).any():  # written before the padding MU: add it
                self._append_padding_mu()
            self._index_schedule()
            self._unserved_now = None


def _params_from_checkpoint(saved: dict[str, Any]) -> Params | None:
    """The parameters a checkpoint was written with, keys it predates at their defaults (None if unreadable)."""
    from thz_uav.params import ConfigError, from_dict, with_legacy

    try:
        return from_dict(Params, with_legacy(saved))
    except (ConfigError, TypeError, ValueError):
        return None
