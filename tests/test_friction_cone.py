"""`PhysicsSettings.friction_cone` on MuJoCo: the pyramid and the elliptic cone (the default)
differ where they should, for a force along the diagonal of the contact plane."""

from __future__ import annotations

import math

import numpy as np
import pytest

from physics_worlds import add_free_box, free_box_position
from piars.envs.physics import make_world
from piars.envs.physics.settings import PhysicsSettings
from piars.envs.terrains.layout import Box, TerrainLayout
from piars.errors import ConfigError

MASS_KG = 2.0


def _diagonal_slide_m(friction_cone: str | None, force_over_weight: float) -> float:
    """How far a loose box slides in 1 s under a horizontal force along (1, 1), as a fraction
    of its weight (friction coefficient 1 on both surfaces)."""
    physics = PhysicsSettings(friction_cone=friction_cone)
    world = make_world("mujoco", physics)
    world.reset()
    world.add_terrain(TerrainLayout(
        boxes=(), floor_height_m=0.0, floor_is_ground=True, spawn_xy_m=(0.0, 0.0),
        spawn_yaw_rad=0.0, moving=(), floor_half_extents_xy_m=(5.0, 5.0)))
    index = add_free_box(world, Box((0.0, 0.0, 0.05), (0.1, 0.1, 0.05)), MASS_KG)
    world.finalize()
    world.advance(round(0.2 / world.time_step_s))  # settle on the floor
    start = free_box_position(world, index)
    body = world.model.body(f"free_box_{index}").id
    force_n = force_over_weight * MASS_KG * physics.gravity_mps2
    world.data.xfrc_applied[body, :2] = force_n / math.sqrt(2.0)
    world.advance(round(1.0 / world.time_step_s))
    slide = float(np.linalg.norm(free_box_position(world, index)[:2] - start[:2]))
    world.close()
    return slide


@pytest.mark.parametrize("friction_cone", ["pyramid", "cone"])
def test_a_force_below_both_limits_does_not_slide(friction_cone):
    assert _diagonal_slide_m(friction_cone, 0.5) < 0.005


def test_the_elliptic_cone_holds_a_diagonal_force_the_pyramid_lets_slide():
    # 0.85 of the weight along the diagonal: within the cone (|f| <= mu N) but outside the
    # pyramid (|f_x| + |f_y| = 1.2 mu N > mu N). The default is the cone.
    assert _diagonal_slide_m("pyramid", 0.85) > 0.5
    assert _diagonal_slide_m("cone", 0.85) < 0.005
    assert _diagonal_slide_m(None, 0.85) < 0.005
    assert _diagonal_slide_m(None, 1.2) > 0.5  # and it still slides beyond mu N


def test_an_unknown_friction_cone_is_a_one_line_error():
    with pytest.raises(ConfigError, match="physics.friction_cone must be one of None, pyramid, "
                                          "cone, got 'elliptic'"):
        PhysicsSettings(friction_cone="elliptic")
