"""The privileged height-scan reference: the true terrain along the foot lines, the task's
proprio, and the task itself (courses, rewards, termination) unchanged."""

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import piars.envs  # noqa: F401  (registers the ids)
from piars.envs.height_scan import FOOT_LINES_Y_M, HEIGHT_RANGE_M, make_height_scan_reference
from piars.errors import ConfigError
from piars.nets.head import make_head_policy

SCAN_IDS = sorted(k for k in gym.registry if "HeightScan" in k)


def test_every_stone_course_has_a_reference_id_with_its_time_limit():
    assert SCAN_IDS == ["piars/EasySteppingStonesHeightScan-v0",
                        "piars/FourStoneCourseHeightScan-v0",
                        "piars/UnevenSteppingStonesHeightScan-v0"]
    for env_id in SCAN_IDS:
        task = env_id.removeprefix("piars/").removesuffix("HeightScan-v0")
        assert gym.spec(env_id).max_episode_steps == gym.spec(
            f"piars/{task}-v1").max_episode_steps


@pytest.mark.parametrize("env_id", SCAN_IDS)
def test_check_env(env_id):
    env = gym.make(env_id)
    try:
        check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()


def test_the_scan_is_the_true_terrain_along_both_foot_lines_relative_to_the_base():
    env = gym.make("piars/UnevenSteppingStonesHeightScan-v0", randomize_dynamics=False)
    try:
        obs, _ = env.reset(seed=3)
        inner = gym.make("piars/UnevenSteppingStones-v1", randomize_dynamics=False,
                         cameras=False)
        task_obs, _ = inner.reset(seed=3)
        assert env.observation_space.shape == (54 + 48,) and env.observation_space.contains(obs)
        np.testing.assert_array_equal(obs[54:], task_obs["proprio"])  # the task's own proprio
        base = env.unwrapped
        state = base.robot_state()
        c, s = math.cos(state.yaw_rad), math.sin(state.yaw_rad)
        x0, y0, z0 = state.base_position_world
        ahead = np.linspace(-0.3, 1.0, 27)
        for line, y in enumerate(FOOT_LINES_Y_M[::-1]):
            for k, x in enumerate(ahead):
                true = base.scene.ground_height_m(x0 + c * x - s * y, y0 + s * x + c * y)
                want = (np.clip(true - z0, *HEIGHT_RANGE_M) if math.isfinite(true)
                        else HEIGHT_RANGE_M[0])
                assert obs[27 * line + k] == pytest.approx(want, abs=1e-6)
        assert (obs[:54] == HEIGHT_RANGE_M[0]).any()  # this course has a gap in view
        # the same course and the same episode as the task's, action by action
        for _ in range(20):
            a = np.zeros(20, np.float32)
            _, r_scan, *_ = env.step(a)
            _, r_task, *_ = inner.step(a)
            assert r_scan == r_task
        inner.close()
    finally:
        env.close()


def test_bad_settings_are_refused_in_one_line():
    with pytest.raises(ConfigError, match=r"task='QuincuncialPiles'; allowed: Uneven"):
        make_height_scan_reference("QuincuncialPiles")
    with pytest.raises(ConfigError, match="env.kwargs.cameras is not allowed"):
        make_height_scan_reference("UnevenSteppingStones", cameras=True)
    with pytest.raises(ConfigError, match="points_per_line must be >= 2"):
        make_height_scan_reference("UnevenSteppingStones", points_per_line=1)


def test_the_head_policy_starts_at_the_nominal_gait_and_draws_from_its_generator():
    space = gym.spaces.Box(-np.inf, np.inf, (102,), np.float32)
    actions = gym.spaces.Box(-1.0, 1.0, (20,), np.float32)
    a = make_head_policy(space, actions, torch.Generator().manual_seed(0))
    b = make_head_policy(space, actions, torch.Generator().manual_seed(0))
    c = make_head_policy(space, actions, torch.Generator().manual_seed(1))
    x = torch.randn(5, 102)
    assert torch.equal(a(x), torch.zeros(5, 20))  # zero output layer: the middle of the bounds
    assert all(torch.equal(p, q) for p, q in zip(a.parameters(), b.parameters(), strict=True))
    assert not torch.equal(a.mlp[0].weight, c.mlp[0].weight)
    assert [m.out_features for m in a.mlp if isinstance(m, torch.nn.Linear)] == [64, 32, 20]
    with pytest.raises(ConfigError, match="policy.name=head needs a flat Box observation"):
        make_head_policy(gym.spaces.Dict({"x": space}), actions, torch.Generator())


def test_a_reference_id_names_the_courses_it_runs_on():
    from piars.envs.height_scan import scanned_task_id

    assert scanned_task_id("piars/FourStoneCourseHeightScan-v0") == "piars/FourStoneCourse-v1"
    assert scanned_task_id("piars/FourStoneCourse-v1") is None


def test_the_reference_runs_the_tasks_courses_with_dynamics_randomisation_on():
    """The same seed gives the same course; the noise draws differ (the task's cameras draw
    their sensor noise from the episode's generator, the reference has no cameras)."""
    scan = gym.make("piars/UnevenSteppingStonesHeightScan-v0")
    task = gym.make("piars/UnevenSteppingStones-v1")
    try:
        for seed in (3, 2000):
            scan.reset(seed=seed)
            task.reset(seed=seed)
            assert scan.unwrapped.scene.layout == task.unwrapped.scene.layout
    finally:
        scan.close()
        task.close()
