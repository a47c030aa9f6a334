"""RLlib's new API stack on the env (``thz_uav.integrations.rllib``): one training iteration on CPU, the trained
modules in the project's evaluation, and a plain first try that names the helper."""
import numpy as np
import pytest
from gymnasium import spaces

from thz_uav import views
from thz_uav.envs import parallel_env
from thz_uav.params import load_params

rllib = pytest.importorskip("ray.rllib", reason='RLlib is the "rllib" extra')

from thz_uav.integrations import rllib as bridge  # noqa: E402

OVERRIDES = {"scenario.num_slots": 5, "scenario.num_mus": 10}
pytestmark = pytest.mark.xdist_group("ray")  # one Ray cluster at a time under pytest -n


@pytest.fixture(scope="module")
def algo():
    import ray

    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False, ignore_reinit_error=True)
    built = (bridge.ppo_config(OVERRIDES)
             .training(train_batch_size_per_learner=60, minibatch_size=30, num_epochs=1)
             .debugging(seed=0)
             .build_algo())
    yield built
    built.stop()
    ray.shutdown()


def test_the_env_in_rllib_form_has_flat_boxes_and_one_module_per_resource_type():
    env = bridge.make_parallel_env({"overrides": OVERRIDES})
    assert bridge.module_ids({"overrides": OVERRIDES}) == ["uplink", "downlink", "power", "alpha", "move"]
    for agent in env.possible_agents:
        assert isinstance(env.observation_space(agent), spaces.Box)
        assert isinstance(env.action_space(agent), spaces.Box)
        assert bridge.policy_mapping(agent) == agent.rsplit("_", 1)[0]
    with pytest.raises(ValueError, match="naming"):
        bridge.make_parallel_env({"naming": "uav"})


def test_box_alpha_reads_as_the_binary_map():
    """α as a Box gives the same physics as its MultiBinary: a > 0 offloads."""
    costs = []
    for box in (False, True):
        env = parallel_env(overrides=OVERRIDES, naming="resource", box_actions=box)
        env.reset(seed=3)
        actions = {a: np.zeros(env.action_space(a).shape) for a in env.agents}
        bits = (np.arange(env.action_space("alpha_0").shape[0]) % 3 == 0).astype(np.int8)
        actions["alpha_0"] = bits if not box else np.where(bits > 0, 0.7, -0.4)
        _, rewards, *_ , infos = env.step(actions)
        costs.append(infos["alpha_0"]["cost"])
    assert costs[0] == costs[1]


def test_a_plain_first_try_names_the_helper():
    """RLlib prints the space it refuses; the space's repr names the flat form and this helper."""
    params = load_params("paper")
    assert "thz_uav.integrations.rllib" in repr(views.observation_space(params))
    assert "box_actions=True" in repr(views.action_space(params, ("alpha",)))
    assert views.observation_space(params) == spaces.Dict(dict(views.observation_space(params).spaces))


def test_one_training_iteration_and_the_projects_evaluation(algo):
    result = algo.train()
    assert result["num_env_steps_sampled_lifetime"] > 0
    from agents.evaluation import run_episodes

    params = bridge.make_parallel_env({"overrides": OVERRIDES}).params
    out = run_episodes(params, bridge.rllib_agents(algo, params), episodes=2, seed=5)
    assert out["cost"].shape == (2, 5) and np.isfinite(out["cost"]).all()
    again = run_episodes(params, bridge.rllib_agents(algo, params), episodes=2, seed=5)
    np.testing.assert_array_equal(out["cost"], again["cost"])  # deterministic modes
    alone = run_episodes(params, bridge.rllib_agents(algo, params, resources=("alpha",)), episodes=2, seed=5)
    assert np.isfinite(alone["cost"]).all()


def test_the_example_trains_and_evaluates(algo, capsys):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
    import rllib_ppo as example

    sets = [f"--set={k}={v}" for k, v in OVERRIDES.items()]
    assert example.main(["--iterations", "1", "--batch", "60", "--episodes", "2", "--baselines", "fairness_all", *sets]) == 0
    out = capsys.readouterr().out
    assert "rllib_ppo" in out and "fairness_all" in out
