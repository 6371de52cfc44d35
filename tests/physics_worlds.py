"""Worlds for the sensor, terrain and robot tests: the same scene built on each engine."""

from __future__ import annotations

from piars.envs.physics import ENGINES, make_world
from piars.envs.physics.settings import PhysicsSettings
from piars.envs.terrains.layout import Box, TerrainLayout

__all__ = ["ENGINES", "box_world"]


def box_world(engine: str, boxes=(), floor_top_m: float = 0.0, moving=(), robot_at=None):
    """A finalised world: a floor box with its top at floor_top_m, the given boxes and moving
    boxes, and the Laikago standing above robot_at (a ground point) when given."""
    from piars.envs.robot.laikago import STANDING_URDF, Laikago

    world = make_world(engine, PhysicsSettings())
    world.reset()
    world.add_terrain(TerrainLayout(
        boxes=tuple(boxes), floor_height_m=floor_top_m, floor_is_ground=True,
        spawn_xy_m=(0.0, 0.0), spawn_yaw_rad=0.0, moving=tuple(moving),
        floor_half_extents_xy_m=(20.0, 20.0)))
    if robot_at is not None:
        world.add_robot(Laikago.standing_base_position(robot_at), 0.0, STANDING_URDF, 1.0)
    world.finalize()
    return world


def box(centre, half) -> Box:
    return Box(tuple(float(v) for v in centre), tuple(float(v) for v in half))
