"""SimCore: sanitising and budgets, moves, reset and association, common random numbers, truncation,
checkpoints and the rate floor. Small scenarios (V = 3, U = 7, M = 4, N = 5) keep every test fast."""
import dataclasses
import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from thz_uav import views
from thz_uav.core import BOUND_SHARE, PhysicalActions, SimCore, SlotResult, zero_actions


from conftest import shared_core, small_params  # noqa: E402
K = 2




def shape(p, k=K):
    return k, p.scenario.num_uavs, p.scenario.max_mus_per_uav


def random_actions(p, rng, k=K, scale=1.0):
    Kk, V, M = shape(p, k)
    return PhysicalActions(
        w_ul=scale * rng.uniform(0, 1, (Kk, V, M)), w_dl=scale * rng.uniform(0, 1, (Kk, V, M)),
        p_dl_w=scale * rng.uniform(0, p.channel.power_dl_max_w, (Kk, V, M)), alpha=rng.uniform(0, 1, (Kk, V, M)),
        move_m=rng.uniform(-30, 30, (Kk, V, 2)))


def float_fields(result: SlotResult):
    for f in dataclasses.fields(result):
        value = getattr(result, f.name)
        if isinstance(value, np.ndarray) and np.issubdtype(value.dtype, np.floating):
            yield f.name, value


NON_NEGATIVE = ("t_local_s", "t_ul_s", "t_mec_s", "t_dl_s", "delay_s", "delay_sum_s", "e_local_j", "e_ul_j",
                "e_mec_j", "e_dl_j", "e_fly_j", "energy_j", "cost", "rate_ul_bps", "rate_dl_bps", "w_ul", "w_dl",
                "p_dl_w", "alpha", "c_local_hz", "c_mec_hz", "speed_mps", "excess_w_ul", "excess_w_dl",
                "excess_power_w", "task_bits", "distance_m")


def check_result_sane(result: SlotResult, p):
    for name, value in float_fields(result):
        assert np.all(np.isfinite(value)), f"{name} has non-finite values"
    for name in NON_NEGATIVE:
        assert np.all(getattr(result, name) >= 0.0), f"{name} has negative values"
    assert np.all(result.alpha <= 1.0)


def check_budgets(result: SlotResult, p):
    pmax = p.channel.power_dl_max_w
    assert np.all(result.w_ul.sum(-1) <= 1.0 + 1e-12)
    assert np.all(result.w_dl.sum(-1) <= 1.0 + 1e-12)
    assert np.all(result.p_dl_w.sum(-1) <= pmax * (1.0 + 1e-12))
    pad = ~result.mu_mask
    for name in ("w_ul", "w_dl", "p_dl_w", "alpha"):
        assert np.all(getattr(result, name)[pad] == 0.0), f"padded slots of {name} not zero"


def check_moves(before_xy, result: SlotResult, p):
    vmax, area = p.uav.speed_max_mps, p.scenario.area_side_m
    assert np.all(result.speed_mps <= vmax * (1 + 1e-12))
    flown = np.linalg.norm(result.uav_xy_m - before_xy, axis=-1)
    assert np.all(flown <= vmax * p.scenario.slot_s * (1 + 1e-12))
    assert np.all((result.uav_xy_m >= 0.0) & (result.uav_xy_m <= area))
    # too_close by a direct pairwise loop
    Kk, V, _ = result.uav_xy_m.shape
    expected = np.zeros((Kk, V), dtype=bool)
    for k in range(Kk):
        for v, w in itertools.permutations(range(V), 2):
            if math.dist(result.uav_xy_m[k, v], result.uav_xy_m[k, w]) < p.uav.separation_min_m:
                expected[k, v] = True
    np.testing.assert_array_equal(result.too_close, expected)


# ----------------------------------------------------------------------------- arbitrary actions

wild = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, 1.0, -1.0, 1e300, -1e300, np.inf, -np.inf, np.nan, 5e-324, 1e6, 1e7]),
)


def wild_array(shape_):
    return arrays(np.float64, shape_, elements=wild)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**32 - 1), st.data())
def test_wild_physical_actions_finite_and_within_budgets(seed, data):
    p = small_params()
    core = shared_core()
    core.reset(seed=seed)
    S = shape(p)
    for _ in range(2):
        req = PhysicalActions(w_ul=data.draw(wild_array(S)), w_dl=data.draw(wild_array(S)),
                              p_dl_w=data.draw(wild_array(S)), alpha=data.draw(wild_array(S)),
                              move_m=data.draw(wild_array(S[:2] + (2,))))
        before = core.uav_xy_m.copy()
        result = core.step(req)
        check_result_sane(result, p)
        check_budgets(result, p)
        check_moves(before, result, p)

        # excess = (Σ requested − budget)⁺ with NaN → 0, −inf/negatives → 0, +inf/huge → the documented bound
        mask = result.mu_mask

        def requested(x, hi):
            x = np.where(np.isnan(x), 0.0, x)
            return np.where(mask, np.clip(x, 0.0, hi), 0.0).sum(-1)

        pmax = p.channel.power_dl_max_w
        np.testing.assert_allclose(result.excess_w_ul, np.maximum(requested(req.w_ul, BOUND_SHARE) - 1, 0), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(result.excess_w_dl, np.maximum(requested(req.w_dl, BOUND_SHARE) - 1, 0), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(result.excess_power_w,
                                   np.maximum(requested(req.p_dl_w, BOUND_SHARE * pmax) - pmax, 0), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("value", [0.0, 1.0, 1e300, -1e300, np.inf, -np.inf, np.nan, 5e-324])
def test_scalar_extreme_actions(value):
    p = small_params()
    core = SimCore(p, K)
    core.reset(seed=3)
    before = core.uav_xy_m.copy()
    a = PhysicalActions(w_ul=value, w_dl=value, p_dl_w=value, alpha=value, move_m=value)
    result = core.step(a)
    check_result_sane(result, p)
    check_budgets(result, p)
    check_moves(before, result, p)


def test_mixed_extreme_shares_keep_rates_finite():
    # one MU asks for a huge share, the others for subnormal ones: after scaling the tiny ones are ~1e-330 → 0 or subnormal
    p = small_params()
    core = SimCore(p, K)
    core.reset(seed=4)
    S = shape(p)
    w = np.full(S, 5e-324)
    w[..., 0] = 1e300
    result = core.step(PhysicalActions(w_ul=w, w_dl=w, p_dl_w=w, alpha=np.ones(S), move_m=np.zeros(S[:2] + (2,))))
    check_result_sane(result, p)
    check_budgets(result, p)


unit_block = st.floats(-1.0, 1.0, width=32)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**32 - 1), st.data())
def test_actions_from_the_views_spaces(seed, data):
    p = small_params()
    core = shared_core()
    core.reset(seed=seed)
    Kk, V, M = shape(p)
    space = views.action_space(p, views.RESOURCES)
    for _ in range(3):
        a = data.draw(arrays(np.float32, (Kk, V) + space.shape, elements=unit_block))
        assert space.contains(a[0, 0])
        blocks = views.split_action(a, views.RESOURCES, p)
        req = views.physical_actions(core, blocks)
        before = core.uav_xy_m.copy()
        result = core.step(req)
        check_result_sane(result, p)
        check_budgets(result, p)
        check_moves(before, result, p)
        mask = result.mu_mask
        for got, asked, budget in ((result.excess_w_ul, req.w_ul, 1.0), (result.excess_w_dl, req.w_dl, 1.0),
                                   (result.excess_power_w, req.p_dl_w, p.channel.power_dl_max_w)):
            want = np.maximum(np.where(mask, asked, 0.0).sum(-1) - budget, 0.0)
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_scaling_is_proportional_when_over_budget():
    # hand example: three present MUs asking 0.5, 0.25, 0.75 (Σ = 1.5) → scaled by 2/3, excess 0.5
    p = small_params()
    core = SimCore(p, 1)
    core.reset(seed=0)
    mask = core.mu_mask[0]
    w = np.zeros(shape(p, 1))
    v = int(np.argmax(mask.sum(-1)))
    idx = np.flatnonzero(mask[v])[:3]
    assert idx.size == 3
    w[0, v, idx] = [0.5, 0.25, 0.75]
    a = zero_actions(core)
    a.w_ul = w
    result = core.step(a)
    np.testing.assert_allclose(result.w_ul[0, v, idx], [1 / 3, 1 / 6, 1 / 2], rtol=1e-15)
    assert result.excess_w_ul[0, v] == pytest.approx(0.5, rel=1e-15)


# ----------------------------------------------------------------------------- reset and association

@pytest.mark.parametrize("seed", range(8))
def test_reset_cluster_association(seed):
    p = small_params()
    core = SimCore(p, 3)
    core.reset(seed=seed)
    Kk, V, M = core.shape
    U = p.scenario.num_mus
    for k in range(Kk):
        counts = np.bincount(core.mu_uav[k], minlength=V)
        assert counts.sum() == U
        assert set(counts.tolist()) <= {U // V, -(-U // V)}
        np.testing.assert_array_equal(core.mu_mask[k].sum(-1), counts)
        # each MU in exactly one padded slot, of its own UAV
        slots = core.slot_mu[k][core.slot_mu[k] >= 0]
        assert sorted(slots.tolist()) == list(range(U))
        for v in range(V):
            members = core.slot_mu[k, v][core.slot_mu[k, v] >= 0]
            assert np.all(core.mu_uav[k, members] == v)
    np.testing.assert_array_equal(core.mu_mask, core.slot_mu >= 0)
    # UAV starts at least L_min apart, inside the area
    for k in range(Kk):
        for v, w in itertools.combinations(range(V), 2):
            assert math.dist(core.uav_xy_m[k, v], core.uav_xy_m[k, w]) >= p.uav.separation_min_m
    assert np.all((core.uav_xy_m >= 0) & (core.uav_xy_m <= p.scenario.area_side_m))
    assert np.all((core.mu_xy_m >= 0) & (core.mu_xy_m <= p.scenario.area_side_m))


def test_uav_starts_respect_a_large_separation():
    p = small_params("uav.separation_min_m=150")
    core = SimCore(p, 4)
    for seed in range(5):
        core.reset(seed=seed)
        for k in range(4):
            for v, w in itertools.combinations(range(3), 2):
                assert math.dist(core.uav_xy_m[k, v], core.uav_xy_m[k, w]) >= 150.0


def test_task_bits_within_range_every_slot():
    p = small_params("scenario.task_bits_min=2e9", "scenario.task_bits_max=2.5e9")
    core = SimCore(p, K)
    core.reset(seed=11)
    for _ in range(p.scenario.num_slots):
        bits = core.task_bits
        present = bits[core.mu_mask]
        assert np.all((present >= 2e9) & (present <= 2.5e9))
        assert np.all(bits[~core.mu_mask] == 0.0)
        result = core.step(zero_actions(core))
        np.testing.assert_array_equal(result.task_bits, bits)


@pytest.mark.parametrize("seed", range(4))
def test_uniform_placement_nearest_association(seed):
    p = small_params("scenario.placement=uniform", "scenario.association=nearest", "scenario.max_mus_per_uav=7")
    core = SimCore(p, K)
    core.reset(seed=seed)
    U, V = p.scenario.num_mus, p.scenario.num_uavs
    for k in range(K):
        for u in range(U):
            d = [math.dist(core.mu_xy_m[k, u], core.uav_xy_m[k, v]) for v in range(V)]
            assert core.mu_uav[k, u] == int(np.argmin(d))
        slots = core.slot_mu[k][core.slot_mu[k] >= 0]
        assert sorted(slots.tolist()) == list(range(U))
    np.testing.assert_array_equal(core.mu_mask, core.slot_mu >= 0)
    result = core.step(zero_actions(core))
    check_result_sane(result, p)


# ----------------------------------------------------------------------------- determinism, CRN

def run(core, actions_seq):
    return [core.step(a) for a in actions_seq]


def assert_results_equal(r1: SlotResult, r2: SlotResult):
    for f in dataclasses.fields(r1):
        a, b = getattr(r1, f.name), getattr(r2, f.name)
        if isinstance(a, np.ndarray):
            assert np.array_equal(a, b), f.name
        else:
            assert a == b, f.name


def test_same_seed_same_actions_identical():
    p = small_params("scenario.mobility=random_walk")
    rng = np.random.default_rng(0)
    acts = [random_actions(p, rng, scale=1.5) for _ in range(p.scenario.num_slots)]
    c1, c2 = SimCore(p, K), SimCore(p, K)
    c1.reset(seed=42)
    c2.reset(seed=42)
    for r1, r2 in zip(run(c1, acts), run(c2, acts)):
        assert_results_equal(r1, r2)


def test_layout_and_tasks_do_not_depend_on_actions():
    p = small_params("scenario.mobility=random_walk", "scenario.mu_speed_mps=5")
    rng = np.random.default_rng(1)
    N = p.scenario.num_slots
    acts_a = [random_actions(p, rng) for _ in range(N)]
    acts_b = [random_actions(p, rng, scale=3.0) for _ in range(N)]
    c1, c2 = SimCore(p, K), SimCore(p, K)
    c1.reset(seed=7)
    c2.reset(seed=7)
    np.testing.assert_array_equal(c1.mu_xy_m, c2.mu_xy_m)
    np.testing.assert_array_equal(c1.slot_mu, c2.slot_mu)
    for a, b in zip(acts_a, acts_b):
        r1, r2 = c1.step(a), c2.step(b)
        np.testing.assert_array_equal(r1.task_bits, r2.task_bits)
        m = r1.mu_mask
        np.testing.assert_array_equal(r1.mu_xy_m[m], r2.mu_xy_m[m])
        np.testing.assert_array_equal(c1.mu_xy_m, c2.mu_xy_m)
    assert not np.array_equal(r1.uav_xy_m, r2.uav_xy_m)  # the actions did differ


def test_scenario_zero_independent_of_batch_size():
    p = small_params()
    c1, c4 = SimCore(p, 1), SimCore(p, 4)
    c1.reset(seed=5)
    c4.reset(seed=5)
    for name in ("uav_xy_m", "mu_xy_m", "mu_uav", "slot_mu", "mu_mask"):
        np.testing.assert_array_equal(getattr(c1, name)[0], getattr(c4, name)[0], err_msg=name)
    assert not np.array_equal(c4.mu_xy_m[0], c4.mu_xy_m[1])
    rng = np.random.default_rng(2)
    for _ in range(p.scenario.num_slots):
        a4 = random_actions(p, rng, k=4, scale=1.5)
        a1 = PhysicalActions.of({r: value[:1] for r, value in a4.values().items()})
        r1, r4 = c1.step(a1), c4.step(a4)
        for name, value in float_fields(r1):
            np.testing.assert_array_equal(value[0], getattr(r4, name)[0], err_msg=name)


def test_reset_without_seed_continues_and_episode_reproduces():
    p = small_params()
    core = SimCore(p, K)
    core.reset(seed=9)
    assert core.episode == 0
    layouts = [core.mu_xy_m.copy()]
    for e in (1, 2):
        core.reset()
        assert core.episode == e
        layouts.append(core.mu_xy_m.copy())
    assert not np.array_equal(layouts[0], layouts[1])
    assert not np.array_equal(layouts[1], layouts[2])
    other = SimCore(p, K)
    other.reset(seed=9, episode=2)
    np.testing.assert_array_equal(other.mu_xy_m, layouts[2])
    other.reset(seed=9)
    np.testing.assert_array_equal(other.mu_xy_m, layouts[0])
    # a never-seeded core works and draws fresh episodes
    fresh = SimCore(p, K)
    fresh.reset()
    fresh.step(zero_actions(fresh))


# ----------------------------------------------------------------------------- truncation, errors

def test_truncation_and_step_errors():
    p = small_params()
    core = SimCore(p, K)
    with pytest.raises(RuntimeError):
        core.step(zero_actions(core))
    core.reset(seed=0)
    N = p.scenario.num_slots
    for n in range(N):
        result = core.step(zero_actions(core))
        assert result.slot == n
        assert result.truncated == (n == N - 1)
    assert core.truncated
    with pytest.raises(RuntimeError):
        core.step(zero_actions(core))
    core.reset()
    assert not core.truncated
    core.step(zero_actions(core))


def test_num_scenarios_must_be_positive():
    with pytest.raises(ValueError):
        SimCore(small_params(), 0)


# ----------------------------------------------------------------------------- a range of network sizes

def _present(core):
    """Per scenario: the MUs in some UAV's slots, sorted."""
    return [sorted(core.slot_mu[k][core.slot_mu[k] >= 0].tolist()) for k in range(core.num_scenarios)]


@pytest.mark.parametrize("placement", [("scenario.placement=clusters",),
                                       ("scenario.placement=uniform", "scenario.association=nearest",
                                        "scenario.max_mus_per_uav=7")])
def test_num_mus_min_draws_each_episode_size(placement):
    p = small_params(*placement)
    U, V = p.scenario.num_mus, p.scenario.num_uavs
    core = SimCore(p, 6, num_mus_min=2)
    core.reset(seed=5)
    sizes = []
    for _ in range(6):
        for k, present in enumerate(_present(core)):
            n = len(present)
            assert 2 <= n <= U and present == list(range(n))  # MUs 0 … n − 1 are present, the rest absent
            assert np.all(core.mu_uav[k, n:] == -1) and np.all(core.mu_uav[k, :n] >= 0)
            assert np.all(core.mu_xy_m[k, n:] == 0.0) and np.all(core._tasks_bits[k, :, n:] == 0.0)
            assert np.all(core._tasks_bits[k, :, :n] >= p.scenario.task_bits_min)
            if p.scenario.association == "cluster":
                counts = np.bincount(core.mu_uav[k, :n], minlength=V)
                assert set(counts.tolist()) <= {n // V, -(-n // V)}
            sizes.append(n)
        np.testing.assert_array_equal(core.mu_mask, core.slot_mu >= 0)
        core.reset()
    assert min(sizes) == 2 and max(sizes) == U and len(set(sizes)) >= 4  # 36 draws from 6 sizes


def test_num_mus_min_steps_stay_finite_and_within_budgets():
    p = small_params("scenario.mobility=random_walk")
    core = SimCore(p, 4, num_mus_min=1)
    core.reset(seed=2)
    rng = np.random.default_rng(0)
    while not core.truncated:
        result = core.step(random_actions(p, rng, k=4, scale=1.5))
        check_result_sane(result, p)
        check_budgets(result, p)
        assert np.all(result.task_bits[~result.mu_mask] == 0.0)


def test_num_mus_min_is_seeded_and_equal_to_u_is_the_fixed_network_bit_for_bit():
    p = small_params("scenario.mobility=random_walk")
    a, b = SimCore(p, 3, num_mus_min=3), SimCore(p, 3, num_mus_min=3)
    a.reset(seed=9)
    b.reset(seed=9)
    assert _present(a) == _present(b)
    np.testing.assert_array_equal(a.mu_xy_m, b.mu_xy_m)
    fixed, full = SimCore(p, 3), SimCore(p, 3, num_mus_min=p.scenario.num_mus)
    rng = np.random.default_rng(1)
    acts = [random_actions(p, rng, k=3) for _ in range(p.scenario.num_slots)]
    fixed.reset(seed=4)
    full.reset(seed=4)
    for r1, r2 in zip(run(fixed, acts), run(full, acts)):
        assert_results_equal(r1, r2)


def test_num_mus_min_out_of_range_or_on_a_dynamic_network_is_refused():
    p = small_params()
    for bad in (0, p.scenario.num_mus + 1):
        with pytest.raises(ValueError, match="num_mus_min"):
            SimCore(p, 1, num_mus_min=bad)
    dynamic = small_params("network.arrival_rate_per_slot=0.5", "scenario.max_mus_per_uav=7")
    with pytest.raises(ValueError, match="arrival"):
        SimCore(dynamic, 1, num_mus_min=2)


# ----------------------------------------------------------------------------- checkpoints

def test_state_dict_round_trip_continues_identically():
    p = small_params("scenario.mobility=random_walk")
    rng = np.random.default_rng(3)
    acts = [random_actions(p, rng, scale=1.5) for _ in range(p.scenario.num_slots)]
    original = SimCore(p, K)
    original.reset(seed=21)
    run(original, acts[:2])
    state = original.state_dict()
    copy = SimCore(p, K)
    copy.load_state_dict(state)
    assert copy.slot == 2 and copy.episode == original.episode
    results = run(original, acts[2:])
    for r1, r2 in zip(results, run(copy, acts[2:])):
        assert_results_equal(r1, r2)
    assert original.truncated and copy.truncated
    # the checkpoint is a copy: continuing both cores did not change it
    third = SimCore(p, K)
    third.load_state_dict(state)
    for r1, r3 in zip(results, run(third, acts[2:])):
        assert_results_equal(r1, r3)
    # the next episode also matches
    original.reset()
    copy.reset()
    np.testing.assert_array_equal(original.mu_xy_m, copy.mu_xy_m)


def test_load_state_dict_refuses_other_params():
    core = SimCore(small_params(), K)
    core.reset(seed=0)
    with pytest.raises(ValueError):
        SimCore(small_params("objective.eta=0.5"), K).load_state_dict(core.state_dict())
    with pytest.raises(ValueError):
        SimCore(small_params(), K + 1).load_state_dict(core.state_dict())


# ----------------------------------------------------------------------------- rate floor

def test_zero_share_with_data_costs_bits_over_rate_floor():
    p = small_params("channel.rate_floor_bps=2e9")
    core = SimCore(p, K)
    core.reset(seed=13)
    a = zero_actions(core)
    a.alpha = np.ones(core.shape)           # offload everything: D_mec = D_pre
    a.p_dl_w = np.full(core.shape, 1.0)     # power but no downlink share
    bits = core.task_bits
    result = core.step(a)
    m = result.mu_mask
    assert np.all(result.rate_ul_bps == 0.0) and np.all(result.rate_dl_bps == 0.0)
    np.testing.assert_allclose(result.t_ul_s[m], bits[m] / 2e9, rtol=1e-15)
    np.testing.assert_allclose(result.t_dl_s[m], 0.2 * bits[m] / 2e9, rtol=1e-15)  # δ = 0.2
    np.testing.assert_allclose(result.e_ul_j[m], 0.5 * bits[m] / 2e9, rtol=1e-15)  # p_ul = 0.5 W
    assert np.all(result.t_local_s[m] == 0.0)
    assert np.all(result.t_ul_s[~m] == 0.0) and np.all(result.delay_s[~m] == 0.0)
    check_result_sane(result, p)


def test_zero_alpha_sends_nothing():
    p = small_params()
    core = SimCore(p, K)
    core.reset(seed=13)
    result = core.step(zero_actions(core))
    assert np.all(result.t_ul_s == 0.0) and np.all(result.t_dl_s == 0.0) and np.all(result.t_mec_s == 0.0)
    assert np.all(result.t_local_s[result.mu_mask] > 0.0)


# ----------------------------------------------------------------------------- mobility of MUs

def test_random_walk_keeps_mus_in_area_and_moves_them():
    p = small_params("scenario.mobility=random_walk", "scenario.mu_speed_mps=50", "scenario.num_slots=8")
    core = SimCore(p, K)
    core.reset(seed=17)
    area = p.scenario.area_side_m
    positions = [core.mu_xy_m.copy()]
    for _ in range(p.scenario.num_slots):
        core.step(zero_actions(core))
        positions.append(core.mu_xy_m.copy())
        assert np.all((core.mu_xy_m >= 0.0) & (core.mu_xy_m <= area))
    for before, after in zip(positions, positions[1:]):
        assert not np.array_equal(before, after)


def test_static_mus_do_not_move():
    p = small_params()
    core = SimCore(p, K)
    core.reset(seed=17)
    start = core.mu_xy_m.copy()
    for _ in range(p.scenario.num_slots):
        core.step(zero_actions(core))
    np.testing.assert_array_equal(core.mu_xy_m, start)


def test_padded_positions_are_zero_and_results_cannot_corrupt_the_core():
    p = small_params("scenario.mobility=random_walk")
    core = SimCore(p, K)
    core.reset(seed=3)
    rng = np.random.default_rng(3)
    for _ in range(3):
        before = core.mu_xy_m.copy()  # the positions this slot uses (the walk applies after it)
        res = core.step(random_actions(p, rng))
        assert np.all(res.mu_xy_m[~res.mu_mask] == 0.0)
        assert np.all(res.distance_m[~res.mu_mask] == p.scenario.altitude_m)  # the point under the UAV
        mu = np.where(res.mu_mask, res.mu_index, 0)
        np.testing.assert_array_equal(res.mu_xy_m[res.mu_mask], before[np.arange(K)[:, None, None], mu][res.mu_mask])
        with pytest.raises(ValueError):  # shared with the core: read-only
            res.mu_xy_m[0, 0, 0, 0] = 1.0
    assert np.all(core.padded_mu_xy_m[~core.mu_mask] == 0.0)
