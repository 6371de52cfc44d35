"""The Laikago as a MuJoCo model, compiled from the same URDF that PyBullet loads.

MuJoCo reads `laikago_toes_zup.urdf` itself (`mujoco.MjSpec.from_file`), so the masses, inertias,
joint axes, joint offsets and the toe spheres are the URDF's, to the digit. What changes:

- the chassis gets a free joint (a URDF's root link is fixed in MuJoCo);
- every collision mesh becomes a box fitted to the mesh's bounding box in the mesh's principal
  frame (chassis, hip motors, thighs), the shanks capsules of 1.5 cm radius from the knee to the
  toe centre; the toes stay spheres of 3 cm. Boxes collide
  faster than meshes and are what the body-contact termination needs;
- the fixed toe links are fused into the shanks (`fusestatic`), so each leg is three bodies;
  the toe sphere is still its own geom, which is how a foot contact is told from a shank one;
- 12 `general` actuators carry the motor model (see `piars.envs.physics.mujoco_step`).

The model is built once per process and kept as MJCF text; every reset parses that text into a
fresh `MjSpec`, adds the terrain and compiles (a few milliseconds, no mesh files involved).

Videos draw the robot's own visual meshes instead (`add_visuals`): the URDF's textured OBJ
meshes, as PyBullet draws them, added to a copy of an episode's model that only the video
renderer uses (`mujoco_video`), so the model that is simulated never holds a mesh.
"""

from __future__ import annotations

import functools
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import mujoco
import numpy as np
import pybullet_data

from piars.envs.robot.motor import NUM_MOTORS

LAIKAGO_DIR = os.path.join(pybullet_data.getDataPath(), "laikago")
URDF_FILE = os.path.join(LAIKAGO_DIR, "laikago_toes_zup.urdf")
# The same robot with low-poly visual meshes (PyBullet's default, `lores_visuals`).
URDF_LORES_FILE = os.path.join(LAIKAGO_DIR, "laikago_toes_zup_lores.urdf")
TEXTURE_FILE = os.path.join(LAIKAGO_DIR, "laikago_tex.jpg")  # the meshes' map_Kd
LEG_NAMES = ("FR", "FL", "RR", "RL")
# URDF joint names in motor order (abduction, hip, knee per leg).
JOINT_NAMES = tuple(
    name for leg in LEG_NAMES for name in (f"{leg}_hip_motor_2_chassis_joint",
                                           f"{leg}_upper_leg_2_hip_motor_joint",
                                           f"{leg}_lower_leg_2_upper_leg_joint"))
TOE_GEOM_NAMES = tuple(f"toe_{leg}" for leg in LEG_NAMES)
SHANK_GEOM_NAMES = tuple(f"shank_{leg}" for leg in LEG_NAMES)
CHASSIS_BODY = "chassis"
# Collision bits: the robot touches the terrain, never itself (PyBullet's self_collision=False)
# and the terrain never touches itself (moving platforms slide past the floor).
ROBOT_CONTYPE, ROBOT_CONAFFINITY = 2, 1
TERRAIN_CONTYPE, TERRAIN_CONAFFINITY = 1, 2
ROBOT_GEOM_GROUP = 1
TOE_OFFSET_SHANK_M = (0.0, -0.25, -0.022)  # the toe link's origin in the shank frame (URDF)
SHANK_RADIUS_M = 0.015
TOE_CONTACT_MARGIN_M = 0.002
TERRAIN_GEOM_GROUP = 0
# The visual meshes: a group that neither the depth cameras' rays nor contacts use; the video
# renderer draws it and hides ROBOT_GEOM_GROUP's collision primitives.
VISUAL_GEOM_GROUP = 2
VISUAL_MATERIAL = "laikago_visual"


@dataclass(frozen=True)
class VisualMesh:
    """One ``<visual>`` mesh of the URDF: its link (a body of the model), file and origin."""

    body: str
    file: str
    pos: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float]


@functools.cache
def visual_meshes(lores: bool = True) -> tuple[VisualMesh, ...]:
    """The URDF's visual meshes, read from its XML (MuJoCo's URDF import keeps only one kind of
    geom per link, and the model keeps the collision ones)."""
    urdf = URDF_LORES_FILE if lores else URDF_FILE
    meshes = []
    for link in ET.parse(urdf).getroot().iter("link"):
        for visual in link.findall("visual"):
            mesh = visual.find("geometry/mesh")
            if mesh is None:
                continue  # the toes' visuals are spheres of radius 0
            origin = visual.find("origin")
            xyz = [float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None
                                      else "0 0 0").split()]
            rpy = [float(v) for v in (origin.get("rpy", "0 0 0") if origin is not None
                                      else "0 0 0").split()]
            quat = np.zeros(4)
            # URDF's roll-pitch-yaw turns about the fixed x, y, z axes in that order
            mujoco.mju_euler2Quat(quat, np.array(rpy), "XYZ")
            meshes.append(VisualMesh(link.get("name"), os.path.join(LAIKAGO_DIR,
                                                                    mesh.get("filename")),
                                     tuple(xyz), tuple(quat.tolist())))
    return tuple(meshes)


@functools.cache
def _texture_rgb() -> np.ndarray:
    """The meshes' texture as RGB rows (MuJoCo reads PNG files; this one is a JPEG)."""
    import cv2

    bgr = cv2.imread(TEXTURE_FILE, cv2.IMREAD_COLOR)
    if bgr is None:
        raise RuntimeError(f"cannot read the Laikago texture {TEXTURE_FILE}")
    return np.ascontiguousarray(bgr[..., ::-1])


def add_visuals(spec: mujoco.MjSpec, prefix: str, lores: bool = True) -> None:
    """Add the robot's textured visual meshes to ``spec``, which holds the robot's bodies under
    ``prefix``. Visual only: contype and conaffinity 0, no mass (the bodies' inertials are the
    URDF's, given explicitly), a group no depth camera casts rays at."""
    rgb = _texture_rgb()
    texture = spec.add_texture()
    texture.name = VISUAL_MATERIAL
    texture.type = mujoco.mjtTexture.mjTEXTURE_2D
    texture.height, texture.width, texture.nchannel = rgb.shape
    texture.data = rgb.tobytes()
    material = spec.add_material()
    material.name = VISUAL_MATERIAL
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = VISUAL_MATERIAL
    material.specular = 0.3
    material.shininess = 0.3
    files: dict[str, str] = {}
    for visual in visual_meshes(lores):
        if visual.file not in files:
            mesh = spec.add_mesh()
            mesh.name = f"{prefix}visual_{len(files)}"
            mesh.file = visual.file
            # the inertia of a surface: some of these meshes are not closed
            mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
            files[visual.file] = mesh.name
        geom = spec.body(prefix + visual.body).add_geom()
        geom.type = mujoco.mjtGeom.mjGEOM_MESH
        geom.meshname = files[visual.file]
        geom.pos = list(visual.pos)
        geom.quat = list(visual.quat_wxyz)
        geom.material = VISUAL_MATERIAL
        geom.rgba = [1.0, 1.0, 1.0, 1.0]
        geom.contype = 0
        geom.conaffinity = 0
        geom.group = VISUAL_GEOM_GROUP
        geom.mass = 0.0


def _quat_rotate(quat_wxyz: np.ndarray, v: np.ndarray) -> np.ndarray:
    out = np.zeros(3)
    mujoco.mju_rotVecQuat(out, np.asarray(v, dtype=np.float64), np.asarray(quat_wxyz, float))
    return out


@functools.cache
def robot_mjcf() -> str:
    """MJCF text of the Laikago with primitive collision shapes and 12 motor actuators."""
    spec = mujoco.MjSpec.from_file(URDF_FILE)
    spec.compiler.discardvisual = True
    spec.compiler.fusestatic = True
    spec.body(CHASSIS_BODY).add_freejoint()
    fitted = spec.compile()
    # The mesh geoms' frames (principal axes) and bounding boxes, read from the compiled model.
    boxes = []
    for i in range(fitted.ngeom):
        if fitted.geom_type[i] != mujoco.mjtGeom.mjGEOM_MESH:
            continue
        aabb = fitted.geom_aabb[i]
        centre = fitted.geom_pos[i] + _quat_rotate(fitted.geom_quat[i], aabb[:3])
        boxes.append((fitted.body(fitted.geom_bodyid[i]).name, centre,
                      fitted.geom_quat[i].copy(), aabb[3:].copy()))

    clean = mujoco.MjSpec.from_file(URDF_FILE)
    clean.compiler.discardvisual = True
    clean.compiler.fusestatic = True
    clean.body(CHASSIS_BODY).add_freejoint()
    clean.meshes.clear() if hasattr(clean.meshes, "clear") else None
    for body in clean.bodies:
        for geom in list(body.geoms):
            if geom.type == mujoco.mjtGeom.mjGEOM_MESH:
                clean.delete(geom)
    for mesh in list(clean.meshes):
        clean.delete(mesh)
    for name, centre, quat, half in boxes:
        body = clean.body(name)
        leg = name[:2]
        geom = body.add_geom()
        if name.endswith("lower_leg"):
            # The shank mesh reaches around the toe; a capsule from the knee to the toe centre
            # keeps the toe sphere the lowest point of the leg, as in Bullet.
            geom.name = f"shank_{leg}"
            geom.type = mujoco.mjtGeom.mjGEOM_CAPSULE
            geom.fromto = [0.0, 0.0, 0.0, *TOE_OFFSET_SHANK_M]
            geom.size = [SHANK_RADIUS_M, 0.0, 0.0]
        else:
            geom.name = f"{name}_box"
            geom.type = mujoco.mjtGeom.mjGEOM_BOX
            geom.size = half
            geom.pos = centre
            geom.quat = quat
    for leg in LEG_NAMES:
        toe_body = clean.body(f"toe{leg}")
        for geom in toe_body.geoms:
            geom.name = f"toe_{leg}"
            # The toe's friction is used alone (priority), as PyBullet multiplies it with the
            # terrain's 1.0; condim 3: sliding friction only (see mujoco_model for why).
            geom.priority = 1
            geom.condim = 3
            # Bullet reports a toe as touching up to ~2 mm above the ground (its contact points
            # with a positive distance, measured); a margin with an equal gap makes MuJoCo list
            # those contacts too, without any force until the toe really touches.
            geom.margin = TOE_CONTACT_MARGIN_M
            geom.gap = TOE_CONTACT_MARGIN_M
    for body in clean.bodies:
        for geom in body.geoms:
            geom.contype = ROBOT_CONTYPE
            geom.conaffinity = ROBOT_CONAFFINITY
            geom.group = ROBOT_GEOM_GROUP
            # Where this model itself is drawn (MuJoCo's viewer): an orange chassis and
            # thighs, dark shanks and toes. Videos draw the meshes instead (add_visuals).
            dark = body.name.endswith(("lower_leg", "hip_motor")) or body.name.startswith("toe")
            geom.rgba = [0.15, 0.15, 0.15, 1.0] if dark else [0.9, 0.5, 0.15, 1.0]
    for joint_name in JOINT_NAMES:
        act = clean.add_actuator()
        act.name = joint_name.replace("_joint", "_motor")
        act.target = joint_name
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        # force = gain * act + bias0 + bias1 * q + bias2 * qd, act integrating ctrl (the swing
        # target velocity); all of it is set per control update (mujoco_step).
        act.dyntype = mujoco.mjtDyn.mjDYN_INTEGRATOR
        act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        act.gainprm[0] = 0.0
        act.biasprm[:3] = [0.0, 0.0, 0.0]
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-30.0, 30.0]
        act.actlimited = mujoco.mjtLimited.mjLIMITED_FALSE
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    clean.compile()
    assert len(JOINT_NAMES) == NUM_MOTORS
    return clean.to_xml()
