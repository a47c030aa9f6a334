"""The reference's trajectory optimisation (thz_uav/trajectory.py): the flight family's geometry, the core's move
limits reproduced exactly, the cost map, the search never worse than its own members (today's orbit, hovering,
constant-speed circles), and the reference flying what it planned."""
import functools

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from agents.evaluation import baseline_agents, fixed_predict, run_episodes
from thz_uav import energy, views
from thz_uav.core import PhysicalActions, SimCore
from thz_uav.mobility import orbit_geometry
from thz_uav.params import load_params
from thz_uav.reference import OptimizationReference
from thz_uav.trajectory import (FixedFlight, MuCostMap, bilinear_blend, cruise_step_m, economical_flight,
                                economical_step_m, family_step_m, flight_cost, fly_m, min_radius_m, plan_flights, rollout)


@functools.lru_cache(maxsize=None)
def params(*overrides):
    return load_params("paper", overrides)


def test_min_radius_is_the_chord_or_the_centripetal_limit():
    p = params()
    assert min_radius_m(10.0, p) == pytest.approx(5.0)  # v τ / 2, no acceleration limit
    assert min_radius_m(0.0, p) == 0.0
    q = params("uav.accel_max_mps2=5")
    assert min_radius_m(10.0, q) == pytest.approx(20.0)  # v² / a
    assert min_radius_m(2.0, q) == pytest.approx(1.0)  # the chord binds at low speed


@pytest.mark.parametrize("overrides", [(), ("uav.accel_max_mps2=5",)])
def test_circle_is_flown_at_its_speed_and_radius(overrides):
    p = params(*overrides)
    v, r = 8.0, 30.0
    centre = np.array([250.0, 250.0])
    xy, speed = rollout(np.array([100.0, 120.0]), np.zeros(2), centre, 15.0, v, r, 1.0, 80, p)
    dist = np.linalg.norm(xy - centre, axis=-1)
    # once on the circle, every slot flies the chord v τ at distance R
    np.testing.assert_allclose(dist[-20:], r, atol=1e-6)
    np.testing.assert_allclose(speed[-20:], v, rtol=1e-9)
    assert np.all(speed <= p.uav.speed_max_mps + 1e-9)


def test_hover_member_flies_to_the_centre_and_stays():
    p = params()
    centre = np.array([300.0, 200.0])
    xy, speed = rollout(np.array([100.0, 100.0]), np.zeros(2), centre, 12.0, 0.0, 0.0, 1.0, 40, p)
    np.testing.assert_allclose(xy[-5:], np.broadcast_to(centre, (5, 2)), atol=1e-9)
    assert np.all(speed[:15] == pytest.approx(12.0))  # 224 m at 12 m/s
    np.testing.assert_allclose(speed[-5:], 0.0, atol=1e-9)


def test_chord_radius_flies_back_and_forth_through_the_centre():
    p = params()
    v = 10.0
    centre = np.array([250.0, 250.0])
    xy, speed = rollout(centre + [5.0, 0.0], np.zeros(2), centre, v, v, min_radius_m(v, p), 1.0, 6, p)
    np.testing.assert_allclose(np.linalg.norm(xy - centre, axis=-1), 5.0, atol=1e-9)
    np.testing.assert_allclose(xy[::2], np.broadcast_to(centre - [5.0, 0.0], (3, 2)), atol=1e-9)
    np.testing.assert_allclose(speed, v)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), accel=st.sampled_from([0.0, 5.0]))
def test_fly_m_is_the_cores_move(seed, accel):
    """fly_m reproduces SimCore.step's limits (acceleration, V_max, area) bit for bit."""
    p = load_params("paper", ["scenario.num_slots=6", f"uav.accel_max_mps2={accel}"])
    core = SimCore(p, 2)
    core.reset(seed=seed)
    rng = np.random.default_rng(seed)
    K, V, M = core.shape
    prev = np.zeros((K, V, 2))
    for _ in range(5):
        request = rng.normal(0.0, 25.0, size=(K, V, 2))
        expect, flown, speed = fly_m(core.uav_xy_m, request, prev, p)
        zeros = np.zeros((K, V, M))
        res = core.step(PhysicalActions(w_ul=zeros, w_dl=zeros, p_dl_w=zeros, alpha=zeros, move_m=request))
        np.testing.assert_array_equal(res.uav_xy_m, expect)
        np.testing.assert_array_equal(res.speed_mps, speed)
        prev = flown


def test_cost_map_is_exact_at_its_nodes_and_interpolates_between():
    p = params()
    rng = np.random.default_rng(0)
    B, M = 2, 5
    mu = rng.uniform(200.0, 300.0, size=(B, M, 2))
    mask = np.ones((B, M), dtype=bool)
    bits = np.full((B, M), 2e9)

    def solve(d, b, m):  # a smooth stand-in: the sum of distances
        return np.where(m, d, 0.0).sum(axis=-1)

    centre = mu.mean(axis=1)
    cmap = MuCostMap(solve, mu, mask, bits, centre, p)
    nodes = cmap.fine_xy[:, [0, 40, 144]].transpose(1, 0, 2)  # [3, B, 2]
    d = np.sqrt(p.scenario.altitude_m**2 + ((nodes[:, :, None, :] - mu[None]) ** 2).sum(-1))
    np.testing.assert_allclose(cmap(nodes), d.sum(-1), rtol=1e-12)
    # between nodes: bilinear interpolation of a convex function lies above it, and close to it
    x = centre + np.array([3.3, -2.1])
    truth = np.sqrt(p.scenario.altitude_m**2 + ((x[:, None] - mu) ** 2).sum(-1)).sum(-1)
    assert np.all(cmap(x) >= truth - 1e-9) and np.all(cmap(x) <= truth * 1.01)
    far = np.array([[5.0, 490.0], [490.0, 5.0]])  # outside the fine grid: the coarse one
    truth = np.sqrt(p.scenario.altitude_m**2 + ((far[:, None] - mu) ** 2).sum(-1)).sum(-1)
    np.testing.assert_allclose(cmap(far), truth, rtol=0.01)


def test_bilinear_blend_is_exact_on_planes_and_the_same_in_torch():
    torch = pytest.importorskip("torch")
    B, n = 3, 5
    rng = np.random.default_rng(1)
    a, b, c = rng.normal(size=(3, B))
    ii, jj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    grid = a[:, None, None] * ii + b[:, None, None] * jj + c[:, None, None]  # a plane per row: bilinear is exact
    xy = rng.uniform(0.0, n - 1.0, size=(7, B, 2))
    i0 = np.minimum(np.floor(xy).astype(np.int64), n - 2)
    got = bilinear_blend(grid, i0, xy - i0)
    np.testing.assert_allclose(got, a * xy[..., 0] + b * xy[..., 1] + c, rtol=1e-12, atol=1e-12)
    t = torch.tensor(xy - i0, requires_grad=True)
    got_t = bilinear_blend(torch.tensor(grid), torch.tensor(i0), t)
    np.testing.assert_allclose(got_t.detach().numpy(), got, rtol=1e-12)
    got_t.sum().backward()  # differentiable in the fractions: d/dt of a plane is its slope
    np.testing.assert_allclose(t.grad.numpy()[..., 0], np.broadcast_to(a, (7, B)), rtol=1e-12)


@pytest.mark.parametrize("overrides", [(), ("uav.flight_model=paper",), ("uav.accel_max_mps2=5",)])
def test_search_is_never_worse_than_the_members_it_is_attacked_with(overrides):
    """On its own surrogate, the plan is at most the cost of today's orbit, hovering at the centroid, and a
    constant-speed flight on circles of several radii, each rolled out independently."""
    p = params(*overrides)
    rng = np.random.default_rng(1)
    B, M = 3, 8
    mu = rng.uniform(150.0, 350.0, size=(B, M, 2))
    mask = np.arange(M) < np.array([8, 4, 1])[:, None]
    ref = OptimizationReference(p, trajectory="orbit")
    cmap = MuCostMap(lambda d, b, m: ref.solve_slot(d, b, m)["cost"], mu, mask, np.full((B, M), 2e9),
                     np.where(mask[..., None], mu, 0).sum(1) / mask.sum(1)[:, None], p)
    start = rng.uniform(0.0, 500.0, size=(B, 2))
    centroid = np.where(mask[..., None], mu, 0).sum(1) / mask.sum(1)[:, None]
    centres = np.stack([centroid, cmap.best_point_m()], axis=1)
    N = 40
    _, cost = plan_flights(start, np.zeros((B, 2)), N, cmap, centres, p)
    v_orbit, r_orbit = orbit_geometry(p)
    members = [(p.uav.speed_max_mps, v_orbit, r_orbit), (p.uav.speed_max_mps, 0.0, 0.0)]
    members += [(v, v, max(r, float(min_radius_m(v, p)))) for v in (5.0, 10.0, 20.0) for r in (0.0, 15.0, 60.0)]
    for va, vc, r in members:
        xy, speed = rollout(start, np.zeros((B, 2)), centroid, va, vc, r, 1.0, N, p)
        assert np.all(cost <= flight_cost(xy, speed, cmap, p) + 1e-9), (va, vc, r)


def test_the_reference_flies_its_plan():
    """The path the planner scored is the path the core flies (rollout from the episode's start)."""
    p = load_params("paper", ["scenario.num_slots=15"])
    ref = OptimizationReference(p)
    core = SimCore(p, 2)
    core.reset(seed=7)
    starts = core.uav_xy_m.reshape(-1, 2).copy()
    flown = []
    while not core.truncated:
        obs = views.rows(views.observe(core))
        action = ref.predict(obs)[0].reshape(2, 3, -1)
        blocks = views.split_action(action, views.RESOURCES, p)
        res = core.step(views.physical_actions(core, blocks, views.encodings(views.RESOURCES, p, learned=False)))
        flown.append(res.uav_xy_m.reshape(-1, 2))
    f = ref.planner.flight
    xy, _ = rollout(starts, np.zeros_like(starts), f.centre_m, f.approach_mps, f.circle_mps, f.radius_m, f.direction,
                    15, p)
    np.testing.assert_allclose(np.stack(flown, axis=1), xy, atol=1e-3)  # float32 actions


@pytest.mark.parametrize("overrides", [(), ("uav.flight_model=paper",), ("uav.accel_max_mps2=5",)])
def test_reference_beats_its_former_orbit_and_hovering_in_evaluation(overrides):
    p = load_params("paper", ["scenario.num_slots=25", *overrides])
    cost = {name: run_episodes(p, baseline_agents(name, p), 2, 4321)["cost"].mean(axis=1)
            for name in ("optimization", "optimization_orbit", "optimization_hover")}
    assert np.all(cost["optimization"] < cost["optimization_orbit"])
    assert np.all(cost["optimization"] < cost["optimization_hover"])


def test_fixed_flight_refuses_an_infeasible_radius():
    with pytest.raises(ValueError, match="smallest feasible radius"):
        FixedFlight(params("uav.accel_max_mps2=5"), 10.0, 10.0, 5.0)


@pytest.mark.parametrize("overrides, speed", [((), "economical"), (("uav.flight_model=paper",), 20.0)])
def test_flight_frame_zero_action_flies_the_economical_flight(overrides, speed):
    """Under ``actions.move_frame=flight`` a learned move of 0 flies at the least-power speed all the way."""
    p = load_params("paper", ["scenario.num_slots=30", "actions.move_frame=flight", *overrides])
    v_star, _ = economical_flight(p)
    if speed != "economical":
        assert v_star == pytest.approx(speed)
    zero = [(("move",), lambda obs: np.zeros((obs["uav"].shape[0], 2), np.float32), True)]
    rest = baseline_agents("fairness_all", p)[0][1]
    others = [(("w_ul", "w_dl", "power", "alpha"), lambda obs: rest(obs)[:, : -2], False)]
    out = run_episodes(p, zero + others, 2, 99)
    power = energy.flight_energy_j(v_star, p.uav, p.scenario.slot_s)
    # every slot at v* except joining the circle (one or two slots per UAV)
    assert np.median(out["e_fly_j"]) == pytest.approx(3 * power, rel=1e-6)


@settings(max_examples=60, deadline=None)
@given(st.floats(-300.0, 300.0), st.floats(-300.0, 300.0), st.sampled_from([(), ("uav.accel_max_mps2=5",)]))
def test_cruise_step_is_the_economical_direction_at_exactly_v_star(dx, dy, overrides):
    p = params(*overrides)
    v, _ = economical_flight(p)
    rel = np.array([[dx, dy]])
    eco, cruise = economical_step_m(rel, p), cruise_step_m(rel, p)
    assert np.linalg.norm(cruise) == pytest.approx(v * p.scenario.slot_s, rel=1e-12)
    if np.linalg.norm(eco) > 1e-9:
        np.testing.assert_allclose(cruise / np.linalg.norm(cruise), eco / np.linalg.norm(eco), atol=1e-12)


@pytest.mark.parametrize("overrides", [(), ("uav.accel_max_mps2=5",)])
def test_cruise_step_is_the_economical_step_on_a_still_circle(overrides):
    """On the economical circle (the centre still) every chord is v* τ long: the two frames fly the same."""
    p = params(*overrides)
    _, r = economical_flight(p)
    bearing = np.linspace(0.0, 2.0 * np.pi, 13)
    rel = -r * np.stack([np.cos(bearing), np.sin(bearing)], axis=-1)  # the UAV on the circle around the centre
    np.testing.assert_allclose(cruise_step_m(rel, p), economical_step_m(rel, p), atol=1e-9)


def test_cruise_frame_zero_action_keeps_v_star_where_the_centroid_jumps():
    """Under churn and MU mobility the flight frame's zero action sprints or slows after the centroid moves; the
    cruise frame's flies v* in (nearly) every slot, and costs less flight energy."""
    fly = {}
    for frame in ("flight", "cruise"):
        p = load_params("dynamic", ["scenario.num_slots=40", f"actions.move_frame={frame}"])
        zero = [(("move",), lambda obs: np.zeros((obs["uav"].shape[0], 2), np.float32), True)]
        rest = baseline_agents("fairness_all", p)[0][1]
        others = [(("w_ul", "w_dl", "power", "alpha"), lambda obs: rest(obs)[:, : -2], False)]
        fly[frame] = run_episodes(p, zero + others, 2, 99)["e_fly_j"]
    v_star, _ = economical_flight(p)
    least = 3 * energy.flight_energy_j(v_star, p.uav, p.scenario.slot_s)
    assert np.all(fly["cruise"] >= least * (1 - 1e-9))  # v* is the least power: no slot flies below it
    assert np.mean(np.isclose(fly["cruise"], least, rtol=1e-6)) >= 0.95
    assert np.mean(fly["cruise"]) < np.mean(fly["flight"])


def test_the_plan_is_made_for_task_draws_that_depend_on_the_slot_only():
    """The planner's cost map is the mean of the maps of a few task draws: the same draws in every episode and for
    every layout (they depend on the slot), inside the task range, and the map of S draws is the mean of S maps."""
    from thz_uav.trajectory import FlightPlanner

    p = params()
    s = p.scenario
    solve = lambda d, b, m: np.where(m, d * b, 0.0).sum(-1)  # noqa: E731 (a toy MU cost, linear in the bits)
    mean = FlightPlanner(p, solve, task_samples=0).planning_tasks(0, (2, 5))
    np.testing.assert_array_equal(mean, np.full((2, 5), 0.5 * (s.task_bits_min + s.task_bits_max)))
    planner = FlightPlanner(p, solve, task_samples=3)
    draws = planner.planning_tasks(4, (2, 5))
    assert draws.shape == (3, 2, 5) and np.all((draws >= s.task_bits_min) & (draws <= s.task_bits_max))
    np.testing.assert_array_equal(draws, FlightPlanner(p, solve, task_samples=3).planning_tasks(4, (2, 5)))
    assert not np.array_equal(draws, planner.planning_tasks(5, (2, 5)))
    rng = np.random.default_rng(3)
    mu, mask = rng.uniform(150.0, 350.0, size=(2, 5, 2)), np.ones((2, 5), dtype=bool)
    centre = mu.mean(axis=1)
    both = MuCostMap(solve, mu, mask, draws, centre, p)
    maps = [MuCostMap(solve, mu, mask, d, centre, p) for d in draws]
    np.testing.assert_allclose(both.values, np.mean([m.values for m in maps], axis=0), rtol=1e-12)
    with pytest.raises(ValueError, match="task_samples"):
        FlightPlanner(p, solve, task_samples=-1)
