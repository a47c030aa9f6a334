"""BenchMARL on the env (``thz_uav.integrations.benchmarl``, the "benchmarl" extra in its own venv): the task's
specs, and the example's MAPPO for one iteration evaluated on the project's episodes."""
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("benchmarl", reason='BenchMARL is the "benchmarl" extra (its own venv: it pins torchrl<0.12)')

from thz_uav.integrations.benchmarl import MecUavTask, make_parallel_env  # noqa: E402

OVERRIDES = {"scenario.num_slots": 5, "scenario.num_mus": 10}


def test_the_task_has_one_group_per_resource_flat_observations_and_a_state():
    from torchrl.envs.utils import check_env_specs

    task = MecUavTask.PAPER.get_task({"overrides": OVERRIDES})
    assert task.config == {"preset": "paper", "overrides": OVERRIDES}
    env = task.get_env_fun(num_envs=1, continuous_actions=True, seed=0, device="cpu")()
    check_env_specs(env)
    assert set(task.group_map(env)) == {"w_ul", "w_dl", "power", "alpha", "move"}
    assert task.max_steps(env) == 5 and task.supports_continuous_actions() and not task.supports_discrete_actions()
    size = make_parallel_env(task.config).observation_space("alpha_0").shape[0]
    assert task.observation_spec(env)["alpha", "observation"].shape == (3, size)  # 3 UAVs, one flat Box each
    assert "state" in task.state_spec(env).keys()
    with pytest.raises(ValueError, match="continuous"):
        task.get_env_fun(num_envs=1, continuous_actions=False, seed=0, device="cpu")
    assert MecUavTask.DYNAMIC.get_task().config["preset"] == "dynamic"


def test_the_example_trains_mappo_and_evaluates_it_on_the_projects_episodes(capsys):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
    import benchmarl_mappo as example

    sets = [f"--set={k}={v}" for k, v in OVERRIDES.items()]
    assert example.main(["--iterations", "1", "--frames", "60", "--episodes", "2", "--baselines", "fairness_all",
                         *sets]) == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if line.strip().startswith(("benchmarl", "fair"))]
    costs = [float(line.split()[1]) for line in lines]
    assert len(costs) == 2 and np.isfinite(costs).all()
