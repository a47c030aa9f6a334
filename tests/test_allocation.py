"""Shares and powers solved for given α (the hybrid rmappo_opt) and the core's use of them."""
import numpy as np
import pytest

from agents.config import load_run_config
from thz_uav.reference import slot_cost
from thz_uav import views
from thz_uav.allocation import allocate_given_alpha
from thz_uav.core import SimCore
from thz_uav.params import load_params

SMALL = ["scenario.num_mus=12", "scenario.max_mus_per_uav=5"]


def random_slot(p, seed, shape=(40,)):
    rng = np.random.default_rng(seed)
    M = p.scenario.max_mus_per_uav
    mask = rng.random(shape + (M,)) < 0.8
    mask[..., 0] = True
    dist = rng.uniform(50.0, 200.0, shape + (M,))
    bits = rng.uniform(1e9, 3e9, shape + (M,))
    alpha = (rng.random(shape + (M,)) < 0.5).astype(float)
    return dist, bits, mask, alpha


def test_budgets_met_and_local_mus_get_nothing():
    p = load_params("paper", SMALL)
    dist, bits, mask, alpha = random_slot(p, 0)
    w_ul, w_dl, power = allocate_given_alpha(p, dist, bits, mask, alpha)
    off = mask & (alpha > 0)
    for x, budget in ((w_ul, 1.0), (w_dl, 1.0), (power, p.channel.power_dl_max_w)):
        assert np.all(np.isfinite(x)) and np.all(x >= 0)
        assert np.all(x.sum(-1) <= budget * (1 + 1e-12))
        np.testing.assert_array_equal(x[~off], 0.0)
    rows = off.any(-1)
    np.testing.assert_allclose(w_ul.sum(-1)[rows], 1.0, rtol=1e-9)  # a share left unused helps nobody


def test_never_worse_than_equal_split_among_offloaders():
    p = load_params("paper", SMALL)
    dist, bits, mask, alpha = random_slot(p, 1)
    w_ul, w_dl, power = allocate_given_alpha(p, dist, bits, mask, alpha)
    off = mask & (alpha > 0)
    eq = np.where(off, 1.0 / np.maximum(off.sum(-1, keepdims=True), 1), 0.0)
    solved = slot_cost(p, dist, bits, mask, w_ul, w_dl, power, alpha)
    equal = slot_cost(p, dist, bits, mask, eq, eq, eq * p.channel.power_dl_max_w, alpha)
    assert np.all(solved <= equal * (1 + 1e-9))
    assert np.mean(solved < equal * (1 - 1e-6)) > 0.5  # and strictly better on most UAVs


def test_hybrid_config_and_core_use_the_solved_allocation():
    cfg = load_run_config("paper", SMALL + ["train.algo=rmappo_opt"])
    assert cfg.params.actions.allocation == "optimal"
    with pytest.raises(Exception, match="only the hybrid"):
        load_run_config("paper", SMALL + ["actions.allocation=optimal"])
    p = cfg.params
    core = SimCore(p, 2)
    core.reset(seed=3)
    V, M = p.scenario.num_uavs, p.scenario.max_mus_per_uav
    blocks = {r: np.zeros((2, V, views.resource_size(r, p))) for r in views.RESOURCES}
    blocks["alpha"] = np.ones((2, V, M))
    r = core.step(views.physical_actions(core, blocks))
    w_ul, w_dl, power = allocate_given_alpha(p, r.distance_m, r.task_bits, r.mu_mask, r.alpha)
    np.testing.assert_array_equal(r.w_ul, w_ul)
    np.testing.assert_array_equal(r.p_dl_w, power)
    np.testing.assert_array_equal(r.excess_w_ul, 0.0)
