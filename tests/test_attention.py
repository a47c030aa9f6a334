"""Tests for agents.attention.MuAttentionExtractor."""


import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces


from agents.attention import MuAttentionExtractor

torch.set_num_threads(1)

M, F_MU, F_UAV = 5, 6, 7
E, U = 16, 8


def make_space(m=M, f_mu=F_MU, f_uav=F_UAV):
    return spaces.Dict(
        {
            "uav": spaces.Box(-np.inf, np.inf, shape=(f_uav,), dtype=np.float32),
            "mus": spaces.Box(-np.inf, np.inf, shape=(m, f_mu), dtype=np.float32),
            "mu_mask": spaces.Box(0.0, 1.0, shape=(m,), dtype=np.float32),
        }
    )


@pytest.fixture(params=["fast", "reference"])
def kernels(request):
    """Both implementations of the attention block must pass every property test."""
    return request.param


def make_ext(pooling, **kw):
    torch.manual_seed(0)
    kw = {"embed_dim": E, "num_heads": 4, "uav_embed_dim": U, **kw}
    return MuAttentionExtractor(make_space(), pooling=pooling, **kw)


def make_obs(b=4, counts=(3, 5, 1, 2), seed=0):
    g = torch.Generator().manual_seed(seed)
    mask = torch.zeros(b, M)
    for i, c in enumerate(counts):
        mask[i, :c] = 1.0
    mus = torch.randn(b, M, F_MU, generator=g) * mask.unsqueeze(-1)
    uav = torch.randn(b, F_UAV, generator=g)
    return {"uav": uav, "mus": mus, "mu_mask": mask}


@pytest.mark.parametrize("pooling,dim", [("concat", M * E + U), ("mean", E + U)])
def test_shape_and_features_dim(pooling, dim):
    ext = make_ext(pooling)
    assert ext.features_dim == dim
    out = ext(make_obs())
    assert out.shape == (4, dim)
    assert torch.isfinite(out).all()


@pytest.mark.parametrize("pooling", ["concat", "mean"])
@pytest.mark.parametrize("train", [True, False])
def test_padded_garbage_ignored(pooling, train, kernels):
    ext = make_ext(pooling, kernels=kernels).train(train)
    obs = make_obs()
    garbage = dict(obs)
    pad = (obs["mu_mask"] < 0.5).unsqueeze(-1)
    junk = torch.randn(obs["mus"].shape) * 1e3
    garbage["mus"] = torch.where(pad, junk, obs["mus"])
    garbage["mus"][1:, -1] = torch.where(pad[1:, -1], torch.tensor(float("nan")), garbage["mus"][1:, -1])
    with torch.no_grad():
        a, b = ext(obs), ext(garbage)
    assert torch.isfinite(b).all()
    torch.testing.assert_close(a, b, atol=1e-6, rtol=0)
    if pooling == "concat":  # padded slots exactly zero
        slots = b[:, : M * E].reshape(4, M, E)
        assert (slots[pad.expand(-1, -1, E)] == 0).all()


@pytest.mark.parametrize("pooling", ["concat", "mean"])
@pytest.mark.parametrize("train", [True, False])
def test_permutation(pooling, train, kernels):
    ext = make_ext(pooling, kernels=kernels).train(train)
    # scattered mask so that the permutation mixes present and padded slots
    mask = torch.tensor([[1, 0, 1, 1, 0], [1, 1, 1, 1, 1], [0, 0, 0, 1, 0]], dtype=torch.float32)
    g = torch.Generator().manual_seed(1)
    obs = {"uav": torch.randn(3, F_UAV, generator=g), "mus": torch.randn(3, M, F_MU, generator=g), "mu_mask": mask}
    perm = torch.tensor([3, 0, 4, 2, 1])
    pobs = {"uav": obs["uav"], "mus": obs["mus"][:, perm], "mu_mask": mask[:, perm]}
    with torch.no_grad():
        a, b = ext(obs), ext(pobs)
    if pooling == "mean":
        torch.testing.assert_close(a, b, atol=1e-5, rtol=0)
    else:
        sa, sb = a[:, : M * E].reshape(3, M, E), b[:, : M * E].reshape(3, M, E)
        torch.testing.assert_close(sa[:, perm], sb, atol=1e-5, rtol=0)
        torch.testing.assert_close(a[:, M * E :], b[:, M * E :], atol=1e-6, rtol=0)


@pytest.mark.parametrize("pooling", ["concat", "mean"])
@pytest.mark.parametrize("num_layers", [1, 2])
def test_empty_set_finite(pooling, num_layers, kernels):
    ext = make_ext(pooling, num_layers=num_layers, kernels=kernels)
    obs = make_obs(counts=(0, 3, 0, 5))
    obs["mus"][0] = torch.randn(M, F_MU)  # garbage in an all-padded row
    ext.eval()
    with torch.no_grad():
        out = ext(obs)
    assert torch.isfinite(out).all()
    assert (out[0, :-U] == 0).all() and (out[2, :-U] == 0).all()
    all_empty = make_obs(counts=(0, 0, 0, 0))
    with torch.no_grad():
        assert torch.isfinite(ext(all_empty)).all()
    assert torch.isfinite(ext(all_empty)).all()  # eval, grad enabled
    ext.train()
    out = ext(obs)
    assert torch.isfinite(out).all()
    out.sum().backward()
    for name, p in ext.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all(), name
    ext.zero_grad()
    ext(all_empty).sum().backward()
    for name, p in ext.named_parameters():
        assert p.grad is None or torch.isfinite(p.grad).all(), name


@pytest.mark.parametrize("pooling", ["concat", "mean"])
@pytest.mark.parametrize("num_layers", [1, 2])
def test_gradients_reach_every_parameter(pooling, num_layers, kernels):
    ext = make_ext(pooling, num_layers=num_layers, kernels=kernels).train()
    obs = make_obs()
    mus = obs["mus"].clone().requires_grad_(True)
    obs["mus"] = mus
    out = ext(obs)
    (out * torch.randn_like(out)).sum().backward()
    for name, p in ext.named_parameters():
        assert p.grad is not None, name
        assert torch.isfinite(p.grad).all(), name
        assert p.grad.abs().sum() > 0, name
    present = (obs["mu_mask"] > 0.5).unsqueeze(-1)
    assert mus.grad[present.expand_as(mus)].abs().sum() > 0
    assert (mus.grad[~present.expand_as(mus)] == 0).all()


@pytest.mark.parametrize(
    "space,match",
    [
        (spaces.Box(0, 1, shape=(3,)), "Dict"),
        (spaces.Dict({"uav": spaces.Box(0, 1, (3,)), "mus": spaces.Box(0, 1, (M, F_MU))}), "mu_mask"),
        (spaces.Dict({**make_space().spaces, "extra": spaces.Box(0, 1, (1,))}), "extra"),
        (spaces.Dict({**make_space().spaces, "mus": spaces.Box(0, 1, (M * F_MU,))}), r"'mus' of shape \(M, F\)"),
        (spaces.Dict({**make_space().spaces, "mu_mask": spaces.Box(0, 1, (M + 1,))}), r"'mu_mask' of shape \(5,\)"),
        (spaces.Dict({**make_space().spaces, "uav": spaces.Box(0, 1, (2, 2))}), r"'uav' of shape"),
        (spaces.Dict({**make_space().spaces, "mu_mask": spaces.MultiBinary(M)}), "Box"),
    ],
)
def test_invalid_space(space, match):
    with pytest.raises(ValueError, match=match) as ei:
        MuAttentionExtractor(space)
    assert "thz_uav" in str(ei.value) or "MultiInputPolicy" in str(ei.value)


@pytest.mark.parametrize("pooling", ["concat", "mean"])
@pytest.mark.parametrize("num_layers", [1, 2])
def test_fast_kernels_compute_the_reference_function(pooling, num_layers):
    """Same parameters (either loads the other's state dict), the same outputs and gradients to float32
    rounding, empty and garbage-padded rows included."""
    fast = make_ext(pooling, num_layers=num_layers, kernels="fast")
    reference = make_ext(pooling, num_layers=num_layers, kernels="reference")
    assert fast.state_dict().keys() == reference.state_dict().keys()
    for a, b in zip(fast.state_dict().values(), reference.state_dict().values()):
        assert torch.equal(a, b)  # the same initialisation from the same seed
    obs = make_obs(counts=(0, 5, 1, 3))
    obs["mus"][0] = torch.randn(M, F_MU) * 1e3
    outs = []
    for ext in (fast, reference):
        out = ext(obs)
        (out * torch.linspace(-1, 1, out.shape[1])).sum().backward()
        outs.append((out.detach(), {n: p.grad.clone() for n, p in ext.named_parameters()}))
    torch.testing.assert_close(outs[0][0], outs[1][0], rtol=1e-5, atol=1e-6)
    for name in outs[0][1]:
        torch.testing.assert_close(outs[0][1][name], outs[1][1][name], rtol=1e-4, atol=1e-5, msg=name)


@pytest.mark.parametrize(
    "kw,match",
    [
        ({"embed_dim": 10, "num_heads": 4}, "divisible by num_heads"),
        ({"pooling": "max"}, "unknown pooling"),
        ({"embed_dim": 0}, "embed_dim must be a positive int"),
        ({"num_layers": 0}, "num_layers"),
        ({"uav_embed_dim": 2.5}, "uav_embed_dim"),
        ({"kernels": "cuda"}, "unknown kernels"),
    ],
)
def test_bad_kwargs(kw, match):
    with pytest.raises(ValueError, match=match):
        MuAttentionExtractor(make_space(), **kw)


class ToyMuEnv(gym.Env):
    """Minimal env with the UAV Dict observation space and a variable MU count."""

    def __init__(self):
        self.observation_space = make_space()
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._t = 0

    def _obs(self):
        n = int(self.np_random.integers(0, M + 1))  # includes the empty set
        mask = np.zeros(M, dtype=np.float32)
        mask[:n] = 1.0
        mus = self.np_random.normal(size=(M, F_MU)).astype(np.float32) * mask[:, None]
        uav = self.np_random.normal(size=F_UAV).astype(np.float32)
        return {"uav": uav, "mus": mus, "mu_mask": mask}

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self._t = 0
        return self._obs(), {}

    def step(self, action):
        self._t += 1
        return self._obs(), float(-np.sum(np.square(action))), self._t >= 10, False, {}


@pytest.mark.parametrize("pooling", ["concat", "mean"])
def test_ppo_end_to_end(pooling):
    from stable_baselines3 import PPO

    model = PPO(
        "MultiInputPolicy",
        ToyMuEnv(),
        n_steps=32,
        batch_size=16,
        n_epochs=2,
        seed=0,
        device="cpu",
        policy_kwargs=dict(
            features_extractor_class=MuAttentionExtractor,
            features_extractor_kwargs=dict(pooling=pooling, embed_dim=16, num_heads=2, uav_embed_dim=8),
        ),
    )
    assert isinstance(model.policy.features_extractor, MuAttentionExtractor)
    model.learn(64)
    obs, _ = ToyMuEnv().reset(seed=3)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (2,) and np.isfinite(action).all()


def test_per_mu_head_is_permutation_equivariant_and_loads():
    """Permuting the MU slots permutes the per-MU head's action means (the same MLP for every slot)."""
    import numpy as np
    from stable_baselines3 import PPO

    from agents.attention import MuAttentionExtractor, PerMuLinear, per_mu_policy_class
    from agents.sb3_bridge import SpacesOnlyVecEnv

    M, F = 5, 5
    obs_space = spaces.Dict({"uav": spaces.Box(-1, 1, (4,), dtype=np.float32),
                             "mus": spaces.Box(-2, 2, (M, F), dtype=np.float32),
                             "mu_mask": spaces.Box(0, 1, (M,), dtype=np.float32)})
    for action_space in (spaces.MultiBinary(M), spaces.Box(-1, 1, (M,), dtype=np.float32)):
        env = SpacesOnlyVecEnv(2, obs_space, action_space)
        model = PPO(per_mu_policy_class(), env, n_steps=8, batch_size=8, seed=0, device="cpu",
                    policy_kwargs=dict(net_arch=dict(pi=[16, 16], vf=[32]), features_extractor_class=MuAttentionExtractor,
                                       features_extractor_kwargs=dict(embed_dim=8, num_heads=2)))
        assert isinstance(model.policy.action_net, PerMuLinear)
        assert any(p is model.policy.action_net.linear.weight for g in model.policy.optimizer.param_groups for p in g["params"])
        rng = np.random.default_rng(0)
        obs = {"uav": rng.uniform(-1, 1, (3, 4)).astype(np.float32), "mus": rng.uniform(-1, 1, (3, M, F)).astype(np.float32),
               "mu_mask": np.ones((3, M), dtype=np.float32)}
        perm = np.array([3, 0, 4, 1, 2])
        permuted = {**obs, "mus": obs["mus"][:, perm]}
        with torch.no_grad():
            def logits(o):
                t = {k: torch.as_tensor(v) for k, v in o.items()}
                return model.policy.action_net(model.policy.mlp_extractor.forward_actor(model.policy.extract_features(t))).numpy()
            np.testing.assert_allclose(logits(permuted), logits(obs)[:, perm], rtol=1e-5, atol=1e-6)


def test_set_head_is_equivariant_and_has_no_weight_tied_to_m():
    """``pooling=mean`` with the per-MU head (the dynamic preset's): permuting the slots permutes the actions,
    the value is permutation invariant, and a model built for M = 5 slots loads into one for M = 7."""
    import numpy as np
    from stable_baselines3 import PPO

    from agents.attention import MuAttentionExtractor, per_mu_policy_class
    from agents.sb3_bridge import SpacesOnlyVecEnv

    def build(m, action_space):
        obs_space = spaces.Dict({"uav": spaces.Box(-1, 1, (4,), dtype=np.float32),
                                 "mus": spaces.Box(-2, 2, (m, 5), dtype=np.float32),
                                 "mu_mask": spaces.Box(0, 1, (m,), dtype=np.float32)})
        return PPO(per_mu_policy_class(), SpacesOnlyVecEnv(2, obs_space, action_space(m)), n_steps=8, batch_size=8,
                   seed=0, device="cpu",
                   policy_kwargs=dict(net_arch=dict(pi=[16, 16], vf=[32]), features_extractor_class=MuAttentionExtractor,
                                      features_extractor_kwargs=dict(embed_dim=8, num_heads=2, pooling="mean",
                                                                     keep_slots=True)))

    for action_space in (spaces.MultiBinary, lambda m: spaces.Box(-1, 1, (m,), dtype=np.float32)):
        small, large = build(5, action_space), build(7, action_space)
        assert small.policy.mlp_extractor.pooled
        large.policy.load_state_dict(small.policy.state_dict())  # every parameter has the same shape
        rng = np.random.default_rng(1)
        obs = {"uav": rng.uniform(-1, 1, (3, 4)).astype(np.float32), "mus": rng.uniform(-1, 1, (3, 5, 5)).astype(np.float32),
               "mu_mask": np.array([[1, 1, 1, 1, 1], [1, 0, 1, 1, 0], [0, 0, 0, 0, 0]], dtype=np.float32)}
        perm = np.array([3, 0, 4, 1, 2])
        permuted = {**obs, "mus": obs["mus"][:, perm], "mu_mask": obs["mu_mask"][:, perm]}
        padded = {"uav": obs["uav"], "mus": np.concatenate([obs["mus"], np.zeros((3, 2, 5), np.float32)], axis=1),
                  "mu_mask": np.concatenate([obs["mu_mask"], np.zeros((3, 2), np.float32)], axis=1)}

        def outputs(model, o):
            t = {k: torch.as_tensor(v) for k, v in o.items()}
            with torch.no_grad():
                features = model.policy.extract_features(t)
                logits = model.policy.action_net(model.policy.mlp_extractor.forward_actor(features)).numpy()
                value = model.policy.value_net(model.policy.mlp_extractor.forward_critic(features)).numpy()
            return logits, value

        logits, value = outputs(small, obs)
        logits_p, value_p = outputs(small, permuted)
        np.testing.assert_allclose(logits_p, logits[:, perm], rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(value_p, value, rtol=1e-5, atol=1e-6)
        logits_l, value_l = outputs(large, padded)  # two more empty slots change nothing on the present ones
        np.testing.assert_allclose(logits_l[:, :5], logits, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(value_l, value, rtol=1e-5, atol=1e-6)
        if isinstance(small.action_space, spaces.Box):
            assert tuple(small.policy.log_std.shape) == (1,)
