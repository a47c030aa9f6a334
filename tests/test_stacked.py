"""train.kernels=stacked: the per-MU agents as one network with a model axis compute what ``fast`` computes."""
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.utils import obs_as_tensor

from agents.coordinator import Coordinator, latest_checkpoint
from agents.safe_io import read_policy_weights
from agents.stacked import StackedGroup, stackable_groups

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_coordinator import assert_same_parameters, parameters, tiny  # noqa: E402

torch.set_num_threads(1)

PER_MU = ["w_ul", "w_dl", "power", "alpha"]
SLOT = "reward.alpha_credit=slot"  # α in the stacked group (under per-MU credit it has its own update)
VARIANTS = {"bernoulli alpha": [], "set head": ["train.pooling=mean"], "all gaussian": ["compute.delay_model=parallel"]}


def filled(*extra):
    """A ``fast`` coordinator whose rollout buffers are full (one rollout ticked, no update yet)."""
    c = Coordinator(tiny(*extra))
    torch.manual_seed(3)
    for _ in range(c.n_steps):
        c.tick()
    return c


def group_of(c):
    names = stackable_groups(c.models)
    assert names == [PER_MU]
    return StackedGroup([c.models[n] for n in PER_MU])


def random_batch(c, rows=10, seed=0):
    """Observations with some padded slots (and one row without any MU) and actions of every model."""
    rng = np.random.default_rng(seed)
    space = c.obs_space
    obs = {k: rng.uniform(-1, 1, (rows, *s.shape)).astype(np.float32) for k, s in space.spaces.items()}
    obs["mu_mask"] = (rng.random((rows, *space["mu_mask"].shape)) < 0.6).astype(np.float32)
    obs["mu_mask"][0] = 0.0
    obs = obs_as_tensor(obs, "cpu")
    actions = []
    for name in PER_MU:
        with torch.no_grad():
            actions.append(c.models[name].policy(obs)[0].float())
    return obs, actions


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_log_probs_entropies_and_values_equal_fast(variant):
    c = Coordinator(tiny(*VARIANTS[variant]))
    group = group_of(c)
    obs, actions = random_batch(c)
    values, log_prob, entropy = group.evaluate_actions(obs, torch.stack(actions))
    for i, name in enumerate(PER_MU):
        v, lp, ent = c.models[name].policy.evaluate_actions(obs, actions[i])
        torch.testing.assert_close(values[i], v.flatten(), rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(log_prob[i], lp, rtol=1e-5, atol=1e-5)
        torch.testing.assert_close(entropy[i], ent.expand_as(entropy[i]) if ent.dim() else ent, rtol=1e-5, atol=1e-5)
    # a different model's weights give a different function (the comparison can fail)
    other = c.models["w_ul"].policy.evaluate_actions(obs, actions[1])[0].flatten()
    assert not torch.allclose(values[1], other, atol=1e-3)


@pytest.mark.parametrize("variant", ["bernoulli alpha", "set head"])
def test_gradients_equal_fast(variant):
    """Each model's loss its own, summed: model i's slice of the stacked gradient is model i's gradient."""
    c = Coordinator(tiny(*VARIANTS[variant]))
    group = group_of(c)
    obs, actions = random_batch(c, seed=1)
    weights = torch.randn(len(PER_MU), 10, generator=torch.Generator().manual_seed(0))

    def loss(values, log_prob, entropy, w):
        return (values ** 2).mean() - (w * log_prob).mean() - 0.01 * entropy.mean()

    values, log_prob, entropy = group.evaluate_actions(obs, torch.stack(actions))
    sum(loss(values[i], log_prob[i], entropy[i], weights[i]) for i in range(len(PER_MU))).backward()
    for i, name in enumerate(PER_MU):
        policy = c.models[name].policy
        policy.zero_grad()
        v, lp, ent = policy.evaluate_actions(obs, actions[i])
        loss(v.flatten(), lp, ent if ent is not None else -lp, weights[i]).backward()
        for pname, param in policy.named_parameters():
            if pname == "log_std":  # the models' own parameter, in both computations: test_log_std_gradients_equal_fast
                continue
            torch.testing.assert_close(group.params[pname].grad[i], param.grad, rtol=1e-4, atol=1e-6, msg=f"{name}.{pname}")
    assert any(group.params[p].grad.abs().max() > 0 for p in group.names)


def test_log_std_gradients_equal_fast():
    c = Coordinator(tiny())
    group = group_of(c)
    obs, actions = random_batch(c, seed=2)
    _, log_prob, entropy = group.evaluate_actions(obs, torch.stack(actions))
    (log_prob[:3].mean(dim=1) + entropy[:3].mean(dim=1)).sum().backward()
    stacked = [c.models[n].policy.log_std.grad.clone() for n in PER_MU[:3]]
    for i, name in enumerate(PER_MU[:3]):
        policy = c.models[name].policy
        policy.zero_grad()
        _, lp, ent = policy.evaluate_actions(obs, actions[i])
        (lp.mean() + ent.mean()).backward()
        torch.testing.assert_close(stacked[i], policy.log_std.grad, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("extra", [["train.n_epochs=1", "train.batch_size=12"], []],
                         ids=["one adam step", "one update, 3 epochs x 2 minibatches"])
def test_ppo_update_equals_fast(extra):
    """The same buffers and minibatch orders: PPO.train of each model and the stacked update give the same
    weights and Adam state; the move agent (not stacked) the very same bits."""
    fast = filled(*extra)
    stacked = Coordinator(tiny("train.kernels=stacked", *extra))
    stacked.load_state_dict(fast.state_dict())
    before = parameters(fast)
    for c in (fast, stacked):
        np.random.seed(11)
        c._update(36)
    stacked.sync_models()
    after_fast, after_stacked = parameters(fast), parameters(stacked)
    moved = 0
    for key in after_fast:
        if key.startswith("move."):
            assert torch.equal(after_fast[key], after_stacked[key]), key
        else:
            torch.testing.assert_close(after_stacked[key], after_fast[key], rtol=0, atol=2e-6, msg=key)
            moved += not torch.equal(before[key], after_fast[key])
    assert moved > 20  # the update changed the weights: the comparison means something
    for name in PER_MU:
        a, b = fast.models[name].policy.optimizer.state_dict(), stacked.models[name].policy.optimizer.state_dict()
        for pid, state in a["state"].items():
            assert float(state["step"]) == float(b["state"][pid]["step"])
            torch.testing.assert_close(b["state"][pid]["exp_avg"], state["exp_avg"], rtol=1e-4, atol=1e-7)


def test_rollout_samples_in_model_order():
    """One stacked forward per tick, sampled model after model: the same draws from torch's RNG as ``fast``."""
    fast, stacked = Coordinator(tiny()), Coordinator(tiny("train.kernels=stacked"))
    for c in (fast, stacked):
        torch.manual_seed(5)
        c._out = c.act(c._raw_obs)
    for name in fast.models:
        for a, b in zip(fast._out[1][name], stacked._out[1][name]):
            np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-5, atol=1e-5)
    assert torch.rand(1).item() != 0  # both consumed the RNG alike: compare the next draw
    torch.manual_seed(5)
    fast.act(fast._raw_obs)
    after_fast = torch.rand(3)
    torch.manual_seed(5)
    stacked.act(stacked._raw_obs)
    assert torch.equal(torch.rand(3), after_fast)


def test_stacked_runs_are_deterministic_whatever_the_workers():
    a, b = Coordinator(tiny("train.kernels=stacked")), Coordinator(tiny("train.kernels=stacked"), workers=2)
    a.learn(), b.learn()
    assert_same_parameters(parameters(a), parameters(b))
    assert [r["utility"] for r in a.history] == [r["utility"] for r in b.history]
    b.close()
    c = Coordinator(tiny("train.kernels=stacked", "seed=1"))
    c.learn()
    assert not torch.equal(parameters(a)["w_ul.value_net.weight"], parameters(c)["w_ul.value_net.weight"])


def test_stacked_resume_is_bit_identical(tmp_path):
    straight = Coordinator(tiny("train.kernels=stacked"))
    straight.learn()
    interrupted = Coordinator(tiny("train.kernels=stacked"))

    def stop_after_first_update(coordinator):
        if coordinator.num_timesteps == 18:  # after 3 ticks: past the first update, mid-rollout
            coordinator.request_stop()

    assert interrupted.learn(on_tick=stop_after_first_update, checkpoint_dir=tmp_path) is False
    resumed = Coordinator.from_checkpoint(latest_checkpoint(tmp_path))
    assert resumed.cfg.train.kernels == "stacked" and resumed.groups
    assert resumed.learn() is True
    assert_same_parameters(parameters(straight), parameters(resumed))
    assert [r["utility"] for r in resumed.history] == [r["utility"] for r in straight.history]


def test_weights_are_synced_before_saving_and_zips_load(tmp_path):
    c = Coordinator(tiny("train.kernels=stacked", SLOT))
    group = c.groups[0][1]
    c.learn()
    for i, name in enumerate(PER_MU):  # synced at the end of learn
        assert torch.equal(c.models[name].policy.state_dict()["value_net.weight"], group.params["value_net.weight"][i])
    stale = {name: c.models[name].policy.state_dict()["value_net.weight"].clone() for name in PER_MU}
    for _ in range(c.n_steps):
        c.tick()
    c._update(96)  # one more update, of the stacked weights only
    paths = c.save_models(tmp_path)
    for i, name in enumerate(PER_MU):
        expected = group.params["value_net.weight"][i].detach()
        assert not torch.equal(expected, stale[name])
        assert torch.equal(c.models[name].policy.state_dict()["value_net.weight"], expected)
        path = tmp_path / f"{name}.zip"
        assert path in paths
        assert torch.equal(read_policy_weights(path)["value_net.weight"], expected)
        loaded = PPO.load(path, device="cpu")
        assert torch.equal(loaded.policy.state_dict()["value_net.weight"], expected)
        assert loaded.policy.features_extractor.kernels == "fast"


def test_only_per_mu_agents_of_one_architecture_are_stacked():
    assert Coordinator(tiny("train.kernels=stacked", "train.algo=rmappo_opt")).groups == []  # one per-MU agent
    assert Coordinator(tiny("train.kernels=stacked", "train.head=mlp")).groups == []
    names = [n for n, _ in Coordinator(tiny("train.kernels=stacked", "train.algo=fairness_w", SLOT)).groups]
    assert names == [["power", "alpha"]]
    assert Coordinator(tiny("train.kernels=stacked", "train.algo=fairness_w")).groups == []  # α: its own update
    assert Coordinator(tiny("train.kernels=fast")).groups == []
    with pytest.raises(ValueError, match="two or more"):
        StackedGroup([Coordinator(tiny()).models["w_ul"]])


def test_train_cli_logs_the_same_scalars_and_the_run_evaluates(tmp_path):
    """A stacked run writes every TensorBoard scalar a fast run writes; its folder loads with the safe loader."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from agents.evaluation import load_run
    from test_train_cli import TINY, train

    tags = {}
    for kernels in ("fast", "stacked"):
        run = tmp_path / kernels
        assert train.main(TINY + ["--set", f"train.kernels={kernels}", "--run-dir", str(run)]) == 0
        for agent in ("w_ul", "alpha", "move"):
            events = EventAccumulator(str(run / "tb" / agent))
            events.Reload()
            tags[kernels, agent] = set(events.Tags()["scalars"])
    for agent in ("w_ul", "alpha", "move"):
        assert tags["stacked", agent] == tags["fast", agent]
    assert {"train/approx_kl", "train/clip_fraction", "train/loss", "train/std", "train/learning_rate"} <= tags["stacked", "w_ul"]
    cfg, agents = load_run(tmp_path / "stacked")
    assert cfg.train.kernels == "stacked" and len(agents) == 5
