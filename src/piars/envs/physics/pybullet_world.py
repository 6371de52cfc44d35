"""The PyBullet implementation of :class:`piars.envs.physics.world.PhysicsWorld`: the paper's
engine.

Joint map (PyBullet joint ids of `laikago_toes_zup.urdf`, checked with getJointInfo):
    leg  abduction  hip  knee  toe link
    FR   0          1    2     3
    FL   4          5    6     7
    RR   8          9    10    11
    RL   12         13   14    15

The motor model runs in Python every physics step (`piars.envs.robot.motor.MotorModel`, with
its latency buffer), its torques sent with TORQUE_CONTROL. Moving boxes are dynamic bodies held
by a fixed constraint to a target pose that follows their motion; the constraint solver gives
the body the matching velocity, so friction carries whatever stands on it (a kinematic teleport
would not).
"""

from __future__ import annotations

import ctypes
import math
import os
import sys
import types

import numpy as np
import pybullet_data

from piars.envs.physics.settings import PhysicsSettings
from piars.envs.physics.world import DepthView, MotorCommand
from piars.envs.robot.motor import NUM_MOTORS, MotorModel, MotorParams
from piars.envs.sensors.cameras import linearise_depth_buffer, projection_matrix
from piars.envs.terrains.layout import FRICTION, MOVING_MASS_KG, Box, TerrainLayout


def _import_pybullet() -> types.ModuleType:
    """``import pybullet`` with its build banner ("pybullet build time: ...", a C printf in
    PyPI's wheels) sent to stderr: a command's stdout (tables, JSON, paths) stays its own."""
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        import pybullet

        ctypes.CDLL(None).fflush(None)  # the banner sits in C's stdout buffer until flushed
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    return pybullet


pybullet = _import_pybullet()

URDF_PATH = "laikago/laikago_toes_zup.urdf"
# Identical physics, low-poly visual meshes: 10x cheaper depth rendering.
URDF_LORES_PATH = "laikago/laikago_toes_zup_lores.urdf"
MOTOR_JOINT_IDS = (0, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14)
TOE_LINK_IDS = (3, 7, 11, 15)
LOWER_LEG_LINK_IDS = (2, 6, 10, 14)
# Links allowed to touch the world (the rest ends an episode with "body_contact").
ALLOWED_CONTACT_LINK_IDS = frozenset(TOE_LINK_IDS + LOWER_LEG_LINK_IDS)
MOVING_MAX_FORCE_N = 5.0e4


def create_box_body(client: int, box: Box, mass_kg: float = 0.0) -> int:
    collision = pybullet.createCollisionShape(pybullet.GEOM_BOX, halfExtents=box.half_extents_m,
                                              physicsClientId=client)
    visual = pybullet.createVisualShape(pybullet.GEOM_BOX, halfExtents=box.half_extents_m,
                                        rgbaColor=box.rgba, physicsClientId=client)
    body = pybullet.createMultiBody(
        baseMass=mass_kg, baseCollisionShapeIndex=collision, baseVisualShapeIndex=visual,
        basePosition=box.centre_world_m,
        baseOrientation=pybullet.getQuaternionFromEuler((0.0, 0.0, box.yaw_rad)),
        physicsClientId=client)
    pybullet.changeDynamics(body, -1, lateralFriction=FRICTION, physicsClientId=client)
    return body


def _create_box_batch(client: int, boxes: list[Box]) -> list[int]:
    """Boxes with identical extents, yaw and colour in one call (pile fields have hundreds)."""
    first = boxes[0]
    collision = pybullet.createCollisionShape(pybullet.GEOM_BOX, halfExtents=first.half_extents_m,
                                              physicsClientId=client)
    visual = pybullet.createVisualShape(pybullet.GEOM_BOX, halfExtents=first.half_extents_m,
                                        rgbaColor=first.rgba, physicsClientId=client)
    bodies = pybullet.createMultiBody(
        baseMass=0.0, baseCollisionShapeIndex=collision, baseVisualShapeIndex=visual,
        baseOrientation=pybullet.getQuaternionFromEuler((0.0, 0.0, first.yaw_rad)),
        batchPositions=[b.centre_world_m for b in boxes], physicsClientId=client)
    bodies = list(bodies) if isinstance(bodies, (list, tuple)) else [bodies]
    for body in bodies:
        pybullet.changeDynamics(body, -1, lateralFriction=FRICTION, physicsClientId=client)
    return bodies


class PyBulletWorld:
    """One PyBullet DIRECT client: a terrain, one Laikago, the Python motor model."""

    engine = "pybullet"

    def __init__(self, physics: PhysicsSettings, lores_visuals: bool = True) -> None:
        self.physics = physics
        self.time_step_s = physics.time_step_s
        self.lores_visuals = lores_visuals
        self.client = pybullet.connect(pybullet.DIRECT)
        self.body_id = -1
        self._kept_body = -1
        self.floor_body_id = -1
        self.static_body_ids: list[int] = []
        self.moving_body_ids: list[int] = []
        self._constraints: list[int] = []
        self._moving = []
        self._time_s = 0.0
        self._joint_ids = list(MOTOR_JOINT_IDS)
        self._zeros12 = [0.0] * NUM_MOTORS
        self.motor = MotorModel(MotorParams(), physics.time_step_s)
        self._command: MotorCommand | None = None
        self._since_command_steps = 0
        self._q = np.zeros(NUM_MOTORS)
        self._qd = np.zeros(NUM_MOTORS)
        self._q_des_now = np.zeros(NUM_MOTORS)
        self._torques = np.zeros(NUM_MOTORS)
        self._external_force_base: list[float] | None = None
        self.nominal_masses: dict[int, float] = {}
        self.nominal_inertias: dict[int, tuple[float, float, float]] = {}

    # ------------------------------------------------------------- building
    def reset(self, keep_robot: bool = False) -> None:
        """A fresh world; ``keep_robot``: remove only the terrain and keep the robot's body for
        the next add_robot (faster, but Bullet's solver caches carry over)."""
        self._check_open()
        c = self.client
        if keep_robot and self.body_id >= 0:
            for i in reversed(range(pybullet.getNumConstraints(physicsClientId=c))):
                pybullet.removeConstraint(pybullet.getConstraintUniqueId(i, physicsClientId=c),
                                          physicsClientId=c)
            bodies = [pybullet.getBodyUniqueId(i, physicsClientId=c)
                      for i in range(pybullet.getNumBodies(physicsClientId=c))]
            for body in bodies:
                if body != self.body_id:
                    pybullet.removeBody(body, physicsClientId=c)
            self._kept_body = self.body_id
        else:
            pybullet.resetSimulation(physicsClientId=c)
            self._kept_body = -1
        pybullet.setGravity(0.0, 0.0, -self.physics.gravity_mps2, physicsClientId=c)
        pybullet.setPhysicsEngineParameter(
            fixedTimeStep=self.physics.time_step_s,
            numSolverIterations=self.physics.solver_iterations,
            enableConeFriction=int(self.physics.friction_cone == "cone"),
            physicsClientId=c)
        self.body_id = -1 if self._kept_body < 0 else self.body_id
        self.floor_body_id = -1
        self.static_body_ids, self.moving_body_ids, self._constraints = [], [], []
        self._moving = []
        self._time_s = 0.0
        self._command = None
        self._external_force_base = None
        self._torques[:] = 0.0

    def add_ground_plane(self, friction: float) -> None:
        c = self.client
        pybullet.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=c)
        self.floor_body_id = pybullet.loadURDF("plane_implicit.urdf", physicsClientId=c)
        pybullet.changeDynamics(self.floor_body_id, -1, lateralFriction=friction,
                                physicsClientId=c)

    def add_terrain(self, layout: TerrainLayout) -> None:
        client = self.client
        floor = layout.floor
        self.floor_body_id = create_box_body(client, floor)
        # Group identical boxes into batches: the pile fields are hundreds of equal columns.
        groups: dict[tuple, list[Box]] = {}
        for box in layout.boxes:
            groups.setdefault((box.half_extents_m, box.yaw_rad, box.rgba), []).append(box)
        for group in groups.values():
            if len(group) == 1:
                self.static_body_ids.append(create_box_body(client, group[0]))
            else:
                self.static_body_ids.extend(_create_box_batch(client, group))
        for moving in layout.moving:
            start = np.asarray(moving.box.centre_world_m) + moving.offset_m(0.0)
            box = Box(tuple(start), moving.box.half_extents_m, moving.box.yaw_rad,
                      moving.box.rgba)
            body = create_box_body(client, box, mass_kg=MOVING_MASS_KG)
            pybullet.resetBaseVelocity(body, moving.velocity_mps(0.0).tolist(), [0.0, 0.0, 0.0],
                                       physicsClientId=client)
            constraint = pybullet.createConstraint(
                body, -1, -1, -1, pybullet.JOINT_FIXED, [0, 0, 0], [0, 0, 0], start.tolist(),
                childFrameOrientation=pybullet.getQuaternionFromEuler((0, 0, box.yaw_rad)),
                physicsClientId=client)
            pybullet.changeConstraint(constraint, maxForce=MOVING_MAX_FORCE_N,
                                      physicsClientId=client)
            # Platforms slide past the floor and each other without touching them.
            pybullet.setCollisionFilterPair(body, self.floor_body_id, -1, -1, 0,
                                            physicsClientId=client)
            for other in self.moving_body_ids:
                pybullet.setCollisionFilterPair(body, other, -1, -1, 0, physicsClientId=client)
            self.moving_body_ids.append(body)
            self._constraints.append(constraint)
        self._moving = list(layout.moving)
        self._motion_centres = np.array([m.box.centre_world_m for m in self._moving]
                                        ).reshape(-1, 3)

    def platform_positions(self) -> np.ndarray:
        """(N, 3) centres of the moving boxes, in layout order."""
        return np.array([pybullet.getBasePositionAndOrientation(
            body, physicsClientId=self.client)[0] for body in self.moving_body_ids]).reshape(-1, 3)

    def add_robot(self, base_position_world: np.ndarray, yaw_rad: float, standing_q: np.ndarray,
                  foot_friction: float) -> None:
        c = self.client
        pybullet.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=c)
        flags = pybullet.URDF_ENABLE_CACHED_GRAPHICS_SHAPES
        if self.physics.self_collision:
            flags |= pybullet.URDF_USE_SELF_COLLISION
        quat = pybullet.getQuaternionFromEuler((0.0, 0.0, yaw_rad))
        if self._kept_body >= 0:
            self._readopt(base_position_world, quat, standing_q, foot_friction)
            return
        self.body_id = pybullet.loadURDF(
            URDF_LORES_PATH if self.lores_visuals else URDF_PATH,
            np.asarray(base_position_world, dtype=float), quat, flags=flags,
            useFixedBase=False, physicsClientId=c)
        pybullet.changeDynamics(self.body_id, -1, linearDamping=0.0, angularDamping=0.0,
                                physicsClientId=c)
        for link in range(-1, 16):
            info = pybullet.getDynamicsInfo(self.body_id, link, physicsClientId=c)
            self.nominal_masses[link] = info[0]
            self.nominal_inertias[link] = tuple(info[2])
        for toe in TOE_LINK_IDS:
            pybullet.changeDynamics(self.body_id, toe, lateralFriction=foot_friction,
                                    spinningFriction=self.physics.foot_spinning_friction,
                                    physicsClientId=c)
        # Torque control: the default velocity motors must be off.
        pybullet.setJointMotorControlArray(
            self.body_id, self._joint_ids, pybullet.VELOCITY_CONTROL, forces=self._zeros12,
            physicsClientId=c)
        for i, joint in enumerate(MOTOR_JOINT_IDS):
            pybullet.resetJointState(self.body_id, joint, float(standing_q[i]), 0.0,
                                     physicsClientId=c)

    def _readopt(self, base_position_world, quat, standing_q, foot_friction) -> None:
        """Put the kept body back in the standing pose: a reset without loading the URDF."""
        c = self.client
        self.body_id = self._kept_body
        pybullet.resetBasePositionAndOrientation(self.body_id, list(base_position_world), quat,
                                                 physicsClientId=c)
        pybullet.resetBaseVelocity(self.body_id, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0],
                                   physicsClientId=c)
        for i, joint in enumerate(MOTOR_JOINT_IDS):
            pybullet.resetJointState(self.body_id, joint, float(standing_q[i]), 0.0,
                                     physicsClientId=c)
        for toe in TOE_LINK_IDS:
            pybullet.changeDynamics(self.body_id, toe, lateralFriction=foot_friction,
                                    spinningFriction=self.physics.foot_spinning_friction,
                                    physicsClientId=c)

    def finalize(self) -> None:
        if self.body_id >= 0:
            self.read_joints(self._q, self._qd)
            self.motor.reset(self._q, self._qd)

    # ------------------------------------------------------- robot dynamics
    def set_mass_scale(self, base_mass_scale: float, leg_mass_scale: float,
                       inertia_scale: float) -> None:
        for link in range(-1, 16):
            scale = base_mass_scale if link == -1 else leg_mass_scale
            inertia = tuple(inertia_scale * scale * v for v in self.nominal_inertias[link])
            pybullet.changeDynamics(self.body_id, link, mass=self.nominal_masses[link] * scale,
                                    localInertiaDiagonal=inertia, physicsClientId=self.client)

    def set_foot_friction(self, friction: float) -> None:
        for toe in TOE_LINK_IDS:
            pybullet.changeDynamics(self.body_id, toe, lateralFriction=friction,
                                    physicsClientId=self.client)

    def set_motor_model(self, torque_limit_nm: float, strength: np.ndarray, gain_scale: float,
                        latency_s: float) -> None:
        params = self.motor.params
        self.motor = MotorModel(MotorParams(params.swing_kp, params.kd_per_leg, torque_limit_nm,
                                            latency_s), self.time_step_s)
        self.motor.strength = np.asarray(strength, dtype=np.float64).copy()
        self.motor.gain_scale = float(gain_scale)
        if self.body_id >= 0:
            self.read_joints(self._q, self._qd)
            self.motor.reset(self._q, self._qd)

    # ---------------------------------------------------------------- state
    def read_base(self, position_world, quaternion_xyzw, velocity_world,
                  angular_velocity_world) -> None:
        c = self.client
        pos, quat = pybullet.getBasePositionAndOrientation(self.body_id, physicsClientId=c)
        lin, ang = pybullet.getBaseVelocity(self.body_id, physicsClientId=c)
        position_world[:] = pos
        quaternion_xyzw[:] = quat
        velocity_world[:] = lin
        angular_velocity_world[:] = ang

    def read_joints(self, angles: np.ndarray, velocities: np.ndarray) -> None:
        states = pybullet.getJointStates(self.body_id, self._joint_ids, physicsClientId=self.client)
        q, qd, _, _ = zip(*states, strict=True)
        angles[:] = q
        velocities[:] = qd

    def read_contacts(self, foot_contacts: np.ndarray, foot_normal_forces_n: np.ndarray) -> bool:
        body = self.body_id
        foot_contacts[:] = False
        foot_normal_forces_n[:] = 0.0
        body_contact = False
        for contact in pybullet.getContactPoints(bodyA=body, physicsClientId=self.client):
            if contact[2] == body:
                continue  # self-contact
            link = contact[3]
            if link in TOE_LINK_IDS:
                leg = (link - 3) // 4
                foot_contacts[leg] = True
                foot_normal_forces_n[leg] += contact[9]
            elif link not in ALLOWED_CONTACT_LINK_IDS:
                body_contact = True
        return body_contact

    def applied_torques(self, out: np.ndarray) -> None:
        out[:] = self._torques

    def toe_positions_world(self) -> np.ndarray:
        states = pybullet.getLinkStates(self.body_id, list(TOE_LINK_IDS),
                                        physicsClientId=self.client)
        return np.array([s[4] for s in states])

    # ------------------------------------------------------------ stepping
    def set_motor_command(self, command: MotorCommand) -> bool:
        for values in (command.q_des, command.qd_des, command.kp, command.kd, command.tau_ff):
            if not math.isfinite(values.dot(values)):
                return False
        self._command = command
        self._since_command_steps = 0
        return True

    def advance(self, steps: int, move_platforms: bool = True) -> int:
        c = self.client
        cmd = self._command
        dt = self.time_step_s
        if cmd is None:  # no robot command yet (terrain-only worlds): physics alone
            for _ in range(steps):
                pybullet.stepSimulation(physicsClientId=c)
                if move_platforms:
                    self._time_s += dt
                    self._move_platforms()
            return steps
        for done in range(steps):
            self.read_joints(self._q, self._qd)
            # The swing targets move on along their velocity (0 for stance) between updates.
            q_des = self._q_des_now
            np.multiply(cmd.qd_des, self._since_command_steps * dt, out=q_des)
            q_des += cmd.q_des
            tau = self.motor.torques(self._q, self._qd, q_des, cmd.qd_des, cmd.kp, cmd.kd,
                                     cmd.tau_ff)
            if not math.isfinite(tau.dot(tau)):  # non-finite joint readings: send nothing
                return done
            self._torques[:] = tau
            pybullet.setJointMotorControlArray(
                self.body_id, self._joint_ids, pybullet.TORQUE_CONTROL, forces=tau.tolist(),
                physicsClientId=c)
            if self._external_force_base is not None:
                pybullet.applyExternalForce(self.body_id, -1, self._external_force_base,
                                            [0, 0, 0], pybullet.LINK_FRAME, physicsClientId=c)
            pybullet.stepSimulation(physicsClientId=c)
            self._since_command_steps += 1
            if move_platforms:
                self._time_s += dt
                self._move_platforms()
        return steps

    def _move_platforms(self) -> None:
        """Moves the constraint targets of the platforms to their pose at the world's time."""
        if not self._constraints:
            return
        t = self._time_s
        for constraint, moving, centre in zip(self._constraints, self._moving,
                                              self._motion_centres.tolist(), strict=True):
            s = moving.displacement_m(t)
            axis = moving.axis_world
            target = [centre[0] + s * axis[0], centre[1] + s * axis[1], centre[2] + s * axis[2]]
            pybullet.changeConstraint(constraint, jointChildPivot=target,
                                      maxForce=MOVING_MAX_FORCE_N, physicsClientId=self.client)

    def set_base_external_force(self, force_base_n: np.ndarray | None) -> None:
        self._external_force_base = None if force_base_n is None else [
            float(v) for v in force_base_n]

    # -------------------------------------------------------------- sensors
    def depth_image(self, view: DepthView) -> np.ndarray:
        eye = np.asarray(view.eye_world, dtype=np.float64)
        target = eye + np.asarray(view.forward_world, dtype=np.float64)
        matrix = pybullet.computeViewMatrix(eye.tolist(), target.tolist(),
                                            np.asarray(view.up_world, dtype=float).tolist())
        projection = projection_matrix(view.horizontal_fov_deg, view.vertical_fov_deg,
                                       view.near_m, view.far_m)
        _, _, _, z_buffer, _ = pybullet.getCameraImage(
            view.width_px, view.height_px, viewMatrix=matrix, projectionMatrix=projection,
            renderer=pybullet.ER_TINY_RENDERER, flags=pybullet.ER_NO_SEGMENTATION_MASK,
            shadow=0, physicsClientId=self.client)
        # Row-major (height, width): reshaping to (width, height) is the reference's bug.
        z_buffer = np.asarray(z_buffer, dtype=np.float32).reshape(view.height_px, view.width_px)
        return linearise_depth_buffer(z_buffer, view.near_m, view.far_m)

    def _camera_image(self, eye_world, target_world, up_world, fov_deg: float, width_px: int,
                      height_px: int, segmentation: bool) -> tuple:
        view = pybullet.computeViewMatrix([float(v) for v in eye_world],
                                          [float(v) for v in target_world],
                                          [float(v) for v in up_world])
        proj = pybullet.computeProjectionMatrixFOV(fov_deg, width_px / height_px, 0.05, 60.0)
        _, _, rgba, _, seg = pybullet.getCameraImage(
            width_px, height_px, view, proj, renderer=pybullet.ER_TINY_RENDERER,
            flags=0 if segmentation else pybullet.ER_NO_SEGMENTATION_MASK,
            physicsClientId=self.client)
        return rgba, seg

    def render_rgb(self, eye_world, target_world, up_world, fov_deg: float, width_px: int,
                   height_px: int) -> np.ndarray:
        rgba, _ = self._camera_image(eye_world, target_world, up_world, fov_deg, width_px,
                                     height_px, segmentation=False)
        return np.ascontiguousarray(
            np.asarray(rgba, dtype=np.uint8).reshape(height_px, width_px, 4)[:, :, :3])

    def robot_pixel_mask(self, eye_world, target_world, up_world, fov_deg: float,
                         width_px: int, height_px: int) -> np.ndarray:
        _, seg = self._camera_image(eye_world, target_world, up_world, fov_deg, width_px,
                                    height_px, segmentation=True)
        # Bullet's segmentation value is body id + (link index + 1) << 24.
        body = np.asarray(seg, dtype=np.int64).reshape(height_px, width_px) & ((1 << 24) - 1)
        return body == self.body_id

    # ---------------------------------------------------------------- misc
    def _check_open(self) -> None:
        if self.client is None or self.client < 0:
            raise RuntimeError("the environment is closed: make a new one")

    def close(self) -> None:
        if self.client is not None and self.client >= 0:
            try:
                pybullet.disconnect(physicsClientId=self.client)
            except pybullet.error:
                pass
            self.client = -1
