"""`render_mode="rgb_array"`: the task's video view, depth images inset, goal/path/finish drawn."""

import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import piars  # noqa: F401  (registers the environments)
from piars.envs.rendering import (
    FINISH_RGB,
    GOAL_RGB,
    INSET_SCALE,
    PATH_RGB,
    CameraView,
    chase_view,
    project_px,
    task_markers,
)


@pytest.mark.parametrize("engine", ["mujoco", "pybullet"])
def test_render_insets_both_depth_images(engine):
    env = gym.make("piars/UnevenSteppingStones-v1", render_mode="rgb_array", engine=engine)
    try:
        obs, _ = env.reset(seed=0)
        obs, *_ = env.step(np.zeros(20, dtype=np.float32))
        frame = env.render()
        base = env.unwrapped
        assert frame.dtype == np.uint8 and frame.shape == (
            base.config.render_height_px, base.config.render_width_px, 3)
        h, w = 24 * INSET_SCALE, 32 * INSET_SCALE
        tiles = {"depth_front": frame[4:4 + h, 4:4 + w],
                 "depth_rear": frame[4:4 + h, -4 - w:-4]}
        for key, tile in tiles.items():
            # a grey tile (R = G = B) that shows this step's depth image: nearer is brighter
            assert (tile[..., 0] == tile[..., 1]).all() and (tile[..., 1] == tile[..., 2]).all()
            depth = obs[key][-1] if obs[key].ndim == 3 else obs[key]
            grey = tile[::INSET_SCALE, ::INSET_SCALE, 0].astype(float)
            if np.ptp(depth) > 1e-3:
                assert np.corrcoef(grey.ravel(), -depth.ravel())[0, 1] > 0.99
        # the scene view itself is in colour
        centre = frame[frame.shape[0] // 2 - 20:frame.shape[0] // 2 + 20]
        assert np.abs(centre[..., 0].astype(int) - centre[..., 2]).max() > 10
    finally:
        env.close()


def test_camera_view_matrices_are_pybullets():
    import pybullet

    view = CameraView((2.0, -1.0, 1.5), (1.0, 2.0, 0.5), (0.0, 0.0, 1.0), 60.0, 0.05, 30.0)
    client = pybullet.connect(pybullet.DIRECT)
    try:
        theirs = pybullet.computeViewMatrix(view.eye_world, view.target_world, view.up_world,
                                            physicsClientId=client)
    finally:
        pybullet.disconnect(client)
    np.testing.assert_allclose(view.view_matrix(), np.reshape(theirs, (4, 4)).T, atol=1e-6)
    proj = pybullet.computeProjectionMatrixFOV(60.0, 4 / 3, 0.05, 30.0)
    np.testing.assert_allclose(view.projection_matrix(4 / 3), np.reshape(proj, (4, 4)).T,
                               rtol=1e-6, atol=1e-6)
    (x, y), = project_px(view.clip_from_world(4 / 3), 160, 120, np.array([view.target_world]))
    assert x == pytest.approx(80.0, abs=1e-6) and y == pytest.approx(60.0, abs=1e-6)
    # The chase view of the courses is the one the videos always had (yaw 45, pitch -25).
    chase = chase_view(np.array([1.0, 2.0, 0.5]))
    np.testing.assert_allclose(np.subtract(chase.eye_world, chase.target_world),
                               [1.0254, -1.0254, 0.6762], atol=1e-4)


def _colour_pixels(frame, rgb):
    return int((frame == np.array(rgb, np.uint8)).all(axis=-1).sum())


@pytest.mark.parametrize("seed", [0, 4])
def test_navigation_video_shows_the_robot_the_goal_and_the_path(seed):
    # Seed 4 after 20 steps is where the old tracking camera saw only a wall.
    env = gym.make("piars/IndoorNavigation-v0", render_mode="rgb_array")
    try:
        env.reset(seed=seed)
        for _ in range(20):
            env.step(np.zeros(20, dtype=np.float32))
        base = env.unwrapped
        view = base.video_view()
        _, robot = base.camera_image(view, robot_mask=True)
        assert robot.sum() >= 50, int(robot.sum())  # the robot's own pixels, by segmentation
        frame = env.render()
        assert _colour_pixels(frame, GOAL_RGB) >= 20  # the goal ring (or the edge arrow)
        assert _colour_pixels(frame, PATH_RGB) >= 20  # the geodesic path
        # The path runs from the robot to the goal.
        markers = task_markers(base.task, base.scene, base.robot.base_position_world)
        path = markers["path"]
        assert np.hypot(*(path[0, :2] - base.robot.base_position_world[:2])) < 0.1
        assert np.hypot(*(path[-1, :2] - base.task.goal_xy_m)) < 0.1
    finally:
        env.close()


def test_course_video_outlines_the_finish_and_keeps_the_chase_view():
    env = gym.make("piars/FourStoneCourse-v1", render_mode="rgb_array")
    try:
        env.reset(seed=0)
        base = env.unwrapped
        view = base.video_view()
        assert view == chase_view(base.robot.base_position_world)
        _, robot = base.camera_image(view, robot_mask=True)
        assert robot.sum() >= 500
        markers = task_markers(base.task, base.scene, base.robot.base_position_world)
        stone = base.scene.finish_stone
        assert markers["finish"][:, 0].min() == pytest.approx(
            stone.centre_world_m[0] - stone.half_extents_m[0])
        assert _colour_pixels(env.render(), FINISH_RGB) >= 10  # the arrow towards the finish
    finally:
        env.close()


def _mujoco_gl_after(code: str, env: dict[str, str]) -> str:
    env = {k: v for k, v in os.environ.items()
           if k not in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY")} | env
    out = subprocess.run([sys.executable, "-c", code + "; print(os.environ.get('MUJOCO_GL'))"],
                         env=env, capture_output=True, text=True, check=True)
    return out.stdout.strip().splitlines()[-1]


def test_import_piars_leaves_the_opengl_backend_to_the_user():
    assert _mujoco_gl_after("import os, piars", {}) == "None"
    # The physics package picks headless EGL only without a display and a user's choice.
    assert _mujoco_gl_after("import os, piars.envs.physics", {}) == "egl"
    assert _mujoco_gl_after("import os, piars.envs.physics", {"DISPLAY": ":0"}) == "None"
    assert _mujoco_gl_after("import os, piars.envs.physics", {"MUJOCO_GL": "osmesa"}) == "osmesa"


def test_a_video_is_refused_in_one_line_when_mujoco_was_imported_with_glfw_and_no_display():
    # mujoco fixes its OpenGL backend at its own import: imported first, without MUJOCO_GL or a
    # display, it picked GLFW, which would abort the process at the first frame
    env = {k: v for k, v in os.environ.items()
           if k not in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY")}
    code = ("import mujoco, gymnasium as gym, piars\n"
            "env = gym.make('piars/FlatGround-v0', render_mode='rgb_array')\n"
            "env.reset(seed=0)\n"
            "try:\n    env.render()\nexcept RuntimeError as exc:\n    print('refused:', exc)\n")
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          timeout=300, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "refused: MuJoCo videos need MUJOCO_GL=egl or osmesa without a display" in done.stdout
    assert "set MUJOCO_GL=egl before anything imports mujoco" in done.stdout


def test_mujoco_videos_draw_the_robot_s_meshes_without_touching_the_simulation():
    import mujoco

    from piars.envs.physics.mujoco_laikago import VISUAL_GEOM_GROUP

    filmed = gym.make("piars/FourStoneCourse-v1", render_mode="rgb_array", engine="mujoco")
    plain = gym.make("piars/FourStoneCourse-v1", engine="mujoco")
    try:
        (obs_f, _), (obs_p, _) = filmed.reset(seed=3), plain.reset(seed=3)
        action = np.full(20, 0.1, dtype=np.float32)
        for _ in range(5):
            filmed.render()
            obs_f, *_ = filmed.step(action)
            obs_p, *_ = plain.step(action)
        for key in obs_p:  # drawing a frame changes nothing that is simulated
            np.testing.assert_array_equal(obs_f[key], obs_p[key])
        world = filmed.unwrapped.world
        simulated = world.model
        video = world._video.posed(world._spec, simulated, world.data)[0]
        assert not (simulated.geom_type == mujoco.mjtGeom.mjGEOM_MESH).any()
        meshes = video.geom_type == mujoco.mjtGeom.mjGEOM_MESH
        assert meshes.sum() == 13  # the chassis, and a hip motor, thigh and shank per leg
        assert (video.geom_contype[meshes] == 0).all()
        assert (video.geom_conaffinity[meshes] == 0).all()
        assert (video.geom_group[meshes] == VISUAL_GEOM_GROUP).all()
        # the meshes weigh nothing (the episode's randomisation scales the simulated copy)
        np.testing.assert_array_equal(video.body_mass, world._nominal_mass)
        np.testing.assert_array_equal(video.body_inertia, world._nominal_inertia)
        # the robot's pixels are its meshes' (the collision boxes are not drawn)
        base = filmed.unwrapped
        _, robot = base.camera_image(base.video_view(), robot_mask=True)
        assert robot.sum() >= 500
    finally:
        filmed.close()
        plain.close()
