"""Worlds for the sensor, terrain and robot tests: the same scene built on each engine."""

from __future__ import annotations

import numpy as np

from piars.envs.physics import ENGINES, make_world
from piars.envs.physics.settings import PhysicsSettings
from piars.envs.terrains.layout import Box, TerrainLayout

__all__ = ["ENGINES", "add_free_box", "box_world", "free_box_position"]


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


def add_free_box(world, box: Box, mass_kg: float) -> int:
    """A loose box that falls, slides and rides on the terrain, added before `finalize`;
    returns the handle `free_box_position` takes (on MuJoCo the n of body free_box_<n>)."""
    if world.engine == "mujoco":
        import piars.envs.physics.mujoco_laikago as laikago_model
        from piars.envs.physics.mujoco_model import _yaw_quat_wxyz

        index = sum(body.name.startswith("free_box_") for body in world._spec.worldbody.bodies)
        body = world._spec.worldbody.add_body()
        body.name = f"free_box_{index}"
        body.pos = list(box.centre_world_m)
        body.quat = _yaw_quat_wxyz(box.yaw_rad)
        body.add_freejoint()
        world._add_box_geom(body, box, centre=(0.0, 0.0, 0.0))
        geom = body.geoms[0]
        geom.quat = [1.0, 0.0, 0.0, 0.0]
        geom.mass = mass_kg
        # It collides like the robot: with the terrain, not with other loose boxes' group.
        geom.contype = laikago_model.ROBOT_CONTYPE
        geom.conaffinity = laikago_model.ROBOT_CONAFFINITY
        return index
    from piars.envs.physics.pybullet_world import create_box_body

    return create_box_body(world.client, box, mass_kg=mass_kg)


def free_box_position(world, handle: int) -> np.ndarray:
    """The centre of the loose box `add_free_box` returned `handle` for, world frame."""
    if world.engine == "mujoco":
        return world.data.xpos[world.model.body(f"free_box_{handle}").id].copy()
    import pybullet

    return np.asarray(pybullet.getBasePositionAndOrientation(
        handle, physicsClientId=world.client)[0])
