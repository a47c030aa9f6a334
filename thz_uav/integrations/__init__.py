"""Bridges to other RL libraries, each importing its library only when used:

- :mod:`thz_uav.integrations.rllib`: RLlib's new API stack (``pip install -e ".[rllib]"``);
- :mod:`thz_uav.integrations.benchmarl`: a BenchMARL task (``pip install -e ".[benchmarl]"``, its own venv).

Both take the PettingZoo env (:func:`thz_uav.envs.parallel_env`) in the form their default models want: flat
observations (one ``Box``, the mask inside), every action a ``Box(−1, 1)`` (α read as 1[a > 0] under the binary
map, the meaning of its default ``MultiBinary``), and one group or module per resource type, shared over the UAVs.
"""
