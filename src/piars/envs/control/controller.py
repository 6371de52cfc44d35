"""The hierarchical locomotion controller: 20-d high-level command in, hybrid motor command out.

Structure (rates with the default ControllerConfig, on either engine's physics step):
- every physics step the motor model runs the PD + feed-forward law of `motor_command` on fresh
  joint readings, with the swing legs' position targets advanced along their target velocity
  (the physics world does this: `piars.envs.physics`);
- every `control_period_s` (10 ms) the environment calls `update`: it reads the sensors,
  updates the state estimator and the gait scheduler, plans the swing feet (trajectory -> leg
  IK -> PD targets) and maps the MPC forces of the stance legs to torques, tau = -J_yaw^T f_yaw;
- every `mpc_period_s` (20 ms) the convex MPC is solved over its 10 x 25 ms horizon with
  the contact schedule that the gait scheduler plans for that horizon.

The command (the policy's action, normalised to [-1, 1]; `ACTION_LOW` / `ACTION_HIGH` give the
physical ranges, the paper's Table I):
    0-11   foothold offset per leg FR, FL, RR, RL (x, y, z), m, relative to the nominal foothold
    12-15  peak swing height per leg, m (above the higher end of the swing)
    16     desired CoM height, m (base origin above the ground under the stance feet)
    17     desired base roll, rad
    18     desired base pitch, rad
    19     desired yaw rate (twist), rad/s
Action 0 is the middle of every range: footholds 2.5 cm ahead of nominal, 7.5 cm swings,
CoM height 0.445 m, level body, no twist; the inverse-Raibert rule turns that into a forward
trot at about 0.25 m/s. A leg takes its foothold and swing height from the latest command at
the moment it lifts off (the reference took them one policy step late).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba
import numpy as np

from piars.envs.control import gait as gait_module
from piars.envs.control import state_estimation, swing
from piars.envs.control.gait import GaitParams, GaitScheduler, LegState
from piars.envs.control.mpc import ConvexMPC, MPCDesired, MPCParams, MPCState, rotation_roll_pitch
from piars.envs.physics.settings import whole_steps
from piars.envs.physics.world import MotorCommand
from piars.envs.robot import kinematics
from piars.envs.robot.laikago import (
    STANDING_URDF,
    TOE_RADIUS_M,
    Laikago,
    SensorReadings,
)
from piars.errors import ConfigError

ACTION_DIM = 20
ACTION_LOW = np.array([-0.05, -0.05, -0.03] * 4 + [0.05] * 4 + [0.42, -0.1, -0.2, -0.2])
ACTION_HIGH = np.array([0.10, 0.05, 0.03] * 4 + [0.10] * 4 + [0.47, 0.1, 0.2, 0.2])
ACTION_NAMES = tuple(
    [f"foothold_{leg}_{axis}" for leg in kinematics.LEG_NAMES for axis in "xyz"]
    + [f"swing_height_{leg}" for leg in kinematics.LEG_NAMES]
    + ["com_height", "roll", "pitch", "twist"]
)
_SWING = int(LegState.SWING)
_LOST = int(LegState.LOST_CONTACT)
_STANCE_LIKE = (int(LegState.STANCE), int(LegState.EARLY_CONTACT))
_ACTION_MID = 0.5 * (ACTION_LOW + ACTION_HIGH)
_ACTION_HALF = 0.5 * (ACTION_HIGH - ACTION_LOW)
# Nominal footholds: the standing pose's toes, in the base frame (x, y only).
NOMINAL_FOOTHOLDS_XY = kinematics.foot_positions_base(STANDING_URDF)[:, :2].copy()


# The per-update arithmetic of the legs, compiled: a Python loop over four legs with numpy
# calls on 3-vectors cost about ten times as much. Their numpy references are in
# tests/test_kernel_references.py.
@numba.njit(cache=True, nogil=True)
def _swing_inputs(states, feet_base, rot_rp, landing_xy, landing_dz_m, ground_z_yaw_m,
                  touchdown_depth_m, phases, fraction, reach_down_m, lost_targets_base,
                  was_lost, swing_mask, landings_base, swing_phases, targets_base) -> bool:
    """For each swing leg its landing target in the base frame and its trajectory phase; the
    IK targets of the others (the lost-contact legs' reach-down point, the measured foot of the
    stance legs). Returns False, clearing `was_lost`, when no leg is in swing or lost contact."""
    active = False
    for leg in range(4):
        active = active or states[leg] == _SWING or states[leg] == _LOST
    if not active:
        was_lost[:] = False
        return False
    for leg in range(4):
        state = states[leg]
        swing_mask[leg] = state == _SWING
        for i in range(3):
            targets_base[leg, i] = feet_base[leg, i]
        if state == _SWING:
            x_yaw = landing_xy[leg, 0]
            y_yaw = landing_xy[leg, 1]
            z_yaw = ground_z_yaw_m + landing_dz_m[leg] - touchdown_depth_m
            for i in range(3):  # R_rp^T landing_yaw
                landings_base[leg, i] = (rot_rp[0, i] * x_yaw + rot_rp[1, i] * y_yaw
                                         + rot_rp[2, i] * z_yaw)
            phase = phases[leg] / fraction
            swing_phases[leg] = phase if phase < 1.0 else 1.0  # Python's min(1.0, phase)
        elif state == _LOST:
            if not was_lost[leg]:  # push down from where the foot lost its contact
                for i in range(3):
                    lost_targets_base[leg, i] = feet_base[leg, i] - reach_down_m * rot_rp[2, i]
            for i in range(3):
                targets_base[leg, i] = lost_targets_base[leg, i]
        was_lost[leg] = state == _LOST
    return True


@numba.njit(cache=True, nogil=True)
def _write_motor_command(states, q, q_ik, jac, f_base, swing_kp, kp, q_des, qd_des,
                         tau_ff) -> None:
    """Stance legs: kp 0, hold the measured angles, tau = -J^T f_base. Swing and lost-contact
    legs: swing kp, the IK angles, no feed-forward (`qd_des` of swing legs is already set; a
    lost-contact leg gets 0)."""
    for leg in range(4):
        state = states[leg]
        if state == _SWING or state == _LOST:
            for i in range(3):
                kp[3 * leg + i] = swing_kp
                q_des[3 * leg + i] = q_ik[leg, i]
                if state == _LOST:
                    qd_des[3 * leg + i] = 0.0
                tau_ff[3 * leg + i] = 0.0
        else:
            for i in range(3):
                kp[3 * leg + i] = 0.0
                q_des[3 * leg + i] = q[leg, i]
                qd_des[3 * leg + i] = 0.0
                tau_ff[3 * leg + i] = -(jac[leg, 0, i] * f_base[leg, 0]
                                        + jac[leg, 1, i] * f_base[leg, 1]
                                        + jac[leg, 2, i] * f_base[leg, 2])


@numba.njit(cache=True, nogil=True)
def _stance_contacts(states, foot_contacts) -> np.ndarray:
    """A new bool (4,): the legs in stance or early contact whose foot touches the ground."""
    out = np.empty(4, dtype=np.bool_)
    for leg in range(4):
        state = states[leg]
        out[leg] = (state == _STANCE_LIKE[0] or state == _STANCE_LIKE[1]) and foot_contacts[leg]
    return out


@numba.njit(cache=True, nogil=True)
def _record_touchdowns(previous_states, states, feet_base, touchdown_positions_base) -> None:
    """Where each leg that was swinging and is now in stance (or early contact) landed."""
    for leg in range(4):
        state = states[leg]
        if previous_states[leg] == _SWING and (state == _STANCE_LIKE[0]
                                              or state == _STANCE_LIKE[1]):
            for i in range(3):
                touchdown_positions_base[leg, i] = feet_base[leg, i]


@numba.njit(cache=True, nogil=True)
def _clip(value, limit):
    """Python's min(limit, max(-limit, value)), NaN included (it gives -limit)."""
    value = value if value > -limit else -limit
    return value if value < limit else limit


@numba.njit(cache=True, nogil=True)
def _raibert_velocity(desired_states, landing_xy, nominal_xy, velocity_yaw, half_swing_s, kx,
                      ky, limit_mps):
    """(False, _) with no leg scheduled in swing, else (True, a new (2,) desired CoM velocity):
    the mean commanded foothold offset of the swing legs, inverted through Raibert's rule and
    clipped to +-limit (`_clip`)."""
    n = 0
    mean_x = 0.0
    mean_y = 0.0
    for leg in range(4):
        if desired_states[leg] == _SWING:
            n += 1
            mean_x += landing_xy[leg, 0] - nominal_xy[leg, 0]
            mean_y += landing_xy[leg, 1] - nominal_xy[leg, 1]
    velocity_xy = np.empty(2)
    if n == 0:
        return False, velocity_xy
    mean_x /= n
    mean_y /= n
    for axis, mean, gain in ((0, mean_x, kx), (1, mean_y, ky)):
        v = velocity_yaw[axis]
        velocity_xy[axis] = _clip(v + (mean - half_swing_s * v) / gain, limit_mps)
    return True, velocity_xy


@numba.njit(cache=True, nogil=True)
def _integrate_corrections(cmd, rpy_rad, dt_s, heading_ref_rad, max_heading_error_rad,
                           heading_gain_per_s, attitude_gain_per_s, max_attitude_correction_rad,
                           attitude_correction_rad, height_correction_m, height_gain_per_s,
                           com_height_m, max_height_correction_m):
    """The heading, attitude and height integrators of one update: returns (heading_ref_rad,
    desired_yaw_rate_radps, height_correction_m) and updates ``attitude_correction_rad`` in
    place. The float operations of its Python reference in tests/test_kernel_references.py, in
    their order; ``_clip`` is Python's min(l, max(-l, v))."""
    yaw = rpy_rad[2]
    heading_ref_rad += cmd[19] * dt_s
    error = (heading_ref_rad - yaw + np.pi) % (2.0 * np.pi) - np.pi
    if abs(error) > max_heading_error_rad:  # anti-windup: never chase more than the limit
        error = _clip(error, max_heading_error_rad)
        heading_ref_rad = yaw + error
    yaw_rate_radps = cmd[19] + heading_gain_per_s * error
    ki = attitude_gain_per_s * dt_s
    for axis in range(2):
        value = attitude_correction_rad[axis] + ki * (cmd[17 + axis] - rpy_rad[axis])
        attitude_correction_rad[axis] = _clip(value, max_attitude_correction_rad)
    height_correction_m += height_gain_per_s * dt_s * (cmd[16] - com_height_m)
    return heading_ref_rad, yaw_rate_radps, _clip(height_correction_m, max_height_correction_m)


def decode_action(action: np.ndarray) -> np.ndarray:
    """Physical command values (20,) from a normalised action; raises ValueError on bad input."""
    a = np.asarray(action, dtype=np.float64)
    if a.shape != (ACTION_DIM,):
        raise ConfigError(f"action must have shape ({ACTION_DIM},), got {a.shape}")
    bad = ~np.isfinite(a) | (np.abs(a) > 1.0 + 1e-6)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ConfigError(
            f"action[{i}] ({ACTION_NAMES[i]}) must be a finite number in [-1, 1], "
            f"got {float(a[i])}")
    return _ACTION_MID + _ACTION_HALF * np.clip(a, -1.0, 1.0)


@dataclass(frozen=True)
class ControllerConfig:
    gait: GaitParams = gait_module.TROT
    mpc: MPCParams = field(default_factory=MPCParams)
    estimator: state_estimation.EstimatorParams = field(
        default_factory=state_estimation.EstimatorParams)
    # Time between controller updates and between MPC solves: measured to walk, turn and
    # recover as well as 5 / 10 ms at 25 % less wall time. Each must be a whole number of
    # physics steps (the controller checks it against the engine's step).
    control_period_s: float = 0.01
    mpc_period_s: float = 0.02  # a multiple of control_period_s
    # Inverse-Raibert gains (reference: -0.25, -0.1 with its sign convention).
    raibert_gain_xy: tuple[float, float] = (0.25, 0.1)
    max_desired_speed_mps: float = 1.0
    # The swing foot aims this far below the ground so it lands firmly and is seen to land.
    touchdown_depth_m: float = 0.02
    # The swing trajectory ends at this fraction of the scheduled swing and the foot then holds
    # its landing target (1: the trajectory spans the whole swing; measured, 0.9 gave no better
    # footholds on flat ground).
    swing_trajectory_fraction: float = 1.0
    # A stance foot that lost its contact is pushed this far down to find the ground.
    reach_down_m: float = 0.05
    # Slow corrections the MPC lacks (it resets yaw to 0 every solve and does not know the
    # lumped-leg CoM offset or the toes' spinning friction): a heading hold on the integral of
    # the commanded twist, and integrators on the roll, pitch and height errors.
    heading_gain_per_s: float = 2.0
    max_heading_error_rad: float = 0.3
    attitude_integral_gain_per_s: float = 2.0
    max_attitude_correction_rad: float = 0.1
    height_integral_gain_per_s: float = 2.0
    max_height_correction_m: float = 0.03

    def __post_init__(self) -> None:
        if not 0 < self.control_period_s <= 0.1:
            raise ConfigError(
                f"control_period_s must be in (0, 0.1], got {self.control_period_s}")
        if not 0.5 <= self.swing_trajectory_fraction <= 1.0:
            raise ConfigError("swing_trajectory_fraction must be in [0.5, 1], got "
                              f"{self.swing_trajectory_fraction}")
        if whole_steps(self.mpc_period_s, self.control_period_s) is None:
            raise ConfigError(
                "mpc_period_s must be a positive multiple of control_period_s "
                f"({self.control_period_s}), got {self.mpc_period_s}")


class LocomotionController:
    """Gait scheduler + swing legs + convex MPC + state estimation on one Laikago."""

    def __init__(self, robot: Laikago, config: ControllerConfig, time_step_s: float) -> None:
        self.robot = robot
        self.config = config
        self.time_step_s = time_step_s
        self.control_period_steps = whole_steps(config.control_period_s, time_step_s)
        if self.control_period_steps is None:
            raise ConfigError(f"controller.control_period_s must be a positive multiple of the "
                              f"physics time step {time_step_s} s, got {config.control_period_s}")
        self.mpc_period_steps = self.control_period_steps * whole_steps(
            config.mpc_period_s, config.control_period_s)
        self.control_dt_s = self.control_period_steps * time_step_s
        self.gait = GaitScheduler(config.gait)
        self.mpc = ConvexMPC(config.mpc)
        self.estimator = state_estimation.COMVelocityEstimator(config.estimator)
        self.sensors = SensorReadings()
        kd = np.array(robot.motor_params.kd_per_leg)
        self._kd = np.tile(kd, 4)
        self._swing_kp = robot.motor_params.swing_kp
        # Hybrid motor command, reused every step.
        self.q_des = STANDING_URDF.copy()
        self.qd_des = np.zeros(12)
        self.kp = np.zeros(12)
        self.kd = self._kd.copy()
        self.tau_ff = np.zeros(12)
        self.command = decode_action(np.zeros(ACTION_DIM))
        # The hybrid command the physics world holds between two updates (the arrays above).
        self.motor_command = MotorCommand(self.q_des, self.qd_des, self.kp, self.kd, self.tau_ff)
        self.reset()

    # ------------------------------------------------------------------ API
    def reset(self) -> None:
        self.gait.reset()
        self.mpc.reset()
        self.estimator.reset()
        self.time_s = 0.0
        self.physics_steps = 0
        self.failure: str | None = None
        self.com_height_m = 0.45
        self.velocity_yaw = np.zeros(3)
        self.desired_velocity_xy = np.zeros(2)
        self.forces_yaw = np.zeros((4, 3))
        self.liftoff_base = kinematics.foot_positions_base(STANDING_URDF)
        self.landing_xy = NOMINAL_FOOTHOLDS_XY.copy()
        self.landing_dz = np.zeros(4)
        self.swing_height_m = np.full(4, 0.075)
        self.foot_positions_base = self.liftoff_base.copy()
        self.foot_jacobians_base = np.zeros((4, 3, 3))
        self._lost_targets = np.zeros((4, 3))
        self._was_lost = np.zeros(4, dtype=bool)
        # Work arrays of the swing legs' kernels, rewritten at every update.
        self._swing_mask = np.zeros(4, dtype=bool)
        self._swing_phases = np.zeros(4)
        self._landings_base = np.zeros((4, 3))
        self._swing_velocities_base = np.zeros((4, 3))
        self._q_ik = np.zeros((4, 3))
        self.touchdown_positions_base = np.full((4, 3), np.nan)
        self.swing_targets_base = np.zeros((4, 3))
        self.heading_ref_rad: float | None = None
        self.attitude_correction_rad = np.zeros(2)
        self.height_correction_m = 0.0
        self.desired_yaw_rate_radps = 0.0

    def set_action(self, action: np.ndarray) -> None:
        """Take a new normalised 20-d command: body height, attitude and twist at once, footholds
        and swing heights for each leg from its next lift-off."""
        self.command = decode_action(action)

    @property
    def update_due(self) -> bool:
        """Whether the next physics step starts with a controller update."""
        return self.physics_steps % self.control_period_steps == 0

    @property
    def steps_to_next_update(self) -> int:
        """Physics steps the current motor command still covers."""
        period = self.control_period_steps
        return period - self.physics_steps % period

    def advance_clock(self, physics_steps: int) -> None:
        """Counts physics steps run with the current motor command."""
        self.physics_steps += physics_steps
        self.time_s = self.physics_steps * self.time_step_s

    def update(self, rng: np.random.Generator) -> str | None:
        """One controller update from the robot's latest state (`Laikago.read_state`): sensors,
        estimation, gait, MPC (every `mpc_period_s`), swing legs and stance torques, leaving
        the new `motor_command`. Returns None, or "qp_failure" (then the command is unchanged
        and must not be sent)."""
        s = self._estimate(rng)
        roll, pitch = float(s.rpy_rad[0]), float(s.rpy_rad[1])
        rot_rp = rotation_roll_pitch(roll, pitch)  # yaw frame from base frame
        feet, jac, q = self.foot_positions_base, self.foot_jacobians_base, self._q_sensed
        cmd = self.command
        # New swings: remember where they start and take the newest command's target.
        if self.gait.lifted_off.any():
            for leg in np.flatnonzero(self.gait.lifted_off):
                self.liftoff_base[leg] = feet[leg]
                self.landing_xy[leg] = NOMINAL_FOOTHOLDS_XY[leg] + cmd[3 * leg: 3 * leg + 2]
                self.landing_dz[leg] = cmd[3 * leg + 2]
                self.swing_height_m[leg] = cmd[12 + leg]
        _record_touchdowns(self._previous_leg_states, self.gait.leg_states, feet,
                           self.touchdown_positions_base)

        self._update_desired_velocity()
        self._update_corrections(s)
        if self.physics_steps % self.mpc_period_steps == 0:
            failure = self._solve_mpc(roll, pitch, rot_rp, feet, s)
            if failure is not None:
                return failure

        self._swing_legs(feet, jac, rot_rp, q)
        self._stance_torques(jac, rot_rp, q)
        return None

    # ------------------------------------------------------------- internals
    def _estimate(self, rng: np.random.Generator) -> SensorReadings:
        """Sensors, leg kinematics, the velocity and height estimates, the gait's leg states."""
        s = self.robot.sense(rng, self.sensors, self.control_dt_s)
        rot = s.rot_world_from_base
        q = s.joint_angles_rad.reshape(4, 3)
        self._q_sensed = q
        feet, jac = kinematics.foot_positions_and_jacobians_base(q)
        self.foot_positions_base = feet
        self.foot_jacobians_base = jac
        foot_vel = (jac @ s.joint_velocities_radps.reshape(4, 3, 1))[:, :, 0]
        prev = self.gait.leg_states.copy()  # the states before the gait's update below
        self._previous_leg_states = prev
        stance_contact = _stance_contacts(prev, s.foot_contacts)
        self.estimator.update(self.control_dt_s, s.accelerometer_base_mps2, rot,
                              s.gyro_base_radps, feet, foot_vel, stance_contact)
        self.velocity_yaw = self.estimator.velocity_yaw
        # Height above the contact surface: toe-centre height plus the toe radius.
        toe_height = state_estimation.estimate_com_height(
            feet, rot, stance_contact, self.com_height_m - TOE_RADIUS_M)
        self.com_height_m = toe_height + TOE_RADIUS_M
        self.gait.update(self.time_s, s.foot_contacts)
        return s

    def _stance_torques(self, jac, rot_rp, q) -> None:
        """The motor command of every leg: stance legs tau = -J_yaw^T f_yaw = -J_base^T R_rp^T
        f_yaw, kp 0, motor damping kd; swing and lost-contact legs the PD targets that
        `_swing_legs` left in `_q_ik` and `qd_des`."""
        f_base = self.forces_yaw @ rot_rp  # rows: R_rp^T f for each leg (numpy: BLAS rounding)
        _write_motor_command(self.gait.leg_states, q, self._q_ik,
                             jac, f_base, float(self._swing_kp), self.kp, self.q_des,
                             self.qd_des, self.tau_ff)

    def _update_desired_velocity(self) -> None:
        """Inverse Raibert: the CoM velocity at which the commanded footholds are neutral."""
        kx, ky = self.config.raibert_gain_xy
        any_swing, velocity_xy = _raibert_velocity(
            self.gait.desired_leg_states, self.landing_xy, NOMINAL_FOOTHOLDS_XY,
            self.velocity_yaw, 0.5 * self.gait.swing_duration_s, float(kx), float(ky),
            float(self.config.max_desired_speed_mps))
        if any_swing:
            self.desired_velocity_xy = velocity_xy

    def _update_corrections(self, s: SensorReadings) -> None:
        cfg = self.config
        yaw = float(s.rpy_rad[2])
        if self.heading_ref_rad is None:
            self.heading_ref_rad = yaw
        self.heading_ref_rad, self.desired_yaw_rate_radps, self.height_correction_m = (
            _integrate_corrections(
                self.command, s.rpy_rad, self.control_dt_s, self.heading_ref_rad,
                float(cfg.max_heading_error_rad), float(cfg.heading_gain_per_s),
                float(cfg.attitude_integral_gain_per_s), float(cfg.max_attitude_correction_rad),
                self.attitude_correction_rad, float(self.height_correction_m),
                float(cfg.height_integral_gain_per_s), self.com_height_m,
                float(cfg.max_height_correction_m)))

    def _solve_mpc(self, roll, pitch, rot_rp, feet, s: SensorReadings) -> str | None:
        cmd = self.command
        state = MPCState(
            roll_rad=roll, pitch_rad=pitch, com_height_m=self.com_height_m,
            com_velocity_yaw=self.velocity_yaw,
            angular_velocity_yaw=rot_rp @ s.gyro_base_radps)
        desired = MPCDesired(
            com_height_m=float(cmd[16]) + self.height_correction_m,
            com_velocity_yaw=self.desired_velocity_xy,
            roll_rad=float(cmd[17] + self.attitude_correction_rad[0]),
            pitch_rad=float(cmd[18] + self.attitude_correction_rad[1]),
            yaw_rate_radps=self.desired_yaw_rate_radps)
        feet_yaw = feet @ rot_rp.T
        feet_yaw[:, 2] -= TOE_RADIUS_M  # forces act at the contact point under the toe sphere
        schedule = self.gait.contact_schedule(self.config.mpc.horizon_steps, self.config.mpc.dt_s)
        solution = self.mpc.solve(state, desired, feet_yaw, schedule)
        if not solution.ok or not np.isfinite(solution.forces_yaw).all():
            self.failure = f"qp_failure: {solution.status}"
            return "qp_failure"
        self.forces_yaw = solution.forces_yaw
        return None

    def _swing_legs(self, feet, jac, rot_rp, q) -> None:
        """Swing legs: trajectory -> leg IK -> PD targets (joint angles into `_q_ik`, rates into
        `qd_des`); lost-contact legs reach down from where they lost it."""
        targets = np.empty((4, 3))  # a new array: swing_targets_base keeps the last one
        ground_z_yaw = -self.com_height_m + TOE_RADIUS_M  # toe-centre height of the ground
        fraction = self.config.swing_trajectory_fraction
        # The foothold is commanded in the yaw-aligned frame (horizontal offsets from the
        # nominal foothold, height from the ground under the body), so a tilted body does not
        # move it; measured, this is what keeps fast and sideways trots upright (with base-frame
        # x, y, as in the reference, a 0.5 m/s sideways trot rolls over).
        if not _swing_inputs(self.gait.leg_states, feet, rot_rp, self.landing_xy,
                             self.landing_dz, ground_z_yaw, self.config.touchdown_depth_m,
                             self.gait.normalized_phase, fraction, self.config.reach_down_m,
                             self._lost_targets, self._was_lost, self._swing_mask,
                             self._landings_base, self._swing_phases, targets):
            return
        # Separate compiled calls (not one kernel calling the others): numba's cache would not
        # see a change to a kernel of another module compiled into one of this module.
        up_base = rot_rp[2]  # world z in the base frame: R_world_from_base^T e_z (yaw-free)
        velocities = self._swing_velocities_base
        swing.swing_foot_states(self._swing_phases, self.liftoff_base, self._landings_base,
                                self.swing_height_m, up_base,
                                self.gait.swing_duration_s * fraction, self._swing_mask,
                                targets, velocities)
        self.swing_targets_base = targets
        # Two Newton steps from the measured angles, the first with the Jacobian we have.
        kinematics.inverse_kinematics_into(targets, q, 2, 1e-4, feet, jac, self._q_ik)
        # qd_des = J^-1 v_foot for the swinging legs.
        kinematics.damped_joint_rates(jac, velocities, self._swing_mask, 1e-6, self.qd_des)
