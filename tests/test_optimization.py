"""Optimisation reference (thz_uav/reference.py): exact slot cost, monotone BCD blocks, feasibility,
never worse than Fairness_All, convergence, block solvers against CVXPY / brute force, near-optimality."""
import functools
import itertools

import numpy as np
import pytest

from agents.evaluation import optimization_agents
from thz_uav.reference import (BLOCKS, OptimizationReference, slot_cost, solve_powers,
                                 solve_shares)
from thz_uav import views
from thz_uav.core import PhysicalActions, SimCore
from thz_uav.p11 import p11_objective
from thz_uav.params import load_params


@functools.lru_cache(maxsize=None)
def params(*overrides):
    return load_params("paper", ["scenario.num_slots=3", *overrides])


@functools.lru_cache(maxsize=None)
def reference(*overrides):
    return OptimizationReference(params(*overrides))


def random_instance(seed, K=4, V=3, M=20, n_min=1):
    """Distances, task sizes and masks [K, V, M] like the paper preset's (some UAVs with few MUs)."""
    rng = np.random.default_rng(seed)
    p = params()
    n = rng.integers(n_min, M + 1, size=(K, V))
    mask = np.arange(M) < n[..., None]
    horiz = np.abs(rng.normal(0.0, 90.0, size=(K, V, M)))
    dist = np.sqrt(p.scenario.altitude_m**2 + horiz**2)
    bits = rng.uniform(p.scenario.task_bits_min, p.scenario.task_bits_max, size=(K, V, M))
    return np.where(mask, dist, 0.0), np.where(mask, bits, 0.0), mask


def test_slot_cost_matches_core_minus_flight_energy():
    p = params()
    core = SimCore(p, num_scenarios=4)
    core.reset(seed=7)
    rng = np.random.default_rng(0)
    K, V, M = core.shape
    eta = p.objective.eta
    while not core.truncated:
        # random allocations, some over budget (the core scales them back), some zero shares (rate floor)
        w_ul = rng.dirichlet(np.ones(M), size=(K, V)) * rng.uniform(0.5, 1.5, size=(K, V, 1))
        w_dl = rng.exponential(size=(K, V, M)) * (rng.random((K, V, M)) > 0.1) / 10.0
        p_dl = rng.dirichlet(np.ones(M), size=(K, V)) * p.channel.power_dl_max_w * rng.uniform(0.3, 1.2, size=(K, V, 1))
        alpha = rng.choice([0.0, 0.3, 1.0, rng.random()], size=(K, V, M))
        move = rng.uniform(-30.0, 30.0, size=(K, V, 2))
        res = core.step(PhysicalActions(w_ul=w_ul, w_dl=w_dl, p_dl_w=p_dl, alpha=alpha, move_m=move))
        mine = slot_cost(p, res.distance_m, res.task_bits, res.mu_mask, w_ul, w_dl, p_dl, alpha)
        np.testing.assert_allclose(mine, res.cost - eta * res.e_fly_j, rtol=1e-12, atol=1e-12)
        # with the core's frequencies given explicitly, and the reference's internal cost
        mine_c = slot_cost(p, res.distance_m, res.task_bits, res.mu_mask, w_ul, w_dl, p_dl, alpha,
                           res.c_local_hz, res.c_mec_hz)
        np.testing.assert_allclose(mine_c, res.cost - eta * res.e_fly_j, rtol=1e-12, atol=1e-12)
        ref = reference()
        g = ref._geometry(res.distance_m.reshape(-1, M), res.task_bits.reshape(-1, M), res.mu_mask.reshape(-1, M))
        st = {"w_ul": res.w_ul, "w_dl": res.w_dl, "p": res.p_dl_w, "alpha": res.alpha,
              "c_in": res.c_local_hz, "c_mec": res.c_mec_hz}
        internal = ref._cost(g, {k: v.reshape(-1, M) for k, v in st.items()}).reshape(K, V)
        np.testing.assert_allclose(internal, res.cost - eta * res.e_fly_j, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_every_block_never_increases_the_cost_and_result_is_feasible(seed):
    p = params()
    ref = reference()
    dist, bits, mask = random_instance(seed)
    sol = ref.solve_slot(dist, bits, mask)
    blocks = sol["block_history"]
    assert blocks.shape[-1] == sol["iterations"] * len(BLOCKS) + 1
    steps = np.diff(blocks, axis=-1)
    assert np.all(steps <= 1e-9 * blocks[..., :-1])
    hist = sol["cost_history"]
    assert np.all(np.diff(hist, axis=-1) <= 1e-9 * hist[..., :-1])
    np.testing.assert_allclose(hist[..., 0], sol["cost_fair"])
    np.testing.assert_allclose(hist[..., -1], sol["cost"])
    # feasibility
    c = p.compute
    assert np.all(sol["w_ul"].sum(-1) <= 1.0) and np.all(sol["w_dl"].sum(-1) <= 1.0)
    assert np.all(sol["p_dl_w"].sum(-1) <= p.channel.power_dl_max_w)
    for key in ("w_ul", "w_dl", "p_dl_w", "alpha", "c_local_hz", "c_mec_hz"):
        assert np.all(sol[key] >= 0) and np.all(np.where(~mask, sol[key], 0.0) == 0)
    assert np.all((sol["alpha"] >= 0) & (sol["alpha"] <= 1))
    cin, cmec = sol["c_local_hz"][mask], sol["c_mec_hz"][mask]
    assert np.all((cin >= c.cpu_min_hz) & (cin <= c.cpu_mu_max_hz)) and np.all(cmec >= c.cpu_min_hz)
    assert np.all(sol["c_mec_hz"].sum(-1) <= c.cpu_uav_max_hz * (1 + 1e-12))
    # offloading MUs always get a share and power (no rate floor); local ones nothing
    off = mask & (sol["alpha"] > 0)
    assert np.all(sol["w_ul"][off] > 0) and np.all(sol["w_dl"][off] > 0) and np.all(sol["p_dl_w"][off] > 0)
    assert np.all(sol["w_ul"][mask & ~off] == 0)
    # the returned allocation has the returned cost (P1.1 recomputed as the core does)
    again = slot_cost(p, dist, bits, mask, sol["w_ul"], sol["w_dl"], sol["p_dl_w"], sol["alpha"])
    np.testing.assert_allclose(again, sol["cost"], rtol=1e-10)
    assert np.all(sol["cost"] < sol["cost_fair"])


@pytest.mark.parametrize("seed", range(3))
def test_blocks_one_to_four_are_exact_minimisers_without_the_guard(seed):
    """Blocks 1-4 applied raw (no acceptance test) to random feasible points never increase the cost."""
    ref = reference()
    p = params()
    dist, bits, mask = random_instance(seed + 10)
    K, V, M = mask.shape
    rng = np.random.default_rng(seed)
    g = ref._geometry(dist.reshape(-1, M), bits.reshape(-1, M), mask.reshape(-1, M))
    m = g["mask"]

    def simplex(scale):
        x = np.where(m, rng.uniform(0.2, 1.0, size=m.shape), 0.0)
        return x / np.maximum(x.sum(-1, keepdims=True), 1e-300) * scale * rng.uniform(0.5, 1.0, size=(m.shape[0], 1))

    st = {"w_ul": simplex(1.0), "w_dl": simplex(1.0), "p": simplex(p.channel.power_dl_max_w),
          "alpha": np.where(m, rng.choice([0.0, 0.5, 1.0, 0.2], size=m.shape), 0.0)}
    st = ref._block_cpu(g, st)
    cost = ref._cost(g, st)
    for _ in range(3):
        for block in (ref._block_w_ul, ref._block_w_dl, ref._block_power, ref._block_alpha, ref._block_cpu):
            new = block(g, st)
            new_cost = ref._cost(g, new)
            assert np.all(new_cost <= cost * (1 + 1e-9)), block.__name__
            st, cost = new, new_cost


def test_empty_uavs_and_tiny_instances():
    ref = reference()
    dist, bits, mask = random_instance(5, K=2, V=3, M=6)
    mask[0, 0] = False
    mask[0, 1, 1:] = False
    sol = ref.solve_slot(dist, bits, mask)
    assert sol["cost"][0, 0] == 0 and np.all(sol["w_ul"][0, 0] == 0)
    assert np.isfinite(sol["cost"]).all() and np.all(sol["cost"][mask.any(-1)] > 0)


def test_converges_before_max_iter_on_paper_preset():
    p = params()
    core = SimCore(p, num_scenarios=20)
    core.reset(seed=3)
    ref = OptimizationReference(p, trajectory="orbit")  # the BCD's slots; planning 20 flights costs minutes
    dist, bits, mask, _ = ref.observation_geometry(views.rows(views.observe(core)))
    sol = ref.solve_slot(dist, bits, mask)
    assert sol["iterations"] < ref.max_iter
    hist = sol["cost_history"]
    assert np.all(np.diff(hist, axis=-1) <= 1e-9 * hist[..., :-1])
    last = (hist[..., -2] - hist[..., -1]) / hist[..., -2]
    assert np.all(last < ref.tol)
    assert np.mean(1 - sol["cost"] / sol["cost_fair"]) > 0.1  # a real improvement over Fairness_All


def test_observation_geometry_is_the_distance_after_the_centroid_move():
    p = params()
    core = SimCore(p, num_scenarios=3)
    core.reset(seed=11)
    ref = reference()
    obs = views.rows(views.observe(core))
    dist, bits, mask, _ = ref.observation_geometry(obs)
    actions, _ = ref.predict(obs)
    assert actions.dtype == np.float32 and actions.shape == (9, 4 * p.scenario.max_mus_per_uav + 2)
    assert np.all(np.abs(actions) <= 1)
    K, V, M = core.shape
    bits_true = core.task_bits
    linear = views.encodings(views.RESOURCES, p, learned=False)
    res = core.step(views.to_physical(views.split_action(actions.reshape(K, V, -1), views.RESOURCES, p), p, core.mu_mask, linear))
    m = res.mu_mask.reshape(-1, M)
    np.testing.assert_allclose(dist[m], res.distance_m.reshape(-1, M)[m], rtol=1e-5)
    np.testing.assert_allclose(bits[m], bits_true.reshape(-1, M)[m], rtol=1e-6)
    # float32 actions rounded down: no budget is exceeded
    assert np.all(res.excess_w_ul == 0) and np.all(res.excess_w_dl == 0) and np.all(res.excess_power_w == 0)


def test_never_worse_than_fairness_all_in_evaluation():
    from agents.evaluation import baseline_agents, run_episodes

    p = load_params("paper", ["scenario.num_slots=10"])
    ours = run_episodes(p, optimization_agents(p), episodes=3, seed=123)
    fair = run_episodes(p, baseline_agents("fairness_all", p), episodes=3, seed=123)
    u_ours, u_fair = ours["utility"], fair["utility"]
    assert np.all(u_ours >= u_fair - 1e-9 * np.abs(u_fair))  # per slot
    assert np.all(u_ours.mean(axis=1) >= u_fair.mean(axis=1) - 1e-9 * np.abs(u_fair.mean(axis=1)))  # per episode
    assert np.all(u_ours.mean(axis=1) > u_fair.mean(axis=1))
    for key in ("violation_w_ul", "violation_w_dl", "violation_power"):
        assert np.all(ours[key] == 0)


# ------------------------------------------------------------------------------- block solvers
@pytest.mark.parametrize("seed", range(2))
def test_share_solver_matches_cvxpy(seed):
    cp = pytest.importorskip("cvxpy")
    rng = np.random.default_rng(seed)
    M = 6
    weight = rng.uniform(0.5, 2.0, size=M) * np.array([1, 1, 1, 1, 0, 1.0])
    k = 10.0 ** rng.uniform(-1.0, 3.0, size=M)
    w = solve_shares(weight[None], k[None])[0]
    assert w[4] == 0 and np.all(w[[0, 1, 2, 3, 5]] > 0) and w.sum() <= 1.0

    def objective(x):
        rate = np.maximum(x * np.log1p(k / np.maximum(x, 1e-300)), 1e-300)
        return float(np.sum(np.where(weight > 0, weight / rate, 0.0)))

    x = cp.Variable(M, nonneg=True)
    rate = -cp.rel_entr(x, x + k)  # ω ln(1 + k/ω), concave
    prob = cp.Problem(cp.Minimize(cp.sum(cp.multiply(weight, cp.inv_pos(rate)))), [cp.sum(x) <= 1])
    prob.solve(solver=cp.CLARABEL)
    assert objective(w) <= objective(np.maximum(x.value, 0)) * (1 + 1e-7)
    np.testing.assert_allclose(w, np.maximum(x.value, 0), atol=2e-4)


def test_power_block_is_the_global_minimum_on_a_grid():
    p = params()
    ch, eta = p.channel, p.objective.eta
    bits = np.array([[0.6e9, 0.2e9]])
    share = np.array([[0.3, 0.7]])
    snr = np.array([[5e2, 8e1]])
    for scale in (1e-3, 1.0, 1e2):  # budget binding or not
        snr_s = snr * scale
        pw = solve_powers(bits, share, snr_s, ch.bandwidth_dl_hz, eta, ch.power_dl_max_w)

        def f(p1, p2):
            out = 0.0
            for j, pj in enumerate((p1, p2)):
                r = share[0, j] * ch.bandwidth_dl_hz * np.log2(1 + pj * snr_s[0, j] / share[0, j])
                out = out + (1 - eta + eta * pj) * bits[0, j] / np.maximum(r, 1e-300)
            return out

        grid = np.linspace(1e-4, ch.power_dl_max_w, 2001)
        p1, p2 = np.meshgrid(grid, grid, indexing="ij")
        vals = np.where(p1 + p2 <= ch.power_dl_max_w, f(p1, p2), np.inf)
        assert pw.sum() <= ch.power_dl_max_w
        assert f(*pw[0]) <= vals.min() * (1 + 1e-9)
        # per-MU stationarity function Q(y) increasing => f + μ p unimodal (the docstring's argument)
        y = np.logspace(-6, 8, 2000)
        for m in snr_s[0] / share[0]:
            for tau in (0.0, 1e-3, 1.0, 1e3):
                q = eta * ((1 + y) * np.log1p(y) - y) + tau * (1 + y) * np.log1p(y) ** 2 - (1 - eta) * m
                assert np.all(np.diff(q) >= 0) and q[-1] > 0 > q[0]


# ------------------------------------------------------------------------------- near-optimality
def _inner_optimum(ref, g, alpha, dl_rounds=30):
    """Exact resources for fixed α: ω_ul, c exactly; (ω_dl, p) by alternation to convergence."""
    st = ref._resources_for(g, alpha)
    cost = ref._cost(g, st)
    for _ in range(dl_rounds):
        for block in (ref._block_power, ref._block_w_dl):
            new = block(g, st)
            new_cost = ref._cost(g, new)
            better = new_cost < cost
            st = {k: np.where(better[..., None], new[k], st[k]) for k in st}
            cost = np.where(better, new_cost, cost)
    return cost


@pytest.mark.parametrize("overrides, M", [((), 8), (("compute.cpu_uav_max_hz=6e9",), 10)])
def test_near_optimal_against_exhaustive_search_over_offloading_sets(overrides, M):
    """α ∈ {0, 1}^M holds at the optimum (J(α) = min over the resources of an affine function of α is
    concave); exhaustive search over the 2^M offloading sets with exact inner solves is the reference."""
    ref = reference(*overrides)
    dist, bits, mask = random_instance(21, K=3, V=1, M=M, n_min=M)
    sol = ref.solve_slot(dist, bits, mask)
    verts = np.array(list(itertools.product([0.0, 1.0], repeat=M)))  # [2^M, M]
    g = ref._geometry(dist.reshape(-1, M), bits.reshape(-1, M), mask.reshape(-1, M))
    gj = {k: np.broadcast_to(v[:, None, :], (v.shape[0], len(verts), M)) for k, v in g.items()}
    alpha = np.broadcast_to(verts, gj["mask"].shape).copy()
    best = _inner_optimum(ref, gj, alpha).min(axis=-1)
    gap = sol["cost"].reshape(-1) / best - 1
    print(f"{overrides} M={M}: offloaders {(sol['alpha'] > 0).sum(-1).ravel()}, gap to exhaustive search {gap}")
    assert np.all(gap <= 1e-3)


@pytest.mark.parametrize("overrides", [(), ("scenario.num_mus=6", "compute.cpu_uav_max_hz=1.5e9")])
def test_near_optimal_on_two_mus_against_a_grid(overrides):
    """2 MUs: grid over α (both MUs, 21 values each), ω_ul, ω_dl and p (201 splits each), c by P1.1."""
    p = params(*overrides)
    ref = reference(*overrides)
    ch, c, eta = p.channel, p.compute, p.objective.eta
    dist = np.array([[60.0, 140.0]])
    bits = np.array([[2.5e9, 1.5e9]])
    mask = np.ones((1, 2), dtype=bool)
    sol = ref.solve_slot(dist, bits, mask)
    g = ref._geometry(dist, bits, mask)
    a = np.linspace(0, 1, 21)
    a1, a2 = np.meshgrid(a, a, indexing="ij")
    alpha = np.stack([a1.ravel(), a2.ravel()], axis=-1)  # [441, 2]
    split = np.linspace(0.0, 1.0, 201)
    s2 = np.stack([split, 1 - split], axis=-1)  # [201, 2]
    dmec = alpha * bits
    # uplink: min over the split per α
    r_ul = s2 * ch.bandwidth_ul_hz * np.log1p(g["k_ul"] / np.maximum(s2, 1e-300)) / np.log(2)
    t_ul = dmec[:, None, :] / np.maximum(r_ul, ch.rate_floor_bps)[None]
    ul = ((eta * ch.power_ul_w + 1 - eta) * t_ul).sum(-1).min(axis=1)
    # downlink: min over (share split, power split) per α
    pw = s2 * ch.power_dl_max_w
    k_dl = pw[None, :, :] * g["m_dl"]  # [1, P, 2]
    ws = s2[:, None, :]
    r_dl = ws * ch.bandwidth_dl_hz * np.log1p(k_dl / np.maximum(ws, 1e-300)) / np.log(2)  # [W, P, 2]
    t_dl = c.result_ratio * dmec[:, None, None, :] / np.maximum(r_dl, ch.rate_floor_bps)[None]
    dl = (((1 - eta) + eta * pw[None, None, :, :]) * t_dl).sum(-1).reshape(len(alpha), -1).min(axis=1)
    # computation: P1.1 per α
    cpu = ref._p11({k: np.broadcast_to(v, alpha.shape) for k, v in g.items()}, alpha)
    comp = p11_objective(cpu[0], cpu[1], bits - dmec, dmec, np.ones_like(alpha, dtype=bool), c, eta)
    grid_best = (ul + dl + comp).min()
    gap = sol["cost"][0] / grid_best - 1
    print(f"2-MU instance: BCD {sol['cost'][0]:.6f}, grid {grid_best:.6f}, gap {gap:+.2e}, alpha {sol['alpha'][0]}")
    assert gap <= 1e-4
