"""The paper's networks: shapes, parameter counts, normalisation, seeding, search subsets."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from piars.errors import ConfigError
from piars.nets.encoder import CameraCNN, Encoder, NormalizerBuffers
from piars.nets.head import PolicyHead
from piars.nets.policy import VisualPolicyConfig as Cfg
from piars.nets.policy import build_policy, make_visual_policy
from piars.normalization import ObservationNormalizer

H, W = 24, 32
# Table I of the paper, per leg (x, y, z foothold) x 4, swing height x 4, CoM height, roll,
# pitch, twist: 20 dims with asymmetric bounds.
TABLE_LOW = np.array([-0.05, -0.05, -0.03] * 4 + [0.05] * 4 + [0.42, -0.1, -0.2, -0.2])
TABLE_HIGH = np.array([0.1, 0.05, 0.03] * 4 + [0.1] * 4 + [0.47, 0.1, 0.2, 0.2])


def spaces(proprio=48, cameras=("depth_front", "depth_rear"), channels=None, goal=False,
           action_dim=20):
    shape = (H, W) if channels is None else (channels, H, W)
    obs = {key: gym.spaces.Box(0.0, 10.0, shape, np.float32) for key in cameras}
    obs["proprio"] = gym.spaces.Box(-np.inf, np.inf, (proprio,), np.float32)
    if goal:
        obs["goal"] = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
    return gym.spaces.Dict(obs), gym.spaces.Box(-1.0, 1.0, (action_dim,), np.float32)


def random_obs(space, batch, seed=0):
    rng = np.random.default_rng(seed)
    return {key: rng.uniform(0.0, 3.0, (batch, *s.shape)).astype(np.float32)
            for key, s in space.spaces.items()}


def make(seed=0, init="torch", **kw):
    # PyTorch's initialisation by default here: the "scaled" one starts with a constant action.
    obs_space, act_space = spaces(**kw)
    return build_policy(Cfg(init=init), obs_space, act_space, torch.Generator().manual_seed(seed))


def cnn_count(channels=1):
    conv1 = channels * 9 * 8 + 8
    conv2 = 8 * 9 * 8 + 8
    flat = 8 * (H - 4) * (W - 4)  # two valid 3x3 convolutions: 20 x 28 x 8 = 4480
    return conv1 + conv2 + flat * 64 + 64


def test_parameter_counts_match_the_paper_architecture():
    # measurements.md: "about 607k, 573k of them in the two 4480x64 linear layers". That figure
    # is the proprio state without the previous action (28-d); ours has 48 (with it).
    for proprio, expected_total in ((28, 607_780), (48, 611_620)):
        policy = make(proprio=proprio)
        counts = policy.parameter_counts()
        projection = (128 + proprio) * 128 + 128
        head = (128 + proprio) * 64 + 64 + 64 * 32 + 32 + 32 * 20 + 20
        assert counts["encoder.cnn.depth_front"] == counts["encoder.cnn.depth_rear"] == cnn_count()
        assert counts["encoder.projection"] == projection
        assert counts["head"] == head
        assert counts["total"] == 2 * cnn_count() + projection + head == expected_total
    big = [p.numel() for n, p in policy.named_parameters() if n.endswith("linear.weight")]
    assert big == [4480 * 64, 4480 * 64] and sum(big) == 573_440


def test_frame_stacking_changes_only_the_first_convolution():
    counts = make(channels=3).parameter_counts()
    assert counts["encoder.cnn.depth_front"] == cnn_count(3) == cnn_count(1) + 2 * 9 * 8


def test_forward_shapes_bounds_and_unbatched_act():
    obs_space, _ = spaces()
    act_space = gym.spaces.Box(TABLE_LOW.astype(np.float32), TABLE_HIGH.astype(np.float32))
    policy = build_policy(Cfg(init="torch"), obs_space, act_space,
                          torch.Generator().manual_seed(1))
    batch = random_obs(obs_space, 7)
    with torch.no_grad():
        action = policy(batch).numpy()
    assert action.shape == (7, 20)
    assert np.all(action >= TABLE_LOW - 1e-6) and np.all(action <= TABLE_HIGH + 1e-6)
    single = policy.act({key: value[3] for key, value in batch.items()})
    np.testing.assert_allclose(single, action[3], rtol=1e-5, atol=1e-6)


def test_head_rescales_tanh_output_to_the_bounds():
    head = PolicyHead(5, TABLE_LOW, TABLE_HIGH)
    last = head.mlp[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.zero_()
        np.testing.assert_allclose(head(torch.randn(3, 5)).numpy()[0],
                                   (TABLE_LOW + TABLE_HIGH) / 2, rtol=1e-6, atol=1e-7)
        last.bias.fill_(50.0)  # saturates the tanh: the upper bound
        np.testing.assert_allclose(head(torch.randn(3, 5)).numpy()[0], TABLE_HIGH, rtol=1e-6)
        last.bias.fill_(-50.0)
        np.testing.assert_allclose(head(torch.randn(3, 5)).numpy()[0], TABLE_LOW, rtol=1e-6)
    with pytest.raises(ConfigError):
        PolicyHead(5, [1.0, 0.0], [0.0, 1.0])


def test_the_two_cnns_are_independent():
    policy = make()
    cnns = policy.encoder.cnns
    front, rear = cnns["depth_front"].linear.weight, cnns["depth_rear"].linear.weight
    assert front.data_ptr() != rear.data_ptr()
    assert not torch.equal(front, rear)
    obs_space, _ = spaces()
    batch = random_obs(obs_space, 4)
    enc = policy.encoder
    with torch.no_grad():
        base = enc.vision_features(enc.prepare(batch))
        changed = dict(batch, depth_front=batch["depth_front"] + 1.0)
        moved = enc.vision_features(enc.prepare(changed))
    assert not torch.allclose(base[:, :64], moved[:, :64])
    torch.testing.assert_close(base[:, 64:], moved[:, 64:])  # rear features untouched


def test_missing_cameras_make_phi_a_projection_of_proprio():
    policy = make(cameras=(), proprio=48)
    assert policy.encoder.camera_keys == ()
    assert policy.parameter_counts()["encoder"] == 48 * 128 + 128
    action = policy.act({"proprio": np.ones(48, np.float32)})
    assert action.shape == (20,)
    assert policy.encoder.future_dim == 48


def test_goal_is_concatenated_with_proprio():
    policy = make(goal=True)
    assert policy.encoder.projection.in_features == 128 + 48 + 2
    obs_space, _ = spaces(goal=True)
    batch = random_obs(obs_space, 2)
    with torch.no_grad():
        a = policy.encoder(batch)
        b = policy.encoder(dict(batch, goal=batch["goal"] + 5.0))
    assert not torch.allclose(a, b)
    with pytest.raises(ConfigError, match="goal"):
        policy({k: v for k, v in batch.items() if k != "goal"})


def test_flat_box_observation_is_proprio():
    policy = build_policy(Cfg(), gym.spaces.Box(-1, 1, (11,)), gym.spaces.Box(-1, 1, (3,)),
                          torch.Generator().manual_seed(0))
    assert policy.act(np.zeros(11, np.float32)).shape == (3,)
    with torch.no_grad():
        assert policy(torch.zeros(4, 11)).shape == (4, 3)


def test_normalizer_merging_is_order_independent_and_normalises():
    rng = np.random.default_rng(3)
    data = rng.normal(2.0, 3.0, (1000, 5))
    whole = NormalizerBuffers({"x": (5,)}, clip=None)
    whole.update({"x": data})
    parts = NormalizerBuffers({"x": (5,)}, clip=None)
    for chunk in np.array_split(data, 7):
        parts.update({"x": chunk})
    torch.testing.assert_close(whole.stats["x"].mean, parts.stats["x"].mean)
    torch.testing.assert_close(whole.stats["x"].m2, parts.stats["x"].m2)
    np.testing.assert_allclose(whole.stats["x"].mean.numpy(), data.mean(0), rtol=1e-10)
    np.testing.assert_allclose(whole.std("x").numpy(), data.std(0, ddof=1), rtol=1e-10)
    out = whole.normalize("x", torch.as_tensor(data, dtype=torch.float32)).numpy()
    np.testing.assert_allclose(out.mean(0), 0.0, atol=1e-5)
    np.testing.assert_allclose(out.std(0, ddof=1), 1.0, atol=1e-4)
    clipped = NormalizerBuffers({"x": (1,)}, clip=2.0)
    assert float(clipped.normalize("x", torch.tensor([[100.0]]))) == 2.0
    # A constant element is divided by min_std, not by zero.
    const = NormalizerBuffers({"x": (1,)}, clip=None, min_std=0.5)
    const.update({"x": np.ones((10, 1))})
    assert float(const.normalize("x", torch.tensor([[2.0]]))) == pytest.approx(2.0)


def test_state_dict_carries_parameters_and_normaliser():
    obs_space, _ = spaces()
    policy = make(seed=0)
    batch = random_obs(obs_space, 64, seed=4)
    policy.encoder.normalizer.update(batch)
    state = policy.state_dict()
    assert "encoder.normalizer.stats.depth_front.mean" in state
    other = make(seed=1)
    with torch.no_grad():
        assert not torch.allclose(other(batch), policy(batch))
        other.load_state_dict(state)
        torch.testing.assert_close(other(batch), policy(batch))


def test_seeded_construction_leaves_the_global_generator_alone():
    before = torch.random.get_rng_state()
    for init in ("torch", "scaled"):
        a, b, c = make(seed=5, init=init), make(seed=5, init=init), make(seed=6, init=init)
        assert torch.equal(torch.random.get_rng_state(), before)
        for (name, pa), (_, pb), (_, pc) in zip(a.named_parameters(), b.named_parameters(),
                                                c.named_parameters(), strict=True):
            assert torch.equal(pa, pb), name
            if pa.abs().sum() > 0:  # zero biases and the zero output layer match anyway
                assert not torch.equal(pa, pc), name


def test_search_subsets():
    policy = make()
    head = policy.searched_parameter_names("head")
    everything = policy.searched_parameter_names("all")
    assert head and all(name.startswith("head.") for name in head)
    assert set(head) < set(everything)
    assert sum(dict(policy.named_parameters())[n].numel() for n in head) == 14_068
    assert not any("normalizer" in name for name in everything)  # buffers are not searched
    with pytest.raises(ConfigError, match="search subset"):
        policy.searched_parameter_names("encoder-only")


def test_bad_input_raises_config_error():
    with pytest.raises(ConfigError, match="policy.latent_dim"):
        build_policy(Cfg(latent_dim=0), *spaces(), torch.Generator())
    with pytest.raises(ConfigError, match="proprio"):
        build_policy(Cfg(), gym.spaces.Dict({"depth_front": gym.spaces.Box(0, 1, (H, W))}),
                     gym.spaces.Box(-1, 1, (2,)), torch.Generator())
    with pytest.raises(ConfigError, match="too small"):
        CameraCNN((3, 4))
    with pytest.raises(ConfigError):
        Encoder({}, proprio_dim=0)


def test_absorbing_the_engine_normaliser_reproduces_its_normalisation():
    obs_space, act_space = spaces()
    gen = torch.Generator().manual_seed(2)
    external = make_visual_policy(obs_space, act_space, gen, normalize_observations=False,
                                  head_hidden=[64, 32])
    engine = ObservationNormalizer(clip=1.5)
    engine.update(random_obs(obs_space, 40, seed=7))
    batch = random_obs(obs_space, 5, seed=8)
    normalised = engine.snapshot()(batch)
    assert max(np.abs(v).max() for v in normalised.values()) == 1.5  # the clip binds
    with torch.no_grad():
        expected = external(normalised)
        external.absorb_normalizer(engine)
        torch.testing.assert_close(external(batch), expected, rtol=1e-4, atol=1e-5)
    ours = external.encoder.normalizer.snapshot()
    for key, std in engine.snapshot().std.items():
        np.testing.assert_array_equal(ours.std[key], std)  # the same statistics and rule
    with pytest.raises(ConfigError, match="policy.kwargs"):
        make_visual_policy(obs_space, act_space, gen, hidden_units=3)


def test_scaled_initialisation():
    obs_space, _ = spaces()
    act_space = gym.spaces.Box(TABLE_LOW.astype(np.float32), TABLE_HIGH.astype(np.float32))
    policy = build_policy(Cfg(), obs_space, act_space, torch.Generator().manual_seed(0))
    assert Cfg().init == "scaled"
    # A zero output layer: the policy starts at the middle of the bounds whatever it sees.
    with torch.no_grad():
        action = policy(random_obs(obs_space, 3)).numpy()
    np.testing.assert_allclose(action, np.broadcast_to((TABLE_LOW + TABLE_HIGH) / 2, (3, 20)),
                               rtol=1e-6, atol=1e-7)
    # He-uniform in the CNN (variance 2 / fan_in), LeCun-uniform in the tanh layers, zero biases.
    big = policy.encoder.cnns["depth_front"].linear.weight.detach()
    assert float(big.var()) == pytest.approx(2.0 / 4480, rel=0.02)
    projection = policy.encoder.projection.weight.detach()
    assert float(projection.var()) == pytest.approx(1.0 / (128 + 48), rel=0.05)
    biases = [p for n, p in policy.named_parameters() if n.endswith("bias")]
    assert all(float(p.detach().abs().sum()) == 0 for p in biases)
    # The camera features reach z_t at a useful scale: features of random images vary.
    batch = random_obs(obs_space, 64)
    with torch.no_grad():
        scaled = policy.encoder.vision_features(policy.encoder.prepare(batch)).std(0).mean()
        default = make(init="torch").encoder
        small = default.vision_features(default.prepare(batch)).std(0).mean()
    assert float(scaled) > 3 * float(small)
    with pytest.raises(ConfigError, match="policy.init"):
        build_policy(Cfg(init="xavier"), obs_space, act_space, torch.Generator())
