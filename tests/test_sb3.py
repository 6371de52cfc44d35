"""piars.sb3: the paper's encoder inside stable-baselines3 (PPO on uneven stepping stones)."""

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import piars  # noqa: F401  (registers the environments)
from piars.nets.encoder import CameraCNN, parameter_count
from piars.sb3 import PIARSEncoderExtractor

ENV_ID = "piars/UnevenSteppingStones-v1"


def _space(goal=False, stack=1):
    image = gym.spaces.Box(0.0, 3.0, (stack, 24, 32), np.float32)
    keys = {"depth_front": image, "depth_rear": image,
            "proprio": gym.spaces.Box(-np.inf, np.inf, (48,), np.float32)}
    if goal:
        keys["goal"] = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
    return gym.spaces.Dict(keys)


def test_extractor_is_the_paper_encoder_and_its_features_are_z_and_proprio():
    extractor = PIARSEncoderExtractor(_space(goal=True, stack=3))
    assert extractor.features_dim == 128 + 48
    cnn = parameter_count(CameraCNN((3, 24, 32)))
    projection = (2 * 64 + 48 + 2) * 128 + 128
    assert parameter_count(extractor) == 2 * cnn + projection
    obs = {key: torch.rand(5, *space.shape) for key, space in _space(True, 3).spaces.items()}
    features = extractor(obs)
    assert features.shape == (5, 176)
    assert torch.equal(features[:, 128:], obs["proprio"])  # no normaliser inside
    assert float(features[:, :128].detach().abs().max()) <= 1.0  # z_t is tanh-squashed
    assert PIARSEncoderExtractor(_space(), include_proprio=False).features_dim == 128


def test_ppo_trains_a_few_hundred_steps_with_the_extractor():
    venv = VecNormalize(DummyVecEnv([lambda: gym.make(ENV_ID, max_episode_steps=64)]),
                        norm_obs=True, norm_reward=False)
    model = PPO("MultiInputPolicy", venv, n_steps=64, batch_size=32, n_epochs=2, seed=0,
                device="cpu", policy_kwargs={"features_extractor_class": PIARSEncoderExtractor})
    extractor = model.policy.features_extractor
    assert isinstance(extractor, PIARSEncoderExtractor)
    before = extractor.encoder.cnns["depth_front"].linear.weight.detach().clone()
    model.learn(total_timesteps=192)
    assert model.num_timesteps >= 192
    after = extractor.encoder.cnns["depth_front"].linear.weight.detach()
    assert not torch.equal(before, after)  # the camera CNN learned from PPO's loss
    obs = venv.reset()
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (1, 20) and np.isfinite(action).all()
    venv.close()


def test_the_ppo_example_wraps_its_envs_in_monitor_so_sb3_logs_episode_returns(load_script):
    from stable_baselines3.common.monitor import Monitor

    example = load_script("examples/ppo_stepping_stones.py")
    env = example.make_env(0.1)()
    try:
        assert isinstance(env, Monitor)
        env.reset(seed=0)
        done = False
        while not done:
            _, _, terminated, truncated, info = env.step(np.zeros(20, np.float32))
            done = terminated or truncated
        assert "episode" in info and info["episode"]["l"] == 2  # 0.1 s: two policy steps
    finally:
        env.close()
