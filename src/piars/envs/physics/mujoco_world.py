"""The MuJoCo implementation of :class:`piars.envs.physics.world.PhysicsWorld`.

Motor model in the actuators, so that no Python runs per physics step. Each motor is a
`general` actuator with integrator dynamics (the activation ``act`` integrates ``ctrl``):

    torque = gain * act + bias0 + bias1 * q + bias2 * qd,   clipped to +-s * torque_limit

and at every control update the world sets, per motor, with g the gain scale and s the motor
strength (s clip(f, +-limit) = clip(s f, +-s limit)):
    gain = s g kp,  bias0 = s (g kd qd_des + tau_ff),  bias1 = -s g kp,
    bias2 = -s g (kd - kp L),  act = q_des,  ctrl = qd_des
so that ``act`` is the swing target moving along its target velocity, exactly the law of
`piars.envs.robot.motor.MotorModel` (including its torque limit and strength) but for the motor
latency L. The Python motor model delays the joint readings by L; here the delay enters to
first order, q(t - L) ~ q(t) - L qd(t), which is the kp L term taken off the damping. That is
the effect of a 0-3 ms latency on a PD loop (less damping); what it leaves out is the delay of
the damping term itself (kd L qdd, under 2 % of the damping torque at the randomised latencies).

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
import os

# MUJOCO_GL: the package's __init__ chose EGL before this import if there is no display.
import mujoco
import numba
import numpy as np

import piars.envs.physics.mujoco_laikago as laikago_model
import piars.envs.physics.raycast as raycast
from piars.envs.physics.settings import PhysicsSettings
from piars.envs.physics.world import DepthView, MotorCommand
from piars.envs.robot.motor import NUM_MOTORS
from piars.envs.terrains.layout import (
    FRICTION,
    MOVING_MASS_KG,
    Box,
    MovingBox,
    TerrainLayout,
)

CONTACT_SOLREF = (0.005, 1.0)
IMPRATIO = 1.0
TOE_CONDIM = 3
SOLVER_TOLERANCE = 1e-8
PLATFORM_SERVO_OMEGA_RADPS = 100.0
PLATFORM_SERVO_DAMPING_RATIO = 0.7
_WARN_BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)  # an index into MjData.warning
ROBOT_PREFIX = "laikago/"  # the robot's names in the world model

# |x| below which 12 squares cannot overflow: set_motor_command's finiteness test then needs no
# dot product (numpy's, whose result decides, is used above it).
_SQUARES_SAFE = 1e150


# Per-update reads and writes of the robot's state and motor command, compiled: as numpy
# calls on arrays of 3 to 12 entries they cost several times more. tests/test_kernel_references.py
# checks them against MuJoCo's own accessors and `_set_motor_command_numpy`.
@numba.njit(cache=True, nogil=True)
def _read_base(qpos, qvel, free_qpos, free_qvel, position_world, quaternion_xyzw,
               velocity_world) -> None:
    """Base position, unit quaternion (x, y, z, w) and linear velocity of the free joint."""
    for i in range(3):
        position_world[i] = qpos[free_qpos + i]
        velocity_world[i] = qvel[free_qvel + i]
    w, x, y, z = qpos[free_qpos + 3], qpos[free_qpos + 4], qpos[free_qpos + 5], qpos[free_qpos + 6]
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    quaternion_xyzw[0] = x / norm
    quaternion_xyzw[1] = y / norm
    quaternion_xyzw[2] = z / norm
    quaternion_xyzw[3] = w / norm


@numba.njit(cache=True, nogil=True)
def _read_joints(qpos, qvel, joint_qpos, joint_qvel, angles, velocities) -> None:
    for i in range(joint_qpos.shape[0]):
        angles[i] = qpos[joint_qpos[i]]
        velocities[i] = qvel[joint_qvel[i]]


@numba.njit(cache=True, nogil=True)
def _read_contacts(contact_geom, contact_efc_address, efc_force, geom_role, elliptic,
                   foot_contacts, foot_normal_forces_n, toe_contacts) -> tuple[bool, int]:
    """Foot contacts and (elliptic cone) their normal forces, as `mj_contactForce` gives them:
    the first efc force of the contact, 0 without one. Returns whether a robot geom other than
    a toe or shank touches the world, and the number of toe contacts listed in `toe_contacts`
    (for the pyramidal cone, whose forces the caller decodes with `mj_contactForce`)."""
    body_contact = False
    count = 0
    for leg in range(4):
        foot_contacts[leg] = False
        foot_normal_forces_n[leg] = 0.0
    for i in range(contact_geom.shape[0]):
        role0 = geom_role[contact_geom[i, 0]]
        role1 = geom_role[contact_geom[i, 1]]
        body_contact = body_contact or role0 == -1 or role1 == -1
        leg = max(role0, role1)  # a toe's leg (>= 0) wins over the world's -3
        if leg >= 0:
            foot_contacts[leg] = True
            toe_contacts[count] = i
            count += 1
            if elliptic:
                address = contact_efc_address[i]
                foot_normal_forces_n[leg] += efc_force[address] if address >= 0 else 0.0
    return body_contact, count


@numba.njit(cache=True, nogil=True)
def _motor_command(q_des, qd_des, kp, kd, tau_ff, strength, gain_scale, latency_s, motors,
                   motor_act, gainprm, biasprm, act, ctrl, bias0) -> int:
    """The actuator parameters of a hybrid command (module docstring). Returns 0 without
    writing anything when bias0, q_des or kp has a non-finite entry, -1 when an entry is so
    large that only the dot products can tell, 1 when written."""
    n = motors.shape[0]
    huge = False
    for i in range(n):
        bias0[i] = strength[i] * (gain_scale * kd[i] * qd_des[i] + tau_ff[i])
        for value in (bias0[i], q_des[i], kp[i]):
            if not math.isfinite(value):
                return 0
            huge = huge or abs(value) > _SQUARES_SAFE
    if huge:
        return -1
    for i in range(n):
        motor = motors[i]
        s = strength[i]
        gainprm[motor, 0] = s * gain_scale * kp[i]
        biasprm[motor, 0] = bias0[i]
        biasprm[motor, 1] = -s * gain_scale * kp[i]
        biasprm[motor, 2] = -s * gain_scale * (kd[i] - kp[i] * latency_s)
        act[motor_act[i]] = q_des[i]
        ctrl[motor] = qd_des[i]
    return 1



def _yaw_quat_wxyz(yaw_rad: float) -> list[float]:
    return [math.cos(yaw_rad / 2.0), 0.0, 0.0, math.sin(yaw_rad / 2.0)]


class MuJoCoWorld:
    """One MuJoCo model + data per episode: a terrain, one Laikago, the motor actuators."""

    engine = "mujoco"

    def __init__(self, physics: PhysicsSettings) -> None:
        self.physics = physics
        self.time_step_s = physics.time_step_s
        self.model: mujoco.MjModel | None = None
        self.data: mujoco.MjData | None = None
        self._spec: mujoco.MjSpec | None = None
        self._closed = False
        self._renderer: mujoco.Renderer | None = None
        self._renderer_model: mujoco.MjModel | None = None
        self._moving: list[MovingBox] = []
        self._time_s = 0.0
        self._torque_limit_nm = 30.0
        self._strength = np.ones(NUM_MOTORS)
        self._gain_scale = 1.0
        self._latency_s = 0.0
        self._command: MotorCommand | None = None
        self._external_force_base: np.ndarray | None = None
        self._ray_cache: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        self._robot_pose: tuple[np.ndarray, float] | None = None

    # ------------------------------------------------------------- building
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

    def _add_box_geom(self, parent, box: Box, centre=None) -> None:
        geom = parent.add_geom()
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
        self._add_box_geom(world, layout.floor)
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

    def platform_positions(self) -> np.ndarray:
        """(N, 3) centres of the moving boxes, in layout order."""
        m = self.model
        return np.array([self.data.xpos[m.body(f"platform_{i}").id]
                         for i in range(len(self._moving))]).reshape(-1, 3)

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


    # ------------------------------------------------------- robot dynamics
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

    # ---------------------------------------------------------------- state
    def read_base(self, position_world, quaternion_xyzw, velocity_world,
                  angular_velocity_world) -> None:
        _read_base(self._qpos, self._qvel, self._free_qpos, self._free_qvel, position_world,
                   quaternion_xyzw, velocity_world)
        v = self._free_qvel
        # The free joint's angular velocity is in the body frame. (numpy's product, not a
        # loop: its BLAS rounding is what the trajectory digests hold.)
        angular_velocity_world[:] = (self._xmat[self._chassis].reshape(3, 3)
                                     @ self._qvel[v + 3:v + 6])

    def read_joints(self, angles: np.ndarray, velocities: np.ndarray) -> None:
        _read_joints(self._qpos, self._qvel, self._joint_qpos, self._joint_qvel, angles,
                     velocities)

    def read_contacts(self, foot_contacts: np.ndarray, foot_normal_forces_n: np.ndarray) -> bool:
        m, d = self.model, self.data
        n = d.ncon
        if n == 0:
            foot_contacts[:] = False
            foot_normal_forces_n[:] = 0.0
            return False
        contacts = d.contact
        if len(self._toe_contacts) < n:
            self._toe_contacts = np.empty(2 * n, dtype=np.int64)
        body_contact, toes = _read_contacts(
            contacts.geom, contacts.efc_address, d.efc_force, self._geom_role, self._elliptic,
            foot_contacts, foot_normal_forces_n, self._toe_contacts)
        if not self._elliptic:  # the pyramid's edge forces decoded by MuJoCo
            force = np.zeros(6)
            for i in self._toe_contacts[:toes].tolist():
                mujoco.mj_contactForce(m, d, i, force)
                leg = int(self._geom_role[contacts.geom[i]].max())
                foot_normal_forces_n[leg] += force[0]
        return bool(body_contact)

    def applied_torques(self, out: np.ndarray) -> None:
        out[:] = self.data.actuator_force[self._motors]  # gear 1: force is the joint torque

    def toe_positions_world(self) -> np.ndarray:
        return self.data.geom_xpos[self._toe_geoms].copy()

    # ------------------------------------------------------------ stepping
    def set_motor_command(self, command: MotorCommand) -> bool:
        arrays = (command.q_des, command.qd_des, command.kp, command.kd, command.tau_ff)
        if all(type(a) is np.ndarray and a.dtype == np.float64 and a.shape == (NUM_MOTORS,)
               for a in arrays):
            written = _motor_command(*arrays, self._strength, self._gain_scale,
                                     self._latency_s, self._motors, self._motor_act,
                                     self._gainprm, self._biasprm, self._act, self._ctrl,
                                     self._bias0)
            if written >= 0:
                if written:
                    self._command = command
                return bool(written)
        return self._set_motor_command_numpy(command)

    def _set_motor_command_numpy(self, command: MotorCommand) -> bool:
        """`set_motor_command` for any array types and for entries large enough that only the
        dot products tell whether their squares overflow."""
        g = self._gain_scale
        s = self._strength
        kp, kd = command.kp, command.kd
        bias0 = s * (g * kd * command.qd_des + command.tau_ff)
        if not (math.isfinite(bias0.dot(bias0)) and math.isfinite(command.q_des.dot(command.q_des))
                and math.isfinite(kp.dot(kp))):
            return False
        m, d = self.model, self.data
        motors = self._motors
        m.actuator_gainprm[motors, 0] = s * g * kp
        m.actuator_biasprm[motors, 0] = bias0
        m.actuator_biasprm[motors, 1] = -s * g * kp
        m.actuator_biasprm[motors, 2] = -s * g * (kd - kp * self._latency_s)
        d.act[self._act_index(motors)] = command.q_des
        d.ctrl[motors] = command.qd_des
        self._command = command
        return True

    def _act_index(self, actuators: np.ndarray) -> np.ndarray:
        return self.model.actuator_actadr[actuators]

    def _set_platform_targets(self, hold: bool = False) -> None:
        """Servo targets from the world's time on; ``hold``: stay at the current target."""
        if not self._moving:
            return
        m, d = self.model, self.data
        t = self._time_s
        acts = self._platform_acts
        adr = m.actuator_actadr[acts]
        for k, moving in enumerate(self._moving):
            v = 0.0 if hold else moving.speed_mps(t)
            a = 0.0 if hold else moving.acceleration_mps2(t)
            d.act[adr[k]] = moving.displacement_m(t)
            d.ctrl[acts[k]] = v
            m.actuator_biasprm[acts[k], 0] = MOVING_MASS_KG * a + self._platform_kv * v

    def advance(self, steps: int, move_platforms: bool = True) -> int:
        m, d = self.model, self.data
        self._set_platform_targets(hold=not move_platforms)
        if self._external_force_base is not None and self._robot_pose is not None:
            rot = d.xmat[self._chassis].reshape(3, 3)
            d.xfrc_applied[self._chassis, :3] = rot @ self._external_force_base
        mujoco.mj_step(m, d, nstep=steps)
        if move_platforms:
            self._time_s += steps * self.time_step_s
        bad = int(self._warning_counts[_WARN_BADQACC])
        if bad != self._bad_qacc:
            # MuJoCo has reset the state after a non-finite acceleration: the step blew up.
            self._bad_qacc = bad
            d.qpos[:] = np.nan
            return 0
        return steps

    def set_base_external_force(self, force_base_n: np.ndarray | None) -> None:
        self._external_force_base = None if force_base_n is None else np.asarray(
            force_base_n, dtype=np.float64).copy()
        if force_base_n is None and self.data is not None:
            self.data.xfrc_applied[self._chassis] = 0.0

    # -------------------------------------------------------------- sensors
    def _ray_grid(self, view: DepthView) -> tuple[np.ndarray, np.ndarray]:
        """The camera-frame ray tangents of the pixel centres: u per column (x right,
        ascending) and v per row (y up, row 0 at the top as OpenGL's read-back flipped)."""
        key = (view.horizontal_fov_deg, view.vertical_fov_deg, view.width_px, view.height_px)
        grid = self._ray_cache.get(key)
        if grid is None:
            tx = math.tan(math.radians(view.horizontal_fov_deg) / 2.0)
            ty = math.tan(math.radians(view.vertical_fov_deg) / 2.0)
            u = (2.0 * (np.arange(view.width_px) + 0.5) / view.width_px - 1.0) * tx
            v = (1.0 - 2.0 * (np.arange(view.height_px) + 0.5) / view.height_px) * ty
            grid = (u, v)
            self._ray_cache[key] = grid
        return grid

    def depth_image(self, view: DepthView) -> np.ndarray:
        """Planar depth by ray casting: `raycast.planar_depth` (numba) over the geoms in front
        of the camera; `piars.envs.physics.multiray` is MuJoCo's own, slower, equivalent."""
        forward = np.asarray(view.forward_world, dtype=np.float64)
        up = np.asarray(view.up_world, dtype=np.float64)
        f, u = forward.tolist(), up.tolist()  # right = forward x up, without np.cross's cost
        right = np.array([f[1] * u[2] - f[2] * u[1], f[2] * u[0] - f[0] * u[2],
                          f[0] * u[1] - f[1] * u[0]])
        geoms = self._seen_geoms if view.sees_robot else self._terrain_geoms
        m, d = self.model, self.data
        out = np.empty(view.width_px * view.height_px, dtype=np.float64)
        u_columns, v_rows = self._ray_grid(view)
        raycast.planar_depth(np.asarray(view.eye_world, dtype=np.float64), u_columns, v_rows,
                             right, up, forward, m.geom_type[geoms],
                             d.geom_xpos[geoms], d.geom_xmat[geoms], m.geom_size[geoms],
                             m.geom_rbound[geoms], float(view.far_m), out)
        return out.reshape(view.height_px, view.width_px).astype(np.float32)

    def _update_render_scene(self, eye_world, target_world, up_world, fov_deg: float,
                             width_px: int, height_px: int) -> mujoco.Renderer:
        if self._renderer is None or self._renderer.width != width_px or (
                self._renderer.height != height_px) or self._renderer_model is not self.model:
            if self._renderer is not None:
                self._renderer.close()
            backend = os.environ.get("MUJOCO_GL", "")
            if backend not in ("egl", "osmesa") and not os.environ.get("DISPLAY"):
                # Without a display GLFW would abort the process instead of raising.
                raise RuntimeError(f"MuJoCo videos need MUJOCO_GL=egl or osmesa without a "
                                   f"display, got MUJOCO_GL={backend!r}")
            self._renderer = mujoco.Renderer(self.model, height_px, width_px)
            self._renderer_model = self.model
        cam = mujoco.MjvCamera()
        eye = np.asarray(eye_world, dtype=np.float64)
        target = np.asarray(target_world, dtype=np.float64)
        offset = eye - target
        cam.lookat[:] = target
        cam.distance = float(np.linalg.norm(offset))
        if np.hypot(offset[0], offset[1]) < 1e-6 * cam.distance:
            # Straight down (or up): the azimuth then sets where the image's top points.
            up = np.asarray(up_world, dtype=np.float64)
            cam.azimuth = math.degrees(math.atan2(up[1], up[0]))
        else:
            cam.azimuth = math.degrees(math.atan2(-offset[1], -offset[0]))
        cam.elevation = math.degrees(math.asin(-offset[2] / cam.distance))
        self.model.vis.global_.fovy = fov_deg
        self._renderer.update_scene(self.data, cam)
        return self._renderer

    def render_rgb(self, eye_world, target_world, up_world, fov_deg: float, width_px: int,
                   height_px: int) -> np.ndarray:
        renderer = self._update_render_scene(eye_world, target_world, up_world, fov_deg,
                                             width_px, height_px)
        return renderer.render().copy()

    def robot_pixel_mask(self, eye_world, target_world, up_world, fov_deg: float,
                         width_px: int, height_px: int) -> np.ndarray:
        renderer = self._update_render_scene(eye_world, target_world, up_world, fov_deg,
                                             width_px, height_px)
        renderer.enable_segmentation_rendering()
        try:
            seg = renderer.render()  # (H, W, 2): object id, object type
        finally:
            renderer.disable_segmentation_rendering()
        ids, types = seg[..., 0], seg[..., 1]
        robot_geoms = np.flatnonzero(self._robot_geom)
        return (types == int(mujoco.mjtObj.mjOBJ_GEOM)) & np.isin(ids, robot_geoms)

    # ---------------------------------------------------------------- misc
    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("the environment is closed: make a new one")

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self._closed = True
        self.model = None
        self.data = None
