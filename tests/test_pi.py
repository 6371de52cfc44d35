"""The PI losses and PITrainer: InfoNCE form, stop-gradient, reward model, learning, checkpoints."""

import math

import numpy as np
import pytest
import torch
from torch.nn import functional as F

from piars.algos.pi import (
    PIConfig,
    PITrainer,
    RewardMoments,
    cosine_infonce_floor,
    infonce_per_sample,
    reward_per_sample,
)
from piars.errors import CheckpointError, ConfigError
from piars.nets.encoder import Encoder, init_parameters
from piars.nets.pi_heads import PIAuxiliary, RewardModel
from piars.runtime.replay import ReplayBuffer

# A synthetic world whose future is predictable. Each camera sees one bright bar on a dim
# background; the bar moves by a constant number of pixels per step (front: along the columns,
# rear: along the rows), and the two speeds are part of the proprioceptive state. So s^v_{t+k}
# follows from s^v_t and s^p_t, and r_t = cos(2 pi c_t / W) + 0.5 a_t[0] from z_t and the actions.
H, W = 24, 32
PROPRIO_DIM = 4
ACTION_DIM = 3
SHAPES = {"depth_front": (H, W), "depth_rear": (H, W), "proprio": (PROPRIO_DIM,)}


def bar_images(positions, size, axis):
    """(T,) bar positions -> (T, H, W) images with a 3-pixel bar at depth 2 on depth 1."""
    images = np.ones((len(positions), H, W), dtype=np.float32)
    for i, p in enumerate(positions):
        index = (int(p) + np.arange(3)) % size
        if axis == 1:
            images[i][:, index] = 2.0
        else:
            images[i][index, :] = 2.0
    return images


def synthetic_episode(rng: np.random.Generator, length: int):
    speed_front = int(rng.integers(-2, 3))
    speed_rear = int(rng.integers(-2, 3))
    t = np.arange(length + 1)
    front = (int(rng.integers(0, W)) + speed_front * t) % W
    rear = (int(rng.integers(0, H)) + speed_rear * t) % H
    proprio = np.zeros((length + 1, PROPRIO_DIM), dtype=np.float32)
    proprio[:, 0] = speed_front / 2.0
    proprio[:, 1] = speed_rear / 2.0
    proprio[:, 2:] = rng.normal(0.0, 0.1, (length + 1, PROPRIO_DIM - 2))
    actions = rng.uniform(-1.0, 1.0, (length, ACTION_DIM)).astype(np.float32)
    rewards = (np.cos(2 * np.pi * front[:-1] / W) + 0.5 * actions[:, 0]).astype(np.float32)
    observations = {
        "depth_front": bar_images(front, W, axis=1),
        "depth_rear": bar_images(rear, H, axis=0),
        "proprio": proprio,
    }
    return observations, actions, rewards


CAMERAS = {"depth_front": SHAPES["depth_front"], "depth_rear": SHAPES["depth_rear"]}


def filled_replay(k=5, episodes=40, length=40, seed=0):
    rng = np.random.default_rng(seed)
    replay = ReplayBuffer(episodes * (length + 1), k, SHAPES, action_dim=ACTION_DIM)
    for _ in range(episodes):
        replay.add_episode(*synthetic_episode(rng, length))
    return replay


def make_trainer(seed=0, **overrides):
    encoder = Encoder(CAMERAS, proprio_dim=PROPRIO_DIM)
    init_parameters(encoder, torch.Generator().manual_seed(1000 + seed))
    config = PIConfig(**overrides)
    return PITrainer(encoder, ACTION_DIM, config, torch.Generator().manual_seed(seed))


def test_infonce_equals_its_cross_entropy_form():
    logits = torch.randn(9, 9, generator=torch.Generator().manual_seed(0)) * 3
    ours = infonce_per_sample(logits)
    cross_entropy = F.cross_entropy(logits, torch.arange(9), reduction="none")
    torch.testing.assert_close(ours, cross_entropy - math.log(9))
    # Explicit form of the paper's expression, row by row.
    for b in range(9):
        expected = -(logits[b, b] - torch.log(torch.exp(logits[b]).mean()))
        torch.testing.assert_close(ours[b], expected)
    # Bounds: perfectly separated logits reach -log B; identical logits give 0.
    separated = float(infonce_per_sample(torch.eye(9) * 100).mean())
    assert separated == pytest.approx(-math.log(9), abs=1e-5)
    assert float(infonce_per_sample(torch.ones(9, 9)).mean()) == pytest.approx(0.0, abs=1e-6)


def test_reward_loss_is_the_k_step_sum_of_squares():
    predicted = torch.tensor([[1.0, 2.0, 3.0], [0.0, 0.0, 0.0]])
    rewards = torch.tensor([[1.0, 1.0, 1.0], [1.0, -2.0, 0.5]])
    torch.testing.assert_close(reward_per_sample(predicted, rewards), torch.tensor([5.0, 5.25]))


def test_reward_model_branches_off_the_second_layer():
    torch.manual_seed(0)
    model = RewardModel(latent_dim=6, action_dim=2, hidden=6)
    z, a = torch.randn(4, 6), torch.randn(4, 2)
    r_hat, z_next = model(z, a)
    h2 = torch.tanh(model.layer2(torch.tanh(model.layer1(torch.cat([z, a], -1)))))
    torch.testing.assert_close(r_hat, model.reward(h2).squeeze(-1))
    torch.testing.assert_close(z_next, torch.tanh(model.layer3(h2)))
    # The first reward does not depend on the third layer; the second does (recurrence).
    rollout = model.rollout(z, torch.randn(4, 2, 2))
    g1 = torch.autograd.grad(rollout[:, 0].sum(), model.layer3.weight, allow_unused=True,
                             retain_graph=True)[0]
    g2 = torch.autograd.grad(rollout[:, 1].sum(), model.layer3.weight)[0]
    assert g1 is None or float(g1.abs().sum()) == 0.0
    assert float(g2.abs().sum()) > 0.0


def test_dot_critic_normalises_only_the_past():
    torch.manual_seed(0)
    aux = PIAuxiliary(latent_dim=8, future_input_dim=5, action_dim=2)
    past, future = aux.past(torch.randn(6, 8)), aux.future(torch.randn(6, 5))
    torch.testing.assert_close(past.norm(dim=-1), torch.ones(6))
    assert not torch.allclose(future.norm(dim=-1), torch.ones(6))  # h's scale is free
    torch.testing.assert_close(aux.logits(past, future), past @ future.T)


def test_cosine_critic_normalises_both_and_temperature_scales_logits():
    aux = PIAuxiliary(latent_dim=8, future_input_dim=5, action_dim=2, critic="cosine",
                      temperature=0.5)
    past, future = aux.past(torch.randn(6, 8)), aux.future(torch.randn(6, 5))
    torch.testing.assert_close(past.norm(dim=-1), torch.ones(6))
    torch.testing.assert_close(future.norm(dim=-1), torch.ones(6))
    torch.testing.assert_close(aux.logits(past, future), past @ future.T * 2.0)


def _train_critic_on_a_predictable_batch(critic: str, steps: int) -> torch.Tensor:
    """The past and future networks of PIAuxiliary, trained with Adam on one batch of B = 64
    where each future input is a fixed function of its past; the per-sample InfoNCE at the end."""
    generator = torch.Generator().manual_seed(0)
    past_inputs = torch.randn(64, 16, generator=generator)
    mixing = torch.randn(16, 12, generator=generator)
    future_inputs = torch.tanh(past_inputs @ mixing)  # the fixed function of the past
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(1)
        aux = PIAuxiliary(latent_dim=16, future_input_dim=12, action_dim=2, critic=critic)
    params = list(aux.past.parameters()) + list(aux.future.parameters())
    optimizer = torch.optim.Adam(params, lr=3e-3)
    for _ in range(steps):
        loss = infonce_per_sample(aux.logits(aux.past(past_inputs),
                                             aux.future(future_inputs))).sum()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    with torch.no_grad():
        return infonce_per_sample(aux.logits(aux.past(past_inputs), aux.future(future_inputs)))


def test_infonce_critic_can_exceed_cosine_cap():
    # The cosine critic at temperature 1 cannot go below its analytic floor, about -1.9 nats
    # at B = 64 (every logit in [-1, 1]); the paper's dot critic learns its scale and nears
    # -log B = -4.16.
    floor = cosine_infonce_floor(64, temperature=1.0)
    assert floor == pytest.approx(-1.905, abs=1e-3)
    assert floor > -3.0
    dot = _train_critic_on_a_predictable_batch("dot", steps=100)
    cosine = _train_critic_on_a_predictable_batch("cosine", steps=100)
    assert float(dot.max()) < -3.0, dot  # every row below -3 nats
    assert float(dot.min()) >= -math.log(64) - 1e-5  # InfoNCE's own bound, -log B
    # Trained alike, the cosine form learns (its loss fell well below 0, about -0.95) but
    # stays above its floor in every row.
    assert float(cosine.mean()) < -0.5, cosine
    assert float(cosine.min()) >= floor - 1e-5, cosine


def test_no_gradient_reaches_phi_v_from_the_future_branch():
    trainer = make_trainer(batch_size=16)
    batch = filled_replay(episodes=8, length=20).sample(16, np.random.default_rng(0))
    assert not trainer.encoder.future_features(batch["next_obs"]).requires_grad
    cnn_params = list(trainer.encoder.cnns.parameters())
    terms = trainer.losses(batch)
    grads = torch.autograd.grad(terms["infonce"].sum(), cnn_params, allow_unused=True)
    # The same loss with the future embedding computed as a constant: identical CNN gradients
    # mean that nothing flowed through phi_v(s^v_{t+k}).
    z_future = trainer.aux.future(trainer.encoder.future_features(batch["next_obs"])).detach()
    z_past = trainer.aux.past(trainer.encoder(batch["obs"]))
    reference = torch.autograd.grad(infonce_per_sample(trainer.aux.logits(z_past, z_future)).sum(),
                                    cnn_params, retain_graph=True)
    for g, r in zip(grads, reference, strict=True):
        torch.testing.assert_close(g, r)
    # Without the stop-gradient, the future branch would add to them.
    prepared = trainer.encoder.prepare(batch["next_obs"])
    z_future_grad = trainer.aux.future(trainer.encoder.vision_features(prepared))
    leaky = torch.autograd.grad(infonce_per_sample(trainer.aux.logits(z_past, z_future_grad)).sum(),
                                cnn_params)
    assert any(not torch.allclose(g, r) for g, r in zip(leaky, reference, strict=True))
    # h itself does learn from the InfoNCE loss.
    terms = trainer.losses(batch)
    h_grad = torch.autograd.grad(terms["infonce"].sum(), trainer.aux.future.net[0].weight)[0]
    assert float(h_grad.abs().sum()) > 0.0


def test_both_losses_fall_on_a_predictable_sequence():
    # lr 1e-3 (the paper uses 1e-4) and batch 64 keep this test to a few seconds.
    trainer = make_trainer(seed=1, batch_size=64, learning_rate=1e-3)
    replay = filled_replay(episodes=60, length=40, seed=2)
    primer = replay.sample(2000, np.random.default_rng(9))
    trainer.encoder.normalizer.update(primer["obs"])
    trainer.reward_moments.update(primer["rewards"])  # so both evaluations use one scale
    held_out = replay.sample(256, np.random.default_rng(123))
    initial = trainer.evaluate(held_out)
    rng = np.random.default_rng(5)
    for _ in range(250):
        metrics = trainer.step(replay.sample(64, rng))
    final = trainer.evaluate(held_out)
    assert set(metrics) >= {"pi/infonce", "pi/reward", "pi/total", "pi/accuracy"}
    # InfoNCE starts near 0 and falls (held-out, so not to -log B).
    assert abs(initial["pi/infonce"]) < 0.05
    assert final["pi/infonce"] < -0.5, (initial, final)
    assert metrics["pi/accuracy"] > 0.2  # chance is 1/64
    assert final["pi/reward"] < 0.3 * initial["pi/reward"], (initial, final)


def test_sum_and_mean_reductions_give_the_same_adam_update():
    batch = filled_replay(episodes=8, length=20).sample(32, np.random.default_rng(0))
    results = []
    for reduction in ("sum", "mean"):
        trainer = make_trainer(seed=3, batch_size=32, reduction=reduction)
        # Adam's epsilon is the only place where the factor B does not cancel: remove it.
        trainer.optimizer.param_groups[0]["eps"] = 1e-30
        trainer.step(batch)
        results.append([p.detach().clone() for p in trainer.parameters()])
    for a, b in zip(*results, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-6)


def test_weight_decay_adds_half_the_squared_norm_to_the_loss():
    batch = filled_replay(episodes=8, length=20).sample(32, np.random.default_rng(0))
    plain = make_trainer(seed=3, batch_size=32)
    decayed = make_trainer(seed=3, batch_size=32, weight_decay=1e-3)
    with torch.no_grad():
        squares = sum(float(p.pow(2).sum()) for p in plain.parameters())
        gap = float(decayed.total_loss(decayed.losses(batch))
                    - plain.total_loss(plain.losses(batch)))
    assert squares > 0
    assert gap == pytest.approx(0.5 * 1e-3 * squares, rel=1e-4)


def test_per_tensor_clip_bounds_each_gradient_global_clip_their_norm():
    batch = filled_replay(episodes=8, length=20).sample(32, np.random.default_rng(0))
    norms = {}
    for mode in ("global", "per_tensor"):
        trainer = make_trainer(seed=3, batch_size=32, max_grad_norm=0.5, grad_clip=mode)
        # Keep the clipped gradients: make the optimiser step a no-op.
        trainer.optimizer.step = lambda: None
        reported = trainer.step(batch)["pi/grad_norm"]
        grads = [p.grad for p in trainer.parameters() if p.grad is not None]
        each = torch.stack([torch.linalg.vector_norm(g) for g in grads])
        norms[mode] = (reported, each)
    assert norms["global"][0] == pytest.approx(norms["per_tensor"][0])  # before clipping
    assert norms["global"][0] > 0.5  # so clipping binds
    assert float(torch.linalg.vector_norm(norms["global"][1])) == pytest.approx(0.5, rel=1e-4)
    per_tensor = norms["per_tensor"][1]
    assert float(per_tensor.max()) <= 0.5 * (1 + 1e-4)
    assert float(torch.linalg.vector_norm(per_tensor)) > 0.5  # each bounded, not their norm


def test_state_dict_round_trip_resumes_exactly():
    replay = filled_replay(episodes=8, length=20)
    batches = [replay.sample(32, np.random.default_rng(i)) for i in range(3)]
    first = make_trainer(seed=4, batch_size=32)
    first.step(batches[0])
    state = {key: (value if not isinstance(value, dict) else
                   {k: (v.clone() if isinstance(v, torch.Tensor) else v) for k, v in value.items()})
             for key, value in first.state_dict().items()}
    state["optimizer"] = first.optimizer.state_dict()
    import copy
    state = copy.deepcopy(state)
    second = make_trainer(seed=99, batch_size=32)
    second.load_state_dict(state)
    assert second.num_steps == 1
    for batch in batches[1:]:
        a, b = first.step(batch), second.step(batch)
        assert a == b
    for p, q in zip(first.parameters(), second.parameters(), strict=True):
        assert torch.equal(p, q)


def test_flat_ground_encoder_uses_proprio_as_the_future():
    encoder = Encoder({}, proprio_dim=PROPRIO_DIM)
    trainer = PITrainer(encoder, ACTION_DIM, PIConfig(batch_size=8), torch.Generator())
    rng = np.random.default_rng(0)
    replay = ReplayBuffer(200, 5, {"proprio": (PROPRIO_DIM,)}, action_dim=ACTION_DIM)
    for _ in range(4):
        obs, actions, rewards = synthetic_episode(rng, 20)
        replay.add_episode({"proprio": obs["proprio"]}, actions, rewards)
    batch = replay.sample(8, rng)
    # no camera: the future MLP h sees the normalised proprio of s_{t+k}, through a stop-gradient
    assert encoder.future_dim == PROPRIO_DIM
    future = encoder.future_features(batch["next_obs"])
    torch.testing.assert_close(future, encoder.prepare(batch["next_obs"])["proprio"])
    assert not future.requires_grad
    shifted = {"proprio": batch["next_obs"]["proprio"] + 1.0}
    assert not torch.allclose(encoder.future_features(shifted), future)
    metrics = trainer.step(batch)
    assert all(np.isfinite(v) for v in metrics.values())


def test_config_validation():
    for field, value in (("k", 0), ("batch_size", 1), ("learning_rate", 0.0),
                         ("temperature", -1.0), ("reduction", "max"), ("critic", "l2"),
                         ("reward_normalization", "minmax"), ("grad_clip", "per_layer"),
                         ("weight_decay", -1e-5)):
        with pytest.raises(ConfigError, match=f"pi.{field}"):
            PIConfig(**{field: value}).validate()


def test_reward_moments_match_numpy_over_all_batches():
    rng = np.random.default_rng(0)
    batches = [rng.normal(0.3, 0.01, size=(n, 5)) for n in (1, 7, 64, 3)]
    moments = RewardMoments()
    for batch in batches:
        moments.update(batch)
    everything = np.concatenate([b.reshape(-1) for b in batches])
    assert moments.count == everything.size
    assert moments.mean == pytest.approx(everything.mean(), rel=1e-12)
    assert moments.std == pytest.approx(everything.std(ddof=1), rel=1e-9)
    restored = RewardMoments()
    restored.load_state_dict(moments.state_dict())
    assert restored.state_dict() == moments.state_dict()


@pytest.mark.parametrize("normalization", ["running", "none"])
def test_reward_normalisation_makes_the_gradient_independent_of_reward_units(normalization):
    # Rewards in metres-per-step or in hundredths of it, plus an offset: with the running
    # normalisation PI's gradient is the same; without it the reward term's weight changes.
    # (Gradients, not Adam steps, are compared: Adam's first step is ~lr * sign(g), which
    # turns float32 rounding in near-zero gradients into differences of 2 lr.)
    batch = filled_replay(episodes=8, length=20).sample(32, np.random.default_rng(0))
    rescaled = dict(batch, rewards=0.01 * np.asarray(batch["rewards"]) + 0.5)
    grads = []
    for rewards_batch in (batch, rescaled):
        trainer = make_trainer(seed=3, batch_size=32, reward_normalization=normalization)
        if normalization == "running":
            trainer.reward_moments.update(rewards_batch["rewards"])
        trainer.total_loss(trainer.losses(rewards_batch)).backward()
        grads.append(torch.cat([p.grad.reshape(-1) for p in trainer.parameters()]))
    relative = float((grads[0] - grads[1]).norm() / grads[0].norm())
    if normalization == "running":
        assert relative < 1e-3
    else:
        assert relative > 1e-2


def test_temperature_belongs_to_the_cosine_critic():
    with pytest.raises(ConfigError, match="pi.temperature"):
        PIConfig(temperature=0.1).validate()
    PIConfig(critic="cosine", temperature=0.1).validate()


def test_a_state_of_the_other_critic_is_refused():
    state = make_trainer(seed=4, batch_size=32).state_dict()
    cosine = make_trainer(seed=4, batch_size=32, critic="cosine")
    with pytest.raises(CheckpointError, match="pi.critic"):
        cosine.load_state_dict(state)
    del state["critic"]  # a state from before the option: trained with the cosine critic
    cosine.load_state_dict(state)
    with pytest.raises(CheckpointError, match="pi.critic"):
        make_trainer(seed=4, batch_size=32).load_state_dict(state)
