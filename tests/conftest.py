"""Small presets shared by the test modules (import them: ``from conftest import SMALL_SCENARIO``)."""
import functools
import os

import pytest

SMALL_SCENARIO = ["scenario.num_slots=5", "scenario.num_uavs=3", "scenario.num_mus=7", "scenario.max_mus_per_uav=4"]
"""5 slots, 3 UAVs, 7 MUs in 4 padded slots: the core, views and baselines tests."""

SMALL_MAPS = ["scenario.num_mus=7", "scenario.max_mus_per_uav=4"]
"""7 MUs in 4 padded slots, the paper preset otherwise: the action-map and reward tests."""

SMALL_DYNAMIC = ["scenario.num_slots=8", "scenario.num_mus=9", "scenario.max_mus_per_uav=5",
                 "network.arrival_rate_per_slot=2", "network.mean_lifetime_slots=4"]
"""The dynamic preset, small and busy: 9 MUs at the start, 2 arrivals and a quarter of the MUs leaving per slot,
5 slots per UAV (so arrivals get blocked)."""


def random_blocks(p, rng, K=3):
    """Random action blocks ``{resource: [K, V, size]}`` for every resource of ``p`` in the learned encodings, α as
    a MultiBinary draw (the reward, credit and polish tests)."""
    import numpy as np

    from thz_uav import views

    V = p.scenario.num_uavs
    blocks = {r: rng.uniform(-1, 1, size=(K, V, views.resource_size(r, p))) for r in views.RESOURCES}
    blocks["alpha"] = (rng.random((K, V, p.scenario.max_mus_per_uav)) < 0.5).astype(float)  # MultiBinary
    return blocks


def small_params(*extra):
    """The paper preset on :data:`SMALL_SCENARIO` with extra ``key=value`` overrides (cached)."""
    return _small_params(tuple(extra))


def shared_core(*extra, num_scenarios: int = 2):
    """One core of :func:`small_params` per configuration, reused across hypothesis examples (reset in each)."""
    return _shared_core(tuple(extra), num_scenarios)


@functools.lru_cache(maxsize=None)
def _small_params(extra):
    from thz_uav.params import load_params

    return load_params("paper", SMALL_SCENARIO + list(extra))


@functools.lru_cache(maxsize=None)
def _shared_core(extra, num_scenarios):
    from thz_uav.core import SimCore

    return SimCore(_small_params(extra), num_scenarios)


@pytest.fixture(scope="session", autouse=True)
def _sb3_logs_in_pytest_tmp(tmp_path_factory):
    """``PPO.learn`` without a logger makes a folder ``SB3-<date>`` in the system's temporary directory on every
    call; the tests' go under pytest's own temporary directory, which pytest prunes."""
    before = os.environ.get("SB3_LOGDIR")
    os.environ["SB3_LOGDIR"] = str(tmp_path_factory.mktemp("sb3"))
    yield
    if before is None:
        del os.environ["SB3_LOGDIR"]
    else:
        os.environ["SB3_LOGDIR"] = before
