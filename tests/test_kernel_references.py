"""Readable numpy references of the compiled (numba) kernels, checked on random inputs.

The kernels in the product code are written for speed: scalar loops, preallocated outputs,
arithmetic spelled out element by element. Each reference here says in plain numpy what its
kernel computes; the kernel must give the same values (to the last bit where the reference does
the same float operations in the same order, to round-off where numpy sums or multiplies in
another order). The trajectory digest (tests/test_trajectory_digest.py) is what holds the
kernels to the last bit; these say what the bits mean.

Kernels with an outside reference are tested beside it instead: forward kinematics and the
Jacobians against PyBullet (test_kinematics), the quaternion helpers against PyBullet
(test_robot), the depth pipeline and the in-painting against numpy and cv2.inpaint
(test_depth, test_inpaint), the MuJoCo ray caster against mj_multiRay (test_cameras), the MPC's
condensing against a rollout least squares (test_mpc).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from physics_worlds import box_world
from piars.envs.control.controller import (
    _clip,
    _integrate_corrections,
    _raibert_velocity,
    _record_touchdowns,
    _stance_contacts,
    _swing_inputs,
    _write_motor_command,
)
from piars.envs.control.gait import TROT, WALK, GaitParams, GaitScheduler, LegState
from piars.envs.control.mpc import _all_finite, _keep_and_project, _warm_start
from piars.envs.control.qp_backends import (
    _DAQP_ACTIVE,
    _DAQP_DUAL_ACTIVE,
    _DAQP_LOWER,
    _fill_h_and_sense,
)
from piars.envs.control.state_estimation import COMVelocityEstimator, EstimatorParams
from piars.envs.control.swing import swing_foot_state, swing_foot_states
from piars.envs.depth import DepthNoiseParams, DepthRange, add_sensor_noise
from piars.envs.physics import MotorCommand
from piars.envs.physics import mujoco_laikago as names
from piars.envs.physics.mujoco_model import ROBOT_PREFIX
from piars.envs.robot.kinematics import (
    damped_joint_rates,
    foot_positions_and_jacobians_base,
    foot_positions_base,
    leg_inverse_kinematics,
    solve_damped,
)
from piars.envs.robot.laikago import (
    KNEE_STRAIGHT_URDF_RAD,
    STANDING_URDF,
    _knee_backwards,
    _rotation_from_rpy,
    _sense,
    _state_is_finite,
    rotation_from_quaternion,
    rpy_from_quaternion,
)
from piars.envs.terrains.boxes import _BoxIndex
from piars.envs.terrains.layout import Box

# ------------------------------------------------------------------ boxes._highest_top


def reference_box_height(boxes: list[Box], x: float, y: float,
                         offsets: np.ndarray | None = None) -> float:
    """Every box tested in its own frame (no search window): the highest top that contains
    (x, y), -inf if none; `offsets` (n, 3) move the boxes (the platforms)."""
    centre = np.array([b.centre_world_m for b in boxes], dtype=np.float64)
    half = np.array([b.half_extents_m[:2] for b in boxes], dtype=np.float64)
    top = np.array([b.top_m for b in boxes], dtype=np.float64)
    yaw = np.array([b.yaw_rad for b in boxes], dtype=np.float64)
    if offsets is not None:
        centre = centre + np.c_[offsets[:, :2], np.zeros(len(boxes))]
        top = top + offsets[:, 2]
    ex, ey = x - centre[:, 0], y - centre[:, 1]
    cos, sin = np.cos(yaw), np.sin(yaw)
    local_x, local_y = cos * ex + sin * ey, -sin * ex + cos * ey
    inside = (np.abs(local_x) <= half[:, 0]) & (np.abs(local_y) <= half[:, 1])
    return float(top[inside].max()) if inside.any() else -math.inf


def _random_boxes(rng: np.random.Generator, n: int) -> list[Box]:
    return [Box((float(rng.uniform(-3, 3)), float(rng.uniform(-1, 1)), float(rng.uniform(-.3, .3))),
                (float(rng.uniform(0.05, 0.5)), float(rng.uniform(0.05, 0.5)),
                 float(rng.uniform(0.05, 0.2))), yaw_rad=float(rng.uniform(-np.pi, np.pi)))
            for _ in range(n)]


def test_box_heights_equal_the_every_box_reference():
    rng = np.random.default_rng(0)
    for n in (1, 7, 60):
        boxes = _random_boxes(rng, n)
        index = _BoxIndex(boxes)
        order = sorted(range(n), key=lambda i: boxes[i].centre_world_m[0])  # the index's order
        for _ in range(400):
            x, y = rng.uniform(-3.6, 3.6), rng.uniform(-1.5, 1.5)
            assert index.height(x, y) == reference_box_height(boxes, x, y)
            offsets = rng.normal(0.0, 0.2, (n, 3))
            moved = offsets[order]
            got = index.height(x, y, moved[:, 0], moved[:, 1], moved[:, 2])
            assert got == reference_box_height(boxes, x, y, offsets)


# ------------------------------------------------------- gait._update_legs, _plan_contacts

TIME_EPS_S = 1e-9  # gait's boundary guard: a time on a boundary belongs to the next phase
PHASE_MAX = float(np.nextafter(1.0, 0.0))


class ReferenceGait:
    """GaitScheduler.update and contact_schedule for four legs at once, in numpy."""

    def __init__(self, params: GaitParams, check_phase: float) -> None:
        self.stance_s, self.swing_s = params.stance_duration_s, params.swing_duration_s
        self.cycle_s = params.cycle_duration_s
        self.offsets_s = np.asarray(params.initial_phases) * self.cycle_s
        self.check_phase = check_phase
        self.desired = np.full(4, LegState.STANCE)  # reset: every leg down, none latched
        self.latched = np.zeros(4, bool)

    def update(self, time_s: float, contacts: np.ndarray) -> None:
        self.time_s = time_s
        in_cycle = np.mod(time_s + TIME_EPS_S + self.offsets_s, self.cycle_s)
        stance = in_cycle < self.stance_s
        self.phase = np.minimum(np.where(stance, in_cycle / self.stance_s,
                                         (in_cycle - self.stance_s) / self.swing_s), PHASE_MAX)
        checking = self.phase >= self.check_phase
        self.lifted_off = ~stance & (self.desired != LegState.SWING)
        # a stance or a new swing clears the early-contact latch; a checked touchdown sets it
        self.latched = (self.latched & ~stance & ~self.lifted_off) | (~stance & checking
                                                                     & contacts)
        self.desired = np.where(stance, LegState.STANCE, LegState.SWING)
        self.states = np.select(
            [stance & checking & ~contacts, stance, self.latched],
            [LegState.LOST_CONTACT, LegState.STANCE, LegState.EARLY_CONTACT], LegState.SWING)

    def contact_schedule(self, horizon: int, dt_s: float) -> np.ndarray:
        step_s = np.arange(horizon, dtype=np.float64)[:, None] * dt_s
        plan = np.mod(step_s + (self.time_s + TIME_EPS_S + self.offsets_s), self.cycle_s
                      ) < self.stance_s
        # a leg latched in early contact stays down for the rest of its swing
        swing_left_s = (1.0 - self.phase) * self.swing_s
        plan |= self.latched & (step_s < swing_left_s - TIME_EPS_S)
        plan[0] = np.isin(self.states, (LegState.STANCE, LegState.EARLY_CONTACT))
        return plan


@pytest.mark.parametrize("params", [TROT, WALK, GaitParams(0.2, 0.45, (0.7, 0.1, 0.35, 0.9))])
def test_gait_update_and_plan_equal_the_numpy_reference(params):
    rng = np.random.default_rng(1)
    scheduler, reference = GaitScheduler(params, 0.4), ReferenceGait(params, 0.4)
    t = 0.0
    for _ in range(600):
        t += float(rng.choice([0.001, 0.01, 0.013]))
        contacts = rng.random(4) < 0.5
        scheduler.update(t, contacts)
        reference.update(t, contacts)
        np.testing.assert_array_equal(scheduler.normalized_phase, reference.phase)
        np.testing.assert_array_equal(scheduler.desired_leg_states, reference.desired)
        np.testing.assert_array_equal(scheduler.leg_states, reference.states)
        np.testing.assert_array_equal(scheduler.lifted_off, reference.lifted_off)
        np.testing.assert_array_equal(scheduler.contact_schedule(10, 0.02),
                                      reference.contact_schedule(10, 0.02))


# ------------------------------------------------------------- swing._profile, swing_foot_states


def reference_swing(phase: float, liftoff: np.ndarray, landing: np.ndarray, peak_m: float,
                    up: np.ndarray, end_phase: float) -> tuple[np.ndarray, np.ndarray]:
    """Position and d/dphase: the straight line on a quintic smooth-step, its component along
    up replaced by a rise to the apex (peak above the higher end) and a descent."""

    def smoothstep(x):
        return 10 * x**3 - 15 * x**4 + 6 * x**5, 30 * x**2 - 60 * x**3 + 30 * x**4

    phase = float(np.clip(phase, 0.0, 1.0))
    u = up / np.linalg.norm(up)
    h0, h1 = liftoff @ u, landing @ u
    apex = max(h0, h1) + peak_m
    s, ds = smoothstep(min(phase / end_phase, 1.0))
    ds /= end_phase
    if phase < 0.5:
        v, dv = smoothstep(2 * phase)
        height, dheight = h0 + (apex - h0) * v, 2 * (apex - h0) * dv
    else:
        v, dv = smoothstep(2 * phase - 1)
        height, dheight = apex + (h1 - apex) * v, 2 * (h1 - apex) * dv
    line = liftoff + s * (landing - liftoff)
    position = line + (height - line @ u) * u
    velocity = ds * (landing - liftoff) + (dheight - ds * (h1 - h0)) * u
    return position, velocity


def test_swing_profile_equals_the_numpy_reference():
    rng = np.random.default_rng(2)
    for _ in range(300):
        liftoff, landing = rng.normal(0, 0.2, 3), rng.normal(0, 0.2, 3)
        up = np.array([0.0, 0.0, 1.0]) + rng.normal(0, 0.1, 3)
        phase, peak, end = rng.uniform(-0.1, 1.1), rng.uniform(0, 0.15), rng.uniform(0.5, 1.0)
        duration = rng.uniform(0.1, 0.4)
        position, velocity = swing_foot_state(phase, liftoff, landing, peak, up, duration, end)
        ref_position, ref_velocity = reference_swing(phase, liftoff, landing, peak, up, end)
        np.testing.assert_allclose(position, ref_position, rtol=0, atol=1e-12)
        np.testing.assert_allclose(velocity, ref_velocity / duration, rtol=1e-12, atol=1e-12)


def test_swing_foot_states_fill_the_swing_legs_rows_only():
    rng = np.random.default_rng(3)
    liftoff, landing = rng.normal(0, 0.2, (4, 3)), rng.normal(0, 0.2, (4, 3))
    phases, peaks, up = rng.uniform(0, 1, 4), rng.uniform(0, 0.1, 4), np.array([0.1, 0.0, 1.0])
    legs = np.array([True, False, True, True])
    targets, velocities = np.full((4, 3), 7.0), np.full((4, 3), 7.0)
    swing_foot_states(phases, liftoff, landing, peaks, up, 0.2, legs, targets, velocities)
    for leg in range(4):
        if legs[leg]:
            p, v = reference_swing(phases[leg], liftoff[leg], landing[leg], peaks[leg], up, 1.0)
            np.testing.assert_allclose(targets[leg], p, rtol=0, atol=1e-12)
            np.testing.assert_allclose(velocities[leg], v / 0.2, rtol=1e-12, atol=1e-12)
        else:
            assert (targets[leg] == 7.0).all() and (velocities[leg] == 7.0).all()


# --------------------------------------------------------------- state_estimation._filter_step


class ReferenceEstimator:
    """Kalman filter on the world velocity: the accelerometer predicts, the stance legs'
    odometry corrects (P stays a multiple of I, so the gain is a scalar), then a moving average
    over the window and a clip; non-finite inputs skip their part."""

    def __init__(self, params: EstimatorParams, dt_s: float) -> None:
        self.p, self.dt_s = params, dt_s
        self.v, self.var = np.zeros(3), params.initial_std_mps**2
        self.window = max(1, round(params.moving_average_window_s / dt_s))
        self.history: list[np.ndarray] = []

    def update(self, accelerometer, rot, gyroscope, feet, feet_velocity, stance):
        p, dt = self.p, self.dt_s
        rot_ok = np.isfinite(rot).all()
        if rot_ok and np.isfinite(accelerometer).all():
            self.v = self.v + (rot @ accelerometer - [0.0, 0.0, p.gravity_mps2]) * dt
            self.var += (p.accel_noise_mps2 * dt) ** 2
        n = int(stance.sum())
        measured = None
        if n and rot_ok:
            # each stance foot is fixed: the base moves at -(v_foot + omega x r_foot)
            with np.errstate(invalid="ignore"):  # an infinite input: skipped below
                odometry = -(rot @ (feet_velocity[stance] + np.cross(gyroscope, feet[stance])).T)
            measured = odometry.mean(axis=1)
            if np.isfinite(measured).all():
                gain = self.var / (self.var + p.odometry_noise_mps**2 / n)
                self.v = self.v + gain * (measured - self.v)
                self.var *= 1.0 - gain
            else:
                measured = None
        self.history = (self.history + [self.v.copy()])[-self.window:]
        velocity = np.clip(np.mean(self.history, axis=0), -p.velocity_clip_mps,
                           p.velocity_clip_mps)
        yaw = math.atan2(rot[1, 0], rot[0, 0]) if rot_ok else 0.0
        c, s = math.cos(yaw), math.sin(yaw)
        velocity_yaw = np.array([c * velocity[0] + s * velocity[1],
                                 -s * velocity[0] + c * velocity[1], velocity[2]])
        return velocity, velocity_yaw, measured


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def test_velocity_filter_equals_the_numpy_reference():
    rng = np.random.default_rng(4)
    params, dt = EstimatorParams(), 0.002
    estimator, reference = COMVelocityEstimator(params), ReferenceEstimator(params, dt)
    for k in range(300):
        rot = _random_rotation(rng)
        accelerometer = rot.T @ [0, 0, 9.81] + rng.normal(0, 0.5, 3)
        gyroscope, feet, feet_velocity = rng.normal(0, 0.3, 3), rng.normal(0, 0.3, (4, 3)), \
            rng.normal(0, 0.3, (4, 3))
        stance = rng.random(4) < 0.6
        if k % 37 == 5:
            accelerometer[1] = np.nan  # the prediction is skipped
        if k % 41 == 7:
            feet_velocity[np.argmax(stance)] = np.inf  # the correction is skipped
        estimator.update(dt, accelerometer, rot, gyroscope, feet, feet_velocity, stance)
        velocity, velocity_yaw, measured = reference.update(
            accelerometer, rot, gyroscope, feet, feet_velocity, stance)
        np.testing.assert_allclose(estimator.velocity_world, velocity, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(estimator.velocity_yaw, velocity_yaw, rtol=1e-9, atol=1e-12)
        if measured is not None:
            np.testing.assert_allclose(estimator.raw_odometry_world, measured, rtol=1e-9,
                                       atol=1e-12)


# ------------------------------------------------------------ the controller's per-update kernels

SWING, LOST, STANCE, EARLY = (int(LegState.SWING), int(LegState.LOST_CONTACT),
                              int(LegState.STANCE), int(LegState.EARLY_CONTACT))


def _random_states(rng: np.random.Generator) -> np.ndarray:
    return rng.choice([STANCE, SWING, EARLY, LOST], 4).astype(np.int64)


def test_swing_inputs_equal_the_numpy_reference():
    rng = np.random.default_rng(5)
    was_lost, lost_targets = np.zeros(4, bool), np.zeros((4, 3))
    ref_was_lost, ref_lost_targets = was_lost.copy(), lost_targets.copy()
    for _ in range(300):
        states = _random_states(rng) if rng.random() > 0.1 else np.full(4, STANCE, np.int64)
        feet, rot_rp = rng.normal(0, 0.3, (4, 3)), _random_rotation(rng)
        landing_xy, landing_dz = rng.normal(0, 0.3, (4, 2)), rng.normal(0, 0.05, 4)
        ground_z, depth, reach = rng.normal(-0.45, 0.05), 0.02, 0.05
        phases, fraction = rng.uniform(0, 1, 4), rng.choice([1.0, 0.8])
        mask, landings, swing_phases, targets = (np.zeros(4, bool), np.zeros((4, 3)),
                                                 np.zeros(4), np.zeros((4, 3)))
        active = _swing_inputs(states, feet, rot_rp, landing_xy, landing_dz, ground_z, depth,
                               phases, fraction, reach, lost_targets, was_lost, mask, landings,
                               swing_phases, targets)
        # reference: legs in swing aim at their landing point (yaw frame -> base frame through
        # R_rp^T) on a phase stretched by the trajectory fraction; a leg that loses contact
        # reaches down along world up from where it lost it; stance legs hold their feet
        swing, lost = states == SWING, states == LOST
        assert active == bool((swing | lost).any())
        if not active:
            assert not was_lost.any()
            ref_was_lost[:] = False
            continue
        landing_yaw = np.c_[landing_xy, ground_z + landing_dz - depth]
        np.testing.assert_allclose(landings[swing], (landing_yaw @ rot_rp)[swing], atol=1e-15)
        np.testing.assert_array_equal(swing_phases[swing], np.minimum(phases / fraction, 1)[swing])
        newly_lost = lost & ~ref_was_lost
        ref_lost_targets[newly_lost] = (feet - reach * rot_rp[2])[newly_lost]
        np.testing.assert_array_equal(lost_targets[lost], ref_lost_targets[lost])
        np.testing.assert_array_equal(targets, np.where(lost[:, None], ref_lost_targets, feet))
        np.testing.assert_array_equal(mask, swing)
        ref_was_lost = lost.copy()
        np.testing.assert_array_equal(was_lost, ref_was_lost)


def test_motor_command_contacts_and_touchdowns_equal_the_numpy_reference():
    rng = np.random.default_rng(6)
    touchdowns = np.zeros((4, 3))
    ref_touchdowns = touchdowns.copy()
    previous = _random_states(rng)
    for _ in range(200):
        states = _random_states(rng)
        q, q_ik, jac, f_base = (rng.normal(size=(4, 3)), rng.normal(size=(4, 3)),
                                rng.normal(size=(4, 3, 3)), rng.normal(0, 50, (4, 3)))
        kp, q_des, qd_des, tau_ff = (np.full(12, 9.0), np.full(12, 9.0), rng.normal(size=12),
                                     np.full(12, 9.0))
        qd_swing = qd_des.copy()
        _write_motor_command(states, q, q_ik, jac, f_base, 40.0, kp, q_des, qd_des, tau_ff)
        moving = np.repeat((states == SWING) | (states == LOST), 3)
        np.testing.assert_array_equal(kp, np.where(moving, 40.0, 0.0))
        np.testing.assert_array_equal(q_des, np.where(moving, q_ik.ravel(), q.ravel()))
        np.testing.assert_array_equal(qd_des, np.where(np.repeat(states == SWING, 3), qd_swing,
                                                       0.0))
        stance_torque = -np.einsum("lji,lj->li", jac, f_base).ravel()  # -J^T f per leg
        np.testing.assert_allclose(tau_ff, np.where(moving, 0.0, stance_torque), atol=1e-12)

        contacts = rng.random(4) < 0.5
        down = np.isin(states, (STANCE, EARLY))
        np.testing.assert_array_equal(_stance_contacts(states, contacts), down & contacts)
        feet = rng.normal(size=(4, 3))
        _record_touchdowns(previous, states, feet, touchdowns)
        landed = (previous == SWING) & down
        ref_touchdowns[landed] = feet[landed]
        np.testing.assert_array_equal(touchdowns, ref_touchdowns)
        previous = states


def reference_clip(value: float, limit: float) -> float:
    return min(limit, max(-limit, value))  # Python's: NaN gives -limit


def test_raibert_velocity_and_integrators_equal_the_python_reference():
    rng = np.random.default_rng(7)
    for _ in range(300):
        desired = rng.choice([STANCE, SWING], 4).astype(np.int64)
        landing, nominal = rng.normal(0, 0.2, (4, 2)), rng.normal(0, 0.2, (4, 2))
        velocity_yaw = rng.normal(0, 0.5, 3)
        found, velocity = _raibert_velocity(desired, landing, nominal, velocity_yaw, 0.1, 0.25,
                                            0.1, 1.0)
        swing = desired == SWING
        assert found == bool(swing.any())
        if found:
            # Raibert's foothold x = v T/2 + k (v - v_des), solved for v_des; the mean offset
            # of the swing legs as Python sums it
            offsets = [landing[leg] - nominal[leg] for leg in range(4) if swing[leg]]
            mean = [sum(o[axis] for o in offsets) / len(offsets) for axis in (0, 1)]
            for axis, gain in ((0, 0.25), (1, 0.1)):
                v = velocity_yaw[axis]
                assert velocity[axis] == reference_clip(v + (mean[axis] - 0.1 * v) / gain, 1.0)

        cmd, rpy = rng.normal(0, 0.3, 20), rng.normal(0, 0.5, 3)
        heading, height, dt = rng.normal(0, 3), rng.normal(0, 0.05), 0.01
        attitude = rng.normal(0, 0.05, 2)
        ref_attitude = attitude.copy()
        got = _integrate_corrections(cmd, rpy, dt, heading, 0.3, 2.0, 1.5, 0.1, attitude, height,
                                     3.0, 0.45, 0.08)
        # reference: the heading reference advances with the commanded yaw rate and never
        # leads the yaw by more than the limit; attitude and height integrate their errors
        heading += cmd[19] * dt
        error = (heading - rpy[2] + math.pi) % (2 * math.pi) - math.pi
        if abs(error) > 0.3:
            error = reference_clip(error, 0.3)
            heading = rpy[2] + error
        for axis in range(2):
            ref_attitude[axis] = reference_clip(
                ref_attitude[axis] + 1.5 * dt * (cmd[17 + axis] - rpy[axis]), 0.1)
        height += 3.0 * dt * (cmd[16] - 0.45)
        assert got == (heading, cmd[19] + 2.0 * error, reference_clip(height, 0.08))
        np.testing.assert_array_equal(attitude, ref_attitude)
    assert _clip(float("nan"), 1.0) == reference_clip(float("nan"), 1.0) == -1.0


# --------------------------------------------------- the MPC's and the QP backend's kernels


def test_mpc_finiteness_warm_start_and_projection_equal_the_numpy_reference():
    rng = np.random.default_rng(8)
    h, rows = 6, 5
    for _ in range(100):
        inputs = [rng.normal(size=13), rng.normal(size=2), rng.normal(size=4),
                  rng.normal(size=(4, 3))]
        assert _all_finite(*inputs)
        spoilt = int(rng.integers(4))
        inputs[spoilt].flat[int(rng.integers(inputs[spoilt].size))] = rng.choice(
            [np.nan, np.inf, -np.inf])
        assert not _all_finite(*inputs)

        stance = rng.random((h, 4)) < 0.6
        steps_idx, legs_idx = np.nonzero(stance)  # the pattern's variables, row-major
        n = steps_idx.size
        prev_z, prev_y = rng.normal(size=(h, 4, 3)), rng.normal(size=(h, 4, rows))
        prev_on = rng.random((h, 4)) < 0.5
        cold_z = rng.normal(size=(n, 3))
        z_ws, y_ws = np.empty(3 * n), np.empty(rows * n)
        _warm_start(prev_z, prev_y, prev_on, steps_idx, legs_idx, cold_z, z_ws, y_ws)
        # reference: last solution's forces where the leg-step was in stance, else the cold
        # even split; last duals as they are
        was_on = prev_on[steps_idx, legs_idx][:, None]
        np.testing.assert_array_equal(z_ws, np.where(was_on, prev_z[steps_idx, legs_idx],
                                                     cold_z).ravel())
        np.testing.assert_array_equal(y_ws, prev_y[steps_idx, legs_idx].ravel())

        z, y = rng.normal(0.3, 0.5, (n, 3)), rng.normal(size=(n, rows))
        plan = np.full((h, 4, 3), 9.0)
        _keep_and_project(z, y, stance, steps_idx, legs_idx, 0.05, 1.5, 0.45, 120.0, prev_z,
                          prev_y, prev_on, plan)
        # reference: the iterate kept on the pattern (zeros elsewhere), the plan in newtons
        # with fz in its bounds and fx, fy in the friction pyramid of that fz
        ref_z, ref_y = np.zeros((h, 4, 3)), np.zeros((h, 4, rows))
        ref_z[steps_idx, legs_idx], ref_y[steps_idx, legs_idx] = z, y
        np.testing.assert_array_equal(prev_z, ref_z)
        np.testing.assert_array_equal(prev_y, ref_y)
        np.testing.assert_array_equal(prev_on, stance)
        fz = np.clip(z[:, 2], 0.05, 1.5)
        fxy = np.clip(z[:, :2], -0.45 * fz[:, None], 0.45 * fz[:, None])
        ref_plan = np.zeros((h, 4, 3))
        ref_plan[steps_idx, legs_idx] = np.c_[fxy, fz] * 120.0
        np.testing.assert_array_equal(plan, ref_plan)


def test_daqp_dense_h_and_active_set_equal_the_numpy_reference():
    rng = np.random.default_rng(9)
    n = 9
    rows, cols = np.tril_indices(n)
    tril_flat, triu_flat = rows * n + cols, cols * n + rows
    for _ in range(50):
        px = rng.normal(size=rows.size)
        y_ws = rng.normal(0, 1e-6, 20) * rng.choice([1.0, 1e6], 20)
        h_flat, sense = np.full(n * n, 7.0), np.full(20, 99, dtype=np.int32)
        _fill_h_and_sense(px, tril_flat, triu_flat, h_flat, y_ws, sense)
        reference = np.zeros((n, n))
        reference[rows, cols] = px
        reference[cols, rows] = px  # H symmetric: P's triangle on both sides
        np.testing.assert_array_equal(h_flat.reshape(n, n), reference)
        # a dual clearly positive: the upper bound active; clearly negative: the lower one
        np.testing.assert_array_equal(sense, np.select(
            [y_ws > _DAQP_DUAL_ACTIVE, y_ws < -_DAQP_DUAL_ACTIVE],
            [_DAQP_ACTIVE, _DAQP_ACTIVE | _DAQP_LOWER], 0))


# ------------------------------------------------------------------- the robot's sensing kernels


def reference_rotation_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    def axis(i, angle):
        c, s = math.cos(angle), math.sin(angle)
        j, k = (i + 1) % 3, (i + 2) % 3
        r = np.eye(3)
        r[j, j], r[j, k], r[k, j], r[k, k] = c, -s, s, c
        return r

    return axis(2, yaw) @ axis(1, pitch) @ axis(0, roll)  # Rz Ry Rx


def test_rotations_and_angles_equal_the_scipy_and_numpy_references():

    rng = np.random.default_rng(10)
    for _ in range(200):
        quaternion = rng.normal(size=4)
        quaternion /= np.linalg.norm(quaternion)
        rotation = Rotation.from_quat(quaternion)  # scipy's order is x, y, z, w too
        np.testing.assert_allclose(rotation_from_quaternion(quaternion), rotation.as_matrix(),
                                   atol=1e-14)
        yaw, pitch, roll = rotation.as_euler("ZYX")
        np.testing.assert_allclose(rpy_from_quaternion(quaternion), [roll, pitch, yaw],
                                   atol=1e-7)  # asin near +-pi/2 amplifies round-off
        out = np.empty((3, 3))
        _rotation_from_rpy(roll, pitch, yaw, out)
        np.testing.assert_allclose(out, reference_rotation_from_rpy(roll, pitch, yaw),
                                   atol=1e-15)


def test_sense_and_state_checks_equal_the_numpy_reference():
    rng = np.random.default_rng(11)
    previous_velocity = rng.normal(size=3)
    for _ in range(100):
        quaternion = rng.normal(size=4)
        quaternion /= np.linalg.norm(quaternion)
        rot = rotation_from_quaternion(quaternion)
        omega, velocity = rng.normal(size=3), rng.normal(size=3)
        angles, rates = rng.normal(size=12), rng.normal(0, 5, 12)
        contacts, noise, elapsed = rng.random(4) < 0.5, rng.normal(0, 0.01, 33), 0.01
        acceleration, kept_previous = np.empty(3), previous_velocity.copy()
        rpy, rot_out, gyro, accelerometer = np.empty(3), np.empty((3, 3)), np.empty(3), \
            np.empty(3)
        angles_out, rates_out, contacts_out = np.empty(12), np.empty(12), np.empty(4, bool)
        _sense(quaternion, rot, omega, velocity, previous_velocity, acceleration, 9.81, elapsed,
               noise, angles, rates, contacts, rpy, rot_out, gyro, accelerometer, angles_out,
               rates_out, contacts_out)
        # reference: the acceleration is the velocity's finite difference; the IMU measures
        # the angular velocity and the specific force (a + g up) in the base frame, plus noise
        ref_acceleration = (velocity - kept_previous) / elapsed
        np.testing.assert_array_equal(acceleration, ref_acceleration)
        np.testing.assert_array_equal(previous_velocity, velocity)
        ref_rpy = rpy_from_quaternion(quaternion) + noise[:3]
        np.testing.assert_array_equal(rpy, ref_rpy)
        np.testing.assert_allclose(rot_out, reference_rotation_from_rpy(*ref_rpy), atol=1e-15)
        np.testing.assert_allclose(gyro, rot.T @ omega + noise[3:6], atol=1e-14)
        np.testing.assert_allclose(accelerometer, rot.T @ (ref_acceleration + [0, 0, 9.81])
                                   + noise[6:9], rtol=1e-13, atol=1e-12)
        np.testing.assert_array_equal(angles_out, angles + noise[9:21])
        np.testing.assert_array_equal(rates_out, rates + noise[21:33])
        np.testing.assert_array_equal(contacts_out, contacts)

        position = rng.normal(size=3)
        velocity = rng.normal(0, 30, 3)
        rates = rng.normal(0, 300, 12)
        if rng.random() < 0.2:
            rates[int(rng.integers(12))] = np.nan
        finite = (np.isfinite(np.r_[position, velocity, angles, rates]).all()
                  and (np.abs(velocity) < 50).all() and (np.abs(rates) < 500).all())
        assert _state_is_finite(position, velocity, angles, rates) == finite
        knees = angles[2::3]  # joint order per leg: abduction, hip, knee
        assert _knee_backwards(angles, KNEE_STRAIGHT_URDF_RAD) == bool(
            (knees > KNEE_STRAIGHT_URDF_RAD).any())


# ------------------------------------------------------------ the MuJoCo world's state kernels


def test_mujoco_reads_and_motor_command_equal_mujocos_own_api():
    rng = np.random.default_rng(12)
    world = box_world("mujoco", robot_at=np.zeros(3))
    try:
        m, d = world.model, world.data
        world.set_motor_model(30.0, rng.uniform(0.8, 1.2, 12), 0.95, 0.002)
        command = MotorCommand(STANDING_URDF.copy(), rng.normal(0, 0.1, 12), np.full(12, 80.0),
                               np.full(12, 1.5), rng.normal(0, 1, 12))
        assert world.set_motor_command(command)
        motors = [m.actuator(ROBOT_PREFIX + n.replace("_joint", "_motor")).id
                  for n in names.JOINT_NAMES]
        written = (m.actuator_gainprm[motors].copy(), m.actuator_biasprm[motors].copy(),
                   d.act.copy(), d.ctrl.copy())
        assert world._set_motor_command_numpy(command)  # the numpy reference of the kernel
        for kernel, reference in zip(written, (m.actuator_gainprm[motors],
                                               m.actuator_biasprm[motors], d.act, d.ctrl),
                                     strict=True):
            np.testing.assert_array_equal(kernel, reference)
        world.advance(300)  # standing: four toes on the floor

        position, quaternion, velocity, omega = (np.empty(3), np.empty(4), np.empty(3),
                                                 np.empty(3))
        world.read_base(position, quaternion, velocity, omega)
        free = m.joint(m.body_jntadr[m.body(ROBOT_PREFIX + names.CHASSIS_BODY).id])
        qpos, qvel = d.joint(free.id).qpos, d.joint(free.id).qvel
        np.testing.assert_array_equal(position, qpos[:3])
        np.testing.assert_array_equal(velocity, qvel[:3])
        w, x, y, z = qpos[3:7] / np.linalg.norm(qpos[3:7])  # MuJoCo's order is w, x, y, z
        np.testing.assert_allclose(quaternion, [x, y, z, w], rtol=0, atol=1e-15)

        angles, rates = np.empty(12), np.empty(12)
        world.read_joints(angles, rates)
        np.testing.assert_array_equal(angles, [d.joint(ROBOT_PREFIX + n).qpos[0]
                                               for n in names.JOINT_NAMES])
        np.testing.assert_array_equal(rates, [d.joint(ROBOT_PREFIX + n).qvel[0]
                                              for n in names.JOINT_NAMES])

        contacts, normal_forces = np.empty(4, bool), np.empty(4)
        body_contact = world.read_contacts(contacts, normal_forces)
        # reference: every contact of a toe geom counts for its leg, with the normal force
        # mj_contactForce decodes from the solver
        toes = [m.geom(ROBOT_PREFIX + n).id for n in names.TOE_GEOM_NAMES]
        ref_contacts, ref_forces, force = np.zeros(4, bool), np.zeros(4), np.zeros(6)
        for i in range(d.ncon):
            for leg, toe in enumerate(toes):
                if toe in d.contact.geom[i]:
                    mujoco.mj_contactForce(m, d, i, force)
                    ref_contacts[leg] = True
                    ref_forces[leg] += force[0]
        assert ref_contacts.all() and not body_contact
        np.testing.assert_array_equal(contacts, ref_contacts)
        np.testing.assert_allclose(normal_forces, ref_forces, rtol=1e-12)
    finally:
        world.close()


# ------------------------------------------------------------ the legs' inverse kinematics


def reference_damped_step(jacobian: np.ndarray, error: np.ndarray, damping: float) -> np.ndarray:
    """Damped least squares: (J^T J + damping I)^-1 J^T e."""
    return np.linalg.solve(jacobian.T @ jacobian + damping * np.eye(3), jacobian.T @ error)


def reference_inverse_kinematics(targets: np.ndarray, q: np.ndarray, iterations: int,
                                 tolerance_m: float, damping: float) -> np.ndarray:
    """Damped Newton steps per leg until every coordinate of the toe is within tolerance."""

    q = q.reshape(4, 3).copy()
    for leg in range(4):
        for _ in range(iterations):
            positions, jacobians = foot_positions_and_jacobians_base(q.ravel())
            error = targets[leg] - positions[leg]
            if np.abs(error).max() < tolerance_m:
                break
            q[leg] += reference_damped_step(jacobians[leg], error, damping)
    return q


def test_inverse_kinematics_and_joint_rates_equal_the_numpy_reference():
    rng = np.random.default_rng(13)
    for _ in range(50):
        q = STANDING_URDF + rng.normal(0, 0.2, 12)
        jacobian, error = rng.normal(size=(3, 3)), rng.normal(size=3)
        np.testing.assert_allclose(solve_damped(jacobian, *error, 1e-3),
                                   reference_damped_step(jacobian, error, 1e-3), rtol=1e-9,
                                   atol=1e-12)
        targets = foot_positions_base(STANDING_URDF + rng.normal(0, 0.2, 12))
        for iterations in (1, 3, 20):
            np.testing.assert_allclose(
                leg_inverse_kinematics(targets, q, iterations, 1e-6, 1e-4),
                reference_inverse_kinematics(targets, q, iterations, 1e-6, 1e-4), rtol=0,
                atol=1e-10)
        jacobians, velocities = rng.normal(size=(4, 3, 3)), rng.normal(size=(4, 3))
        legs = rng.random(4) < 0.6
        rates = np.full(12, 5.0)
        damped_joint_rates(jacobians, velocities, legs, 1e-4, rates)
        for leg in range(4):
            expected = (reference_damped_step(jacobians[leg], velocities[leg], 1e-4)
                        if legs[leg] else np.full(3, 5.0))
            np.testing.assert_allclose(rates[3 * leg:3 * leg + 3], expected, rtol=1e-8,
                                       atol=1e-10)


# ------------------------------------------------------------ depth._noise_and_dropout


def reference_sensor_noise(clean: np.ndarray, rng: np.random.Generator, params, far_m: float
                           ) -> np.ndarray:
    """The depth-dependent error, then pixels go missing (0) on random dropout, on a depth
    edge (a 4-neighbour differs by more than the threshold) drawn with its own probability,
    and beyond the far range; the draws in add_sensor_noise's order."""
    height, width = clean.shape
    normal = rng.standard_normal((height, width), dtype=np.float32)
    dropout_u = rng.random((height, width), dtype=np.float32)
    edge_u = rng.random((height, width), dtype=np.float32)
    depth = clean.astype(np.float32)
    std_m = (params.std_base_m + params.std_quadratic_per_m * depth * depth).astype(np.float32)
    depth += std_m * normal
    missing = dropout_u < params.dropout_probability
    edge = np.zeros((height, width), dtype=bool)
    jump_x = np.abs(np.diff(clean, axis=1)) > params.edge_threshold_m
    jump_y = np.abs(np.diff(clean, axis=0)) > params.edge_threshold_m
    edge[:, 1:] |= jump_x
    edge[:, :-1] |= jump_x
    edge[1:, :] |= jump_y
    edge[:-1, :] |= jump_y
    missing |= edge & (edge_u < params.edge_dropout_probability)
    missing |= depth > far_m
    depth[missing] = 0.0
    return depth


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_sensor_noise_equals_the_numpy_reference(dtype):
    rng = np.random.default_rng(14)
    params, depth_range = DepthNoiseParams(edge_dropout_probability=0.5), DepthRange(0.2, 3.0)
    clean = rng.uniform(0.1, 3.5, (48, 64)).astype(dtype)
    clean[:, 30:] += 0.5  # an edge, on top of the random jumps
    seed = int(rng.integers(1 << 30))
    np.testing.assert_array_equal(
        add_sensor_noise(clean, np.random.default_rng(seed), params, depth_range),
        reference_sensor_noise(clean, np.random.default_rng(seed), params, depth_range.far_m))
