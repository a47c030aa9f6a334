"""The resource registry: a sixth resource is one entry plus its physics, and every env takes it.

The toy resource sets each MU's local CPU frequency (which P1.1 solves otherwise): x ∈ [0, 1] of the way from C_min
to the MU's maximum. Registered, it is an agent of every env, and the envs pass Gymnasium's, SB3's and PettingZoo's
checkers with it."""
import numpy as np
import pytest

from thz_uav import resources as registry
from thz_uav import views
from thz_uav.core import PhysicalActions, SimCore, zero_actions
from thz_uav.params import load_params
from thz_uav.resources import Resource

OVERRIDES = {"scenario.num_slots": 6, "scenario.num_mus": 9, "scenario.max_mus_per_uav": 4}


def local_cpu_physics(params, level, mask):
    c = params.compute
    return {"c_local_hz": c.cpu_min_hz + np.clip(level, 0.0, 1.0) * (c.cpu_mu_max_hz - c.cpu_min_hz)}


CPU = Resource("cpu_local", per_mu=True, field="c_local_level", agent_type="cpu", fair_value=1.0,
               physics=local_cpu_physics)


@pytest.fixture
def cpu():
    with registry.registered(CPU):
        yield CPU


def test_the_registry_holds_the_five_and_refuses_unknown_names():
    assert views.RESOURCES == ("w_ul", "w_dl", "power", "alpha", "move") == registry.names()
    assert views.BUDGETED == ("w_ul", "w_dl", "power") and registry.shares() == ("w_ul", "w_dl")
    with pytest.raises(ValueError, match="unknown resource 'bandwidth'; choose from w_ul, w_dl"):
        registry.get("bandwidth")
    with pytest.raises(ValueError, match="learned_map"):
        Resource("x", True, "x_field", learned_map="softmax")
    with pytest.raises(ValueError, match="already registered"):
        with registry.registered(Resource("alpha", True, "other")):
            pass


def test_physical_actions_are_keyed_by_resource():
    params = load_params("paper", OVERRIDES)
    core = SimCore(params, num_scenarios=2)
    core.reset(seed=0)
    actions = zero_actions(core)
    assert actions["power"] is actions.p_dl_w and set(actions.values()) == set(registry.names())
    half = actions.replaced("alpha", np.full(actions.alpha.shape, 0.5))
    assert np.all(half["alpha"] == 0.5) and np.all(actions.alpha == 0.0)


def test_a_registered_resource_is_a_sixth_agent_with_its_own_physics(cpu):
    params = load_params("paper", OVERRIDES)
    assert views.RESOURCES[-1] == "cpu_local" and views.resource_size("cpu_local", params) == 4
    assert views.encoding("cpu_local", params) == "linear"
    core = SimCore(params, num_scenarios=2)
    core.reset(seed=1)
    base = zero_actions(core).values()
    base.update(w_ul=core.mu_mask / 4.0, w_dl=core.mu_mask / 4.0, alpha=core.mu_mask * 0.5)
    slowest = core.step(PhysicalActions.of({**base, "cpu_local": np.zeros(core.shape)}))
    mask = slowest.mu_mask
    np.testing.assert_allclose(slowest.c_local_hz[mask], params.compute.cpu_min_hz)
    assert slowest.extra["cpu_local"].shape == core.shape
    fastest = core.step(PhysicalActions.of({**base, "cpu_local": np.ones(core.shape)}))
    np.testing.assert_allclose(fastest.c_local_hz[fastest.mu_mask], params.compute.cpu_mu_max_hz)
    assert np.isfinite(fastest.cost).all()


def test_the_envs_pass_their_checkers_with_it(cpu):
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env as gym_check
    from pettingzoo.test import parallel_api_test
    from stable_baselines3.common.env_checker import check_env as sb3_check

    from thz_uav.envs import MecUavEnv, MecUavResourceEnv, parallel_env

    single = MecUavResourceEnv(resource="cpu_local", overrides=OVERRIDES)
    assert single.action_space == gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
    gym_check(single, skip_render_check=True)
    sb3_check(MecUavResourceEnv(resource="cpu_local", overrides=OVERRIDES))
    whole = MecUavEnv(overrides=OVERRIDES)
    gym_check(whole, skip_render_check=True)
    assert whole.action_space.shape[0] == 3 * (4 * 4 + 2 + 4)  # V × (four per-MU blocks, the move, the CPUs)
    penv = parallel_env(overrides=OVERRIDES)
    assert "uav0_cpu_local" in penv.possible_agents
    parallel_api_test(penv, num_cycles=6)
    assert "cpu_1" in parallel_env(overrides=OVERRIDES, naming="resource").possible_agents


def test_its_counterfactual_reward_is_zero_at_its_idle_value(cpu):
    from thz_uav.envs import MecUavResourceEnv

    env = MecUavResourceEnv(resource="cpu_local", overrides=OVERRIDES)
    env.reset(seed=2)
    idle = 2.0 * CPU.fair_value - 1.0  # the linear map of its fair value
    _, reward, *_ = env.step(np.full(4, idle, dtype=np.float32))
    assert reward == pytest.approx(0.0, abs=1e-12)
    _, slower, *_ = env.step(np.full(4, -1.0, dtype=np.float32))
    assert np.isfinite(slower)


def test_nested_registrations_undo_in_order(cpu):
    assert "cpu_local" in views.RESOURCES
    with registry.registered(Resource("toy_two", True, "toy_two_level")):
        assert views.RESOURCES[-2:] == ("cpu_local", "toy_two")
    assert views.RESOURCES[-1] == "cpu_local"


def test_the_registry_is_the_five_again_after_a_registration():
    assert views.RESOURCES == ("w_ul", "w_dl", "power", "alpha", "move")
