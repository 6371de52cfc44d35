"""Building the MuJoCo world's model: terrain, moving platforms (with their servos), the
Laikago and its dynamics parameters (`MuJoCoModel`, a part of
`piars.envs.physics.mujoco_world.MuJoCoWorld`).

Contact settings and why:
- time step 1 ms (`ENGINE_TIME_STEP_S`), as PyBullet's; the controller's periods are in
  seconds (10 ms updates, 20 ms MPC), so they mean the same at any step. At 2 ms the oracle
  crossed 47 of 50 stone courses instead of 50 (docs/TASKS.md);
- integrator `implicitfast`: the actuators' damping (bias2) and the platform servos are
  integrated implicitly, stable at any gain the controller sends;
- the elliptic friction cone (`PhysicsSettings.friction_cone` None or "cone"; "pyramid" for
  MuJoCo's pyramid): the Coulomb cone, at the pyramid's cost. MuJoCo's pyramid bounds |f_x| +
  |f_y| by mu N, so it admits only mu N / sqrt(2) along the diagonals, where Bullet's pyramid
  (each of |f_x|, |f_y| below mu N) admits sqrt(2) mu N; with the pyramid the oracle lost 3 of 50
  stone courses on MuJoCo (none on PyBullet), with the cone none. The MPC plans forces with
  |f_x|, |f_y| <= 0.45 f_z, whose corners (0.64 f_z from the axis) lie within the cone for
  every randomised friction but 0.6-0.64, and outside MuJoCo's pyramid for any friction below
  0.9. condim 3 for the toes: sliding friction only.
  PyBullet adds 0.01 m of spinning friction on the toes, which resists about 1 N m of yaw in a
  trot; leaving it out was measured to change the twist tracking by less than the test's tolerance;
- friction: the toe geoms have priority, so a contact uses the toe's (randomised) friction
  alone, as PyBullet multiplies it with the terrain's 1.0;
- solref (0.005, 1): a contact time constant of 5 physics steps (MuJoCo advises at least 2),
  stiffer than the default 20 ms so the toes sink about as little as in Bullet (a few mm),
  which is what the height estimator assumes; solimp default;
- Newton solver, 20 iterations at most (the `solver_iterations` of the settings), tolerance
  1e-8: it converges in 2-4 iterations on this robot.

Moving platforms: a free-floating `mocap` body would move, but MuJoCo gives mocap bodies no
velocity, so friction would not carry what stands on one. Each platform is instead a body on a
slide joint along its axis, compensated for gravity, driven by a stiff servo (natural frequency
100 rad/s) whose target ramps along the platform's analytic motion between control updates, with
the motion's acceleration fed forward: it follows its sinusoid within a millimetre and carries a
standing robot by friction, as the constraint-driven platforms of the PyBullet world do.
"""

from __future__ import annotations

import math

# MUJOCO_GL: the package's __init__ chose EGL before this import if there is no display.
import mujoco
import numpy as np

import piars.envs.physics.mujoco_laikago as laikago_model
import piars.envs.physics.raycast as raycast
from piars.envs.physics.mujoco_video import FLOOR_GEOM
from piars.envs.robot.motor import NUM_MOTORS
from piars.envs.terrains.layout import FRICTION, MOVING_MASS_KG, Box, TerrainLayout

CONTACT_SOLREF = (0.005, 1.0)
IMPRATIO = 1.0
TOE_CONDIM = 3
SOLVER_TOLERANCE = 1e-8
PLATFORM_SERVO_OMEGA_RADPS = 100.0
PLATFORM_SERVO_DAMPING_RATIO = 0.7
ROBOT_PREFIX = "laikago/"  # the robot's names in the world model


def _yaw_quat_wxyz(yaw_rad: float) -> list[float]:
    return [math.cos(yaw_rad / 2.0), 0.0, 0.0, math.sin(yaw_rad / 2.0)]


class MuJoCoModel:
    """The model-building methods of `MuJoCoWorld`: a fresh spec per episode, the terrain and
    the robot added to it, compiled by `finalize`."""

    def reset(self, keep_robot: bool = False) -> None:
        """A fresh model (``keep_robot`` changes nothing here: compiling the robot is cheap)."""
        self._check_open()
        spec = mujoco.MjSpec()
        spec.option.timestep = self.physics.time_step_s
        spec.option.gravity = [0.0, 0.0, -self.physics.gravity_mps2]
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        spec.option.cone = (mujoco.mjtCone.mjCONE_PYRAMIDAL
                            if self.physics.friction_cone == "pyramid"
                            else mujoco.mjtCone.mjCONE_ELLIPTIC)
        spec.option.impratio = IMPRATIO
        spec.option.solver = mujoco.mjtSolver.mjSOL_NEWTON
        spec.option.iterations = self.physics.solver_iterations
        spec.option.tolerance = SOLVER_TOLERANCE
        spec.visual.global_.offwidth = 1280
        spec.visual.global_.offheight = 960
        self._spec = spec
        self._platform_kv = 0.0
        self._moving = []
        self._time_s = 0.0
        self._command = None
        self._external_force_base = None
        self.model = None
        self.data = None
        self._standing_q = None
        self._robot_pose = None

    def _add_box_geom(self, parent, box: Box, centre=None, name: str = "") -> None:
        geom = parent.add_geom()
        geom.name = name
        geom.type = mujoco.mjtGeom.mjGEOM_BOX
        geom.size = list(box.half_extents_m)
        geom.pos = list(box.centre_world_m if centre is None else centre)
        geom.quat = _yaw_quat_wxyz(box.yaw_rad)
        geom.rgba = list(box.rgba)
        geom.friction = [FRICTION, 0.005, 0.0001]
        geom.contype = laikago_model.TERRAIN_CONTYPE
        geom.conaffinity = laikago_model.TERRAIN_CONAFFINITY
        geom.group = laikago_model.TERRAIN_GEOM_GROUP
        geom.solref = list(CONTACT_SOLREF)

    def add_ground_plane(self, friction: float) -> None:
        geom = self._spec.worldbody.add_geom()
        geom.name = FLOOR_GEOM
        geom.type = mujoco.mjtGeom.mjGEOM_PLANE
        geom.size = [0.0, 0.0, 1.0]  # infinite
        geom.friction = [friction, 0.005, 0.0001]
        geom.rgba = [0.35, 0.35, 0.38, 1.0]
        geom.contype = laikago_model.TERRAIN_CONTYPE
        geom.conaffinity = laikago_model.TERRAIN_CONAFFINITY
        geom.group = laikago_model.TERRAIN_GEOM_GROUP
        geom.solref = list(CONTACT_SOLREF)

    def add_terrain(self, layout: TerrainLayout) -> None:
        world = self._spec.worldbody
        self._add_box_geom(world, layout.floor, name=FLOOR_GEOM)
        for box in layout.boxes:
            self._add_box_geom(world, box)
        kp = MOVING_MASS_KG * PLATFORM_SERVO_OMEGA_RADPS ** 2
        kv = 2.0 * PLATFORM_SERVO_DAMPING_RATIO * MOVING_MASS_KG * PLATFORM_SERVO_OMEGA_RADPS
        for i, moving in enumerate(layout.moving):
            body = world.add_body()
            body.name = f"platform_{i}"
            body.pos = list(moving.box.centre_world_m)
            body.gravcomp = 1.0
            body.mass = MOVING_MASS_KG
            body.inertia = [MOVING_MASS_KG * 0.1] * 3
            body.explicitinertial = True
            joint = body.add_joint()
            joint.name = f"platform_{i}_slide"
            joint.type = mujoco.mjtJoint.mjJNT_SLIDE
            joint.axis = list(moving.axis_world)
            self._add_box_geom(body, moving.box, centre=(0.0, 0.0, 0.0))
            act = self._spec.add_actuator()
            act.name = f"platform_{i}_servo"
            act.target = joint.name
            act.trntype = mujoco.mjtTrn.mjTRN_JOINT
            act.dyntype = mujoco.mjtDyn.mjDYN_INTEGRATOR
            act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
            act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
            act.gainprm[0] = kp
            act.biasprm[:3] = [0.0, -kp, -kv]
        self._moving = list(layout.moving)
        self._platform_kv = kv

    def add_robot(self, base_position_world: np.ndarray, yaw_rad: float, standing_q: np.ndarray,
                  foot_friction: float) -> None:
        robot = mujoco.MjSpec.from_string(laikago_model.robot_mjcf())
        frame = self._spec.worldbody.add_frame()
        frame.attach_body(robot.body(laikago_model.CHASSIS_BODY), ROBOT_PREFIX, "")
        self._standing_q = np.asarray(standing_q, dtype=np.float64).copy()
        self._robot_pose = (np.asarray(base_position_world, dtype=np.float64).copy(),
                            float(yaw_rad))
        self._foot_friction = foot_friction

    def finalize(self) -> None:
        m = self._spec.compile()
        d = mujoco.MjData(m)
        self.model, self.data = m, d
        # Views of the arrays read and written at every control update (an attribute of an
        # MjData costs a new array object each time).
        self._qpos, self._qvel, self._xmat = d.qpos, d.qvel, d.xmat
        self._act, self._ctrl = d.act, d.ctrl
        self._warning_counts = d.warning.number  # (mjNWARNING,) a view, read every step
        self._gainprm, self._biasprm = m.actuator_gainprm, m.actuator_biasprm
        self._elliptic = int(m.opt.cone) != int(mujoco.mjtCone.mjCONE_PYRAMIDAL)
        self._toe_contacts = np.empty(16, dtype=np.int64)
        self._bias0 = np.empty(NUM_MOTORS)
        if self._robot_pose is not None:
            self._index_robot()
        self._platform_joints = [m.joint(f"platform_{i}_slide").id
                                 for i in range(len(self._moving))]
        self._platform_acts = np.array([m.actuator(f"platform_{i}_servo").id
                                        for i in range(len(self._moving))], dtype=np.int64)
        self._platform_qpos = np.array([m.jnt_qposadr[j] for j in self._platform_joints],
                                       dtype=np.int64)
        self._platform_qvel = np.array([m.jnt_dofadr[j] for j in self._platform_joints],
                                       dtype=np.int64)
        if self._robot_pose is not None:
            self._place_robot()
        for k, moving in enumerate(self._moving):
            d.qpos[self._platform_qpos[k]] = moving.displacement_m(0.0)
            d.qvel[self._platform_qvel[k]] = moving.speed_mps(0.0)
        self._set_platform_targets()
        self._bad_qacc = 0
        # The geoms a depth camera can see (all of them, or the terrain only), for the ray
        # casting kernel, which knows planes, spheres, capsules and boxes.
        supported = np.isin(m.geom_type, (raycast.PLANE, raycast.SPHERE, raycast.CAPSULE,
                                          raycast.BOX))
        if not supported.all():
            raise RuntimeError("MuJoCoWorld: a geom type the depth cameras cannot ray-cast")
        self._seen_geoms = np.arange(m.ngeom)
        self._terrain_geoms = np.flatnonzero(m.geom_group == laikago_model.TERRAIN_GEOM_GROUP)
        mujoco.mj_forward(m, d)
        if self._robot_pose is not None:
            self._apply_motor_model()

    def _index_robot(self) -> None:
        """Ids and addresses of the robot's joints, actuators, geoms and bodies."""
        m = self.model
        names = laikago_model
        p = ROBOT_PREFIX
        self._chassis = m.body(p + names.CHASSIS_BODY).id
        self._free_qpos = m.jnt_qposadr[m.body_jntadr[self._chassis]]
        self._free_qvel = m.jnt_dofadr[m.body_jntadr[self._chassis]]
        self._joint_qpos = np.array([m.jnt_qposadr[m.joint(p + n).id]
                                     for n in names.JOINT_NAMES])
        self._joint_qvel = np.array([m.jnt_dofadr[m.joint(p + n).id] for n in names.JOINT_NAMES])
        self._motors = np.array([m.actuator(p + n.replace("_joint", "_motor")).id
                                 for n in names.JOINT_NAMES])
        self._motor_act = self._act_index(self._motors)
        self._toe_geoms = np.array([m.geom(p + n).id for n in names.TOE_GEOM_NAMES])
        self._shank_geoms = np.array([m.geom(p + n).id for n in names.SHANK_GEOM_NAMES])
        robot_bodies = [b for b in range(m.nbody) if m.body_rootid[b] == self._chassis]
        self._robot_bodies = np.array(robot_bodies)
        self._leg_bodies = np.array([b for b in robot_bodies if b != self._chassis])
        robot_geom = np.isin(m.geom_bodyid, self._robot_bodies)
        self._robot_geom = robot_geom
        # Geom id -> leg (0-3) for toes, -2 for shanks (allowed), -1 other robot, -3 world.
        role = np.full(m.ngeom, -3, dtype=np.int64)
        role[robot_geom] = -1
        role[self._shank_geoms] = -2
        role[self._toe_geoms] = np.arange(4)
        self._geom_role = role
        self._nominal_mass = m.body_mass.copy()
        self._nominal_inertia = m.body_inertia.copy()

    def _place_robot(self) -> None:
        """The robot standing above the spawn point, the toes' friction."""
        m, d = self.model, self.data
        m.geom_friction[self._toe_geoms, 0] = self._foot_friction
        m.geom_solref[self._robot_geom] = CONTACT_SOLREF
        position, yaw = self._robot_pose
        d.qpos[self._free_qpos:self._free_qpos + 3] = position
        d.qpos[self._free_qpos + 3:self._free_qpos + 7] = _yaw_quat_wxyz(yaw)
        d.qpos[self._joint_qpos] = self._standing_q

    def set_mass_scale(self, base_mass_scale: float, leg_mass_scale: float,
                       inertia_scale: float) -> None:
        m = self.model
        c = self._chassis
        m.body_mass[c] = self._nominal_mass[c] * base_mass_scale
        m.body_inertia[c] = self._nominal_inertia[c] * base_mass_scale * inertia_scale
        legs = self._leg_bodies
        m.body_mass[legs] = self._nominal_mass[legs] * leg_mass_scale
        m.body_inertia[legs] = self._nominal_inertia[legs] * leg_mass_scale * inertia_scale

    def set_foot_friction(self, friction: float) -> None:
        self.model.geom_friction[self._toe_geoms, 0] = friction

    def set_motor_model(self, torque_limit_nm: float, strength: np.ndarray, gain_scale: float,
                        latency_s: float) -> None:
        self._torque_limit_nm = float(torque_limit_nm)
        self._strength = np.asarray(strength, dtype=np.float64).copy()
        self._gain_scale = float(gain_scale)
        self._latency_s = float(latency_s)
        if self.model is not None:
            self._apply_motor_model()

    def _apply_motor_model(self) -> None:
        m = self.model
        # Strength s scales the clipped torque: s clip(f, +-L) = clip(s f, +-s L). Not through
        # the gear, which would also scale the joint angle and velocity the PD acts on.
        limit = self._strength * self._torque_limit_nm
        m.actuator_forcerange[self._motors, 0] = -limit
        m.actuator_forcerange[self._motors, 1] = limit
        if self._command is not None:
            self.set_motor_command(self._command)
