"""thz-uav: MEC-enabled UAVs serving mobile users over sub-THz links (simulator core).

The simulator is independent of any learning library. Entry points:

- :func:`thz_uav.params.load_params` — presets (``thz_uav/configs/*.yaml``, package data) with ``key=value`` overrides;
- :class:`thz_uav.core.SimCore` — K scenarios advanced one slot at a time;
- :mod:`thz_uav.views` — per-resource-agent observations, actions and rewards;
- ``gymnasium.make("thz_uav/MecUav-v0")``, one resource agent alone: ``gymnasium.make("thz_uav/MecUavResource-v0",
  resource="alpha")``, and :func:`thz_uav.envs.parallel_env` (PettingZoo).
"""
from gymnasium.envs.registration import register, registry

from thz_uav.params import ConfigError, Params, load_params

__version__ = "0.2.0"

__all__ = ["ConfigError", "Params", "load_params", "__version__"]

if "thz_uav/MecUav-v0" not in registry:
    register(id="thz_uav/MecUav-v0", entry_point="thz_uav.envs:MecUavEnv", max_episode_steps=None)
if "thz_uav/MecUavResource-v0" not in registry:
    register(id="thz_uav/MecUavResource-v0", entry_point="thz_uav.envs:MecUavResourceEnv", max_episode_steps=None)
