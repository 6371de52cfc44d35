"""The sensor-limited oracle's view of the ground: what the current depth frames' rays reach."""

import math
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

import piars  # noqa: F401  (registers the ids)
from piars.envs.oracle import ImageLimitedOracle, SensorLimitedOracle
from piars.envs.physics.world import DepthView
from piars.envs.terrain_view import DepthFrame, DepthImageTerrain, VisibleTerrain
from piars.errors import ConfigError


class _Plane:
    """A scene whose ground is z = 0 for x < gap_from_m and a gap beyond."""

    layout = None

    def __init__(self, gap_from_m: float = math.inf) -> None:
        self.gap_from_m = gap_from_m

    def ground_height_m(self, x: float, y: float) -> float:
        return 0.0 if x < self.gap_from_m else -math.inf


def _down_view(height_m: float = 1.0) -> DepthView:
    """A 90 x 90 deg camera at (0, 0, height) looking straight down, image up = world +x."""
    return DepthView(np.array([0.0, 0.0, height_m]), np.array([0.0, 0.0, -1.0]),
                     np.array([1.0, 0.0, 0.0]), 90.0, 90.0, 0.1, 6.0, 20, 20)


def test_a_point_is_seen_where_its_pixel_reaches_it_and_not_behind_an_obstacle():
    depth = np.full((20, 20), 1.0)  # the floor, 1 m below the camera
    depth[0:5, :] = 0.5  # something 0.5 m above the floor over the image's top quarter (+x)
    frame = DepthFrame(_down_view(), depth, range_far_m=3.0)
    # The field of view is x, y in [-1, 1] at the floor; the top rows are x in [0.5, 1].
    points = np.array([[0.0, 0.0, 0.0],    # straight below: seen
                       [-0.9, 0.4, 0.0],   # near the image's lower edge: seen
                       [0.7, 0.0, 0.0],    # under the obstacle: hidden
                       [1.2, 0.0, 0.0],    # outside the field of view
                       [0.4, 0.0, 0.5]])   # the obstacle's own top (0.5 m up): seen
    assert frame.sees(points).tolist() == [True, True, False, False, True]


def test_range_limits_what_is_seen():
    frame = DepthFrame(_down_view(height_m=4.0), np.full((20, 20), 4.0), range_far_m=3.0)
    assert not frame.sees(np.array([[0.0, 0.0, 0.0]]))[0]  # 4 m away, the range is 3 m
    assert frame.sees(np.array([[0.0, 0.0, 1.5]]))[0]  # a surface 2.5 m away would be seen


def test_visible_terrain_is_true_where_seen_and_the_stance_height_elsewhere():
    depth = np.full((20, 20), 1.0)  # a surface at z = 0 under the whole image
    frame = DepthFrame(_down_view(), depth, 3.0)
    terrain = VisibleTerrain(_Plane(), [frame], assumed_height_m=0.2)
    # In view: the true height; out of view (x = 1.5): the assumed one.
    assert terrain.heights_m(np.array([0.5, -0.5, 1.5]), np.zeros(3)).tolist() == [0.0, 0.0, 0.2]

    # Over a gap (x >= 0) the rays must pass the assumed level unblocked: then the gap is
    # known (-inf); hidden under an obstacle above that level it is not.
    depth[0:5, :] = 0.5  # an obstacle 0.5 m up over x in [0.5, 1]
    terrain = VisibleTerrain(_Plane(gap_from_m=0.0), [frame], assumed_height_m=0.0)
    heights = terrain.heights_m(np.array([-0.5, 0.2, 0.7, 1.5]), np.zeros(4))
    assert heights.tolist() == [0.0, -math.inf, 0.0, 0.0]


def _spawned(env_id: str):
    env = gym.make(env_id, randomize_dynamics=False)
    env.reset(seed=3)
    return env


@pytest.mark.parametrize("env_id, landing_strip_seen", [
    ("piars/UnevenSteppingStones-v0", False), ("piars/UnevenSteppingStones-v1", True)])
def test_the_v1_cameras_see_where_the_front_feet_land_and_the_v0_cameras_do_not(
        env_id, landing_strip_seen):
    env = _spawned(env_id)
    try:
        oracle = SensorLimitedOracle()
        base = env.unwrapped
        terrain = VisibleTerrain(base.scene, oracle.frames(env), assumed_height_m=0.0)
        position = base.robot.base_position_world
        # The start platform is flat and 1-1.2 m long: the ground 0.20-0.31 m ahead of the
        # base (where the front feet land, on the lines y = +-0.13 m) is the platform.
        ahead = np.arange(0.20, 0.31, 0.01)
        for y in (-0.13, 0.13):
            seen = terrain.seen(position[0] + ahead, np.full(ahead.shape, position[1] + y))
            assert seen.all() == landing_strip_seen, (env_id, y, seen)
        # Both layouts see under the belly and 0.5 m ahead.
        assert terrain.seen(position[0] + np.array([0.0, 0.5]), np.full(2, position[1])).all()
    finally:
        env.close()


def test_the_sensor_oracle_acts_validly_and_needs_cameras():
    env = _spawned("piars/UnevenSteppingStones-v1")
    try:
        action = SensorLimitedOracle().act(env)
        assert action.shape == (20,) and np.all(np.abs(action) <= 1.0)
    finally:
        env.close()
    blind = gym.make("piars/UnevenSteppingStones-v1", cameras=False)
    blind.reset(seed=0)
    try:
        with pytest.raises(ConfigError, match="has no cameras"):
            SensorLimitedOracle().act(blind)
    finally:
        blind.close()


def test_the_image_terrain_reads_each_point_from_its_nearest_pixel():
    # 20 x 20 pixels over x, y in [-1, 1] (10 cm apart): the floor 1 m below the camera, and
    # over x > 0 (the image's top half) a drop of 0.5 m: a gap
    depth = np.full((20, 20), 1.0)
    depth[:10, :] = 1.5
    terrain = DepthImageTerrain([DepthFrame(_down_view(), depth, 3.0)], assumed_height_m=0.0)
    heights = terrain.heights_m(np.array([-0.52, -0.05, 0.05, 0.5, 1.5]), np.zeros(5))
    # on the floor; the last floor pixel (centre x = -0.05); the first gap pixel; the gap;
    # beyond the image: unseen, the assumed height
    assert heights.tolist() == [0.0, 0.0, -math.inf, -math.inf, 0.0]
    assert terrain.seen(np.array([0.5, 1.5]), np.zeros(2)).tolist() == [True, False]
    # The edge is placed to a pixel: the true edge at x = 0 reads as the pixels give it.
    coarse_view = replace(_down_view(), width_px=10, height_px=10)
    coarse = DepthImageTerrain([DepthFrame(coarse_view, depth[::2, ::2], 3.0)],
                               assumed_height_m=0.0)
    # (a 10 x 10 image of the same view: pixels 20 cm apart, the first gap pixel centred at
    # x = 0.1 and the last floor pixel at x = -0.1; 0.02 m is nearer the floor's)
    assert coarse.heights_m(np.array([-0.02, 0.02]), np.zeros(2)).tolist() == [0.0, -math.inf]
    # A point more than gap_drop_m above the stance level (a leg, say) gives no sample.
    tall = depth.copy()
    tall[15, 10] = 0.5
    assert DepthImageTerrain([DepthFrame(_down_view(), tall, 3.0)],
                             0.0).samples_z.size == depth.size - 1
    with pytest.raises(ValueError, match="reach"):
        DepthImageTerrain([], 0.0, reach=0.0)


def test_the_image_oracle_reads_the_start_platform_from_the_policys_images():
    env = _spawned("piars/UnevenSteppingStones-v1")
    try:
        oracle = ImageLimitedOracle()
        action = oracle.act(env)
        assert action.shape == (20,) and np.all(np.abs(action) <= 1.0)
        frames = oracle.image_frames(env)
        assert [f.depth_m.shape for f in frames] == [(24, 32), (24, 32)]
        base = env.unwrapped
        position = base.robot.base_position_world
        platform = base.robot_state().ground_height_m
        terrain = oracle.last_terrain
        # where the front feet land (0.20-0.31 m ahead, on the platform): seen, and the
        # platform's height to the millimetre (the feet's own pixels are left out)
        ahead = position[0] + np.arange(0.20, 0.31, 0.01)
        for y in (-0.13, 0.13):
            lateral = np.full(ahead.shape, position[1] + y)
            assert terrain.seen(ahead, lateral).all()
            np.testing.assert_allclose(terrain.heights_m(ahead, lateral), platform, atol=1e-3)
    finally:
        env.close()
