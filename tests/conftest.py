"""Small presets shared by the test modules (import them: ``from conftest import SMALL_SCENARIO``)."""

SMALL_SCENARIO = ["scenario.num_slots=5", "scenario.num_uavs=3", "scenario.num_mus=7", "scenario.max_mus_per_uav=4"]
"""5 slots, 3 UAVs, 7 MUs in 4 padded slots: the core, views and baselines tests."""

SMALL_MAPS = ["scenario.num_mus=7", "scenario.max_mus_per_uav=4"]
"""7 MUs in 4 padded slots, the paper preset otherwise: the action-map and reward tests."""
