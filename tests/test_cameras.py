"""Depth cameras: linear planar depth, (H, W) orientation, mounts, frame stacking."""

import math
from dataclasses import replace

import numpy as np
import pytest

from physics_worlds import ENGINES, box, box_world
from piars.envs.depth import NO_NOISE
from piars.envs.physics.multiray import depth_image_multiray
from piars.envs.sensors.cameras import (
    BELLY_MOUNT_POSITION_BASE_M,
    FRONT_MOUNT_POSITION_BASE_M,
    DepthCamera,
    d435_front_config,
    default_cameras,
    l515_belly_config,
    linearise_depth_buffer,
)
from piars.errors import ConfigError

LEVEL = (0.0, 0.0, 0.0, 1.0)
YAWED_AROUND = (0.0, 0.0, 1.0, 0.0)  # 180 deg about z


@pytest.fixture(params=ENGINES)
def engine(request):
    return request.param


@pytest.fixture
def worlds(engine):
    """world(*boxes): a fresh world of the engine with a floor at z = 0 and the boxes."""
    made = []

    def make(*boxes):
        made.append(box_world(engine, [box(c, h) for c, h in boxes]))
        return made[-1]

    yield make
    for world in made:
        world.close()


def test_linearisation_inverts_the_perspective_depth_buffer():
    near, far = 0.2, 6.0
    z_m = np.array([0.2, 0.5, 1.0, 3.0, 6.0])
    ndc = (far + near) / (far - near) - 2.0 * far * near / ((far - near) * z_m)
    window = 0.5 * (ndc + 1.0)
    np.testing.assert_allclose(linearise_depth_buffer(window, near, far), z_m, rtol=1e-5)


def test_belly_camera_sees_planar_depth_equal_to_its_height(worlds):
    camera = DepthCamera(replace(l515_belly_config(), noise=NO_NOISE))
    base_height = 0.45
    raw = camera.render_depth_m(worlds(), [1.0, 2.0, base_height], LEVEL)
    assert raw.shape == (48, 64) and raw.dtype == np.float32
    expected = base_height + BELLY_MOUNT_POSITION_BASE_M[2]
    # Planar (z) depth of a plane facing the camera is the same in every pixel.
    np.testing.assert_allclose(raw, expected, atol=2e-3)


def test_front_camera_axis_depth_rows_and_columns(worlds):
    camera = DepthCamera(replace(d435_front_config(), noise=NO_NOISE))
    pitch = camera.config.pitch_down_rad
    base = np.array([0.0, 0.0, 0.45])
    height = base[2] + FRONT_MOUNT_POSITION_BASE_M[2]
    raw = camera.render_depth_m(worlds(), base, LEVEL)
    centre = raw[23:25, 31:33].mean()
    assert abs(centre - height / math.sin(pitch)) < 0.02
    # Image rows run top (far, ahead) to bottom (near): the (H, W) layout, not (W, H).
    column = raw[:, 32]
    assert np.all(np.diff(column) < 0)
    # A box on the robot's right shows up in the right half of the image.
    eye = base + FRONT_MOUNT_POSITION_BASE_M
    world = worlds(([eye[0] + height / math.tan(pitch), -0.4, 0.1], [0.1, 0.1, 0.1]))
    with_box = camera.render_depth_m(world, base, LEVEL)
    changed = np.abs(with_box - raw) > 0.02
    assert changed[:, 32:].sum() > 10 and changed[:, :32].sum() == 0


def test_yawing_the_base_turns_the_view(worlds):
    camera = DepthCamera(replace(d435_front_config(), noise=NO_NOISE))
    plane = camera.render_depth_m(worlds(), [0, 0, 0.45], LEVEL)
    world = worlds(([0.55, 0.0, 0.1], [0.1, 0.2, 0.1]))  # in view of the face-mounted camera
    facing = camera.render_depth_m(world, [0, 0, 0.45], LEVEL)
    away = camera.render_depth_m(world, [0, 0, 0.45], YAWED_AROUND)
    assert (facing < plane - 0.1).sum() > 50
    np.testing.assert_allclose(away, plane, atol=1e-4)


def test_observe_runs_the_pipeline_and_stacks_frames(worlds):
    client = worlds()
    front, belly = default_cameras(frame_stack=3)
    assert front.name == "depth_front" and belly.name == "depth_rear"
    assert belly.output_shape == (3, 24, 32)
    rng = np.random.default_rng(0)
    first = belly.observe(client, [0, 0, 0.45], LEVEL, rng)
    assert first.shape == (3, 24, 32) and first.dtype == np.float32
    np.testing.assert_array_equal(first[0], first[2])  # repeated first frame
    second = belly.observe(client, [0, 0, 0.60], LEVEL, rng)
    np.testing.assert_array_equal(second[1], first[2])  # oldest first
    assert abs(second[2].mean() - 0.48) < 0.01 and abs(second[1].mean() - 0.33) < 0.01
    belly.reset()
    third = belly.observe(client, [0, 0, 0.60], LEVEL, rng)
    assert abs(third[0].mean() - 0.48) < 0.01
    single = DepthCamera(d435_front_config()).observe(client, [0, 0, 0.45], LEVEL, rng)
    assert single.shape == (1, 24, 32) and np.isfinite(single).all()
    assert single.min() >= 0.2 and single.max() <= 3.0


def test_navigation_front_camera_looks_about_three_metres_ahead():
    front, _ = default_cameras(navigation=True)
    front = DepthCamera(replace(front.config, noise=NO_NOISE))
    height = 0.45 + FRONT_MOUNT_POSITION_BASE_M[2]
    ahead_m = height / math.tan(front.config.pitch_down_rad)
    assert 2.5 < ahead_m < 3.5
    assert front.config.far_m > ahead_m


def test_bad_camera_config_raises():
    with pytest.raises(ConfigError, match="horizontal_fov_deg"):
        replace(d435_front_config(), horizontal_fov_deg=0.0)
    with pytest.raises(ConfigError, match="render_width_px"):
        replace(d435_front_config(), render_width_px=16)
    with pytest.raises(ConfigError, match="frame_stack"):
        replace(d435_front_config(), frame_stack=0)


def test_belly_image_right_is_robot_forward(worlds):
    camera = DepthCamera(replace(l515_belly_config(), noise=NO_NOISE))
    plane = camera.render_depth_m(worlds(), [0, 0, 0.45], LEVEL)
    world = worlds(([0.15, 0.0, 0.05], [0.03, 0.03, 0.05]))  # ahead of the camera, centred
    changed = np.abs(camera.render_depth_m(world, [0, 0, 0.45], LEVEL) - plane) > 0.02
    rows, cols = np.nonzero(changed)
    assert cols.size > 0 and cols.min() > 40 and abs(rows.mean() - 23.5) < 3


def test_floor_and_box_give_the_analytic_depth_within_a_millimetre(worlds):
    """Planar depth of a floor at a known height, then of a box face at a known distance."""
    belly = DepthCamera(replace(l515_belly_config(), noise=NO_NOISE))
    base = np.array([0.3, -0.2, 0.52])
    raw = belly.render_depth_m(worlds(), base, LEVEL)
    np.testing.assert_allclose(raw, base[2] + BELLY_MOUNT_POSITION_BASE_M[2], atol=1e-3)
    # A level camera (no pitch), 2 m up, facing a wall-like box whose near face is 1.234 m
    # ahead: every pixel sees the face (the floor would only come into view 3.5 m ahead).
    level = DepthCamera(replace(d435_front_config(pitch_down_rad=0.0), noise=NO_NOISE))
    base = np.array([0.3, -0.2, 2.0])
    face_x = base[0] + FRONT_MOUNT_POSITION_BASE_M[0] + 1.234
    world = worlds(([face_x + 0.5, base[1], 1.5], [0.5, 3.0, 3.0]))
    raw = level.render_depth_m(world, base, LEVEL)
    np.testing.assert_allclose(raw, 1.234, atol=1e-3)


@pytest.mark.parametrize("task", ["UnevenSteppingStones", "QuincuncialPiles",
                                  "IndoorNavigation"])
def test_mujoco_ray_casting_matches_mj_multiray_with_the_robot_in_view(task):
    # Stones: few large boxes and the robot's legs; piles: about a hundred small boxes, each
    # tested on its own pixel rectangle; rooms: long walls seen from inside, partly behind the
    # camera.
    import gymnasium as gym

    env = gym.make(f"piars/{task}-v0", engine="mujoco").unwrapped
    try:
        env.reset(seed=2)
        for _ in range(6):
            env.step(np.zeros(20, np.float32))  # legs in swing, under the belly camera
        robot, world = env.robot, env.world
        for camera in env.cameras:
            eye, forward, up = camera.pose_world(robot.base_position_world,
                                                 robot.base_quaternion_xyzw)
            view = camera.depth_view(eye, forward, up)
            fast, reference = world.depth_image(view), depth_image_multiray(world, view)
            assert np.abs(fast - reference).max() < 1e-5
            assert (reference < camera.config.far_m).mean() > 0.5  # it sees something
        if task != "UnevenSteppingStones":
            return
        belly = env.cameras[1]
        eye, forward, up = belly.pose_world(robot.base_position_world, robot.base_quaternion_xyzw)
        legs = world.depth_image(belly.depth_view(eye, forward, up))
        terrain_only = world.depth_image(replace(belly.depth_view(eye, forward, up),
                                                 sees_robot=False))
        assert (legs < terrain_only - 0.05).sum() > 20  # the belly camera sees the legs
    finally:
        env.close()


def test_each_course_version_fixes_its_camera_layout_and_nothing_else():
    import gymnasium as gym

    import piars  # noqa: F401
    from piars.envs import registered_camera_layout
    from piars.envs.sensors.cameras import CAMERA_LAYOUTS

    old = gym.make("piars/UnevenSteppingStones-v0", randomize_dynamics=False).unwrapped
    new = gym.make("piars/UnevenSteppingStones-v1", randomize_dynamics=False).unwrapped
    try:
        assert (old.camera_layout, new.camera_layout) == ("front45", "under60")
        assert registered_camera_layout("piars/UnevenSteppingStones-v0") == "front45"
        assert registered_camera_layout("piars/IndoorNavigation-v0") is None
        pitches = [math.degrees(env.cameras[0].config.pitch_down_rad) for env in (old, new)]
        assert np.allclose(pitches, [45.0, 60.0])
        assert new.cameras[0].config.sees_robot and not old.cameras[0].config.sees_robot
        # -v1 moves the D435 under the chassis nose and the L515 5 cm back; the same images
        assert old.cameras[0].config.mount_position_base_m == (0.29, 0.0, -0.03)
        assert new.cameras[0].config.mount_position_base_m == (0.15, 0.0, -0.12)
        assert new.cameras[1].config.mount_position_base_m == (-0.05, 0.0, -0.12)
        assert old.cameras[1].config == replace(new.cameras[1].config,
                                                mount_position_base_m=(0.0, 0.0, -0.12))
        assert old.observation_space == new.observation_space
        old.reset(seed=5)
        new.reset(seed=5)
        assert old.scene.layout == new.scene.layout  # the same course for the same seed
        assert set(CAMERA_LAYOUTS) == {"front45", "front70", "under60"}
    finally:
        old.close()
        new.close()
    with pytest.raises(ConfigError, match="camera_layout: must be one of"):
        gym.make("piars/UnevenSteppingStones-v1", camera_layout="front60")
