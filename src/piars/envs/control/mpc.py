"""Condensed convex MPC for the stance-leg ground reaction forces (single rigid body model).

State (13): roll, pitch, yaw, px, py, pz, wx, wy, wz, vx, vy, vz and a constant state holding
-g, all in the yaw-aligned frame (yaw = 0 now). Inputs: the force of the ground on each foot.
The continuous model is linearised at the current roll and pitch and held over the horizon; it
is discretised by an exact zero-order hold (the model's A is nilpotent, A^3 = 0, so the matrix
exponential and its integral are finite sums). The QP is condensed onto the forces of the legs
that the contact schedule puts in stance at each horizon step; swing-leg forces are not
variables at all, so they are exactly zero. See docs/CONTROLLER_MATH.md for the derivation.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numba
import numpy as np

from piars.envs.control.qp_backends import QP_SOLVERS, ROWS_PER_FORCE, StanceQP, make_stance_qp
from piars.errors import ConfigError

NUM_LEGS = 4
STATE_DIM = 13
# Whole-body inertia about the whole-body CoM of laikago_toes_zup.urdf in the standing pose
# (abduction 0, hip 0.67, knee -1.25), diagonal part, computed from the URDF link inertias with
# the parallel-axis theorem (docs/CONTROLLER_MATH.md). The off-diagonal Ixz is -0.069.
LAIKAGO_COMPOSITE_INERTIA_KGM2 = (0.512, 1.226, 1.385)
_MAX_PATTERNS = 4096  # distinct contact schedules kept with their index maps


@dataclass(frozen=True)
class MPCParams:
    # URDF total: our model matches the simulator (the reference used 23.98).
    mass_kg: float = 25.567
    # The reference's Laikago body inertia (2.5 x the motion_imitation value), kept as the
    # default because the reference's gains were tuned with it. The URDF whole-body value is
    # LAIKAGO_COMPOSITE_INERTIA_KGM2, about 2.2-2.8 x larger.
    inertia_body_kgm2: tuple[float, float, float] = (0.183375, 0.6267, 0.636175)
    horizon_steps: int = 10
    dt_s: float = 0.025
    weights: tuple[float, ...] = (5, 5, 0.2, 0, 0, 10, 0.5, 0.5, 0.2, 0.2, 0.2, 0.1, 0)
    force_regularization: float = 1e-6
    friction_coeff: float = 0.45
    fz_min_factor: float = 0.1  # times m*g, per stance leg
    fz_max_factor: float = 10.0
    gravity_mps2: float = 9.81  # must match the simulator's gravity
    # The QP solver (piars.envs.control.qp_backends): "daqp", a dense active-set solver, exact
    # and several times faster here; or "osqp", ADMM to the tolerances below.
    qp_solver: str = "daqp"
    # OSQP tolerances, on forces in units of m*g. The relative one matters when the state
    # error is large (docs/BENCHMARKS.md: 1e-4 left up to 19 N of step-0 net force error
    # on poorly warm-started states, 1e-5 under 3 N).
    eps_abs: float = 1e-4
    eps_rel: float = 1e-5
    max_iter: int = 4000  # either solver's iteration limit
    polishing: bool = False
    osqp_scaling: int = 1  # Ruiz iterations; the variables are already normalised (m*g units)
    # "stance": only the forces of legs in stance at each step are variables (preferred).
    # Solver workspaces kept, one per number of stance leg-steps; 1 means a fresh setup whenever
    # that number changes.
    max_qp_instances: int = 8

    def __post_init__(self) -> None:
        positive = {
            "mass_kg": self.mass_kg,
            "dt_s": self.dt_s,
            "friction_coeff": self.friction_coeff,
            "fz_max_factor": self.fz_max_factor,
            "gravity_mps2": self.gravity_mps2,
            "eps_abs": self.eps_abs,
        }
        if self.qp_solver not in QP_SOLVERS:
            raise ConfigError(
                f"MPCParams.qp_solver must be one of {', '.join(QP_SOLVERS)}, "
                f"got {self.qp_solver!r}"
            )
        for name, value in positive.items():
            if not (np.isfinite(value) and value > 0.0):
                raise ConfigError(f"MPCParams.{name} must be a positive number, got {value!r}")
        if len(self.inertia_body_kgm2) != 3 or not all(
            np.isfinite(v) and v > 0.0 for v in self.inertia_body_kgm2
        ):
            raise ConfigError(
                f"MPCParams.inertia_body_kgm2 must be 3 positive numbers, "
                f"got {self.inertia_body_kgm2!r}"
            )
        if not (isinstance(self.horizon_steps, int) and self.horizon_steps >= 1):
            raise ConfigError(
                f"MPCParams.horizon_steps must be an integer >= 1, got {self.horizon_steps!r}"
            )
        if len(self.weights) != STATE_DIM or not all(
            np.isfinite(w) and w >= 0.0 for w in self.weights
        ):
            raise ConfigError(
                f"MPCParams.weights must be 13 non-negative numbers, got {self.weights!r}"
            )
        if not (np.isfinite(self.force_regularization) and self.force_regularization > 0.0):
            raise ConfigError(
                "MPCParams.force_regularization must be a positive number, "
                f"got {self.force_regularization!r}"
            )
        if not (0.0 <= self.fz_min_factor < self.fz_max_factor):
            raise ConfigError(
                "MPCParams.fz_min_factor must lie in [0, fz_max_factor), "
                f"got {self.fz_min_factor!r}"
            )
        if not (np.isfinite(self.eps_rel) and self.eps_rel >= 0.0):
            raise ConfigError(f"MPCParams.eps_rel must be >= 0, got {self.eps_rel!r}")
        if not (isinstance(self.max_qp_instances, int) and self.max_qp_instances >= 1):
            raise ConfigError(
                f"MPCParams.max_qp_instances must be an integer >= 1, got {self.max_qp_instances!r}"
            )
        if not (isinstance(self.osqp_scaling, int) and self.osqp_scaling >= 0):
            raise ConfigError(
                f"MPCParams.osqp_scaling must be an integer >= 0, got {self.osqp_scaling!r}"
            )
        if not (isinstance(self.max_iter, int) and self.max_iter >= 1):
            raise ConfigError(f"MPCParams.max_iter must be an integer >= 1, got {self.max_iter!r}")


@dataclass
class MPCState:
    """Current state, all in the yaw-aligned frame (yaw = 0 there)."""

    roll_rad: float
    pitch_rad: float
    com_height_m: float
    com_velocity_yaw: np.ndarray  # (3,) m/s
    angular_velocity_yaw: np.ndarray  # (3,) rad/s, world angular velocity in the yaw frame


@dataclass
class MPCDesired:
    com_height_m: float
    com_velocity_yaw: np.ndarray  # (2,) vx, vy
    roll_rad: float
    pitch_rad: float
    yaw_rate_radps: float


@dataclass
class MPCSolution:
    forces_yaw: np.ndarray  # (4, 3) force of the ground on each foot, yaw frame; 0 for swing legs
    ok: bool
    status: str
    build_time_s: float
    solve_time_s: float
    # Planned forces over the whole horizon (horizon, 4, 3), zeros where a leg is not in stance.
    plan_forces_yaw: np.ndarray = field(default_factory=lambda: np.zeros((0, NUM_LEGS, 3)))
    iterations: int = 0


@numba.njit(cache=True, nogil=True)
def _all_finite(x0: np.ndarray, desired_v: np.ndarray, desired: np.ndarray,
                feet: np.ndarray) -> bool:
    """No NaN or inf in the solver's inputs (one compiled call for four np.isfinite().all())."""
    for values in (x0.ravel(), desired_v.ravel(), desired.ravel()):
        for v in values:
            if not math.isfinite(v):
                return False
    for v in feet.ravel():
        if not math.isfinite(v):
            return False
    return True


@numba.njit(cache=True, nogil=True)
def rotation_roll_pitch(roll_rad: float, pitch_rad: float) -> np.ndarray:
    """R = Ry(pitch) Rx(roll): the yaw frame from the base frame (Rz Ry Rx with yaw = 0).
    Compiled, so that `_condensed_qp` calls the same function."""
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cp, sp_ = math.cos(pitch_rad), math.sin(pitch_rad)
    return np.array([[cp, sp_ * sr, sp_ * cr], [0.0, cr, -sr], [-sp_, cp * sr, cp * cr]])


@numba.njit(cache=True, nogil=True)
def _condensed_qp(roll, pitch, feet, w0, v0, com_height_m, desired, gravity, mg, linear_acc,
                  inv_inertia_body, w_pos, w_vel, t_pos, t_vel, s_pos, s_vel, k_dt, q_take,
                  step_pair, col_pair, diag_pos, regularization):
    """The condensed QP's P (upper triangle, OSQP's CSC order) and q for one contact pattern,
    in closed form (docs/CONTROLLER_MATH.md): compiled, since it is dozens of small array
    operations per solve. `desired` is (roll, pitch, yaw rate, height, vx, vy); forces are in
    units of m*g."""
    cp = math.cos(pitch)
    tp = math.tan(pitch)
    rot = rotation_roll_pitch(roll, pitch)
    inv_inertia = np.zeros((3, 3))  # world-frame inverse inertia, R diag(I^-1) R^T
    for i in range(3):
        for j in range(3):
            inv_inertia[i, j] = (rot[i, 0] * inv_inertia_body[0] * rot[j, 0]
                                 + rot[i, 1] * inv_inertia_body[1] * rot[j, 1]
                                 + rot[i, 2] * inv_inertia_body[2] * rot[j, 2])
    # Accelerations per unit force: rows 0-2 angular (I^-1 [r]x), 3-5 linear; `pos_rows` is
    # what the angle and position rows see (the Euler-rate map E of the angular rows).
    acc = np.zeros((6, 12))
    for leg in range(4):
        rx, ry, rz = feet[leg, 0], feet[leg, 1], feet[leg, 2]
        for i in range(3):
            a0, a1, a2 = inv_inertia[i, 0], inv_inertia[i, 1], inv_inertia[i, 2]
            acc[i, 3 * leg] = mg * (a1 * rz - a2 * ry)
            acc[i, 3 * leg + 1] = mg * (a2 * rx - a0 * rz)
            acc[i, 3 * leg + 2] = mg * (a0 * ry - a1 * rx)
            acc[3 + i, 3 * leg + i] = linear_acc
    pos_rows = acc.copy()
    for c in range(12):
        pos_rows[0, c] = acc[0, c] / cp
        pos_rows[2, c] = tp * acc[0, c] + acc[2, c]
    g_pos = np.zeros((12, 12))  # pos_rows^T diag(w_pos) pos_rows, and the same for acc
    g_vel = np.zeros((12, 12))
    for a in range(12):
        for b in range(12):
            sum_pos = 0.0
            sum_vel = 0.0
            for r in range(6):
                sum_pos += pos_rows[r, a] * w_pos[r] * pos_rows[r, b]
                sum_vel += acc[r, a] * w_vel[r] * acc[r, b]
            g_pos[a, b] = sum_pos
            g_vel[a, b] = sum_vel
    # Free response (zero forces) minus the desired trajectory at the end of each step,
    # weighted.
    h = k_dt.shape[0]
    des_roll, des_pitch, des_yaw_rate, des_height, des_vx, des_vy = (
        desired[0], desired[1], desired[2], desired[3], desired[4], desired[5])
    e_pos = np.empty((h, 6))
    e_vel = np.empty((h, 6))
    for k in range(h):
        t = k_dt[k]
        e_pos[k, 0] = (roll + t * (w0[0] / cp) - des_roll) * w_pos[0]
        e_pos[k, 1] = (pitch + t * w0[1] - des_pitch) * w_pos[1]
        e_pos[k, 2] = t * (tp * w0[0] + w0[2] - des_yaw_rate) * w_pos[2]
        e_pos[k, 3] = t * (v0[0] - des_vx) * w_pos[3]
        e_pos[k, 4] = t * (v0[1] - des_vy) * w_pos[4]
        e_pos[k, 5] = (com_height_m + t * v0[2] - 0.5 * gravity * t * t - des_height) * w_pos[5]
        e_vel[k, 0] = w0[0] * w_vel[0]
        e_vel[k, 1] = w0[1] * w_vel[1]
        e_vel[k, 2] = (w0[2] - des_yaw_rate) * w_vel[2]
        e_vel[k, 3] = (v0[0] - des_vx) * w_vel[3]
        e_vel[k, 4] = (v0[1] - des_vy) * w_vel[4]
        e_vel[k, 5] = (v0[2] - gravity * t) * w_vel[5]
    m_pos = e_pos @ pos_rows  # (h, 12)
    m_vel = e_vel @ acc
    q_full = (t_pos @ m_pos + t_vel @ m_vel).ravel()
    qvec = np.empty(q_take.shape[0])
    for a in range(q_take.shape[0]):
        qvec[a] = 2.0 * q_full[q_take[a]]
    # P = 2 (S_pos (x) G_pos + S_vel (x) G_vel) + alpha I, only the variables' entries.
    g_pos_flat = g_pos.ravel()
    g_vel_flat = g_vel.ravel()
    px = np.empty(step_pair.shape[0])
    for e in range(step_pair.shape[0]):
        px[e] = 2.0 * (s_pos[step_pair[e]] * g_pos_flat[col_pair[e]]
                       + s_vel[step_pair[e]] * g_vel_flat[col_pair[e]])
    for e in diag_pos:
        px[e] += regularization
    return px, qvec


@numba.njit(cache=True, nogil=True)
def _warm_start(prev_z, prev_y, prev_on, steps_idx, legs_idx, cold_z, z_ws, y_ws) -> None:
    """The previous solution's forces (m*g units) and duals of this pattern's (step, leg)
    variables into z_ws (3 per force) and y_ws (ROWS_PER_FORCE per force); a leg-step that was
    not in stance last time starts from the even split `cold_z`."""
    rows = prev_y.shape[2]
    for a in range(steps_idx.shape[0]):
        k, leg = steps_idx[a], legs_idx[a]
        for i in range(3):
            z_ws[3 * a + i] = prev_z[k, leg, i] if prev_on[k, leg] else cold_z[a, i]
        for r in range(rows):
            y_ws[rows * a + r] = prev_y[k, leg, r]


@numba.njit(cache=True, nogil=True)
def _keep_and_project(z, y, stance, steps_idx, legs_idx, fz_min, fz_max, friction_coeff, mg,
                      prev_z, prev_y, prev_on, plan) -> None:
    """Keep the solver's iterate (z, y) as the next warm start (zeros off the pattern) and
    write the plan (h, 4, 3), N: the forces projected onto the fz bounds and the friction
    pyramid, which removes the solver's small (< 1e-3 m*g) violations."""
    rows = prev_y.shape[2]  # z (num_forces, 3), y (num_forces, rows)
    prev_z[:] = 0.0
    prev_y[:] = 0.0
    prev_on[:] = stance
    plan[:] = 0.0
    for a in range(steps_idx.shape[0]):
        k, leg = steps_idx[a], legs_idx[a]
        for r in range(rows):
            prev_y[k, leg, r] = y[a, r]
        fx, fy, fz = z[a, 0], z[a, 1], z[a, 2]
        prev_z[k, leg, 0], prev_z[k, leg, 1], prev_z[k, leg, 2] = fx, fy, fz
        # np.minimum(np.maximum(.)) on finite values
        fz = fz if fz > fz_min else fz_min
        fz = fz if fz < fz_max else fz_max
        limit = friction_coeff * fz
        fx = fx if fx > -limit else -limit
        fx = fx if fx < limit else limit
        fy = fy if fy > -limit else -limit
        fy = fy if fy < limit else limit
        plan[k, leg, 0], plan[k, leg, 1], plan[k, leg, 2] = fx * mg, fy * mg, fz * mg


class _Pattern:
    """Index maps for one contact schedule: which (step, leg) forces are variables, and where
    each entry of the upper triangle of their P comes from."""

    def __init__(self, schedule: np.ndarray) -> None:
        h = schedule.shape[0]
        width = 3 * NUM_LEGS
        self.stance = schedule
        stance_idx = np.flatnonzero(schedule.reshape(-1))
        self.num_forces = len(stance_idx)
        self.steps_idx, self.legs_idx = np.divmod(stance_idx, NUM_LEGS)
        var_step = np.repeat(self.steps_idx, 3)
        var_col = (3 * self.legs_idx[:, None] + np.arange(3)[None, :]).reshape(-1)
        # Variable a is column var_col[a] of horizon step var_step[a] in (step, 12) layouts.
        self.q_take = var_step * width + var_col
        # Upper triangle of P in OSQP's CSC order (= row-major lower triangle, P symmetric).
        a, b = np.tril_indices(3 * self.num_forces)
        self.step_pair = (var_step[a] * h + var_step[b]).astype(np.int16)
        self.col_pair = (var_col[a] * width + var_col[b]).astype(np.int16)
        self.diag_pos = np.flatnonzero(a == b)
        per_step = np.maximum(schedule.sum(axis=1), 1)[self.steps_idx]
        self.cold_z = np.zeros((self.num_forces, 3))
        self.cold_z[:, 2] = 1.0 / per_step  # weight shared evenly, in units of m*g


# Every controller of a process shares the index maps: they depend on the schedule alone, and
# a new controller per episode would otherwise rebuild the few dozen schedules of a trot (tens
# of microseconds each) every episode. The key's length carries the horizon.
_PATTERNS: dict[bytes, _Pattern] = {}


def _pattern_for(schedule: np.ndarray) -> _Pattern | None:
    """The index maps of a (horizon, 4) bool contact schedule; None when no leg is in stance."""
    key = schedule.tobytes()
    pattern = _PATTERNS.get(key)
    if pattern is None:
        if not schedule.any():
            return None
        if len(_PATTERNS) >= _MAX_PATTERNS:
            _PATTERNS.clear()
        pattern = _Pattern(schedule.copy())
        _PATTERNS[key] = pattern
    return pattern


class ConvexMPC:
    """Stance-force MPC. One instance per robot; keeps its QP solvers and warm start."""

    def __init__(self, params: MPCParams | None = None) -> None:
        self.params = params if params is not None else MPCParams()
        p = self.params
        self.horizon_steps = p.horizon_steps
        self.dt_s = p.dt_s
        self._mg = p.mass_kg * p.gravity_mps2
        weights = np.asarray(p.weights, dtype=np.float64)
        self._inv_inertia_body = 1.0 / np.asarray(p.inertia_body_kgm2, dtype=np.float64)

        h = self.horizon_steps
        dt = p.dt_s
        # Condensing in closed form (docs/CONTROLLER_MATH.md): the effect of the force applied
        # during step j on the state at the end of step i >= j is A_d^(i-j) B_d, whose angle and
        # position rows are dt^2 (i - j + 1/2) times the accelerations they cause and whose
        # rate and velocity rows are dt times them.
        lag = np.arange(h)[None, :] - np.arange(h)[:, None]  # [j, i] = i - j
        self._t_pos = np.where(lag >= 0, dt**2 * (lag + 0.5), 0.0)  # (j, i)
        self._t_vel = np.where(lag >= 0, dt, 0.0)
        self._s_pos = (self._t_pos @ self._t_pos.T).ravel()  # sum over i of the products
        self._s_vel = (self._t_vel @ self._t_vel.T).ravel()
        self._k_dt = np.arange(1, h + 1) * dt  # end times of the horizon steps
        self._w_pos = weights[0:6].copy()
        self._w_vel = weights[6:12].copy()
        self._reg = p.force_regularization * self._mg**2
        # Linear acceleration per unit force (m*g units): g.
        self._linear_acc = self._mg / p.mass_kg

        self._instances: dict[int, StanceQP] = {}
        # Previous solution, per (step, leg): forces in units of m*g, and the 5 duals.
        self._prev_z = np.zeros((h, NUM_LEGS, 3))
        self._prev_y = np.zeros((h, NUM_LEGS, ROWS_PER_FORCE))
        self._prev_on = np.zeros((h, NUM_LEGS), dtype=bool)
        self._have_prev = False
        self.reset()

    def reset(self) -> None:
        """Forget the warm start."""
        self._prev_z[:] = 0.0
        self._prev_y[:] = 0.0
        self._prev_on[:] = False
        self._have_prev = False

    # -- solve -----------------------------------------------------------------------------

    def _failure(self, status: str, t0: float, build_s: float = 0.0) -> MPCSolution:
        total = time.perf_counter() - t0
        return MPCSolution(
            forces_yaw=np.zeros((NUM_LEGS, 3)),
            ok=False,
            status=status,
            build_time_s=build_s if build_s else total,
            solve_time_s=total - build_s if build_s else 0.0,
        )

    def solve(
        self,
        state: MPCState,
        desired: MPCDesired,
        foot_positions_yaw: np.ndarray,
        contact_schedule: np.ndarray,
    ) -> MPCSolution:
        """Ground reaction forces for the current step; ok=False (never an exception) on a
        non-finite input or a failed solve.

        Every leg pushes from its current foot position (relative to the CoM, yaw frame) over
        the whole horizon, also a leg that is in swing now and lands inside it.
        """
        t0 = time.perf_counter()
        p = self.params
        h = self.horizon_steps
        feet = np.asarray(foot_positions_yaw, dtype=np.float64)
        schedule = np.asarray(contact_schedule, dtype=bool)
        if feet.shape != (NUM_LEGS, 3):
            raise ConfigError(f"foot_positions_yaw must have shape (4, 3), got {feet.shape}")
        if schedule.shape != (h, NUM_LEGS):
            raise ConfigError(f"contact_schedule must have shape ({h}, 4), got {schedule.shape}")
        x0 = np.empty(STATE_DIM)
        try:
            x0[0] = state.roll_rad
            x0[1] = state.pitch_rad
            x0[2] = 0.0
            x0[3:5] = 0.0
            x0[5] = state.com_height_m
            x0[6:9] = state.angular_velocity_yaw
            x0[9:12] = state.com_velocity_yaw
            x0[12] = -p.gravity_mps2
            des_v = np.asarray(desired.com_velocity_yaw, dtype=np.float64).reshape(2)
            des = np.array(
                [desired.com_height_m, desired.roll_rad, desired.pitch_rad, desired.yaw_rate_radps],
                dtype=np.float64,
            )
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"MPC state or desired has a wrong shape or type: {exc}") from exc
        if not _all_finite(x0, des_v, des, feet):
            return self._failure("non-finite input", t0)
        if abs(state.pitch_rad) > 1.4:
            return self._failure("pitch out of the model's range", t0)

        pattern = _pattern_for(schedule)
        if pattern is None:
            # Nothing on the ground over the whole horizon: no force to plan, not a failure.
            build_s = time.perf_counter() - t0
            return MPCSolution(
                forces_yaw=np.zeros((NUM_LEGS, 3)),
                ok=True,
                status="no stance legs",
                build_time_s=build_s,
                solve_time_s=0.0,
                plan_forces_yaw=np.zeros((h, NUM_LEGS, 3)),
            )
        qp_pattern = pattern  # the forces of the legs in stance at each step are the variables
        inst = self._instances.get(qp_pattern.num_forces)
        if inst is None:
            if len(self._instances) >= p.max_qp_instances:
                del self._instances[next(iter(self._instances))]
            inst = make_stance_qp(qp_pattern.num_forces, p)
            self._instances[qp_pattern.num_forces] = inst

        # --- condensed QP in closed form ---
        pat = qp_pattern
        px, qvec = _condensed_qp(
            state.roll_rad, state.pitch_rad, feet,
            np.asarray(state.angular_velocity_yaw, dtype=np.float64),
            np.asarray(state.com_velocity_yaw, dtype=np.float64), float(state.com_height_m),
            np.array([desired.roll_rad, desired.pitch_rad, desired.yaw_rate_radps,
                      desired.com_height_m, des_v[0], des_v[1]]),
            p.gravity_mps2, self._mg, self._linear_acc, self._inv_inertia_body, self._w_pos,
            self._w_vel, self._t_pos, self._t_vel, self._s_pos, self._s_vel, self._k_dt,
            pat.q_take, pat.step_pair, pat.col_pair, pat.diag_pos, self._reg)

        steps_idx, legs_idx = qp_pattern.steps_idx, qp_pattern.legs_idx
        if self._have_prev:
            z_ws = np.empty(3 * qp_pattern.num_forces)
            y_ws = np.empty(qp_pattern.num_forces * ROWS_PER_FORCE)
            _warm_start(self._prev_z, self._prev_y, self._prev_on, steps_idx, legs_idx,
                        qp_pattern.cold_z, z_ws, y_ws)
        else:
            z_ws = qp_pattern.cold_z.ravel()
            y_ws = np.zeros(qp_pattern.num_forces * ROWS_PER_FORCE)
        t_build = time.perf_counter()

        try:
            result = inst.solve(px, qvec, z_ws, y_ws)
        except Exception as exc:  # never raise on a numerical failure
            self._have_prev = False
            return self._failure(f"{p.qp_solver} error: {exc}", t0, t_build - t0)
        t_end = time.perf_counter()
        status = result.status
        z = result.x
        ok = result.ok
        if ok and not np.isfinite(z).all():
            ok = False
            status = "non-finite solution"
        if not ok:
            self._have_prev = False
            return MPCSolution(
                forces_yaw=np.zeros((NUM_LEGS, 3)),
                ok=False,
                status=status,
                build_time_s=t_build - t0,
                solve_time_s=t_end - t_build,
                iterations=result.iterations,
            )

        plan = np.empty((h, NUM_LEGS, 3))
        num_forces = qp_pattern.num_forces
        _keep_and_project(np.ascontiguousarray(z, dtype=np.float64).reshape(num_forces, 3),
                          np.ascontiguousarray(result.y, dtype=np.float64).reshape(
                              num_forces, ROWS_PER_FORCE), pattern.stance,
                          steps_idx, legs_idx, float(p.fz_min_factor), float(p.fz_max_factor),
                          float(p.friction_coeff), self._mg, self._prev_z, self._prev_y,
                          self._prev_on, plan)
        self._have_prev = True
        return MPCSolution(
            forces_yaw=plan[0].copy(),
            ok=True,
            status=status,
            build_time_s=t_build - t0,
            solve_time_s=t_end - t_build,
            plan_forces_yaw=plan,
            iterations=result.iterations,
        )
