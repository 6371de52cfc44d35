"""Stepping the MuJoCo world and its state I/O: the motor model in the actuators, the
compiled reads of base, joints and contacts (`MuJoCoStepping`, a part of
`piars.envs.physics.mujoco_world.MuJoCoWorld`).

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
"""

from __future__ import annotations

import math

# MUJOCO_GL: the package's __init__ chose EGL before this import if there is no display.
import mujoco
import numba
import numpy as np

from piars.envs.physics.world import MotorCommand
from piars.envs.robot.motor import NUM_MOTORS
from piars.envs.terrains.layout import MOVING_MASS_KG

_WARN_BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)  # an index into MjData.warning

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


class MuJoCoStepping:
    """The state reads, motor command and stepping of `MuJoCoWorld`."""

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

    def platform_positions(self) -> np.ndarray:
        """(N, 3) centres of the moving boxes, in layout order."""
        m = self.model
        return np.array([self.data.xpos[m.body(f"platform_{i}").id]
                         for i in range(len(self._moving))]).reshape(-1, 3)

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
