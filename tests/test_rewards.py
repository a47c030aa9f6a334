"""The reward object: counterfactual credit against a direct re-simulation, the move proxy, state."""
import copy

import numpy as np
import pytest

from thz_uav import views
from thz_uav.core import SimCore
from thz_uav.params import load_params
from thz_uav.rewards import RewardModel

from conftest import SMALL_DYNAMIC, SMALL_MAPS as SMALL, random_blocks  # noqa: E402
K = 3


def params(*extra):
    return load_params("paper", SMALL + list(extra))


def resimulated_cost(core_before, p, blocks, idle):
    """c_v of the slot re-simulated from the same state with the resources in ``idle`` at their idle action."""
    core = copy.deepcopy(core_before)
    phys = views.physical_actions(core, blocks)
    mask = core.mu_mask
    if "alpha" in idle:
        phys.alpha = views.idle_physical("alpha", p, mask, None)
    for name, field in (("w_ul", "w_ul"), ("w_dl", "w_dl"), ("power", "p_dl_w")):
        if name in idle:
            setattr(phys, field, views.idle_physical(name, p, mask, phys.alpha))
        elif p.actions.share_weight == "offload" and views.encoding(name, p) == "softmax":  # the map follows α
            setattr(phys, field, views.block_to_physical(name, blocks[name], "softmax", p, mask, phys.alpha))
    return core.step(phys).cost


@pytest.mark.parametrize("extra", [(), ("actions.share_weight=offload",), ("actions.budget=penalty", "actions.alpha=box"),
                                   ("compute.delay_model=parallel",), ("dynamic",)])
def test_counterfactual_gain_equals_a_direct_resimulation(extra):
    """Also under churn, with blocked MUs priced (their cost is the same in both slots)."""
    p = load_params("dynamic", SMALL_DYNAMIC) if extra == ("dynamic",) else params(*extra)
    rng = np.random.default_rng(3)
    core = SimCore(p, K)
    core.reset(seed=11)
    unserved = 0.0
    for _ in range(6 if extra == ("dynamic",) else 3):  # a few slots in, so that the UAVs have moved
        blocks = random_blocks(p, rng)
        if views.alpha_map(p) == "box":
            blocks["alpha"] = rng.uniform(-1, 1, size=blocks["alpha"].shape)
        before = copy.deepcopy(core)
        result = core.step(views.physical_actions(core, blocks))
        model = RewardModel(p, {r: (r,) for r in ("w_ul", "w_dl", "power", "alpha")} | {"wp": ("w_ul", "power")})
        rewards, penalties = model(result, blocks)
        for name, res in model.agents.items():
            want = (resimulated_cost(before, p, blocks, res) - result.cost) / p.reward.cost_scale
            np.testing.assert_allclose(rewards[name] + penalties[name], want, rtol=1e-9, atol=1e-12, err_msg=name)
        unserved += result.unserved_cost.sum()
    assert unserved > 0 or extra != ("dynamic",)


@pytest.mark.parametrize("extra", [(), ("actions.share_weight=equal",), ("actions.allocation=optimal",), ("dynamic",)])
def test_alpha_flip_gain_equals_a_direct_resimulation_per_mu(extra):
    """MU u's flip gain is the slot re-simulated with that MU's α alone flipped (the shares mapped again), minus
    the slot; 0 in padded slots; under churn too."""
    p = load_params("dynamic", SMALL_DYNAMIC) if extra == ("dynamic",) else params(*extra)
    rng = np.random.default_rng(5)
    core = SimCore(p, K)
    core.reset(seed=13)
    model = RewardModel(p, {"alpha": ("alpha",)})
    assert model.uses_mu_credit("alpha")  # reward.alpha_credit=auto: per-MU under the binary map
    for _ in range(4):
        blocks = random_blocks(p, rng)
        before = copy.deepcopy(core)
        result = core.step(views.physical_actions(core, blocks))
        gain = model.alpha_flip_gain(result, blocks, {})
        mask = result.mu_mask
        assert gain.shape == mask.shape and np.all(gain[~mask] == 0.0) and np.isfinite(gain).all()
        for u in range(mask.shape[-1]):
            flipped = dict(blocks, alpha=blocks["alpha"].copy())
            flipped["alpha"][..., u] = 1.0 - (blocks["alpha"][..., u] > 0)
            want = (copy.deepcopy(before).step(views.physical_actions(before, flipped)).cost - result.cost) / p.reward.cost_scale
            np.testing.assert_allclose(gain[..., u], np.where(mask[..., u], want, 0.0), rtol=1e-9, atol=1e-12)
        assert np.abs(gain[mask]).max() > 0


@pytest.mark.parametrize("dynamic", [False, True])
def test_alpha_flip_gain_with_exact_shares_equals_both_choices_resimulated_with_solved_shares(dynamic):
    """With exact_shares MU u's flip gain is the slot re-simulated with u's α flipped minus the slot with its own α,
    both with the shares and powers solved for their α (the core's actions.allocation=optimal), whatever the agents'
    share blocks; under churn too. It differs from the agents' credit."""
    import dataclasses

    p = load_params("dynamic", SMALL_DYNAMIC) if dynamic else params()
    solved = dataclasses.replace(p, actions=dataclasses.replace(p.actions, allocation="optimal"))
    rng = np.random.default_rng(9)
    core = SimCore(p, K)
    core.reset(seed=19)
    model = RewardModel(p, {"alpha": ("alpha",)})
    for _ in range(4):
        blocks = random_blocks(p, rng)
        before = copy.deepcopy(core)
        result = core.step(views.physical_actions(core, blocks))
        gain = model.alpha_flip_gain(result, blocks, {}, exact_shares=True)
        mask = result.mu_mask
        assert gain.shape == mask.shape and np.all(gain[~mask] == 0.0) and np.isfinite(gain).all()

        def cost_solved(alpha_block):
            twin = copy.deepcopy(before)
            twin.params = solved  # the same state, stepped with the core solving the shares (SimCore.step reads it)
            return twin.step(views.physical_actions(twin, dict(blocks, alpha=alpha_block))).cost

        base = cost_solved(blocks["alpha"])
        for u in range(mask.shape[-1]):
            flipped = blocks["alpha"].copy()
            flipped[..., u] = 1.0 - (blocks["alpha"][..., u] > 0)
            want = (cost_solved(flipped) - base) / p.reward.cost_scale
            np.testing.assert_allclose(gain[..., u], np.where(mask[..., u], want, 0.0), rtol=1e-9, atol=1e-12)
        assert np.abs(gain - model.alpha_flip_gain(result, blocks, {}))[mask].max() > 1e-6


@pytest.mark.parametrize("extra", [(), ("actions.allocation=optimal",), ("dynamic",)])
def test_alpha_polish_is_a_local_optimum_no_worse_than_the_slot(extra):
    """The polished α, re-simulated from the same state, costs at most what the slot's α costs (per UAV), no single
    flip of it lowers c_v any further, it changes no padded slot, and one flip per UAV at most with max_flips=1:
    the best single flip. From another α (``alpha=``) the same holds against that α's cost."""
    p = load_params("dynamic", SMALL_DYNAMIC) if extra == ("dynamic",) else params(*extra)
    rng = np.random.default_rng(7)
    core = SimCore(p, K)
    core.reset(seed=17)
    model = RewardModel(p, {"alpha": ("alpha",)})
    improved = 0
    for _ in range(3):
        blocks = random_blocks(p, rng)
        before = copy.deepcopy(core)
        result = core.step(views.physical_actions(core, blocks))
        mask = result.mu_mask
        alpha = model.alpha_polish(result, blocks, {})
        assert alpha.shape == mask.shape and np.all(alpha[~mask] == 0.0) and set(np.unique(alpha)) <= {0.0, 1.0}
        polished = dict(blocks, alpha=alpha)
        again = copy.deepcopy(before).step(views.physical_actions(before, polished))
        eta = p.objective.eta
        assert np.all(again.mu_cost(eta) <= result.mu_cost(eta) * (1 + 1e-12))
        improved += int(np.sum(again.mu_cost(eta) < result.mu_cost(eta) * (1 - 1e-9)))
        gain = model.alpha_flip_gain(again, polished, {})
        assert np.all(gain[mask] >= -1e-9 * np.abs(again.mu_cost(eta)).max() / p.reward.cost_scale)
        one = model.alpha_polish(result, blocks, {}, max_flips=1)
        changed = (one > 0.5) != (np.asarray(result.alpha) > 0.5)
        assert np.all(changed.sum(axis=-1) <= 1)
        best = np.maximum(-model.alpha_flip_gain(result, blocks, {}).min(axis=-1), 0.0)  # the best single flip's saving
        once = copy.deepcopy(before).step(views.physical_actions(before, dict(blocks, alpha=one)))
        np.testing.assert_allclose((result.mu_cost(eta) - once.mu_cost(eta)) / p.reward.cost_scale, best,
                                   rtol=1e-9, atol=1e-12)
        start = (rng.random(mask.shape) < 0.5) & mask  # another α, judged with the same shares and powers
        other = model.alpha_polish(result, blocks, {}, alpha=start.astype(float))
        from_start = copy.deepcopy(before).step(views.physical_actions(before, dict(blocks, alpha=start.astype(float))))
        polished_other = dict(blocks, alpha=other)
        after = copy.deepcopy(before).step(views.physical_actions(before, polished_other))
        assert np.all(after.mu_cost(eta) <= from_start.mu_cost(eta) * (1 + 1e-12)) and np.all(other[~mask] == 0.0)
        gain = model.alpha_flip_gain(after, polished_other, {})
        assert np.all(gain[mask] >= -1e-9 * np.abs(after.mu_cost(eta)).max() / p.reward.cost_scale)
    assert improved > 0  # random α is not a local optimum


def test_alpha_flip_gain_needs_the_binary_map():
    from thz_uav.config_io import ConfigError

    with pytest.raises(ConfigError, match="reward.alpha_credit: per_mu needs the binary α map"):
        params("actions.alpha=box", "reward.alpha_credit=per_mu")
    assert views.alpha_credit(params("actions.alpha=box", "reward.alpha_credit=auto")) == "slot"
    assert views.alpha_credit(params("reward.alpha_credit=auto")) == "per_mu"
    p = params("actions.alpha=box")
    assert not RewardModel(p, {"alpha": ("alpha",)}).uses_mu_credit("alpha")
    core = SimCore(p, K)
    core.reset(seed=1)
    blocks = random_blocks(p, np.random.default_rng(0))
    result = core.step(views.physical_actions(core, blocks))
    with pytest.raises(ValueError, match="actions.alpha=binary"):
        RewardModel(p, {"alpha": ("alpha",)}).alpha_flip_gain(result, blocks, {})


def test_idle_actions_earn_nothing_and_the_move_keeps_the_basis():
    p = params()
    core = SimCore(p, K)
    core.reset(seed=2)
    V, M = p.scenario.num_uavs, p.scenario.max_mus_per_uav
    blocks = {r: np.zeros((K, V, views.resource_size(r, p))) for r in views.RESOURCES}
    blocks["alpha"] = np.ones((K, V, M))
    result = core.step(views.physical_actions(core, blocks))
    model = RewardModel(p, {"w_ul": ("w_ul",), "power": ("power",), "move": ("move",), "all": views.RESOURCES})
    rewards, _ = model(result, blocks)
    np.testing.assert_allclose(rewards["w_ul"], 0.0, atol=1e-12)  # zero softmax action = the idle equal split
    np.testing.assert_allclose(rewards["power"], 0.0, atol=1e-12)
    basis = -result.cost / p.reward.cost_scale
    np.testing.assert_allclose(rewards["move"], basis - p.reward.xi * result.too_close, rtol=1e-15)
    assert not model.uses_counterfactual("all")
    with pytest.raises(ValueError, match="action blocks"):
        RewardModel(p, {"w_ul": ("w_ul",)})(result)


def test_move_proxy_at_the_centroid_is_the_flight_energy():
    p = params("reward.move_credit=proxy", "reward.xi=0", "actions.move_frame=centroid")  # zero move: hover
    core = SimCore(p, 1)
    core.reset(seed=5)
    mask = core.mu_mask
    xy = core.padded_mu_xy_m
    centroid = np.where(mask[..., None], xy, 0.0).sum(2) / mask.sum(-1)[..., None]
    core.uav_xy_m = centroid.copy()
    blocks = {r: np.zeros((1, p.scenario.num_uavs, views.resource_size(r, p))) for r in views.RESOURCES}
    result = core.step(views.physical_actions(core, blocks))  # hover at the centroid
    model = RewardModel(p, {"move": ("move",)})
    assert model.uses_proxy("move")
    rewards, _ = model(result, blocks)
    np.testing.assert_allclose(rewards["move"], -p.objective.eta * result.e_fly_j / p.reward.cost_scale, rtol=1e-12)


def test_move_proxy_is_finite_and_charges_at_least_the_flight_energy_near_the_centroid():
    p = params("reward.move_credit=proxy")
    core = SimCore(p, 4)
    core.reset(seed=7)
    rng = np.random.default_rng(0)
    model = RewardModel(p, {"move": ("move",)})
    for _ in range(5):
        blocks = random_blocks(p, rng, K=4)
        result = core.step(views.physical_actions(core, blocks))
        reward = model(result, blocks)[0]["move"]
        assert np.all(np.isfinite(reward))
        assert np.all(reward <= -p.objective.eta * 120.0 / p.reward.cost_scale)  # the UAVs start far from their MUs


def test_state_dict_round_trip():
    p = params("reward.basis=delta", "reward.credit=shared")
    core = SimCore(p, K)
    core.reset(seed=1)
    blocks = random_blocks(p, np.random.default_rng(1))
    r1 = core.step(views.physical_actions(core, blocks))
    r2 = core.step(views.physical_actions(core, blocks))
    a = RewardModel(p, {"alpha": ("alpha",)})
    a(r1)
    b = RewardModel(p, {"alpha": ("alpha",)})
    b.load_state_dict(a.state_dict())
    np.testing.assert_array_equal(a(r2)[0]["alpha"], b(r2)[0]["alpha"])


def test_team_move_credit_is_the_basis_averaged_over_the_uavs():
    p = params("reward.move_credit=team")
    rng = np.random.default_rng(5)
    core = SimCore(p, K)
    core.reset(seed=2)
    blocks = random_blocks(p, rng)
    result = core.step(views.physical_actions(core, blocks))
    model = RewardModel(p, {"move": ("move",), "alpha": ("alpha",)})
    rewards, penalties = model(result, blocks)
    team = -result.cost.mean(axis=-1, keepdims=True) / p.reward.cost_scale
    np.testing.assert_allclose(rewards["move"] + penalties["move"], np.broadcast_to(team, result.cost.shape), rtol=1e-12)
    alone = RewardModel(params(), {"alpha": ("alpha",)})(result, blocks)[0]["alpha"]
    np.testing.assert_allclose(rewards["alpha"], alone, rtol=1e-12)  # the per-MU agents keep their credit
