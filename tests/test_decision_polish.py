"""The decision-time α polish of the evaluation (:class:`agents.evaluation.DecisionPolish`): the core's state kept,
the slot it then steps costs at most what the agents' α costs, per UAV, and is a local optimum over single flips."""
import copy

import numpy as np
import pytest

from agents.evaluation import DecisionPolish, baseline_agents, episode_slots, run_episodes
from thz_uav import views
from thz_uav.core import SimCore
from thz_uav.params import ConfigError, load_params
from thz_uav.rewards import RewardModel

from conftest import SMALL_DYNAMIC, SMALL_MAPS, random_blocks

K = 3


def _params(preset):
    return load_params("dynamic", SMALL_DYNAMIC) if preset == "dynamic" else load_params("paper", SMALL_MAPS)


def _state_equal(a, b):
    assert a.keys() == b.keys()
    for key in a:
        if isinstance(a[key], np.ndarray):
            np.testing.assert_array_equal(a[key], b[key])
        elif isinstance(a[key], dict):
            _state_equal(a[key], b[key])
        else:
            assert a[key] == b[key]


@pytest.mark.parametrize("preset", ["paper", "dynamic"])
def test_the_polished_slot_costs_at_most_the_agents_and_no_flip_improves_it(preset):
    p = _params(preset)
    encoding_of = {r: views.encoding(r, p) for r in views.RESOURCES}
    polish = DecisionPolish(p, encoding_of)
    model = RewardModel(p, {})
    eta = p.objective.eta
    rng = np.random.default_rng(3)
    core = SimCore(p, K)
    core.reset(seed=11)
    improved = 0
    for _ in range(4):
        blocks = random_blocks(p, rng, K)
        before = copy.deepcopy(core)
        state = core.state_dict()
        polished = polish(core, blocks)
        _state_equal(core.state_dict(), state)  # the look-ahead left the core as it was
        assert set(polished) == set(blocks) and all(polished[r] is blocks[r] for r in blocks if r != "alpha")
        mask = core.mu_mask
        np.testing.assert_array_equal(polished["alpha"][~mask], blocks["alpha"][~mask])
        theirs = copy.deepcopy(before).step(views.physical_actions(before, blocks, encoding_of))
        ours = core.step(views.physical_actions(core, polished, encoding_of))
        assert np.all(ours.mu_cost(eta) <= theirs.mu_cost(eta) * (1 + 1e-12))
        improved += int(np.sum(ours.mu_cost(eta) < theirs.mu_cost(eta) * (1 - 1e-9)))
        gain = model.alpha_flip_gain(ours, polished, encoding_of)
        assert np.all(gain[mask] >= -1e-9 * np.abs(ours.mu_cost(eta)).max() / p.reward.cost_scale)
        np.testing.assert_array_equal(ours.uav_xy_m, theirs.uav_xy_m)  # the move is the agents'
    assert improved > 0  # a random α is not a local optimum


def _random_learned_agents(p, seed):
    """Learned-encoding agents that ignore the observation and draw the same actions whatever α did."""
    rng = np.random.default_rng(seed)

    def agent(resources):
        space = views.action_space(p, resources)
        size = space.shape[-1]
        binary = resources == ("alpha",)

        def predict(obs):
            rows = next(iter(obs.values())).shape[0]
            draw = rng.random((rows, size))
            return (draw < 0.5).astype(np.float32) if binary else (2 * draw - 1).astype(np.float32)
        return resources, predict, True
    return [agent(r) for r in (("move",), ("w_ul",), ("w_dl",), ("power",), ("alpha",))]


def test_episodes_under_the_polish_cost_less_slot_by_slot_and_are_reproducible():
    p = load_params("paper", SMALL_MAPS + ["scenario.num_slots=6"])
    plain = run_episodes(p, _random_learned_agents(p, 5), 2, 21)
    ours = run_episodes(p, _random_learned_agents(p, 5), 2, 21, alpha_polish=True)
    again = run_episodes(p, _random_learned_agents(p, 5), 2, 21, alpha_polish=True)
    np.testing.assert_array_equal(ours["cost"], again["cost"])
    np.testing.assert_array_equal(ours["e_fly_j"], plain["e_fly_j"])  # the same flight, slot by slot
    assert np.all(ours["cost"] <= plain["cost"] * (1 + 1e-12)) and ours["cost"].mean() < plain["cost"].mean()


def test_the_polish_needs_a_learned_binary_alpha():
    p = load_params("paper", SMALL_MAPS + ["scenario.num_slots=3"])
    with pytest.raises(ConfigError, match="learned α agent under the binary map"):
        next(episode_slots(p, baseline_agents("fairness_all", p), 1, 0, alpha_polish=True))
