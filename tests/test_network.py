"""The dynamic network (issue 11): arrivals, departures, Gauss–Markov mobility, handover with hysteresis."""
import dataclasses
import hashlib
import warnings

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from thz_uav import network
from thz_uav.core import PhysicalActions, SimCore, zero_actions
from thz_uav.metrics import slot_metrics
from thz_uav.params import ConfigError, is_dynamic, load_params

from conftest import SMALL_DYNAMIC  # noqa: E402


def dynamic_params(*extra):
    return load_params("dynamic", SMALL_DYNAMIC + list(extra))


def random_moves(core, rng, sigma_m=15.0):
    K, V, M = core.shape
    return PhysicalActions(w_ul=np.full((K, V, M), 1.0 / M), w_dl=np.full((K, V, M), 1.0 / M),
                           p_dl_w=np.full((K, V, M), 0.5), alpha=rng.uniform(size=(K, V, M)),
                           move_m=rng.normal(0.0, sigma_m, size=(K, V, 2)))


def episode(core, seed, policy_seed=0, sigma_m=15.0):
    core.reset(seed=seed)
    rng = np.random.default_rng(policy_seed)
    results = []
    while not core.truncated:
        results.append(core.step(random_moves(core, rng, sigma_m)))
    return results


# --------------------------------------------------------------------------- pure functions, by hand

def test_arrival_counts_start_empty_and_average_lambda():
    rng = np.random.default_rng(0)
    counts = network.arrival_counts(rng, 0.5, 20_001)
    assert counts[0] == 0 and counts.dtype == np.int64
    assert abs(counts[1:].mean() - 0.5) < 0.02
    assert (network.arrival_counts(rng, 0.0, 10) == 0).all()


def test_lifetimes_are_geometric_at_least_one_slot_or_never():
    rng = np.random.default_rng(1)
    life = network.lifetimes_slots(rng, 100.0, 50_000)
    assert life.min() >= 1 and abs(life.mean() - 100.0) < 2.0
    assert (network.lifetimes_slots(rng, 0.0, 3) == network.NEVER).all()
    assert (network.lifetimes_slots(rng, 0.5, 100) == 1).all()  # a mean below one slot: leave after one


def test_reflection_by_hand():
    folded, flipped = network.reflect_m(np.array([-3.0, 2.0, 102.0, 201.0, 250.0]), 100.0)
    np.testing.assert_allclose(folded, [3.0, 2.0, 98.0, 1.0, 50.0])
    assert flipped.tolist() == [True, False, True, False, False]  # 250: two reflections, direction kept


def test_gauss_markov_full_memory_is_a_straight_line_at_the_mean_speed():
    start = np.array([[250.0, 250.0], [100.0, 400.0]])
    heading, noise = network.gauss_markov_draws(np.random.default_rng(2), 2, 5)
    path = network.gauss_markov_path_m(start, np.array([0, 3]), heading, noise, 1.0, 500.0, memory=1.0,
                                       mean_speed_mps=1.5, speed_std_mps=0.7, heading_std_rad=0.9)
    direction = np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    for n in range(6):
        moved = np.array([n, max(0, n - 3)])  # MU 1 arrives at slot 3 and waits there until then
        np.testing.assert_allclose(path[n], start + 1.5 * moved[:, None] * direction, atol=1e-9)


def test_gauss_markov_memoryless_speed_and_heading_by_hand():
    # a = 0: s_n = s̄ + σ_s w_n, θ_n = θ̄ + σ_θ w'_n; the first move is at s̄ along θ̄, the second at s_1 along θ_1
    start = np.array([[250.0, 250.0]])
    heading, noise = np.array([0.3]), np.zeros((3, 2, 1))
    noise[1, 0, 0], noise[1, 1, 0] = 2.0, -1.0
    path = network.gauss_markov_path_m(start, np.array([0]), heading, noise, 2.0, 500.0, memory=0.0,
                                       mean_speed_mps=1.5, speed_std_mps=0.25, heading_std_rad=0.1)
    first = start[0] + 1.5 * 2.0 * np.array([np.cos(0.3), np.sin(0.3)])
    second = first + (1.5 + 0.5) * 2.0 * np.array([np.cos(0.2), np.sin(0.2)])
    np.testing.assert_allclose(path[1, 0], first)
    np.testing.assert_allclose(path[2, 0], second)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), memory=st.floats(0.0, 1.0), speed=st.floats(0.0, 40.0))
def test_gauss_markov_stays_in_the_area_and_finite(seed, memory, speed):
    rng = np.random.default_rng(seed)
    start = rng.uniform(0.0, 100.0, size=(3, 7, 2))  # any batch shape: 3 scenarios × 7 MUs
    heading, noise = network.gauss_markov_draws(rng, 21, 30)
    path = network.gauss_markov_path_m(start, rng.integers(0, 10, (3, 7)), heading.reshape(3, 7),
                                       noise.reshape(31, 2, 3, 7), 1.0, 100.0, memory, speed, 2.0, 3.0)
    assert path.shape == (31, 3, 7, 2)
    assert np.isfinite(path).all() and (path >= 0.0).all() and (path <= 100.0).all()


def test_random_walk_path_waits_for_the_arrival_and_clips():
    steps = np.zeros((4, 2, 2))
    steps[:, :, 0] = 5.0
    path = network.random_walk_path_m(np.array([[1.0, 1.0], [8.0, 1.0]]), steps, np.array([0, 2]), 10.0)
    np.testing.assert_allclose(path[:, 0, 0], [1.0, 6.0, 10.0, 10.0])  # clipped at the wall
    np.testing.assert_allclose(path[:, 1, 0], [8.0, 8.0, 8.0, 10.0])  # waits until after slot 2


def test_handover_hysteresis_by_hand():
    # one MU served by UAV 0 at 50 m; UAV 1 at 45 m (5 m closer: stays), then at 35 m (15 m closer: hands over)
    current = np.array([[0, -1]])
    stay = network.handover_targets(np.array([[[50.0, 45.0], [10.0, 20.0]]]), current, margin_m=10.0)
    move = network.handover_targets(np.array([[[50.0, 35.0], [10.0, 20.0]]]), current, margin_m=10.0)
    assert stay.tolist() == [[0, -1]] and move.tolist() == [[1, -1]]  # an absent MU (−1) stays absent
    assert network.handover_targets(np.array([[[50.0, 45.0]]]), np.array([[0]]), margin_m=0.0).tolist() == [[1]]


def test_admit_first_come_first_served_into_the_lowest_free_slots():
    free = np.array([[[False, True, True], [True, False, False]]])  # UAV 0: slots 1, 2 free; UAV 1: slot 0
    accepted, slot = network.admit(free, [0, 0, 0, 0], [1, 0, 1, 0])
    assert accepted.tolist() == [True, True, False, True]
    assert slot.tolist() == [0, 1, -1, 2]
    assert network.per_uav_counts([0, 0, 0], [1, 0, 1], (1, 2)).tolist() == [[1, 2]]



@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**31), count=st.sampled_from([1, 2, 3, 5, 8, 40, 64, 65, 200]),
       free_fraction=st.sampled_from([0.0, 0.1, 0.5, 1.0]))
def test_admit_matches_first_come_first_served_one_by_one(seed, count, free_fraction):
    """Every path of admit (one candidate per UAV, a few sharing UAVs, many) against the rule taken literally."""
    rng = np.random.default_rng(seed)
    free = rng.random((4, 3, 6)) < free_fraction
    k, v = rng.integers(4, size=count), rng.integers(3, size=count)
    accepted, slot = network.admit(free, k, v)
    left = free.copy()
    for i in range(count):
        open_slots = np.flatnonzero(left[k[i], v[i]])
        assert accepted[i] == (open_slots.size > 0)
        assert slot[i] == (open_slots[0] if open_slots.size else -1)
        if open_slots.size:
            left[k[i], v[i], open_slots[0]] = False


# --------------------------------------------------------------------------- the core under churn

def test_preset_is_dynamic_and_paper_is_not():
    assert is_dynamic(load_params("dynamic")) and not is_dynamic(load_params("paper"))


@pytest.mark.parametrize("association", ["nearest", "cluster"])
def test_every_present_mu_has_exactly_one_uav_and_no_uav_more_than_m(association):
    extra = [] if association == "nearest" else ["scenario.association=cluster", "network.handover=false"]
    params = dynamic_params(*extra)
    core = SimCore(params, num_scenarios=3)
    K, V, M = core.shape
    for seed in range(3):
        results = episode(core, seed)
        served_before = None
        for r in results:
            idx = r.mu_index[r.mu_mask]
            assert (r.mu_index[~r.mu_mask] == -1).all()
            for k in range(K):
                members = r.mu_index[k][r.mu_mask[k]]
                assert len(np.unique(members)) == len(members)  # in one slot of one UAV only
            assert (r.mu_mask.sum(axis=-1) <= M).all()
            assert (r.task_bits[~r.mu_mask] == 0).all() and (r.task_bits[r.mu_mask] > 0).all()
            served = r.mu_mask.sum(axis=(1, 2))
            if served_before is not None:  # handovers move MUs, arrivals and departures change the count
                np.testing.assert_array_equal(served, served_before + r.arrivals.sum(-1) - r.departures.sum(-1))
                np.testing.assert_array_equal(r.handovers_in.sum(-1), r.handovers_out.sum(-1))
            served_before = served
            assert idx.size > 0
        # every MU that arrived within the episode was admitted (then present until it left) or blocked
        arrived = sum(r.arrivals.sum() + r.blocked.sum() for r in results[1:])
        due = ((core.mu_arrive_slot >= 1) & (core.mu_arrive_slot < params.scenario.num_slots)).sum()
        assert arrived == due
        assert (core.mu_blocked_by >= 0).sum() == sum(r.blocked.sum() for r in results)
        for r in results:  # every MU in the network is served by one UAV or was refused (unserved), never both
            present = ((core.mu_arrive_slot <= r.slot) & (core.mu_leave_slot > r.slot)).sum(axis=1)
            np.testing.assert_array_equal(r.mu_mask.sum(axis=(1, 2)) + r.unserved.sum(axis=-1), present)
    assert sum(r.blocked.sum() for r in results) > 0  # the small preset does fill its UAVs
    if association == "nearest":
        assert sum(r.handovers_in.sum() for r in results) > 0
    else:
        assert sum(r.handovers_in.sum() for r in results) == 0


def test_the_mask_changes_and_every_array_stays_finite():
    core = SimCore(dynamic_params(), num_scenarios=2)
    results = episode(core, seed=5)
    masks = np.stack([r.mu_mask for r in results])
    assert (masks[1:] != masks[:-1]).any()
    for r in results:
        for name, value in vars(r).items():
            if isinstance(value, np.ndarray) and value.dtype.kind == "f":
                assert np.isfinite(value).all(), name


def test_padded_views_read_zeros_from_the_padding_mu():
    """Empty slots gather the last MU of a scenario, which never arrives, never moves from (0, 0) and has no tasks:
    the padded positions and tasks are 0 wherever the mask is off, and the present MUs' own values elsewhere."""
    core = SimCore(dynamic_params(), num_scenarios=3)
    core.reset(seed=2)
    assert (core.mu_arrive_slot[:, -1] == network.NEVER).all()
    assert (core._mu_path_m[:, :, -1] == 0).all() and (core._tasks_bits[:, :, -1] == 0).all()
    rng = np.random.default_rng(0)
    while not core.truncated:
        mask, idx, k = core.mu_mask, core.slot_mu, np.arange(3)[:, None, None]
        assert (core.padded_mu_xy_m[~mask] == 0).all() and (core.task_bits[~mask] == 0).all()
        np.testing.assert_array_equal(core.padded_mu_xy_m[mask], core.mu_xy_m[k, idx][mask])
        np.testing.assert_array_equal(core.task_bits[mask], core._tasks_bits[:, core.slot][k, idx][mask])
        assert (core.task_bits[mask] > 0).all()
        actions = zero_actions(core)
        core.step(dataclasses.replace(actions, move_m=rng.uniform(-20, 20, actions.move_m.shape)))


def test_arrival_process_is_the_same_for_two_policies():
    params = dynamic_params()
    a, b = SimCore(params, num_scenarios=2), SimCore(params, num_scenarios=2)
    ra, rb = episode(a, seed=11, policy_seed=1, sigma_m=30.0), episode(b, seed=11, policy_seed=2, sigma_m=1.0)
    for name in ("mu_arrive_slot", "mu_leave_slot", "_mu_path_m", "_tasks_bits"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert not np.array_equal(ra[-1].uav_xy_m, rb[-1].uav_xy_m)  # the policies did differ
    # under cluster association even the admissions are action-independent
    params = dynamic_params("scenario.association=cluster", "network.handover=false")
    a, b = SimCore(params, num_scenarios=2), SimCore(params, num_scenarios=2)
    ra, rb = episode(a, seed=11, policy_seed=1, sigma_m=30.0), episode(b, seed=11, policy_seed=2, sigma_m=1.0)
    for x, y in zip(ra, rb):
        np.testing.assert_array_equal(x.mu_index, y.mu_index)
        np.testing.assert_array_equal(x.blocked, y.blocked)


def test_scenario_k_is_the_same_whatever_k():
    params = dynamic_params()
    one, three = SimCore(params, num_scenarios=1), SimCore(params, num_scenarios=3)
    one.reset(seed=4)
    three.reset(seed=4)
    n = (one.mu_arrive_slot[0] < network.NEVER).sum()
    np.testing.assert_array_equal(one.mu_arrive_slot[0, :n], three.mu_arrive_slot[0, :n])
    np.testing.assert_array_equal(one._mu_path_m[0, :, :n], three._mu_path_m[0, :, :n])
    np.testing.assert_array_equal(one.slot_mu[0], three.slot_mu[0])


def test_handover_in_the_core_by_hand():
    # 2 UAVs and 2 static MUs, no churn, margin 10 m; positions set by hand after the reset
    params = load_params("paper", ["scenario.num_uavs=2", "scenario.num_mus=2", "scenario.max_mus_per_uav=2",
                                   "scenario.num_slots=4", "scenario.placement=uniform", "scenario.association=nearest",
                                   "network.handover=true", "network.handover_margin_m=10"])
    core = SimCore(params, num_scenarios=1)
    core.reset(seed=0)
    core.mu_xy_m[:, :2] = [[100.0, 100.0], [400.0, 400.0]]  # MU 2, the last, is the padding MU that never arrives
    core._mu_path_m[:] = core.mu_xy_m[:, None]
    core.uav_xy_m[:] = [[100.0, 100.0], [400.0, 400.0]]
    core.slot_mu[:] = -1
    core.mu_uav[:] = -1
    core.mu_slot[:] = -1
    core._admit(np.array([0, 0]), np.array([0, 1]), np.array([0, 1]))
    core._refresh_mus()
    assert core.slot_mu[0].tolist() == [[0, -1], [1, -1]]
    core.step(zero_actions(core))  # nobody moves: nobody hands over
    assert core.mu_uav[0, :2].tolist() == [0, 1]
    core.uav_xy_m[0] = [[150.0, 100.0], [145.0, 100.0]]  # MU 0: own UAV at 50 m, the other at 45 m (5 m closer)
    core.step(zero_actions(core))
    assert core.mu_uav[0, :2].tolist() == [0, 1]
    core.uav_xy_m[0, 1] = [135.0, 100.0]  # the other at 35 m: closer by 15 m > 10 m
    core.step(zero_actions(core))
    assert core.mu_uav[0, :2].tolist() == [1, 1]
    r = core.step(zero_actions(core))
    assert r.mu_index[0].tolist() == [[-1, -1], [1, 0]]  # MU 1 kept its slot, MU 0 took UAV 1's free one
    assert r.handover_from[0].tolist() == [[-1, -1], [-1, 0]]
    assert r.handovers_in[0].tolist() == [0, 1] and r.handovers_out[0].tolist() == [1, 0]


def assert_resumes_identically(edit=lambda state: state):
    """Three slots, a checkpoint, three more; a fresh core loaded from ``edit(checkpoint)`` repeats those three."""
    params = dynamic_params()
    core = SimCore(params, num_scenarios=2)
    core.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(3):
        core.step(random_moves(core, rng))
    state, rng_state = core.state_dict(), rng.bit_generator.state
    first = [core.step(random_moves(core, rng)) for _ in range(3)]
    other = SimCore(params, num_scenarios=2)
    other.load_state_dict(edit(state))
    rng.bit_generator.state = rng_state
    second = [other.step(random_moves(other, rng)) for _ in range(3)]
    for x, y in zip(first, second):
        for name, value in vars(x).items():
            if isinstance(value, np.ndarray):
                np.testing.assert_array_equal(value, getattr(y, name), err_msg=name)


def test_checkpoint_mid_episode_continues_bit_identically():
    assert_resumes_identically()


def test_a_dynamic_checkpoint_without_the_padding_mu_continues_identically():
    """Checkpoints written before the padding MU at the end of each scenario (which the padded views read for
    empty slots) get one on loading, and continue as they would have."""
    def as_before(state):
        old = dict(state)
        for name in SimCore._PADDING_MU:
            axis = 2 if name in ("_tasks_bits", "_mu_path_m") else 1
            old[name] = np.delete(state[name], -1, axis=axis)  # as the previous version wrote them
        assert (old["mu_arrive_slot"][:, -1] != network.NEVER).any()  # its last MU is a real one
        return old

    assert_resumes_identically(as_before)


# --------------------------------------------------------------------------- the static model is untouched

GOLDEN = {  # SlotResult membership, positions and tasks of the static model, computed before issue 11
    "paper": ([], "a4a9bdf4868bd26d6283b29572f5e833ac17ecb56b6e27b305bb2f367fa07a88"),
    "random_walk": (["scenario.mobility=random_walk"], "f9a74d89e25c3a04bda95a95eebca96a5f859c50572e39495049a1af1dbc7c38"),
    "nearest_uniform": (["scenario.placement=uniform", "scenario.association=nearest", "scenario.max_mus_per_uav=50",
                         "scenario.mobility=random_walk"], "a2c40c9dfd41b7e610ff5f2ed5ecf7852b4518d1e126af68b8ba145180c87636"),
}


@pytest.mark.parametrize("case", sorted(GOLDEN))
def test_static_model_bit_for_bit_as_before_the_dynamic_network(case):
    """The static draws and updates are those of the code before issue 11: a digest of every slot's MU
    indices, mask, MU and UAV positions, tasks, distances and speeds (exact IEEE operations only, so that the
    digest is the same on any x86-64 machine) under seeded random actions."""
    overrides, expected = GOLDEN[case]
    params = load_params("paper", ["scenario.num_slots=6"] + overrides)
    assert not is_dynamic(params)
    core = SimCore(params, 3)
    digest = hashlib.sha256()
    rng = np.random.default_rng(0)
    core.reset(seed=7)
    for e in range(2):
        if e:
            core.reset()
        while not core.truncated:
            K, V, M = core.shape
            a = PhysicalActions(w_ul=rng.uniform(size=(K, V, M)) / M, w_dl=rng.uniform(size=(K, V, M)) / M,
                                p_dl_w=rng.uniform(size=(K, V, M)), alpha=rng.uniform(size=(K, V, M)),
                                move_m=rng.normal(0, 15, size=(K, V, 2)))
            r = core.step(a)
            assert r.arrivals.sum() == r.departures.sum() == r.handovers_in.sum() == r.blocked.sum() == 0
            for name in ("mu_index", "mu_mask", "mu_xy_m", "task_bits", "uav_xy_m", "distance_m", "speed_mps"):
                digest.update(np.ascontiguousarray(getattr(r, name)).tobytes())
    assert digest.hexdigest() == expected


# --------------------------------------------------------------------------- configuration

def test_handover_needs_nearest_association():
    with pytest.raises(ConfigError, match="network.handover"):
        load_params("dynamic", ["scenario.association=cluster"])


def test_initial_population_must_fit():
    with pytest.raises(ConfigError, match="scenario.max_mus_per_uav"):
        load_params("dynamic", ["scenario.max_mus_per_uav=16"])  # 3 × 16 < 50


def test_preset_extends_paper():
    dyn, paper = load_params("dynamic"), load_params("paper")
    assert dyn.channel == paper.channel and dyn.compute == paper.compute and dyn.uav == paper.uav
    assert dyn.scenario.association == "nearest" and dyn.network.handover


def test_extends_loop_is_refused(tmp_path):
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.write_text("extends: b.yaml\n")
    b.write_text("extends: a.yaml\n")
    with pytest.raises(ConfigError, match="loops"):
        load_params(a)


# --------------------------------------------------------------------------- the envs under churn

@pytest.mark.parametrize("extra", [[], ["observation.mu_count=false"]])
def test_gymnasium_and_sb3_checkers_pass_under_churn(extra):
    from gymnasium.utils.env_checker import check_env as gym_check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    from thz_uav.envs import MecUavEnv

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(MecUavEnv(params=dynamic_params(*extra)), skip_render_check=True)
        sb3_check_env(MecUavEnv(params=dynamic_params(*extra)), warn=True)


def test_pettingzoo_api_and_seed_tests_pass_under_churn():
    from pettingzoo.test import parallel_api_test, parallel_seed_test

    from thz_uav.envs import MecUavParallelEnv

    parallel_api_test(MecUavParallelEnv(params=dynamic_params()), num_cycles=10)
    parallel_seed_test(lambda: MecUavParallelEnv(params=dynamic_params()))


def test_pettingzoo_aec_and_the_resource_env_pass_under_churn():
    from gymnasium.utils.env_checker import check_env as gym_check_env
    from pettingzoo.test import api_test, seed_test
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    from thz_uav.envs import MecUavResourceEnv, env as aec_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # api_test's notes on mixed Box/MultiBinary action spaces, by design
        api_test(aec_env(params=dynamic_params()), num_cycles=10)
    seed_test(lambda: aec_env(params=dynamic_params()))
    for resource in ("alpha", "w_ul"):
        gym_check_env(MecUavResourceEnv(resource, params=dynamic_params()), skip_render_check=True)
        with pytest.warns(UserWarning, match="unconventional shape"):  # the (M, F) MU features, by design
            sb3_check_env(MecUavResourceEnv(resource, params=dynamic_params()))


def test_a_checkpoint_from_before_the_dynamic_network_still_loads():
    params = load_params("paper", ["scenario.num_slots=4", "scenario.num_mus=7", "scenario.max_mus_per_uav=4"])
    core = SimCore(params, num_scenarios=2)
    core.reset(seed=1)
    core.step(zero_actions(core))
    state = core.state_dict()
    old = dict(state, params={k: v for k, v in state["params"].items() if k != "network"})
    old["params"]["scenario"] = {k: v for k, v in old["params"]["scenario"].items() if not k.startswith("gm_")}
    old.pop("events")
    other = SimCore(params, num_scenarios=2)
    other.load_state_dict(old)  # the keys it predates are at their defaults: the same parameters
    np.testing.assert_array_equal(other.step(zero_actions(other)).cost, core.step(zero_actions(core)).cost)
    changed = dict(old, params={**old["params"], "objective": {"eta": 0.5}})
    with pytest.raises(ValueError, match="other parameters"):
        other.load_state_dict(changed)


def test_the_learned_action_maps_follow_the_mask_of_every_slot():
    """Under churn the MU mask changes each slot; the default maps give padded slots nothing and spend every
    budget exactly on the MUs present in that slot (random actions in every block)."""
    from thz_uav import views

    params = dynamic_params()
    core = SimCore(params, num_scenarios=3)
    core.reset(seed=2)
    K, V, M = core.shape
    rng = np.random.default_rng(0)
    encoding_of = views.encodings(views.RESOURCES, params)
    changed = 0
    while not core.truncated:
        mask = core.mu_mask.copy()
        blocks = {r: rng.uniform(-1, 1, (K, V, views.resource_size(r, params))) for r in views.RESOURCES}
        blocks["alpha"] = (rng.random((K, V, M)) < 0.5).astype(np.float64)  # the Bernoulli agent's {0, 1}
        phys = views.physical_actions(core, blocks, encoding_of)
        served = mask.any(axis=-1)
        for name, budget in (("w_ul", 1.0), ("w_dl", 1.0), ("p_dl_w", params.channel.power_dl_max_w)):
            value = getattr(phys, name)
            assert (value[~mask] == 0).all(), name
            np.testing.assert_allclose(value.sum(axis=-1)[served], budget, rtol=1e-12, err_msg=name)
        r = core.step(phys)
        assert (r.alpha[~mask] == 0).all() and (r.mu_mask == mask).all()  # the core zeroes padded α itself
        assert max(r.excess_w_ul.max(), r.excess_w_dl.max(), r.excess_power_w.max() / 5.0) < 1e-12  # rounding only
        m = slot_metrics(r, params)
        assert (m["violation_w_ul"] == 0).all() and (m["violation_w_dl"] == 0).all() and (m["violation_power"] == 0).all()
        changed += int((core.mu_mask != mask).any())
    assert changed > 0


# --------------------------------------------------------------------------- the price of an unserved MU

def test_local_only_cost_by_hand():
    # 2 Gbit at 0.2 cycle/bit on 1 GHz: 0.4 s and 1e-28 (1e9)² 4e8 = 0.04 J; η = 0.05: 0.05·0.04 + 0.95·0.4
    from thz_uav.computation import local_only_cost

    assert local_only_cost(0.05, 2e9, 0.2, 1e9, 1e-28) == pytest.approx(0.382, rel=1e-12)
    assert local_only_cost(0.05, 0.0, 0.2, 1e9, 1e-28) == 0.0


def test_unserved_mus_pay_what_they_would_computing_locally_when_served():
    """A blocked MU's cost in a slot is the cost P1.1 gives the same task served with α = 0, and it counts to
    the UAV that refused the MU until the MU leaves."""
    from thz_uav.core import mu_slot_quantities
    from thz_uav.computation import uav_cost
    from thz_uav.p11 import make_p11_solver

    params = dynamic_params()
    core = SimCore(params, num_scenarios=2)
    p11 = make_p11_solver(params)
    results = episode(core, seed=4)
    assert sum(r.unserved.sum() for r in results) > 0
    for r in results:
        kk, uu = np.nonzero((core.mu_blocked_by >= 0) & (core.mu_leave_slot > r.slot) & (core.mu_arrive_slot <= r.slot))
        vv = core.mu_blocked_by[kk, uu]
        np.testing.assert_array_equal(r.unserved, network.per_uav_counts(kk, vv, r.unserved.shape))
        expect = np.zeros(r.cost.shape)
        for k, u, v in zip(kk, uu, vv):
            bits = np.array([[core._tasks_bits[k, r.slot, u]]])
            q = mu_slot_quantities(params, np.full((1, 1), 60.0), bits, np.ones((1, 1), bool), np.zeros((1, 1)),
                                   np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), p11)
            energy_j = q["e_local_j"] + q["e_ul_j"] + q["e_mec_j"] + q["e_dl_j"]
            expect[k, v] += uav_cost(params.objective.eta, energy_j, q["delay_s"])[0, 0]
        np.testing.assert_allclose(r.unserved_cost, expect, rtol=1e-12, atol=0)
        served = uav_cost(params.objective.eta, r.energy_j, r.delay_sum_s)
        np.testing.assert_allclose(r.cost, served + r.unserved_cost, rtol=1e-13)


def test_unserved_cost_none_keeps_the_count_and_prices_nothing():
    priced, free = SimCore(dynamic_params(), 2), SimCore(dynamic_params("network.unserved_cost=none"), 2)
    for a, b in zip(episode(priced, seed=4), episode(free, seed=4)):
        np.testing.assert_array_equal(a.unserved, b.unserved)  # the same network: only the objective differs
        assert (b.unserved_cost == 0).all()
        np.testing.assert_allclose(a.cost - a.unserved_cost, b.cost, rtol=1e-13)
    assert sum(a.unserved.sum() for a in episode(priced, seed=4)) > 0


def test_static_network_has_nothing_unserved():
    core = SimCore(load_params("paper", ["scenario.num_slots=3"]), 2)
    for r in episode(core, seed=0):
        assert (r.unserved == 0).all() and (r.unserved_cost == 0).all()


def test_cost_per_mu_counts_the_unserved():
    params = dynamic_params()
    for r in episode(SimCore(params, 2), seed=4):
        m = slot_metrics(r, params)
        np.testing.assert_allclose(m["cost_per_mu"] * np.maximum(m["served_mus"] + m["unserved_mus"], 1), m["cost"])


def test_runs_of_a_static_network_evaluate_together_whatever_their_network_keys():
    """A run written before ``network.unserved_cost`` existed (it reads as ``none``) and a new one (``local``) simulate
    the same static network; under churn they differ."""
    from agents.evaluation import physics

    old, new = load_params("paper", ["network.unserved_cost=none"]), load_params("paper")
    assert physics(old) == physics(new)
    assert physics(dynamic_params("network.unserved_cost=none")) != physics(dynamic_params())
