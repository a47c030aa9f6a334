"""The resource registry and the action maps of thz_uav.views: invariants, hand values, inverses."""
import numpy as np
import pytest
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from thz_uav import mobility, views
from thz_uav.params import load_params

from conftest import SMALL_MAPS as SMALL  # noqa: E402


def params(*extra):
    return load_params("paper", SMALL + list(extra))


def random_mask(rng, shape):
    mask = rng.random(shape) < 0.6
    mask[..., 0] = True  # every UAV has an MU (an empty UAV is tested apart)
    return mask


def test_registry_covers_every_resource_and_refuses_unknown_ones():
    assert views.RESOURCES == ("w_ul", "w_dl", "power", "alpha", "move")
    p = params()
    assert [views.resource_size(r, p) for r in views.RESOURCES] == [4, 4, 4, 4, 2]
    with pytest.raises(ValueError, match="unknown resource 'bandwidth'"):
        views.get_resource("bandwidth")
    with pytest.raises(ValueError, match="unknown encoding"):
        views.block_to_physical("w_ul", np.zeros(4), "cubic", p)


def test_encodings_by_config_and_for_fixed_policies():
    p = params()
    assert views.encodings(views.RESOURCES, p) == {"w_ul": "softmax", "w_dl": "softmax", "power": "softmax",
                                                  "alpha": "binary", "move": "move_cruise"}
    assert views.encodings(("move",), params("actions.move_frame=centroid")) == {"move": "move_centroid"}
    assert set(views.encodings(views.RESOURCES, p, learned=False).values()) == {"linear", "move"}
    paper = params("actions.budget=penalty", "actions.alpha=box")
    assert views.encodings(("w_ul", "alpha"), paper) == {"w_ul": "linear", "alpha": "linear"}
    assert views.alpha_map(params("compute.delay_model=parallel")) == "box"  # auto: interior α there
    assert views.alpha_map(params("compute.delay_model=parallel", "actions.alpha=binary")) == "binary"


def test_action_spaces_bernoulli_alpha_alone_box_otherwise():
    p = params()
    assert views.action_space(p, ("alpha",)) == spaces.MultiBinary(4)
    assert views.action_space(p, ("alpha",), learned=False).shape == (4,)
    assert isinstance(views.action_space(p, views.RESOURCES), spaces.Box)  # GMAPPO: α thresholded inside the Box
    assert isinstance(views.action_space(params("actions.alpha=box"), ("alpha",)), spaces.Box)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31), data=st.data())
def test_softmax_sums_equal_the_budget_padded_slots_get_nothing(seed, data):
    p = params()
    rng = np.random.default_rng(seed)
    mask = random_mask(rng, (3, 2, 4))
    a = data.draw(arrays(np.float64, (3, 2, 4), elements=st.floats(-1e3, 1e3)))
    for name, budget in (("w_ul", 1.0), ("power", p.channel.power_dl_max_w)):
        x = views.block_to_physical(name, a, "softmax", p, mask)
        assert np.all(np.isfinite(x)) and np.all(x >= 0)
        np.testing.assert_array_equal(x[~mask], 0.0)
        np.testing.assert_allclose(x.sum(-1), budget, rtol=1e-12)


def test_softmax_zero_action_is_the_equal_split_and_larger_action_more_share():
    p = params("actions.share_weight=equal")
    mask = np.array([[True, True, True, False], [True, False, False, False]])
    x = views.block_to_physical("w_dl", np.zeros((2, 4)), "softmax", p, mask)
    np.testing.assert_allclose(x, [[1 / 3, 1 / 3, 1 / 3, 0.0], [1.0, 0.0, 0.0, 0.0]], rtol=1e-15)
    a = np.array([[0.5, 0.0, -0.5, 1.0], [0.0, 0.0, 0.0, 0.0]])
    x = views.block_to_physical("w_dl", a, "softmax", p, mask)
    k = p.actions.softmax_scale
    e = np.exp(k * np.array([0.5, 0.0, -0.5]))
    np.testing.assert_allclose(x[0, :3], e / e.sum(), rtol=1e-14)  # hand-computed softmax
    assert x[0, 0] > x[0, 1] > x[0, 2]
    # out-of-range and non-finite actions are clipped, never NaN
    x = views.block_to_physical("w_dl", np.array([[np.nan, np.inf, -np.inf, 7.0]]), "softmax", p, mask[:1])
    assert np.all(np.isfinite(x)) and x.sum() == pytest.approx(1.0)


def test_softmax_offload_weighting():
    p = params("actions.share_weight=offload")
    mask = np.array([[True, True, True, False], [True, True, False, False]])
    alpha = np.array([[1.0, 0.0, 1.0, 1.0], [0.0, 0.0, 0.0, 0.0]])
    x = views.block_to_physical("w_ul", np.zeros((2, 4)), "softmax", p, mask, alpha)
    # the offloaders share equally; a UAV where nobody offloads splits among all its MUs
    np.testing.assert_allclose(x, [[0.5, 0.0, 0.5, 0.0], [0.5, 0.5, 0.0, 0.0]], rtol=1e-15)
    np.testing.assert_allclose(views.idle_physical("w_ul", p, mask, alpha), x, rtol=1e-15)


def test_softmax_map_has_finite_bounded_derivatives():
    """Finite differences of the map stay finite and bounded by scale · budget even at extreme actions."""
    p = params()
    mask = np.array([True, True, True, True])
    for a in (np.zeros(4), np.array([1.0, -1.0, 0.9999, -0.9999]), np.array([0.3, 0.2, -0.7, 0.1])):
        for j in range(4):
            h = 1e-7
            up, down = a.copy(), a.copy()
            up[j], down[j] = min(a[j] + h, 1.0), max(a[j] - h, -1.0)
            step = up[j] - down[j]
            grad = (views.block_to_physical("w_ul", up, "softmax", p, mask)
                    - views.block_to_physical("w_ul", down, "softmax", p, mask)) / step
            assert np.all(np.isfinite(grad))
            assert np.all(np.abs(grad) <= p.actions.softmax_scale * 0.25 + 1e-6)  # |∂s_i/∂a_j| ≤ k/4


def test_binary_alpha_threshold_and_multibinary_values():
    p = params()
    a = np.array([-1.0, -1e-9, 0.0, 1e-9, 1.0])
    np.testing.assert_array_equal(views.block_to_physical("alpha", a, "binary", p), [0, 0, 0, 1, 1])
    np.testing.assert_array_equal(views.block_to_physical("alpha", np.array([0.0, 1.0]), "binary", p), [0, 1])
    np.testing.assert_array_equal(views.block_from_physical("alpha", np.array([0.0, 0.4, 0.6, 1.0]), "binary", p),
                                  [-1, -1, 1, 1])


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31))
def test_softmax_inverse_round_trip(seed):
    p = params()
    rng = np.random.default_rng(seed)
    mask = random_mask(rng, (4, 4))
    a = rng.uniform(-0.45, 0.45, size=(4, 4))  # ratios within e^{2·scale}: exactly representable
    x = views.block_to_physical("power", a, "softmax", p, mask)
    back = views.block_from_physical("power", x, "softmax", p, mask)
    np.testing.assert_allclose(views.block_to_physical("power", back, "softmax", p, mask), x, rtol=1e-12, atol=1e-15)


def test_to_physical_needs_the_mask_for_softmax():
    p = params("actions.move_frame=world")
    blocks = {r: np.zeros((1, 3, views.resource_size(r, p))) for r in views.RESOURCES}
    with pytest.raises(ValueError, match="needs the MU mask"):
        views.to_physical(blocks, p)
    mask = np.ones((1, 3, 4), dtype=bool)
    a = views.to_physical(blocks, p, mask)
    np.testing.assert_allclose(a.w_ul, 0.25)
    np.testing.assert_array_equal(a.alpha, 0.0)  # binary: a = 0 is "local"


def test_idle_actions():
    p = params("actions.share_weight=equal")
    mask = np.array([[True, True, False, False]])
    np.testing.assert_array_equal(views.idle_physical("alpha", p, mask, None), [[0.5, 0.5, 0.0, 0.0]])
    np.testing.assert_allclose(views.idle_physical("power", p, mask, None), [[2.5, 2.5, 0.0, 0.0]])
    with pytest.raises(ValueError, match="move"):
        views.idle_physical("move", p, mask, None)


def test_centroid_move_frame():
    """Radial actions fly towards the MUs' centroid, tangential ones across it; fixed policies stay in the world frame."""
    from thz_uav.core import SimCore

    p = params("actions.move_frame=centroid")
    assert views.encoding("move", p) == "move_centroid" and views.encoding("move", p, learned=False) == "move"
    core = SimCore(p, 1)
    core.reset(seed=4)
    frame = views.centroid_frame(core)
    np.testing.assert_allclose(np.linalg.norm(frame, axis=-1), 1.0, rtol=1e-12)
    mask = core.mu_mask
    centroid = np.where(mask[..., None], core.padded_mu_xy_m, 0.0).sum(2) / mask.sum(-1)[..., None]
    toward = (centroid - core.uav_xy_m) / np.linalg.norm(centroid - core.uav_xy_m, axis=-1, keepdims=True)
    np.testing.assert_allclose(frame, toward, atol=1e-12)
    V = p.scenario.num_uavs
    blocks = {r: np.zeros((1, V, views.resource_size(r, p))) for r in views.RESOURCES}
    blocks["move"] = np.tile([1.0, 0.0], (1, V, 1))
    np.testing.assert_allclose(views.physical_actions(core, blocks).move_m, 20.0 * toward, atol=1e-12)
    blocks["move"] = np.tile([0.0, 0.5], (1, V, 1))
    move = views.physical_actions(core, blocks).move_m
    np.testing.assert_allclose((move * toward).sum(-1), 0.0, atol=1e-12)  # tangential: across the radius
    np.testing.assert_allclose(np.linalg.norm(move, axis=-1), 10.0, rtol=1e-12)
    with pytest.raises(ValueError, match="centroid"):
        views.to_physical(blocks, p, core.mu_mask)


def test_orbit_move_map_zero_action_is_the_economical_orbit():
    """Under ``move_frame=orbit`` the zero action flies Fairness_All-on-the-orbit's step, a residual adds to it in
    the centroid frame, and no move exceeds V_max τ (also from far away, with an acceleration limit, without MUs)."""
    from thz_uav.baselines import fairness_all_orbit
    from thz_uav.core import SimCore

    for extra in ((), ("uav.accel_max_mps2=5",)):
        p = params("actions.move_frame=orbit", "actions.move_residual_scale=1", *extra)
        assert views.encoding("move", p) == "move_orbit" and views.encoding("move", p, learned=False) == "move"
        core = SimCore(p, 2)
        core.reset(seed=4)
        V = p.scenario.num_uavs
        zero = {r: np.zeros((2, V, views.resource_size(r, p))) for r in views.RESOURCES}
        orbit = fairness_all_orbit(p, ("move",))
        rng = np.random.default_rng(0)
        for _ in range(12):  # the approach, then the circle
            rows = {k: v.reshape(2 * V, *v.shape[2:]) for k, v in views.observe(core).items()}
            want = views.block_to_physical("move", orbit.predict(rows)[0].reshape(2, V, 2), "move", p)
            got = views.physical_actions(core, zero).move_m
            np.testing.assert_allclose(got, want, atol=1e-4)  # the baseline reads float32 observations
            moves = dict(zero, move=rng.uniform(-1, 1, size=(2, V, 2)))
            moved = views.physical_actions(core, moves).move_m
            assert np.isfinite(moved).all() and (np.linalg.norm(moved, axis=-1) <= 20.0 + 1e-9).all()
            core.step(views.physical_actions(core, zero))
    mask = np.zeros((1, 1, 4), dtype=bool)  # a UAV without MUs: no orbit, the residual only
    move = views.block_to_physical("move", np.array([[[0.5, 0.0]]]), "move_orbit", p, mask,
                                   frame=np.array([[[1.0, 0.0]]]), centroid_m=np.zeros((1, 1, 2)))
    np.testing.assert_allclose(move, [[[10.0, 0.0]]])
    with pytest.raises(ValueError, match="centroid"):
        views.block_to_physical("move", np.zeros((1, 1, 2)), "move_orbit", p, mask, frame=np.array([[[1.0, 0.0]]]))


def test_cruise_move_map_zero_action_is_the_cruise_step_and_a_residual_adds_to_it():
    """Under ``move_frame=cruise`` the zero action flies :func:`thz_uav.trajectory.cruise_step_m` around the frame's
    current centre, a residual (scaled by ``move_residual_scale``) adds to it in the centroid frame, within V_max τ."""
    from thz_uav import trajectory
    from thz_uav.core import SimCore

    p = load_params("dynamic", ["actions.move_frame=cruise"])
    assert views.encoding("move", p) == "move_cruise"
    core = SimCore(p, 2)
    core.reset(seed=5)
    V = p.scenario.num_uavs
    zero = {r: np.zeros((2, V, views.resource_size(r, p))) for r in views.RESOURCES}
    rng = np.random.default_rng(1)
    for _ in range(8):
        rel = views.frame_offset_m(core)  # the frame's centre (``move_centre``, its own test below)
        centred = (core.mu_mask.any(axis=-1) | (rel != 0).any(axis=-1))[..., None]
        want = np.where(centred, trajectory.cruise_step_m(rel, p), 0.0)
        np.testing.assert_allclose(views.physical_actions(core, zero).move_m, want, atol=1e-9)
        a = rng.uniform(-1, 1, size=(2, V, 2))
        frame = views.centroid_frame(core, rel)
        residual = views.block_to_physical("move", a, "move_centroid", p, frame=frame) * p.actions.move_residual_scale
        moved = views.physical_actions(core, dict(zero, move=a)).move_m
        np.testing.assert_allclose(moved, mobility.limit_move_m(want + residual, 20.0), atol=1e-9)
        core.step(views.physical_actions(core, zero))


def _demand_centre_by_hand(core):
    """:func:`thz_uav.views.frame_offset_m` under ``move_centre=demand``, one MU at a time."""
    K, V, M = core.mu_mask.shape
    points = [[[core.padded_mu_xy_m[k, v, m] for m in range(M) if core.mu_mask[k, v, m]] for v in range(V)]
              for k in range(K)]
    free = M - core.mu_mask.sum(axis=-1)
    everyone = [[] for _ in range(K)]
    for k in range(K):
        for u in range(core.mu_xy_m.shape[1]):
            blocked = core.mu_blocked_by[k, u] >= 0 and core.mu_leave_slot[k, u] > core.slot
            if core.mu_uav[k, u] >= 0 or blocked:
                everyone[k].append(core.mu_xy_m[k, u])
            if blocked and (free[k] > 0).any():
                dist = [np.hypot(*(core.mu_xy_m[k, u] - core.uav_xy_m[k, v])) if free[k, v] > 0 else np.inf
                        for v in range(V)]
                points[k][int(np.argmin(dist))].append(core.mu_xy_m[k, u])
    want = np.zeros((K, V, 2))
    for k in range(K):
        for v in range(V):
            if points[k][v]:
                want[k, v] = np.mean(points[k][v], axis=0) - core.uav_xy_m[k, v]
            elif everyone[k]:
                want[k, v] = np.mean(everyone[k], axis=0) - core.uav_xy_m[k, v]
    return want


def test_the_demand_centre_by_hand_and_the_own_centroid_where_nobody_is_blocked():
    """``actions.move_centre=demand``: a blocked MU still present counts towards the nearest UAV with a free slot,
    a UAV with nothing to serve flies to the centroid of the network's MUs; where nobody is blocked and every UAV
    has MUs it is the own centroid, and where no MU arrives, leaves or hands over it is always the own centroid."""
    from conftest import SMALL_DYNAMIC
    from thz_uav.core import SimCore

    paper = load_params("paper", ["actions.move_centre=demand"])
    core = SimCore(paper, 2)
    core.reset(seed=3)
    np.testing.assert_array_equal(views.frame_offset_m(core), views.centroid_offset_m(core))

    p = load_params("dynamic", [*SMALL_DYNAMIC, "actions.move_centre=demand", "scenario.num_slots=30"])
    core = SimCore(p, 3)
    V = p.scenario.num_uavs
    rng = np.random.default_rng(0)
    seen = {"blocked": 0, "idle": 0, "same": 0}
    for seed in range(4):
        core.reset(seed=seed)
        for _ in range(p.scenario.num_slots):
            got = views.frame_offset_m(core)
            assert np.isfinite(got).all()
            np.testing.assert_allclose(got, _demand_centre_by_hand(core), atol=1e-9)
            blocked = ((core.mu_blocked_by >= 0) & (core.mu_leave_slot > core.slot)).any(axis=1)  # [K]
            idle = (~core.mu_mask.any(axis=-1)).any(axis=1)
            seen["blocked"] += int(blocked.sum())
            seen["idle"] += int(idle.sum())
            same = ~blocked & ~idle
            seen["same"] += int(same.sum())
            np.testing.assert_array_equal(got[same], views.centroid_offset_m(core)[same])
            blocks = {r: rng.uniform(-1, 1, (3, V, views.resource_size(r, p))) for r in views.RESOURCES}
            core.step(views.physical_actions(core, blocks))
    assert min(seen.values()) > 0, seen  # every case was exercised


def test_under_the_demand_centre_an_idle_uav_flies_and_under_the_own_centroid_it_does_not():
    """A UAV without MUs: the zero action of the cruise frame is a v* τ step towards the network's MUs under
    ``demand``, and no move under ``own``."""
    from thz_uav import trajectory
    from thz_uav.core import SimCore

    for centre in ("own", "demand"):
        p = load_params("dynamic", [f"actions.move_centre={centre}"])
        core = SimCore(p, 1)
        core.reset(seed=0)
        core.slot_mu[0, 0] = -1  # UAV 0 loses its MUs (the others keep theirs)
        core.mu_uav[0, core.mu_uav[0] == 0] = -1
        core._refresh_mus()
        V = p.scenario.num_uavs
        zero = {r: np.zeros((1, V, views.resource_size(r, p))) for r in views.RESOURCES}
        move = views.physical_actions(core, zero).move_m[0, 0]
        if centre == "own":
            np.testing.assert_array_equal(move, 0.0)
        else:
            v_star, _ = trajectory.economical_flight(p)
            assert np.hypot(*move) == pytest.approx(v_star * p.scenario.slot_s)
            towards = views.frame_offset_m(core)[0, 0]
            assert move @ towards > 0


def test_the_observed_centre_is_the_frames_under_frame_and_the_own_centroid_elsewhere():
    """``observation.centre=frame``: the ``uav`` features' centroid is the move frame's centre over the area, which
    differs from the own centroid while an MU is blocked or a UAV has none; under ``own``, or without churn, the
    features are those of today bit for bit."""
    from conftest import SMALL_DYNAMIC
    from thz_uav.core import SimCore

    V = load_params("paper").scenario.num_uavs
    at = slice(2 + 2 * (V - 1) + 1, 2 + 2 * (V - 1) + 3)  # the centroid's two features
    for preset, extra in (("paper", []), ("dynamic", SMALL_DYNAMIC)):
        own, frame = (load_params(preset, [*extra, f"observation.centre={c}"]) for c in ("own", "frame"))
        cores = [SimCore(q, 3) for q in (own, frame)]
        rng = np.random.default_rng(1)
        differ = 0
        for core in cores:
            core.reset(seed=5)
        for _ in range(own.scenario.num_slots if preset == "dynamic" else 5):
            obs_own, obs_frame = (views.observe(core) for core in cores)
            np.testing.assert_array_equal(obs_own["mus"], obs_frame["mus"])
            rest = np.ones(obs_own["uav"].shape[-1], dtype=bool)
            rest[at] = False
            np.testing.assert_array_equal(obs_own["uav"][..., rest], obs_frame["uav"][..., rest])
            if preset == "paper":
                np.testing.assert_array_equal(obs_own["uav"], obs_frame["uav"])
            else:
                want = views.frame_offset_m(cores[1]) / own.scenario.area_side_m
                np.testing.assert_allclose(obs_frame["uav"][..., at], want, rtol=1e-6, atol=1e-7)
                differ += int(np.any(np.abs(obs_own["uav"][..., at] - obs_frame["uav"][..., at]) > 1e-6))
            blocks = {r: rng.uniform(-1, 1, (3, V, views.resource_size(r, own))) for r in views.RESOURCES}
            for core in cores:
                core.step(views.physical_actions(core, blocks))
        assert (differ > 0) is (preset == "dynamic")
