"""The model MuJoCo's videos draw: an episode's model dressed with the robot's visual meshes, a
textured floor, a sky and lights, close to what PyBullet films.

The dressing goes on a copy of the episode's `MjSpec`, compiled at the episode's first frame and
posed from the simulated model's `qpos` for every frame. It is never stepped, so the simulated
model holds no mesh (resets compile none), the dressing cannot change the physics, and the depth
cameras, which ray-cast the simulated model's geoms, see what they saw without it.
"""

from __future__ import annotations

import mujoco

import piars.envs.physics.mujoco_laikago as laikago_model

FLOOR_GEOM = "floor"  # the name of the terrain's floor box or the ground plane
SKY_RGB = ((0.92, 0.94, 0.97), (0.62, 0.72, 0.85))  # horizon, zenith
# A terrain's floor (the pit below stones and piles, the rooms' floor): two greys, dark enough
# that the stones stand out, as in PyBullet.
FLOOR_CHECKER_RGB = ((0.52, 0.52, 0.55), (0.45, 0.45, 0.48))
FLOOR_CHECKER_M = 0.5  # the side of one square
# The open ground plane: light squares, as PyBullet's plane.urdf, lit as brightly (emission
# 0.5 puts its pixels within a few levels of PyBullet's).
PLANE_CHECKER_RGB = ((0.93, 0.93, 0.95), (0.64, 0.73, 0.90))
PLANE_CHECKER_M = 1.0
PLANE_EMISSION = 0.5


def _checker_material(spec: mujoco.MjSpec, name: str, rgb: tuple[tuple[float, ...], ...],
                      square_m: float, emission: float) -> str:
    checker = spec.add_texture()
    checker.name = name
    checker.type = mujoco.mjtTexture.mjTEXTURE_2D
    checker.builtin = mujoco.mjtBuiltin.mjBUILTIN_CHECKER
    checker.rgb1, checker.rgb2 = rgb[0], rgb[1]
    checker.width = checker.height = 256
    material = spec.add_material()
    material.name = name
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = name
    material.texuniform = True
    material.emission = emission
    # the builtin checker is 2 x 2 squares, repeated this often per metre
    material.texrepeat = [1.0 / (2.0 * square_m)] * 2
    return name


def dress_scene(spec: mujoco.MjSpec) -> None:
    """Sky, floor texture and lights (visual fields only)."""
    sky = spec.add_texture()
    sky.name = "video_sky"
    sky.type = mujoco.mjtTexture.mjTEXTURE_SKYBOX
    sky.builtin = mujoco.mjtBuiltin.mjBUILTIN_GRADIENT
    sky.rgb1, sky.rgb2 = SKY_RGB[0], SKY_RGB[1]
    sky.width = sky.height = 256
    for i, geom in enumerate(g for g in spec.worldbody.geoms if g.name == FLOOR_GEOM):
        plane = geom.type == mujoco.mjtGeom.mjGEOM_PLANE
        geom.material = _checker_material(
            spec, f"video_floor_{i}", PLANE_CHECKER_RGB if plane else FLOOR_CHECKER_RGB,
            PLANE_CHECKER_M if plane else FLOOR_CHECKER_M, PLANE_EMISSION if plane else 0.0)
        geom.rgba = [1.0, 1.0, 1.0, 1.0]
    spec.visual.headlight.ambient = [0.45, 0.45, 0.45]
    spec.visual.headlight.diffuse = [0.45, 0.45, 0.45]
    spec.visual.headlight.specular = [0.1, 0.1, 0.1]
    sun = spec.worldbody.add_light()
    sun.name = "video_sun"
    sun.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    sun.dir = [0.3, 0.2, -1.0]
    sun.pos = [0.0, 0.0, 10.0]
    sun.diffuse = [0.6, 0.6, 0.6]
    sun.specular = [0.2, 0.2, 0.2]
    sun.castshadow = False  # software GL: shadows would double the frame's cost


class VideoModel:
    """The dressed copy of one world's episode model, rebuilt when the episode's model changes."""

    def __init__(self, robot_prefix: str, lores_visuals: bool = True) -> None:
        self.robot_prefix = robot_prefix
        self.lores_visuals = lores_visuals  # low-poly meshes, PyBullet's default
        self._built: tuple[mujoco.MjModel, mujoco.MjModel, mujoco.MjData] | None = None
        # what the renderer draws: the meshes, not the robot's collision primitives
        self.option = mujoco.MjvOption()
        self.option.geomgroup[laikago_model.ROBOT_GEOM_GROUP] = 0

    def posed(self, spec: mujoco.MjSpec, model: mujoco.MjModel,
              data: mujoco.MjData) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """The dressed model and its data, posed as ``data`` (of ``model``, compiled from
        ``spec``) is now."""
        if self._built is None or self._built[0] is not model:
            dressed = spec.copy()
            if self._robot_in(model):
                laikago_model.add_visuals(dressed, self.robot_prefix, self.lores_visuals)
            dress_scene(dressed)
            video = dressed.compile()
            if video.nq != model.nq or video.nbody != model.nbody:
                raise RuntimeError("the video model lost a body or a joint")
            self._built = (model, video, mujoco.MjData(video))
        _, video, video_data = self._built
        video_data.qpos[:] = data.qpos
        mujoco.mj_kinematics(video, video_data)
        return video, video_data

    def _robot_in(self, model: mujoco.MjModel) -> bool:
        name = self.robot_prefix + laikago_model.CHASSIS_BODY
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name) >= 0

    def close(self) -> None:
        self._built = None
