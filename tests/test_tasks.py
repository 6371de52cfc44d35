"""The registered task environments: spaces, reproducible terrains, rewards, short rollouts."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import piars  # noqa: F401  (registers the environments)
from piars.envs import paper_tasks
from piars.envs.oracle import SteppingStoneOracle
from piars.envs.physics import ENGINES
from piars.envs.scene import FlatScene
from piars.envs.terrains.stepping_stones import SteppingStonesScene
from piars.errors import ConfigError

# A four-stone course the oracle crosses without dynamics randomisation (it fails some).
FOUR_STONE_ORACLE_SEED = 0
# Every registered camera task, both versions of the camera layout.
TASK_IDS = sorted(env_id for env_id in gym.registry
                  if env_id.startswith("piars/") and env_id != "piars/FlatGround-v0"
                  and "HeightScan" not in env_id)  # the privileged references: test_height_scan


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("env_id", TASK_IDS)
def test_check_env_and_spaces(env_id, engine):
    env = gym.make(env_id, engine=engine).unwrapped
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    shape = (3 if "Moving" in env_id else 1, 24, 32)  # channels first on every task
    assert obs["depth_front"].shape == shape and obs["depth_rear"].shape == shape
    assert obs["proprio"].shape == (48,)
    assert ("goal" in obs) == ("Navigation" in env_id)
    assert {"base_position", "distance_travelled_m", "success"} <= set(info)
    env.close()


def _terrain(env):
    layout = env.unwrapped.scene.layout
    return layout.boxes, layout.moving


def test_every_reset_draws_a_new_terrain_and_seeds_reproduce_it():
    env = paper_tasks.make_four_stone_course(cameras=False, randomize_dynamics=False)
    env.reset(seed=11)
    first = _terrain(env)
    env.reset()
    second = _terrain(env)
    env.reset(seed=11)
    again = _terrain(env)
    assert first != second and first == again
    env.close()


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("env_id", ["piars/UnevenSteppingStones-v1",
                                    "piars/MovingPlatforms-v1", "piars/IndoorNavigation-v0",
                                    "piars/QuincuncialPiles-v1"])
def test_random_and_extreme_actions_end_with_a_reason(env_id, engine):
    env = gym.make(env_id, time_limit_s=1.0, engine=engine).unwrapped
    rng = np.random.default_rng(0)
    policies = [lambda: rng.uniform(-1, 1, 20), lambda: rng.choice([-1.0, 1.0], 20)]
    for k, policy in enumerate(policies):
        env.reset(seed=k)
        for _ in range(40):
            obs, reward, terminated, truncated, info = env.step(policy().astype(np.float32))
            assert all(np.isfinite(v).all() for v in obs.values()) and math.isfinite(reward)
            if terminated or truncated:
                break
        assert terminated or truncated
        assert info["termination_reason"] in (
            "fell", "roll", "pitch", "invalid_joints", "body_contact", "qp_failure",
            "non_finite_state", "time_limit", *paper_tasks.TASK_REASONS)
    with pytest.raises(ValueError, match="action"):
        env.step(np.full(20, np.nan))
    env.close()


def test_course_task_success_when_the_finish_is_crossed():
    env = paper_tasks.make_uneven_stepping_stones(cameras=False, randomize_dynamics=False)
    env.reset(seed=0)
    task = env.task
    state = env.robot_state()
    assert task.finish_stone is None  # the base crossing the finish line is success
    assert not task.success(state) and task.terminated(state) is None
    state.base_position_world[0] = task.finish_x_m + 0.01
    assert task.terminated(state) == "course_crossed" and task.success(state)
    env.close()


def test_four_stone_course_success_needs_all_four_feet_on_the_last_stone():
    env = paper_tasks.make_four_stone_course(cameras=False, randomize_dynamics=False)
    env.reset(seed=0)
    task, stone = env.task, env.scene.finish_stone
    assert stone is not None and stone is env.scene.layout.boxes[-1]
    state = env.robot_state()
    assert not task.success(state) and task.terminated(state) is None
    # The base far onto the last stone is not enough while the hind feet are behind it.
    state.base_position_world[0] = stone.centre_world_m[0]
    state.foot_positions_world[:, 0] = stone.centre_world_m[0] + np.array([0.2, 0.2, -0.5, -0.5])
    state.foot_positions_world[:, 2] = stone.top_m + 0.02
    state.foot_contacts[:] = True
    assert task.terminated(state) is None and not task.success(state)
    # The front feet in swing after landing on it, the hind feet landing on it: crossed.
    state.foot_positions_world[2:, 0] = stone.centre_world_m[0] - 0.1
    state.foot_contacts[:] = [False, False, True, True]
    assert task.terminated(state) == "course_crossed" and task.success(state)
    # A foot whose last landing was beyond the stone's end does not count.
    env.reset(seed=0)
    state.foot_positions_world[:2, 0] = stone.centre_world_m[0] + stone.half_extents_m[0] + 0.05
    state.foot_contacts[:] = True
    assert task.terminated(state) is None
    state.foot_contacts[:] = [False, False, True, True]
    assert task.terminated(state) is None and not task.success(state)
    env.close()


def test_the_oracle_crosses_the_four_stone_course_with_all_feet_on_the_last_stone():
    env = paper_tasks.make_four_stone_course(cameras=False, randomize_dynamics=False)
    env.reset(seed=FOUR_STONE_ORACLE_SEED)
    oracle = SteppingStoneOracle()
    stone = env.scene.finish_stone
    # Steps with the base 0.25 m onto the last stone (the former rule) before the success.
    steps_past_the_base_line = 0
    while True:
        _, _, terminated, truncated, info = env.step(oracle.act(env))
        if terminated or truncated:
            break
        assert not info["success"]
        steps_past_the_base_line += info["base_position"][0] >= env.task.finish_x_m
    state = env.robot_state()
    assert info["termination_reason"] == "course_crossed" and info["success"]
    assert all(paper_tasks.on_box_top(stone, foot) for foot in state.foot_positions_world)
    assert steps_past_the_base_line > 0
    env.close()


def test_navigation_reward_is_geodesic_progress_and_goal_is_relative():
    env = paper_tasks.make_indoor_navigation(cameras=False, randomize_dynamics=False)
    obs, _ = env.reset(seed=5)
    task = env.task
    state = env.robot_state()
    goal = np.asarray(env.scene.goal_xy_m)
    relative = goal - state.base_position_world[:2]
    assert np.linalg.norm(obs["goal"]) == pytest.approx(np.linalg.norm(relative), abs=1e-4)
    heading = np.array([math.cos(state.yaw_rad), math.sin(state.yaw_rad)])
    assert obs["goal"][0] == pytest.approx(float(heading @ relative), abs=1e-4)
    # Moving 10 cm along the field's descent is rewarded about 0.1 m; stepping back costs it.
    field = env.scene.indoor.field
    x, y = state.base_position_world[:2]
    grad = np.array([field(x + 0.05, y) - field(x - 0.05, y),
                     field(x, y + 0.05) - field(x, y - 0.05)]) / 0.1
    moved = type(state)(**{**state.__dict__,
                           "base_position_world": state.base_position_world.copy()})
    moved.base_position_world[:2] -= 0.1 * grad / np.linalg.norm(grad)
    forward = task.reward(state, moved, 0.05)
    assert 0.07 < forward < 0.11
    assert task.reward(moved, state, 0.05) == pytest.approx(-forward)
    moved.base_position_world[:2] = goal + 0.3
    assert task.terminated(moved) == "goal_reached" and task.success(moved)
    env.close()


def test_oracle_returns_a_valid_action():
    env = paper_tasks.make_uneven_stepping_stones(cameras=False, randomize_dynamics=False)
    env.reset(seed=0)
    oracle = SteppingStoneOracle()
    for _ in range(5):
        action = oracle.act(env)
        assert action.shape == (20,) and np.all(np.abs(action) <= 1.0)
        env.step(action)
    env.close()


def test_tasks_reject_wrong_scenes():
    with pytest.raises(ConfigError, match="goal_radius_m"):
        paper_tasks.NavigationTask(goal_radius_m=0.0)
    env = paper_tasks.make_uneven_stepping_stones(cameras=False, randomize_dynamics=False)
    env.reset(seed=0)
    state = env.unwrapped.robot_state()
    env.close()
    flat = FlatScene()  # no finish line, no goal
    rng = np.random.default_rng(0)
    with pytest.raises(ConfigError, match="CourseTask: the scene must have a finish_x_m"):
        paper_tasks.CourseTask().reset(state, flat, rng)
    with pytest.raises(ConfigError, match="NavigationTask: the scene must be an Indoor"):
        paper_tasks.NavigationTask().reset(state, flat, rng)
    with pytest.raises(ConfigError, match="NavigationTask: the scene must be an Indoor"):
        paper_tasks.NavigationTask().reset(state, SteppingStonesScene(), rng)


@pytest.mark.parametrize("env_id", TASK_IDS + ["piars/FlatGround-v0"])
def test_both_engines_give_the_same_spaces_terrain_and_info_keys(env_id):
    made = {engine: gym.make(env_id, engine=engine, time_limit_s=0.2).unwrapped
            for engine in ENGINES}
    try:
        first = {}
        for engine, env in made.items():
            obs, info = env.reset(seed=4)
            _, _, _, _, step_info = env.step(np.zeros(20, np.float32))
            layout = getattr(env.scene, "layout", None)
            first[engine] = (env.observation_space, env.action_space, sorted(obs), sorted(info),
                             sorted(step_info), layout)
        mujoco_view, pybullet_view = first["mujoco"], first["pybullet"]
        assert mujoco_view == pybullet_view  # spaces, keys and the seeded terrain itself
    finally:
        for env in made.values():
            env.close()
