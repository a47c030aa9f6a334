"""Fixed policies: fair and random allocations, fixed α, centroid and hover trajectories, Fairness_All."""
import functools
import math

import numpy as np
import pytest

from thz_uav import baselines, metrics, views
from thz_uav.baselines import BaselinePolicy
from thz_uav.core import SimCore
from thz_uav.params import load_params

from conftest import SMALL_SCENARIO as SMALL  # noqa: E402
# U_v = 12 and 11: counts for which 1/U_v does not survive a float32 action unless rounded down
AWKWARD = ["scenario.num_slots=5", "scenario.num_uavs=2", "scenario.num_mus=23", "scenario.max_mus_per_uav=12"]
K = 2


@functools.lru_cache(maxsize=None)
def params(*extra, base=tuple(SMALL)):
    return load_params("paper", list(base) + list(extra))


def physical(policy, core):
    """Policy actions for every UAV of ``core`` mapped to physics (as an environment would)."""
    p = core.params
    Kk, V, _ = core.shape
    a, state = policy.predict(views.rows(views.observe(core)))
    assert state is None
    assert a.dtype == np.float32
    assert a.shape == (Kk * V, views.action_space(p, policy.resources).shape[0])
    assert np.all((a >= -1) & (a <= 1))
    blocks = views.split_action(a.reshape(Kk, V, -1), policy.resources, p)
    return blocks


def full_physical(policy, core):
    return views.to_physical(physical(policy, core), core.params, core.mu_mask,
                             views.encodings(views.RESOURCES, core.params, learned=False))


def run_episode(policy, core, seed):
    core.reset(seed=seed)
    results = []
    while not core.truncated:
        results.append(core.step(full_physical(policy, core)))
    return results


@pytest.mark.parametrize("base", [SMALL, AWKWARD])
@pytest.mark.parametrize("seed", range(3))
def test_fair_shares_equal_and_sum_to_budget(base, seed):
    p = params(base=tuple(base))
    core = SimCore(p, K)
    core.reset(seed=seed)
    a = full_physical(BaselinePolicy(p, allocation="fair"), core)
    mask = core.mu_mask
    pmax = p.channel.power_dl_max_w
    for k in range(K):
        for v in range(p.scenario.num_uavs):
            m = mask[k, v]
            n = m.sum()
            for x, budget in ((a.w_ul, 1.0), (a.w_dl, 1.0), (a.p_dl_w, pmax)):
                present = x[k, v][m]
                assert np.all(present == present[0])                      # equal shares
                assert present[0] == pytest.approx(budget / n, rel=1e-6)  # float32 actions: ≈ 1 / U_v
                total = present.sum()
                assert total <= budget                                    # never over the budget
                assert total == pytest.approx(budget, rel=1e-6)
                assert np.all(x[k, v][~m] == 0.0)


@pytest.mark.parametrize("base", [SMALL, AWKWARD])
def test_random_shares_sum_to_budget_differ_and_reproduce(base):
    p = params(base=tuple(base))
    core = SimCore(p, K)
    core.reset(seed=1)
    mask = core.mu_mask
    pol = BaselinePolicy(p, allocation="random", alpha=None, trajectory="random", seed=3)
    draws = [full_physical(pol, core) for _ in range(20)]
    for a in draws:
        for x, budget in ((a.w_ul, 1.0), (a.w_dl, 1.0), (a.p_dl_w, p.channel.power_dl_max_w)):
            total = np.where(mask, x, 0.0).sum(-1)
            assert np.all(total <= budget)
            np.testing.assert_allclose(total, budget, rtol=1e-6)
            assert np.all(x[~mask] == 0.0)
        assert np.all((a.alpha >= 0) & (a.alpha <= 1))
    assert not np.array_equal(draws[0].w_ul, draws[1].w_ul)
    assert not np.array_equal(draws[0].w_ul, draws[0].w_dl)
    assert not np.array_equal(draws[0].alpha, draws[1].alpha)
    assert not np.array_equal(draws[0].move_m, draws[1].move_m)
    again = BaselinePolicy(p, allocation="random", alpha=None, trajectory="random", seed=3)
    for a, b in zip(draws, (full_physical(again, core) for _ in range(20))):
        for name in ("w_ul", "w_dl", "p_dl_w", "alpha", "move_m"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    pol.seed(3)
    np.testing.assert_array_equal(full_physical(pol, core).w_ul, draws[0].w_ul)
    other = full_physical(BaselinePolicy(p, allocation="random", alpha=None, seed=4), core)
    assert not np.array_equal(other.w_ul, draws[0].w_ul)


def test_random_allocation_episode_has_no_excess():
    p = params(base=tuple(AWKWARD))
    core = SimCore(p, K)
    for seed in range(3):
        for r in run_episode(baselines.random_allocation(p, seed=seed), core, seed):
            assert np.all(r.excess_w_ul == 0) and np.all(r.excess_w_dl == 0) and np.all(r.excess_power_w == 0)


@pytest.mark.parametrize("alpha", [0.0, 0.3, 0.5, 0.7, 1.0])
def test_fixed_alpha(alpha):
    p = params()
    core = SimCore(p, K)
    core.reset(seed=0)
    a = full_physical(BaselinePolicy(p, alpha=alpha), core)
    m = core.mu_mask
    np.testing.assert_allclose(a.alpha[m], alpha, atol=1e-7)
    result = core.step(a)
    np.testing.assert_allclose(result.alpha[m], alpha, atol=1e-7)
    assert np.all(result.alpha[~m] == 0)


def test_invalid_arguments():
    p = params()
    for kwargs in ({"allocation": "greedy"}, {"trajectory": "spiral"}, {"alpha": 1.5}, {"alpha": -0.1}):
        with pytest.raises(ValueError):
            BaselinePolicy(p, **kwargs)
    with pytest.raises(ValueError):
        BaselinePolicy(p, resources=("w_ul", "bogus"))


def test_single_resource_policy_shape():
    p = params()
    core = SimCore(p, K)
    core.reset(seed=0)
    blocks = physical(BaselinePolicy(p, resources=("move",)), core)
    assert set(blocks) == {"move"}
    blocks = physical(BaselinePolicy(p, resources=("alpha", "power")), core)
    assert blocks["alpha"].shape[-1] == blocks["power"].shape[-1] == p.scenario.max_mus_per_uav


@pytest.mark.parametrize("seed", range(4))
def test_centroid_move_points_to_centroid(seed):
    p = params()
    core = SimCore(p, K)
    core.reset(seed=seed)
    move = physical(BaselinePolicy(p, resources=("move",), trajectory="centroid"), core)["move"]
    step_m = p.uav.speed_max_mps * p.scenario.slot_s
    for k in range(K):
        for v in range(p.scenario.num_uavs):
            members = np.flatnonzero(core.mu_uav[k] == v)
            centroid = core.mu_xy_m[k, members].mean(axis=0)
            delta = centroid - core.uav_xy_m[k, v]
            dist = math.hypot(*delta)
            got = move[k, v].astype(np.float64)
            assert np.linalg.norm(got) == pytest.approx(min(1.0, dist / step_m), rel=1e-5, abs=1e-6)
            cos = got @ delta / (np.linalg.norm(got) * dist)
            assert cos == pytest.approx(1.0, abs=1e-6)


def test_centroid_move_short_distance_lands_on_centroid():
    p = params()
    core = SimCore(p, 1)
    core.reset(seed=0)
    for v in range(3):
        members = np.flatnonzero(core.mu_uav[0] == v)
        core.uav_xy_m[0, v] = core.mu_xy_m[0, members].mean(axis=0) + [3.0, -4.0]  # 5 m away
    move = physical(BaselinePolicy(p, resources=("move",)), core)["move"]
    np.testing.assert_allclose(move[0], np.tile([-3.0, 4.0], (3, 1)) / 20.0, atol=1e-5)


def test_centroid_episode_ends_on_cluster_centroid():
    # 40 slots at V_max = 20 m/s cover the 707 m diagonal of the 500 m area
    p = params("scenario.num_slots=40")
    core = SimCore(p, K)
    pol = BaselinePolicy(p, allocation="fair", alpha=0.5, trajectory="centroid")
    results = run_episode(pol, core, seed=12)
    assert len(results) == 40
    for k in range(K):
        for v in range(p.scenario.num_uavs):
            members = np.flatnonzero(core.mu_uav[k] == v)
            centroid = core.mu_xy_m[k, members].mean(axis=0)
            assert math.dist(core.uav_xy_m[k, v], centroid) < 1.0
    for r in results:
        assert np.all(r.speed_mps <= p.uav.speed_max_mps * (1 + 1e-12))


def test_hover_gives_zero_moves():
    p = params()
    core = SimCore(p, K)
    core.reset(seed=2)
    start = core.uav_xy_m.copy()
    pol = BaselinePolicy(p, trajectory="hover")
    a = full_physical(pol, core)
    np.testing.assert_array_equal(a.move_m, 0.0)
    r = core.step(a)
    np.testing.assert_array_equal(r.uav_xy_m, start)
    np.testing.assert_array_equal(r.speed_mps, 0.0)


@pytest.mark.parametrize("base", [SMALL, AWKWARD])
def test_fairness_all_episode(base):
    p = params(base=tuple(base))
    core = SimCore(p, K)
    pol = baselines.fairness_all(p)
    assert (pol.allocation, pol.alpha, pol.trajectory) == ("fair", 0.5, "centroid")
    for seed in range(2):
        results = run_episode(pol, core, seed)
        assert len(results) == p.scenario.num_slots
        for r in results:
            assert np.all(r.excess_w_ul == 0) and np.all(r.excess_w_dl == 0) and np.all(r.excess_power_w == 0)
            m = metrics.slot_metrics(r, p)
            assert np.all(np.isfinite(m["utility"]))
            assert np.all(m["violation_w_ul"] == 0) and np.all(m["violation_power"] == 0)
            np.testing.assert_array_equal(views.penalty(r, ("w_ul", "w_dl", "power"), p), 0.0)
