"""The provable lower bound (thz_uav.bound): each inner minimum against brute force, the slot bound against random
feasible allocations at random reachable positions, and the episode bound against every method."""
import functools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import small_params
from thz_uav import allocation, bound, channel, energy
from thz_uav.params import load_params
from thz_uav.reference import slot_cost

SMALL_BOUND = ["scenario.num_slots=4", "scenario.num_mus=6", "scenario.max_mus_per_uav=4", "scenario.area_side_m=200"]
"""4 slots, 6 MUs in a 200 m area: the episode checks (every method, several configurations)."""


@functools.lru_cache(maxsize=None)
def _tables(extra=()):
    p = small_params(*extra)
    return p, bound.tables_for(p)


def _rate(share, bandwidth_hz, power_w, gain, noise):
    return channel.rate_from_gain_bps(share, bandwidth_hz, power_w, gain, noise)


# ---------------------------------------------------------------- 1. inner minima against brute force

def test_share_min_lb_below_and_close_to_brute_force():
    rng = np.random.default_rng(0)
    a = rng.uniform(0.5, 1.5, 200)
    k = 10.0 ** rng.uniform(-3, 3, 200)
    nu = np.where(rng.random(200) < 0.1, 0.0, 10.0 ** rng.uniform(-14, -8, 200))
    B = 2e11
    lb = bound.share_min_lb(a, k, nu, B)
    w = np.geomspace(1e-9, 1.0, 200_001)[:, None]
    brute = (a / (w * B * np.log2(1.0 + k / w)) + nu * w).min(axis=0)
    assert np.all(lb * (1 - bound.FLOAT_MARGIN) <= brute)  # float64 rounding: the bound's documented margin
    assert np.all(lb >= brute * (1.0 - 1e-6))


def test_cpu_min_lb_below_and_close_to_brute_force():
    p = small_params()
    c = p.compute
    for eta in (0.0, 0.05, 0.5, 1.0):
        mu = np.concatenate([[0.0], np.geomspace(1e-24, 1e-15, 60)])
        lb = bound.cpu_min_lb(mu, c, eta)
        f = np.geomspace(c.cpu_min_hz, c.cpu_uav_max_hz, 400_001)[:, None]
        brute = (c.cycles_per_bit_uav * (eta * c.capacitance_uav * f**2 + (1 - eta) / f) + mu * f).min(axis=0)
        assert np.all(lb * (1 - bound.FLOAT_MARGIN) <= brute) and np.all(lb >= brute * (1 - 1e-6) - 1e-30), eta


@pytest.mark.parametrize("model", ["rotary", "paper"])
@pytest.mark.parametrize("cap", [0.0, 0.5, 5.0, 20.0, 40.0])
def test_min_flight_power_below_and_close_to_the_curve(model, cap):
    u = small_params(f"uav.flight_model={model}").uav
    lb = bound.min_flight_power_lb_w(u, cap)
    v = np.linspace(0.0, cap, 400_001)
    brute = energy.flight_energy_j(v, u, 1.0).min()
    assert lb * (1 - bound.FLOAT_MARGIN) <= brute <= lb * (1 + 1e-6)


def test_flight_bound_follows_the_acceleration_limit():
    free = bound.flight_energy_lb_j(small_params())
    limited = bound.flight_energy_lb_j(small_params("uav.accel_max_mps2=2"))
    assert np.all(limited >= free) and limited[0] > free[0] * 1.05  # 2 m/s in slot 0: near hover power
    np.testing.assert_allclose(bound.reach_radius_m(small_params("uav.accel_max_mps2=2")), [2, 6, 12, 20, 30])


def _brute_mu_term(p, d, D, lam):
    """min over α ∈ {0, 1} and a fine resource grid of f_u + λ·x (the core's formulas), for one MU."""
    ch, c, eta = p.channel, p.compute, p.objective.eta
    gain = channel.path_gain_lin(d, ch.gain_ref_lin, ch.absorption_per_m)
    w = np.concatenate([[0.0], np.geomspace(1e-6, 1.0, 3001)])
    r_ul = np.maximum(_rate(w, ch.bandwidth_ul_hz, ch.power_ul_w, gain, ch.noise_w_per_hz), ch.rate_floor_bps)
    ul = (D * (eta * ch.power_ul_w + 1 - eta) / r_ul + lam[0] * w).min()
    pw = np.concatenate([[0.0], np.geomspace(1e-5, ch.power_dl_max_w, 600)])[:, None]
    wd = np.concatenate([[0.0], np.geomspace(1e-6, 1.0, 600)])[None, :]
    r_dl = np.maximum(_rate(wd, ch.bandwidth_dl_hz, pw, gain, ch.noise_w_per_hz), ch.rate_floor_bps)
    dl = (D * c.result_ratio * (1 - eta + eta * pw) / r_dl + lam[1] * wd + lam[2] * pw).min()
    f = np.geomspace(c.cpu_min_hz, c.cpu_uav_max_hz, 20001)
    cpu = (D * c.cycles_per_bit_uav * (eta * c.capacitance_uav * f**2 + (1 - eta) / f) + lam[3] * f).min()
    local = D * bound.local_cost_per_bit(p) + lam[3] * c.cpu_min_hz
    return min(local, ul + dl + cpu)


@pytest.mark.parametrize("eta", [0.05, 0.5])
def test_per_mu_term_below_brute_force_off_the_grids(eta):
    p, t = _tables((f"objective.eta={eta}",))
    rng = np.random.default_rng(1)
    for _ in range(12):
        d = rng.uniform(50, 400)
        D = rng.uniform(1e9, 3e9)
        lam = np.array([10 ** rng.uniform(-2, 1), 10 ** rng.uniform(-3, 0), 10 ** rng.uniform(-3, 0),
                        10 ** rng.uniform(-11, -9)]) * (rng.random(4) > 0.15)
        g = bound.dual_value(p, t, np.array([D]), np.array([True]), bound.distance_index(t, [d]), lam)
        budget = lam[0] + lam[1] + lam[2] * p.channel.power_dl_max_w + lam[3] * p.compute.cpu_uav_max_hz
        brute = _brute_mu_term(p, d, D, lam)
        assert (g + budget) * (1 - bound.FLOAT_MARGIN) <= brute
        assert g + budget >= 0.97 * brute  # the tables are tight to a few per cent on one MU


# ---------------------------------------------------------------- 2. random feasible allocations, reachable positions

def _random_allocation(rng, p, M, mask, d, D):
    ch = p.channel
    kind = rng.integers(3)
    alpha = rng.random(M) if kind == 0 else (rng.random(M) < 0.6).astype(float)
    if kind == 2:  # exact shares and powers for the α: the near-optimal allocations that stress the bound
        w_ul, w_dl, p_dl = allocation.allocate_given_alpha(p, d, D, mask, alpha)
    else:
        w_ul = rng.dirichlet(np.ones(M)) * rng.uniform(0.3, 1.0)
        w_dl = rng.dirichlet(np.ones(M)) * rng.uniform(0.3, 1.0)
        p_dl = rng.dirichlet(np.ones(M)) * ch.power_dl_max_w * rng.uniform(0.1, 1.0)
    return w_ul, w_dl, p_dl, alpha


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), eta=st.sampled_from([0.0, 0.05, 0.3, 1.0]), M=st.integers(1, 5),
       slot=st.integers(0, 3), accel=st.sampled_from([0.0, 3.0]))
def test_slot_bound_below_random_feasible_allocations(seed, eta, M, slot, accel):
    p, t = _tables((f"objective.eta={eta}", f"uav.accel_max_mps2={accel}"))
    rng = np.random.default_rng(seed)
    s, N = p.scenario, slot + 1
    area = s.area_side_m
    start = rng.uniform(0, area, 2)
    mu_xy = np.broadcast_to(rng.uniform(0, area, (M, 2)), (N, M, 2))
    D = rng.uniform(s.task_bits_min, s.task_bits_max, (N, M))
    mask = np.ones((N, M), dtype=bool)
    mask[:, rng.random(M) < 0.2] = False
    lb = bound.uav_mu_cost_lb(p, t, start, mu_xy, D, mask)[slot]
    radius = bound.reach_radius_m(p)[slot]
    for _ in range(8):
        ang, rad = rng.uniform(0, 2 * np.pi), radius * np.sqrt(rng.random())
        xy = np.clip(start + rad * np.array([np.cos(ang), np.sin(ang)]), 0, area)
        d = channel.distance_m(xy, mu_xy[slot], s.altitude_m)
        alloc = _random_allocation(rng, p, M, mask[slot], d, D[slot])
        cost = slot_cost(p, d, D[slot], mask[slot], *alloc)
        assert lb * (1 - bound.FLOAT_MARGIN) <= cost, (lb, cost)


def test_slot_bound_is_tight_at_a_fixed_position():
    """At fixed distances the dual bound lies below, and within a few per cent of, the best of every 0/1
    offloading set with the exact shares and powers and P1.1 (an upper bound of the optimum)."""
    p, t = _tables()
    rng = np.random.default_rng(3)
    for _ in range(3):
        M = 4
        d = rng.uniform(55, 150, (1, M))
        D = rng.uniform(1e9, 3e9, (1, M))
        mask = np.ones((1, M), dtype=bool)
        best = np.inf
        for bits in range(2**M):
            alpha = np.array([(bits >> i) & 1 for i in range(M)], dtype=float)[None]
            w_ul, w_dl, p_dl = allocation.allocate_given_alpha(p, d, D, mask, alpha, rounds=6)
            best = min(best, float(slot_cost(p, d, D, mask, w_ul, w_dl, p_dl, alpha)[0]))
        idx = bound.distance_index(t, d)
        lam = bound.ascend_multipliers(p, t, D, mask, idx, bound._initial_multipliers(p, D, mask, d))
        fixed = bound.dual_value(p, t, D, mask, idx, lam)[0]
        assert fixed * (1 - bound.FLOAT_MARGIN) <= best <= fixed * 1.05, (fixed, best)


# ---------------------------------------------------------------- 3. every method on small random scenarios

METHOD_CONFIGS = [
    ("uav.flight_model=rotary", "objective.eta=0.05", "scenario.num_uavs=2"),
    ("uav.flight_model=paper", "objective.eta=0.3", "scenario.num_uavs=3", "uav.accel_max_mps2=5"),
    ("uav.flight_model=rotary", "objective.eta=0.8", "scenario.num_uavs=1", "uav.accel_max_mps2=2",
     "scenario.mobility=random_walk", "scenario.max_mus_per_uav=6"),
    ("uav.flight_model=paper", "objective.eta=0.05", "scenario.num_uavs=2", "scenario.association=nearest",
     "scenario.placement=uniform", "scenario.max_mus_per_uav=6"),
    # the dynamic network, busy (arrivals get blocked; M = 3: slot-0 arrivals can find the UAVs full): its relaxed association
    ("scenario.num_uavs=2", "scenario.association=nearest", "scenario.mobility=gauss_markov", "network.handover=true",
     "network.arrival_rate_per_slot=3", "network.mean_lifetime_slots=3", "scenario.max_mus_per_uav=3"),
    ("scenario.num_uavs=3", "uav.accel_max_mps2=3", "network.arrival_rate_per_slot=2", "network.mean_lifetime_slots=4",
     "network.unserved_cost=none"),
]


class _UniformActions:
    def __init__(self, size, seed):
        self.size, self.rng = size, np.random.default_rng(seed)

    def predict(self, obs, deterministic=True):
        rows = next(iter(obs.values())).shape[0]
        return self.rng.uniform(-1, 1, (rows, self.size)).astype(np.float32), None


@pytest.mark.parametrize("extra", METHOD_CONFIGS)
def test_episode_bound_below_every_method(extra):
    from agents.evaluation import BASELINES, baseline_agents, fixed_predict, run_episodes
    from thz_uav import views

    p = load_params("paper", SMALL_BOUND + list(extra))
    episodes, seed = 3, 20000 + len(extra)
    lb = bound.episode_lower_bound(p, episodes, seed)
    assert lb.shape == (episodes, p.scenario.num_slots) and np.all(np.isfinite(lb)) and np.all(lb > 0)
    size = views.action_space(p, views.RESOURCES).shape[0]
    costs = {name: run_episodes(p, baseline_agents(name, p), episodes, seed)["cost"] for name in BASELINES}
    for s in range(2):
        costs[f"uniform_{s}"] = run_episodes(p, [(views.RESOURCES, fixed_predict(_UniformActions(size, s)))],
                                             episodes, seed)["cost"]
    for name, cost in costs.items():
        assert np.all(lb <= cost), (name, (lb - cost).max())
    best = min(c.mean() for c in costs.values())
    assert lb.mean() >= 0.5 * best  # not a trivial bound


# ---------------------------------------------------------------- 4. finite everywhere, refusals

@pytest.mark.parametrize("extra", [("objective.eta=0",), ("objective.eta=1",), ("channel.absorption_per_m=0.05",),
                                   ("channel.rate_floor_bps=1e12",)])
def test_bound_finite_and_positive(extra):
    p = load_params("paper", SMALL_BOUND + list(extra))
    parts = bound.episode_lower_bound_parts(p, 2, 7)
    for key in ("flight_j", "mu_cost", "cost"):
        assert np.all(np.isfinite(parts[key])) and np.all(parts[key] >= 0), key
    t = bound.tables_for(p)
    for a in (t.ul, t.dl, t.cpu):
        assert np.all(np.isfinite(a)) and np.all(a >= 0)


def test_tables_are_monotone():
    _, t = _tables()
    assert np.all(np.diff(t.ul, axis=0) >= 0) and np.all(np.diff(t.ul, axis=1) >= 0)
    assert np.all(np.diff(t.dl, axis=0) >= -1e-30) and np.all(np.diff(t.dl, axis=2) >= 0)
    assert np.all(np.diff(t.cpu) >= 0)


def test_parallel_delay_model_is_refused():
    with pytest.raises(ValueError, match="compute.delay_model=sequential"):
        bound.episode_lower_bound(load_params("paper", SMALL_BOUND + ["compute.delay_model=parallel"]), 1, 0)


def test_fixed_path_diagnostic_refused_in_a_dynamic_network():
    p = load_params("paper", SMALL_BOUND + ["network.arrival_rate_per_slot=1"])
    with pytest.raises(ValueError, match="static networks"):
        bound.episode_lower_bound_parts(p, 1, 0, positions_xy_m=np.zeros((1, 3, 4, 2)))


def test_split_cells_tile_their_parent():
    parent = np.array([[0.0, 0.3, 1.0 / 3.0, 7.0]])
    sub = bound._split_cells(parent, 3)[0]  # [3, 3, 4]
    assert sub[0, 0, 0] == 0.0 and sub[-1, 0, 1] == 0.3 and sub[0, 0, 2] == 1.0 / 3.0 and sub[0, -1, 3] == 7.0
    np.testing.assert_array_equal(sub[1:, 0, 0], sub[:-1, 0, 1])  # shared edges, no gaps
    np.testing.assert_array_equal(sub[0, 1:, 2], sub[0, :-1, 3])


def test_term_columns_agree_with_dual_value():
    p, t = _tables()
    rng = np.random.default_rng(5)
    N, M = 3, 4
    D = rng.uniform(1e9, 3e9, (N, M))
    mask = rng.random((N, M)) < 0.8
    lam = np.abs(rng.normal(size=(N, 4))) * np.array([1.0, 0.1, 0.1, 1e-10])
    m_col, budget = bound._term_columns(p, t, D, mask, lam)
    d_idx = rng.integers(0, t.distance_m.size, (N, M))
    via_columns = np.take_along_axis(m_col, d_idx[..., None], axis=-1)[..., 0].sum(axis=-1) - budget
    np.testing.assert_allclose(via_columns, bound.dual_value(p, t, D, mask, d_idx, lam), rtol=1e-12)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), V=st.integers(1, 3), eta=st.sampled_from([0.01, 0.05, 0.3, 0.9]),
       model=st.sampled_from(["rotary", "paper"]), accel=st.sampled_from([0.0, 4.0]), dynamic=st.booleans())
def test_random_scenarios_bound_below_random_actions(seed, V, eta, model, accel, dynamic):
    from agents.evaluation import baseline_agents, fixed_predict, run_episodes
    from thz_uav import views

    extra = [f"scenario.num_uavs={V}", f"objective.eta={eta}", f"uav.flight_model={model}", f"uav.accel_max_mps2={accel}",
             "scenario.max_mus_per_uav=6"]
    if dynamic:
        extra += ["scenario.association=nearest", "network.handover=true", "network.arrival_rate_per_slot=2",
                  "network.mean_lifetime_slots=3"]
    p = load_params("paper", SMALL_BOUND + extra)
    lb = bound.episode_lower_bound(p, 2, seed)
    size = views.action_space(p, views.RESOURCES).shape[0]
    for agents in ([(views.RESOURCES, fixed_predict(_UniformActions(size, seed)))], baseline_agents("fairness_all_orbit", p)):
        cost = run_episodes(p, agents, 2, seed)["cost"]
        assert np.all(lb <= cost), (lb - cost).max()


def test_slot_chunks_do_not_change_the_bound():
    p, t = _tables(("scenario.mobility=random_walk",))
    rng = np.random.default_rng(9)
    N, M = 5, 4
    mu_xy = rng.uniform(0, p.scenario.area_side_m, (N, M, 2))
    D = rng.uniform(1e9, 3e9, (N, M))
    mask = np.ones((N, M), dtype=bool)
    whole = bound.uav_mu_cost_lb(p, t, np.array([10.0, 20.0]), mu_xy, D, mask)
    np.testing.assert_array_equal(whole, bound.uav_mu_cost_lb(p, t, np.array([10.0, 20.0]), mu_xy, D, mask, slot_chunk=2))
