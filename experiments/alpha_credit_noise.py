"""Is the α agent's per-MU credit biased by the other agents' exploration? Its flip gains at the mean actions
against the flip gains under the draws that training sees, on a trained run's own slots.

    python experiments/alpha_credit_noise.py paper runs/suite_paper/paper__s0 [--episodes 2 --draws 8]

The run acts deterministically on the suite scenario's evaluation episodes (seed ``eval_seed`` of ``suite.yaml``),
as evaluation does. On every slot, for every present MU u, the gain of offloading, ``d_u = Q(α_u = 1) − Q(α_u = 0)``
(Q = −MU cost / cost_scale, :meth:`thz_uav.rewards.RewardModel.alpha_flip_gain`), is computed

- ``at the mean``: every other choice as evaluation makes it (the other agents' mean actions, the other MUs' α at
  the mode, the move at its mean);
- ``under the draws``: the other agents' actions and the other MUs' α sampled from the run's policies, as the
  rollout draws them in training, on ``--draws`` independent draws from the same state (a copy of the core), averaged.

Training under ``reward.alpha_credit=per_mu`` pushes each MU's choice toward the sign of the drawn ``d_u``;
evaluation pays the choice at the mean. The script prints how often the policy's choice is the worse one at the
mean, how often it is the worse one under the draws, how often the two signs differ, what flipping each MU that
is wrong at the mean would save (one at a time, summed: a first-order estimate, in % of the MU cost), what the best
single flip of each UAV, greedy flips to a local optimum (:meth:`~thz_uav.rewards.RewardModel.alpha_polish`) and
all of those flips at once save when the slot is stepped with them, and how these relate to the MUs where the policy
disagrees with the exact reference. Writes nothing.
"""
from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path

import numpy as np
import torch
from gymnasium import spaces

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import agents.evaluation as evaluation  # noqa: E402
from agents.reproduce.suite import SUITE, scenario_params  # noqa: E402
from thz_uav import views  # noqa: E402
from thz_uav.core import SimCore  # noqa: E402
from thz_uav.reference import OptimizationReference  # noqa: E402
from thz_uav.rewards import RewardModel  # noqa: E402


def load_models(run: Path):
    """(cfg, [(resources, model or None, predict, learned)], normalizer) of a run folder, the models kept."""
    captured = []
    original = evaluation.model_predict

    def model_predict(model, normalizer):
        captured.append((model, normalizer))
        return original(model, normalizer)
    evaluation.model_predict = model_predict
    try:
        cfg, agents = evaluation.load_run(run)
    finally:
        evaluation.model_predict = original
    models = iter(captured)
    out, normalizer = [], None
    for agent in agents:
        learned = len(agent) == 3 and agent[2]
        model = None
        if learned:
            model, normalizer = next(models)
        out.append((agent[0], model, agent[1], learned))
    return cfg, out, normalizer


def on_suite_episodes(scenario: str, run: Path, episodes: int):
    """(params, [(resources, model or None, predict, learned)], normalizer, a core reset on the first ``episodes`` of
    the suite scenario's evaluation episodes, the agents' encodings) for a run acting on them."""
    cfg, agents, normalizer = load_models(run)
    params = cfg.params
    if params != scenario_params(scenario):
        print(f"warning: {run} was not trained on the suite's {scenario}")
    core = SimCore(params, num_scenarios=episodes)
    core.reset(seed=SUITE["eval_seed"])
    encoding_of = {r: views.encoding(r, params, learned) for resources, _, _, learned in agents for r in resources}
    return params, agents, normalizer, core, encoding_of


def sampled_action(model, tensors) -> np.ndarray:
    with torch.no_grad():
        actions = model.policy.get_distribution(tensors).sample().cpu().numpy()
    if isinstance(model.action_space, spaces.Box):
        actions = np.clip(actions, -1.0, 1.0)
    return actions


def gain_of_offloading(rewards: RewardModel, result, blocks, encoding_of) -> np.ndarray:
    """``d_u = Q(1) − Q(0)`` ``[K, V, M]`` of each MU given the rest of the slot of ``result``."""
    g = rewards.alpha_flip_gain(result, blocks, encoding_of)  # Q(α_u) − Q(1 − α_u)
    return np.where(np.asarray(result.alpha) > 0.5, g, -g)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("scenario")
    parser.add_argument("runs", type=Path, nargs="+")
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--draws", type=int, default=8)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    for run in args.runs:
        params, agents, normalizer, core, encoding_of = on_suite_episodes(args.scenario, run, args.episodes)
        torch.manual_seed(0)
        ref = OptimizationReference(params)
        rewards = RewardModel(params, {})
        K, V = core.num_scenarios, params.scenario.num_uavs
        tallies = {k: 0.0 for k in ("mus", "wrong_mean", "wrong_draws", "signs_differ", "ref_disagree",
                                    "ref_disagree_wrong_mean", "ref_disagree_wrong_draws", "saving", "mu_cost",
                                    "sure_wrong_mean", "joint_saving", "best_single", "best_single_stepped", "polish_stepped",
                                    "polish_flips")}
        while not core.truncated:
            obs = views.rows(views.observe(core))
            tensors = {k: torch.as_tensor(v) for k, v in normalizer(obs).items()}
            mean_blocks = {}
            for resources, _, predict, _ in agents:
                mean_blocks.update(views.split_action(np.asarray(predict(obs)).reshape(K, V, -1), resources, params))
            drawn = []
            for _ in range(args.draws):
                blocks = {}
                for resources, model, predict, learned in agents:
                    action = sampled_action(model, tensors) if learned else np.asarray(predict(obs))
                    blocks.update(views.split_action(action.reshape(K, V, -1), resources, params))
                twin = copy.deepcopy(core)
                result = twin.step(views.physical_actions(twin, blocks, encoding_of))
                drawn.append(gain_of_offloading(rewards, result, blocks, encoding_of))
            twin = copy.deepcopy(core)
            result = core.step(views.physical_actions(core, mean_blocks, encoding_of))
            d_mean = gain_of_offloading(rewards, result, mean_blocks, encoding_of)
            d_draws = np.mean(drawn, axis=0)
            m = np.asarray(result.mu_mask, dtype=bool)
            offload = np.asarray(result.alpha) > 0.5
            sol = ref.solve_slot(result.distance_m, result.task_bits, result.mu_mask)
            ref_off = sol["alpha"].reshape(offload.shape) > 0.5
            wrong_mean = m & (offload != (d_mean > 0)) & (d_mean != 0)
            wrong_draws = m & (offload != (d_draws > 0)) & (d_draws != 0)
            disagree = m & (offload != ref_off)
            tallies["mus"] += m.sum()
            tallies["wrong_mean"] += wrong_mean.sum()
            tallies["wrong_draws"] += wrong_draws.sum()
            tallies["signs_differ"] += (m & ((d_mean > 0) != (d_draws > 0))).sum()
            tallies["ref_disagree"] += disagree.sum()
            tallies["ref_disagree_wrong_mean"] += (disagree & wrong_mean).sum()
            tallies["ref_disagree_wrong_draws"] += (disagree & wrong_draws).sum()
            tallies["saving"] += np.abs(np.where(wrong_mean, d_mean, 0.0)).sum() * params.reward.cost_scale
            tallies["mu_cost"] += result.mu_cost(params.objective.eta).sum()
            tallies["sure_wrong_mean"] += (wrong_mean & ~wrong_draws).sum()
            eta = params.objective.eta

            def saving(flip: np.ndarray) -> float:
                """What the slot saves, stepped from the same state with the MUs of ``flip`` flipped."""
                alpha_block = np.where(offload != flip, 1.0, -1.0)  # the binary map reads a > 0
                again = copy.deepcopy(twin)
                stepped = again.step(views.physical_actions(
                    again, dict(mean_blocks, alpha=alpha_block.reshape(mean_blocks["alpha"].shape)), encoding_of))
                return float((result.mu_cost(eta) - stepped.mu_cost(eta)).sum())

            # the best single flip of each UAV (UAVs are independent given the positions): a saving one can have
            best = np.where(wrong_mean, np.abs(d_mean), 0.0)
            tallies["best_single"] += best.max(axis=-1).sum() * params.reward.cost_scale
            tallies["best_single_stepped"] += saving((best == best.max(axis=-1, keepdims=True)) & (best > 0))
            polished = rewards.alpha_polish(result, mean_blocks, encoding_of) > 0.5
            tallies["polish_stepped"] += saving(m & (polished != offload))
            tallies["polish_flips"] += (m & (polished != offload)).sum()
            tallies["joint_saving"] += saving(wrong_mean)  # every MU wrong at the mean flipped at once
        t = tallies
        print(f"{run}: {args.episodes} episodes, {int(t['mus'])} MU slots, {args.draws} draws per slot")
        print(f"  the policy's choice is the worse one at the mean:      {100 * t['wrong_mean'] / t['mus']:.2f} % of MUs")
        print(f"  ... and the worse one under the training draws:        {100 * t['wrong_draws'] / t['mus']:.2f} %")
        print(f"  wrong at the mean but right under the draws:           {100 * t['sure_wrong_mean'] / t['mus']:.2f} %")
        print(f"  the sign of d differs between the mean and the draws:  {100 * t['signs_differ'] / t['mus']:.2f} %")
        print(f"  disagrees with the reference:                          {100 * t['ref_disagree'] / t['mus']:.2f} %; of "
              f"these, wrong at the mean {100 * t['ref_disagree_wrong_mean'] / max(t['ref_disagree'], 1):.0f} %, "
              f"wrong under the draws {100 * t['ref_disagree_wrong_draws'] / max(t['ref_disagree'], 1):.0f} %")
        print(f"  flipping each MU wrong at the mean, one at a time:     {100 * t['saving'] / t['mu_cost']:.3f} % of the "
              "MU cost (first order)")
        print(f"  the best single flip of each UAV:                      {100 * t['best_single'] / t['mu_cost']:.3f} % (stepped: "
              f"{100 * t['best_single_stepped'] / t['mu_cost']:.3f} %)")
        print(f"  greedy single flips to a local optimum (alpha_polish): {100 * t['polish_stepped'] / t['mu_cost']:.3f} %, "
              f"flipping {100 * t['polish_flips'] / t['mus']:.2f} % of the MUs")
        print(f"  flipping them all at once:                             {100 * t['joint_saving'] / t['mu_cost']:.3f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
