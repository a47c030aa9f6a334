"""Per-agent views: observations, action spaces and mapping, rewards and penalties; slot metrics."""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from thz_uav.rewards import RewardModel
from thz_uav import metrics, views
from thz_uav.core import PhysicalActions, SimCore, zero_actions
from thz_uav.params import load_params

from conftest import SMALL_SCENARIO as SMALL, shared_core, small_params  # noqa: E402,F401
K = 2




def obs_rows_in_space(obs, p):
    space = views.observation_space(p)
    flat = views.rows(obs)
    n = flat["uav"].shape[0]
    for i in range(n):
        row = {k: v[i] for k, v in flat.items()}
        assert space.contains(row), {k: (v.min(), v.max()) for k, v in row.items()}
    return flat


unit = st.floats(-1.0, 1.0, width=32)


# ----------------------------------------------------------------------------- observations

@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**32 - 1), st.data())
def test_observations_within_space_padded_zero_mask(seed, data):
    p = small_params("scenario.mobility=random_walk", "scenario.mu_speed_mps=30")
    core = shared_core("scenario.mobility=random_walk", "scenario.mu_speed_mps=30")
    core.reset(seed=seed)
    Kk, V, M = core.shape
    D = views.action_space(p, views.RESOURCES).shape[0]
    for n in range(p.scenario.num_slots + 1):
        obs = views.observe(core)
        assert obs["uav"].shape == (Kk, V, views.uav_feature_size(p))
        assert obs["mus"].shape == (Kk, V, M, views.MU_FEATURES)
        assert all(v.dtype == np.float32 for v in obs.values())
        obs_rows_in_space(obs, p)
        np.testing.assert_array_equal(obs["mu_mask"], core.mu_mask.astype(np.float32))
        assert np.all(obs["mus"][~core.mu_mask] == 0.0)
        slot_at = 2 + 2 * (V - 1)  # own position, the others, then n / N (motion features after it)
        assert np.all(obs["uav"][..., slot_at] == np.float32(n / p.scenario.num_slots))
        if n == p.scenario.num_slots:
            break
        # extreme moves push UAVs into corners (±1 in the position features)
        a = data.draw(st.one_of(arrays(np.float32, (Kk, V, D), elements=unit),
                                arrays(np.float32, (Kk, V, D), elements=st.sampled_from([-1.0, 1.0]))))
        core.step(views.physical_actions(core, views.split_action(a, views.RESOURCES, p)))


def test_observation_features_hand_checked():
    p = small_params()
    core = SimCore(p, 1)
    core.reset(seed=1)
    area, H = p.scenario.area_side_m, p.scenario.altitude_m
    core.uav_xy_m[0] = [[0.0, 500.0], [250.0, 125.0], [400.0, 100.0]]
    obs = views.observe(core)
    np.testing.assert_allclose(obs["uav"][0, 0, :7], [-1, 1, 0.5, -0.75, 0.8, -0.8, 0.0], atol=1e-7)
    np.testing.assert_allclose(obs["uav"][0, 1, :7], [0, -0.5, -0.5, 0.75, 0.3, -0.05, 0.0], atol=1e-7)
    # motion features: the centroid of the UAV's MUs relative to it, and its velocity (at rest at the start)
    for v in range(3):
        members = core.mu_xy_m[0, core.slot_mu[0, v][core.mu_mask[0, v]]]
        np.testing.assert_allclose(obs["uav"][0, v, 7:9], (members.mean(0) - core.uav_xy_m[0, v]) / area, atol=1e-7)
        np.testing.assert_array_equal(obs["uav"][0, v, 9:11], 0.0)
    moves = np.zeros((1, 3, 2))
    moves[0, 0] = [10.0, 0.0]  # UAV 0 flies 10 m along x: 10 m/s, half of V_max
    core.step(PhysicalActions(*(np.zeros(core.shape),) * 4, move_m=moves))
    np.testing.assert_allclose(views.observe(core)["uav"][0, 0, 9:11], [0.5, 0.0], atol=1e-7)
    assert views.uav_feature_size(small_params("observation.motion=false", "observation.mu_count=false")) == 7
    counted = SimCore(small_params("observation.mu_count=true"), 1)
    counted.reset(seed=1)
    feats = views.observe(counted)["uav"]
    uncounted = small_params("observation.mu_count=false")
    assert views.uav_feature_size(counted.params) == feats.shape[-1] == views.uav_feature_size(uncounted) + 1
    np.testing.assert_allclose(feats[0, :, -1], counted.mu_mask[0].sum(-1) / counted.shape[2], atol=1e-7)
    v = 1
    j = int(np.flatnonzero(core.mu_mask[0, v])[0])
    u = core.slot_mu[0, v, j]
    dx, dy = core.mu_xy_m[0, u] - core.uav_xy_m[0, v]
    want = [dx / area, dy / area, math.sqrt(H**2 + dx**2 + dy**2) / area,
            core._tasks_bits[0, 0, u] / p.scenario.task_bits_max, 0.1e9 / 1e9]
    np.testing.assert_allclose(obs["mus"][0, v, j], want, rtol=1e-6, atol=1e-7)


def test_observations_are_fresh_arrays():
    p = small_params()
    core = SimCore(p, K)
    core.reset(seed=2)
    first = views.observe(core)
    snapshot = {k: v.copy() for k, v in first.items()}
    for v in first.values():
        v[...] = 123.0
    second = views.observe(core)
    for k in snapshot:
        np.testing.assert_array_equal(second[k], snapshot[k])
    # nor do they alias the core's state
    assert not np.shares_memory(second["mu_mask"], core.mu_mask)


# ----------------------------------------------------------------------------- actions

def test_action_space_shapes():
    p = small_params()
    M = p.scenario.max_mus_per_uav
    for r in ("w_ul", "w_dl", "power", "alpha"):
        assert views.action_space(p, (r,)).shape == (M,)
    assert views.action_space(p, ("move",)).shape == (2,)
    space = views.action_space(p, views.RESOURCES)
    assert space.shape == (4 * M + 2,)
    assert np.all(space.low == -1.0) and np.all(space.high == 1.0)
    with pytest.raises(ValueError):
        views.action_space(p, ("speed",))
    with pytest.raises(ValueError):
        views.action_space(p, ("w_ul", "w_ul"))
    with pytest.raises(ValueError):
        views.action_space(p, ())


def test_split_action_sizes_and_errors():
    p = small_params()
    M = p.scenario.max_mus_per_uav
    a = np.arange(2 * 3 * (4 * M + 2), dtype=float).reshape(2, 3, 4 * M + 2)
    blocks = views.split_action(a, views.RESOURCES, p)
    assert list(blocks) == list(views.RESOURCES)
    for i, r in enumerate(("w_ul", "w_dl", "power", "alpha")):
        np.testing.assert_array_equal(blocks[r], a[..., i * M:(i + 1) * M])
    np.testing.assert_array_equal(blocks["move"], a[..., 4 * M:])
    two = views.split_action(np.zeros((5, M + 2)), ("alpha", "move"), p)
    assert two["alpha"].shape == (5, M) and two["move"].shape == (5, 2)
    for bad in (4 * M + 1, 4 * M + 3, 1):
        with pytest.raises(ValueError):
            views.split_action(np.zeros((3, bad)), views.RESOURCES, p)


def test_to_physical_hand_values_and_missing_resource():
    p = small_params()
    M = p.scenario.max_mus_per_uav
    blocks = {"w_ul": np.full((1, 1, M), -1.0), "w_dl": np.full((1, 1, M), 1.0), "power": np.full((1, 1, M), 0.0),
              "alpha": np.full((1, 1, M), 0.5), "move": np.array([[[1.0, -0.25]]])}
    linear = views.encodings(views.RESOURCES, p, learned=False)
    a = views.to_physical(blocks, p, encoding_of=linear)
    np.testing.assert_array_equal(a.w_ul, 0.0)
    np.testing.assert_array_equal(a.w_dl, 1.0)
    np.testing.assert_array_equal(a.p_dl_w, 2.5)        # P_max / 2
    np.testing.assert_array_equal(a.alpha, 0.75)
    np.testing.assert_array_equal(a.move_m, [[[20.0, -5.0]]])  # V_max τ = 20 m
    # values outside [−1, 1] are clipped
    blocks["w_ul"] = np.full((1, 1, M), 7.0)
    blocks["move"] = np.array([[[-3.0, 3.0]]])
    a = views.to_physical(blocks, p, encoding_of=linear)
    np.testing.assert_array_equal(a.w_ul, 1.0)
    np.testing.assert_array_equal(a.move_m, [[[-20.0, 20.0]]])
    del blocks["alpha"]
    with pytest.raises(ValueError, match="alpha"):
        views.to_physical(blocks, p, encoding_of=linear)


@settings(max_examples=40, deadline=None)
@given(st.data())
def test_to_from_physical_round_trip(data):
    p = small_params()
    M = p.scenario.max_mus_per_uav
    shape = (2, 3)
    blocks = {r: data.draw(arrays(np.float64, shape + (views.resource_size(r, p),), elements=st.floats(-1, 1)))
              for r in views.RESOURCES}
    linear = views.encodings(views.RESOURCES, p, learned=False)
    phys = views.to_physical(blocks, p, encoding_of=linear)
    back = views.from_physical(phys, p)
    for r in views.RESOURCES:
        np.testing.assert_allclose(back[r], blocks[r], atol=1e-15)
    again = views.to_physical(back, p, encoding_of=linear)
    for name in ("w_ul", "w_dl", "p_dl_w", "alpha", "move_m"):
        np.testing.assert_allclose(getattr(again, name), getattr(phys, name), atol=1e-14)
    assert phys.w_ul.shape == shape + (M,)


# ----------------------------------------------------------------------------- rewards

def make_result(p, seed=0, all_ones=False, close_pair=False):
    core = SimCore(p, K)
    core.reset(seed=seed)
    if close_pair:  # UAVs 0 and 1 of scenario 0 are 10 m apart (< L_min = 20 m), UAV 2 far away
        core.uav_xy_m[0] = [[100.0, 100.0], [110.0, 100.0], [400.0, 400.0]]
        core.uav_xy_m[1] = [[100.0, 100.0], [200.0, 100.0], [400.0, 400.0]]
    a = zero_actions(core)
    if all_ones:
        Kk, V, M = core.shape
        blocks = {r: np.ones((Kk, V, views.resource_size(r, p))) for r in views.RESOURCES}
        blocks["move"] = np.zeros((Kk, V, 2))
        a = views.to_physical(blocks, p, encoding_of=views.encodings(views.RESOURCES, p, learned=False))
    else:
        a.alpha = np.full(core.shape, 0.5)
        a.w_ul = a.w_dl = np.full(core.shape, 0.2)
        a.p_dl_w = np.full(core.shape, 1.0)
    return core, core.step(a)


def shared_reward(result, prev_cost, resources, p):
    """The reward of an agent of ``resources`` under the shared credit, given the previous slot's cost."""
    model = RewardModel(p, {"agent": resources})
    assert not model.uses_counterfactual("agent")
    model.prev_cost = prev_cost
    return model(result)[0]["agent"]


def test_delta_reward_zero_first_then_difference():
    p = small_params("reward.basis=delta", "reward.credit=shared")
    _, r1 = make_result(p, seed=3)
    _, r2 = make_result(p, seed=4)
    np.testing.assert_array_equal(shared_reward(r1, None, ("alpha",), p), np.zeros((K, 3)))
    np.testing.assert_array_equal(RewardModel(p, {}).base(r1), np.zeros((K, 3)))
    prev = r1.cost
    np.testing.assert_allclose(shared_reward(r2, prev, ("alpha",), p), prev - r2.cost, rtol=1e-15)
    model = RewardModel(p, {"a": ("alpha",)})
    model(r1)
    np.testing.assert_allclose(model(r2)[0]["a"], prev - r2.cost, rtol=1e-15)  # the object keeps the state
    model.reset()
    np.testing.assert_array_equal(model(r2)[0]["a"], np.zeros((K, 3)))


def test_utility_reward():
    p = small_params("reward.basis=utility", "reward.cost_scale=4", "reward.credit=shared")
    _, r = make_result(p, seed=3)
    want = -r.cost / 4.0
    np.testing.assert_allclose(shared_reward(r, None, ("alpha",), p), want, rtol=1e-15)
    np.testing.assert_allclose(shared_reward(r, np.ones((K, 3)), ("alpha",), p), want, rtol=1e-15)


def test_penalties_only_for_own_resources():
    p = small_params("reward.basis=utility", "reward.zeta_ul=2", "reward.zeta_dl=3", "reward.nu_per_w=0.5",
                     "reward.xi=7", "reward.credit=shared")
    core, r = make_result(p, seed=5, all_ones=True, close_pair=True)
    n_mu = core.mu_mask.sum(-1).astype(float)          # U_v
    base = -r.cost / p.reward.cost_scale
    # a = 1 everywhere: ω = 1 per MU → Σ = U_v, excess U_v − 1; p = P_max per MU → excess (U_v − 1) P_max
    np.testing.assert_allclose(r.excess_w_ul, n_mu - 1, rtol=1e-15)
    np.testing.assert_allclose(r.excess_power_w, (n_mu - 1) * 5.0, rtol=1e-15)
    close = np.array([[1.0, 1.0, 0.0], [0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(r.too_close, close.astype(bool))
    expect = {
        ("w_ul",): 2 * (n_mu - 1),
        ("w_dl",): 3 * (n_mu - 1),
        ("power",): 0.5 * 5.0 * (n_mu - 1),
        ("alpha",): np.zeros_like(n_mu),
        ("move",): 7 * close,
        views.RESOURCES: 2 * (n_mu - 1) + 3 * (n_mu - 1) + 2.5 * (n_mu - 1) + 7 * close,
    }
    for res, pen in expect.items():
        np.testing.assert_allclose(views.penalty(r, res, p), pen, rtol=1e-14, err_msg=str(res))
        np.testing.assert_allclose(shared_reward(r, None, res, p), base - pen, rtol=1e-14, err_msg=str(res))


def test_no_penalty_within_budgets():
    p = small_params()
    _, r = make_result(p, seed=6)   # ω = 0.2 × ≤ 3 MUs, p = 1 W × ≤ 3 MUs: within budgets
    for res in (views.RESOURCES, ("w_ul",), ("power",)):
        np.testing.assert_array_equal(views.penalty(r, res, p), np.zeros((K, 3)))


# ----------------------------------------------------------------------------- metrics

@pytest.mark.parametrize("all_ones", [False, True])
def test_slot_metrics(all_ones):
    p = small_params()
    _, r = make_result(p, seed=8, all_ones=all_ones, close_pair=True)
    m = metrics.slot_metrics(r, p)
    assert set(m) == set(metrics.METRICS)
    np.testing.assert_allclose(m["utility"], -r.cost.sum(-1), rtol=1e-15)
    np.testing.assert_allclose(m["utility"], -m["cost"], rtol=1e-15)
    for k in ("qos_ul", "qos_dl", "violation_w_ul", "violation_w_dl", "violation_power", "violation_separation"):
        assert m[k].shape == (K,)
        assert np.all((m[k] >= 0) & (m[k] <= 1)), k
    # independent re-computation with loops over present MUs
    for k in range(K):
        present = [(v, j) for v in range(3) for j in range(4) if r.mu_mask[k, v, j]]
        ul = [r.rate_ul_bps[k, v, j] for v, j in present]
        assert m["qos_ul"][k] == pytest.approx(sum(x >= p.channel.rate_min_bps for x in ul) / len(present))
        assert m["mean_rate_ul_bps"][k] == pytest.approx(sum(ul) / len(present), rel=1e-12)
    np.testing.assert_allclose(m["violation_separation"], [2 / 3, 0.0])
    if all_ones:
        np.testing.assert_allclose(m["violation_w_ul"], (r.mu_mask.sum(-1) > 1).mean(-1))
    else:
        np.testing.assert_array_equal(m["violation_power"], 0.0)


def test_named_feature_columns_hold_what_they_say():
    from thz_uav.core import SimCore

    params = load_params("paper", SMALL)
    core = SimCore(params, 2)
    core.reset(seed=4)
    obs = views.observe(core)
    mask = core.mu_mask
    mus = obs["mus"]
    s = params.scenario
    np.testing.assert_allclose(mus[..., views.MU_TASK][mask], (core.task_bits / s.task_bits_max)[mask], rtol=1e-6)
    rel = (core.padded_mu_xy_m - core.uav_xy_m[:, :, None, :]) / s.area_side_m
    np.testing.assert_allclose(mus[..., views.MU_REL_XY][mask], rel[mask], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(obs["uav"][..., views.UAV_OWN_XY], 2 * core.uav_xy_m / s.area_side_m - 1, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(mus[..., views.MU_CPU_MIN][mask], params.compute.cpu_min_hz / params.compute.cpu_mu_max_hz, rtol=1e-6)
