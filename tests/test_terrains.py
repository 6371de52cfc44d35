"""Terrain generators: the paper's distributions, reproducibility, ground height, scenes."""

import math
from dataclasses import replace

import numpy as np
import pytest

from physics_worlds import add_free_box, free_box_position
from piars.envs.physics import ENGINES, DepthView, make_world
from piars.envs.physics.settings import PhysicsSettings
from piars.envs.terrains import indoor_navigation, moving_platforms, quincuncial_piles
from piars.envs.terrains import stepping_stones as stones
from piars.envs.terrains.boxes import Box, BoxTerrainScene
from piars.errors import ConfigError


@pytest.fixture(params=ENGINES)
def world(request):
    made = make_world(request.param, PhysicsSettings())
    made.reset()
    yield made
    made.close()


def _gap(a, b):
    return (b.centre_world_m[0] - b.half_extents_m[0]) - (a.centre_world_m[0] + a.half_extents_m[0])


def _top_under(world, x, y):
    """The simulator's answer: planar depth of a tiny camera looking straight down from 2 m."""
    view = DepthView(np.array([x, y, 2.0]), np.array([0.0, 0.0, -1.0]), np.array([1.0, 0.0, 0.0]),
                     0.1, 0.1, 0.05, 10.0, 2, 2)
    return 2.0 - float(world.depth_image(view).mean())


def _stone_boxes(layout):
    """Stones in course order (the first box is the start platform)."""
    return sorted(layout.boxes, key=lambda b: b.centre_world_m[0])


@pytest.mark.parametrize("seed", range(5))
def test_stepping_stones_default_heights_are_per_stone_offsets(seed):
    """Default reading: each element's height offset from a base level is U[0.13, 0.2]."""
    layout = stones.generate(np.random.default_rng(seed), stones.UNEVEN_STEPPING_STONES)
    tops = np.array([b.top_m for b in _stone_boxes(layout)[:-1]])
    assert tops[0] == 0.0  # the start platform
    assert tops.max() - tops.min() <= 0.07 + 1e-9  # every offset lies in the same 7 cm range
    assert np.abs(np.diff(tops)).max() > 0.01  # and the course is uneven
    many = np.concatenate([[b.top_m for b in _stone_boxes(stones.generate(
        np.random.default_rng(s), stones.UNEVEN_STEPPING_STONES))[1:-1]] for s in range(40)])
    assert many.min() < -0.05 and many.max() > 0.05  # both signs relative to the start


@pytest.mark.parametrize("seed", range(5))
def test_stepping_stones_follow_the_paper_distributions(seed):
    config = replace(stones.UNEVEN_STEPPING_STONES, height_mode="neighbour_step")
    layout = stones.generate(np.random.default_rng(seed), config)
    boxes = _stone_boxes(layout)
    assert len(boxes) == config.num_stones + 2  # start and end platform
    course = boxes[1:-1]
    tops = [b.top_m for b in boxes[:-1]]
    for box in course:
        assert 0.55 <= 2 * box.half_extents_m[1] <= 0.7
        assert 0.5 <= 2 * box.half_extents_m[0] <= 0.8
    for a, b in zip(boxes[:-1], boxes[1:], strict=True):
        gap = _gap(a, b)
        assert 0.05 - 1e-9 <= gap <= 0.1 + 1e-9
    offsets = np.abs(np.diff(tops))
    assert (offsets >= 0.13 - 1e-9).all() and (offsets <= 0.2 + 1e-9).all()
    assert max(abs(t) for t in tops) <= config.max_abs_height_m + 1e-9
    assert boxes[-1].top_m == pytest.approx(tops[-1])
    assert layout.floor_height_m == pytest.approx(min(tops) - 0.5)
    assert layout.finish_x_m > course[-1].centre_world_m[0]


def test_generators_are_reproducible_and_vary():
    for generate in (stones.generate, quincuncial_piles.generate, moving_platforms.generate):
        a = generate(np.random.default_rng(7))
        b = generate(np.random.default_rng(7))
        c = generate(np.random.default_rng(8))
        assert a == b
        assert a != c


def _neighbour_steps_m(config, seeds):
    """|top difference| of every pair of neighbouring elements over the courses of ``seeds``."""
    return np.concatenate([
        np.abs(np.diff([b.top_m for b in _stone_boxes(stones.generate(
            np.random.default_rng(seed), config))])) for seed in seeds])


def test_easy_stepping_stones_change_height_less_than_the_default():
    # The paper: "an easier version of uneven stepping stones where stone heights change less".
    easy = _neighbour_steps_m(stones.EASY_STEPPING_STONES, range(100))
    default = _neighbour_steps_m(stones.UNEVEN_STEPPING_STONES, range(100))
    assert len(easy) == len(default)  # the same number of stones, only the heights differ
    assert easy.mean() < default.mean(), (easy.mean(), default.mean())
    assert easy.max() < default.max(), (easy.max(), default.max())
    assert easy.max() <= 0.03 + 1e-9
    assert easy.mean() > 0.005  # still uneven


def test_variants_easy_and_four_stone_course():
    course = stones.generate(np.random.default_rng(0), stones.FOUR_STONE_COURSE)
    boxes = _stone_boxes(course)
    assert len(boxes) == 4  # the start stone and three more; no end platform
    for a, b in zip(boxes[:-1], boxes[1:], strict=True):
        gap = _gap(a, b)
        assert 0.12 - 1e-9 <= gap <= 0.18 + 1e-9
    last = boxes[-1]
    assert last.centre_world_m[0] - last.half_extents_m[0] < course.finish_x_m < (
        last.centre_world_m[0] + last.half_extents_m[0])


def test_ground_height_on_stones_and_over_gaps(world):
    scene = stones.SteppingStonesScene()
    spawn = scene.build(world, np.random.default_rng(2))
    world.finalize()
    assert spawn.position_world[2] == 0.0 and spawn.yaw_rad == 0.0
    boxes = _stone_boxes(scene.layout)
    for a, b in zip(boxes[:-1], boxes[1:], strict=True):
        gap_x = 0.5 * ((a.centre_world_m[0] + a.half_extents_m[0])
                       + (b.centre_world_m[0] - b.half_extents_m[0]))
        assert scene.ground_height_m(gap_x, 0.0) == -math.inf
        assert scene.ground_height_m(b.centre_world_m[0], 0.0) == pytest.approx(b.top_m)
        assert scene.ground_height_m(b.centre_world_m[0], 0.5) == -math.inf  # beside the stone
    # The simulator agrees: looking down onto a stone sees its top.
    b = boxes[3]
    assert _top_under(world, b.centre_world_m[0], 0.0) == pytest.approx(b.top_m, abs=1e-3)


@pytest.mark.parametrize("seed", range(3))
def test_quincuncial_piles_lattice(seed):
    layout = quincuncial_piles.generate(np.random.default_rng(seed))
    piles = [b for b in layout.boxes if b.half_extents_m[0] == pytest.approx(0.075)]
    assert len(piles) > 60
    yaw = piles[0].yaw_rad
    assert -0.1 <= yaw <= 0.1 and all(p.yaw_rad == yaw for p in piles)
    tops = np.array([p.top_m for p in piles])
    assert 0.009 < tops.std() < 0.021 and np.abs(tops).max() <= 0.045 + 1e-9
    # Undo the rotation: piles sit on a checkerboard with steps in [0.13, 0.17] in x and y.
    xy = np.array([p.centre_world_m[:2] for p in piles])
    c, s = math.cos(yaw), math.sin(yaw)
    u = c * xy[:, 0] + s * xy[:, 1]
    v = -s * xy[:, 0] + c * xy[:, 1]
    rows = np.unique(np.round(u, 6))
    step_x = np.diff(rows)
    assert np.allclose(step_x, step_x[0]) and 0.13 <= step_x[0] <= 0.17
    first_row = np.sort(v[np.isclose(u, rows[0])])
    second_row = np.sort(v[np.isclose(u, rows[1])])
    step_y = np.diff(first_row)[0] / 2.0
    assert 0.13 <= step_y <= 0.17
    # Quincunx: the next row is shifted by half its pitch.
    assert abs(abs(second_row[0] - first_row[0]) - step_y) < 1e-6


def test_pile_field_ground_height_has_holes(world):
    scene = quincuncial_piles.QuincuncialPilesScene(
        replace(quincuncial_piles.QUINCUNCIAL_PILES, yaw_rad=(0.0, 0.0),
                spacing_m=(0.16, 0.16)))
    scene.build(world, np.random.default_rng(0))
    world.finalize()
    pile = next(b for b in scene.layout.boxes if b.half_extents_m[0] == pytest.approx(0.075))
    x, y = pile.centre_world_m[:2]
    assert scene.ground_height_m(x, y) == pytest.approx(pile.top_m)
    assert scene.ground_height_m(x + 0.16, y) == -math.inf  # the empty checkerboard cell
    assert _top_under(world, x, y) == pytest.approx(pile.top_m, abs=1e-3)


def test_moving_platforms_distribution():
    layout = moving_platforms.generate(np.random.default_rng(4))
    assert len(layout.moving) == 10
    axes = [m.axis_world for m in layout.moving]
    assert axes.count((0.0, 1.0, 0.0)) == 5 and axes.count((0.0, 0.0, 1.0)) == 5
    for m in layout.moving:
        assert 0.10 <= m.amplitude_m <= 0.15 and 0.4 <= m.frequency_hz <= 1.0
        assert 0.0 <= m.phase_rad < 2 * math.pi


def test_moving_platform_carries_a_box_resting_on_it(world):
    layout = moving_platforms.generate(np.random.default_rng(1))
    scene = BoxTerrainScene(lambda rng: layout)
    scene.build(world, np.random.default_rng(0))
    probes, start = [], []
    for m in layout.moving[:4]:
        centre = np.asarray(m.box.centre_world_m) + m.offset_m(0.0)
        top = centre[2] + m.box.half_extents_m[2]
        start.append(np.array([centre[0], centre[1], top + 0.1]))
        probes.append(add_free_box(world, Box(tuple(start[-1]), (0.1, 0.1, 0.1)), mass_kg=25.0))
    world.finalize()
    start = [free_box_position(world, p) for p in probes]  # as built (before any step)
    control_steps = round(0.01 / world.time_step_s)
    for i in range(150):  # 1.5 s in control-sized stretches of 10 ms
        world.advance(control_steps)
        scene.update(world, (i + 1) * 0.01)
    platforms = world.platform_positions()
    for k, (m, probe, p0) in enumerate(zip(layout.moving[:4], probes, start, strict=True)):
        platform = platforms[k]
        target = np.asarray(m.box.centre_world_m) + m.offset_m(1.5)
        assert np.abs(platform - target).max() < 0.01  # the platform follows its motion
        box = free_box_position(world, probe)
        moved = target - (np.asarray(m.box.centre_world_m) + m.offset_m(0.0))
        # The box rode along: it moved with the platform and still rests on it.
        assert np.abs((box - p0) - moved).max() < 0.03
        assert box[2] - platform[2] == pytest.approx(m.box.half_extents_m[2] + 0.1, abs=0.005)
        assert scene.ground_height_m(box[0], box[1]) == pytest.approx(
            target[2] + m.box.half_extents_m[2], abs=1e-6)


@pytest.mark.parametrize("seed", range(2))
def test_indoor_floor_boxes_start_and_goal(seed):
    config = indoor_navigation.INDOOR_NAVIGATION
    layout = indoor_navigation.generate(np.random.default_rng(seed), config)
    kinds = layout.box_kinds
    assert len(kinds) == 50
    assert (kinds.count("sofa"), kinds.count("chair"), kinds.count("pillar")) == (10, 20, 20)
    furniture = layout.terrain.boxes[-50:]
    for kind, box in zip(kinds, furniture, strict=True):
        spec = {"sofa": indoor_navigation.SOFA, "chair": indoor_navigation.CHAIR,
                "pillar": indoor_navigation.PILLAR}[kind]
        length, width, height = (2 * h for h in box.half_extents_m)
        assert spec.length_m[0] <= length <= spec.length_m[1]
        assert spec.width_m[0] <= width <= spec.width_m[1]
        assert spec.height_m[0] <= height <= spec.height_m[1]
    start = layout.terrain.spawn_xy_m
    assert layout.free[layout.grid.cell_of(*start)]
    assert layout.free[layout.grid.cell_of(*layout.goal_xy_m)]
    assert layout.field(*layout.goal_xy_m) < 0.05
    d = layout.field(*start)
    assert config.goal_distance_m[0] - 0.05 <= d <= config.goal_distance_m[1] + 0.05
    assert d >= math.dist(start, layout.goal_xy_m) - 0.05  # a path is never shorter than a line


def test_indoor_scene_builds(world):
    scene = indoor_navigation.IndoorNavigationScene()
    spawn = scene.build(world, np.random.default_rng(0))
    world.finalize()
    assert spawn.position_world[2] == 0.0
    assert scene.geodesic_distance_m(*spawn.position_world[:2]) > 2.9
    assert len(scene.layout.boxes) > 50  # walls and the 50 pieces of furniture
    # The simulator has the furniture: looking down on a box sees its top.
    box = scene.layout.boxes[-1]
    assert _top_under(world, *box.centre_world_m[:2]) == pytest.approx(box.top_m, abs=1e-3)


def test_bad_terrain_configs_raise():
    with pytest.raises(ConfigError, match="gap_m"):
        stones.SteppingStonesConfig(gap_m=(0.1, 0.05))
    with pytest.raises(ConfigError, match="num_stones"):
        stones.SteppingStonesConfig(num_stones=0)
    with pytest.raises(ConfigError, match="spacing_m"):
        quincuncial_piles.QuincuncialPilesConfig(spacing_m=(-0.1, 0.1))
    with pytest.raises(ConfigError, match="floor_depth_m"):
        moving_platforms.MovingPlatformsConfig(floor_depth_m=0.1)
    with pytest.raises(ConfigError, match="num_boxes"):
        indoor_navigation.IndoorNavigationConfig(num_boxes=-1)
