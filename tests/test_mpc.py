"""Convex MPC: physics of the solution, constraints, swing legs, schedule preview, failures."""

import numpy as np
import pytest
import scipy.linalg

from mpc_model import continuous_model, discrete_model
from piars.envs.control.gait import TROT, GaitScheduler
from piars.envs.control.mpc import (
    ConvexMPC,
    MPCDesired,
    MPCParams,
    MPCState,
    rotation_roll_pitch,
)
from piars.envs.control.qp_backends import QP_SOLVERS
from piars.errors import ConfigError

PARAMS = MPCParams()
MG = PARAMS.mass_kg * PARAMS.gravity_mps2
H = PARAMS.horizon_steps
# Feet under the hips of the standing Laikago, relative to the base origin (yaw frame).
FEET = np.array(
    [[0.17, -0.12, -0.45], [0.17, 0.12, -0.45], [-0.24, -0.12, -0.45], [-0.24, 0.12, -0.45]]
)


def standing_state(**kw) -> MPCState:
    args = dict(
        roll_rad=0.0,
        pitch_rad=0.0,
        com_height_m=0.45,
        com_velocity_yaw=np.zeros(3),
        angular_velocity_yaw=np.zeros(3),
    )
    args.update(kw)
    return MPCState(**args)


def desired(**kw) -> MPCDesired:
    args = dict(
        com_height_m=0.45,
        com_velocity_yaw=np.zeros(2),
        roll_rad=0.0,
        pitch_rad=0.0,
        yaw_rate_radps=0.0,
    )
    args.update(kw)
    return MPCDesired(**args)


def all_stance() -> np.ndarray:
    return np.ones((H, 4), dtype=bool)


def net_moment(forces: np.ndarray, feet: np.ndarray = FEET) -> np.ndarray:
    return np.cross(feet, forces).sum(axis=0)


def check_constraints(forces: np.ndarray, stance: np.ndarray, tol_n: float = 1e-9) -> None:
    mu = PARAMS.friction_coeff
    fz = forces[..., 2]
    on = stance.astype(bool)
    assert np.all(fz[on] >= PARAMS.fz_min_factor * MG - tol_n)
    assert np.all(fz[on] <= PARAMS.fz_max_factor * MG + tol_n)
    assert np.all(np.abs(forces[..., 0][on]) <= mu * fz[on] + tol_n)
    assert np.all(np.abs(forces[..., 1][on]) <= mu * fz[on] + tol_n)
    assert np.all(forces[~on] == 0.0)


@pytest.mark.parametrize("solver", QP_SOLVERS)
def test_standing_supports_weight(solver: str) -> None:
    mpc = ConvexMPC(MPCParams(qp_solver=solver))
    sol = mpc.solve(standing_state(), desired(), FEET, all_stance())
    assert sol.ok, sol.status
    total = sol.forces_yaw.sum(axis=0)
    # The force regularisation lets the last horizon steps sag; step 0 compensates by ~1-2 %.
    assert total[2] == pytest.approx(MG, rel=0.03)
    assert np.all(np.abs(total[:2]) < 0.01 * MG)
    # Front feet are closer to the CoM than rear feet: they carry more.
    assert sol.forces_yaw[0, 2] > sol.forces_yaw[2, 2]
    assert np.all(np.abs(net_moment(sol.forces_yaw)) < 1.0)
    check_constraints(sol.plan_forces_yaw, all_stance())


@pytest.mark.parametrize("solver", QP_SOLVERS)
def test_condensing_matches_a_rollout_least_squares(solver: str) -> None:
    """Unconstrained optimum of a cost built by rolling the discrete model out step by step."""
    mpc = ConvexMPC(MPCParams(qp_solver=solver, eps_abs=1e-8, eps_rel=1e-8, max_iter=100000))
    state = standing_state(
        roll_rad=0.03,
        pitch_rad=-0.02,
        angular_velocity_yaw=np.array([0.1, -0.05, 0.02]),
        com_velocity_yaw=np.array([0.1, 0.0, 0.0]),
    )
    des = desired(com_velocity_yaw=np.array([0.15, 0.02]), yaw_rate_radps=0.1)
    schedule = all_stance()
    schedule[4:, 1] = False
    schedule[:3, 2] = False  # RR in swing now, lands at step 3
    sol = mpc.solve(state, des, FEET, schedule)
    assert sol.ok

    a_d, b_d = discrete_model(mpc.params, state.roll_rad, state.pitch_rad, FEET)
    x0 = np.concatenate(
        (
            [0.03, -0.02, 0.0, 0.0, 0.0, 0.45],
            [0.1, -0.05, 0.02],
            [0.1, 0.0, 0.0],
            [-PARAMS.gravity_mps2],
        )
    )
    w = np.asarray(PARAMS.weights)
    var = [(k, leg) for k in range(H) for leg in range(4) if schedule[k, leg]]
    n = 3 * len(var)
    # Each predicted state is affine in the stacked forces: x_k = c_k + G_k u.
    c = x0.copy()
    g = np.zeros((13, n))
    rows_c, rows_g, targets = [], [], []
    for k in range(H):
        g = a_d @ g
        c = a_d @ c
        for i, (kk, leg) in enumerate(var):
            if kk == k:
                g[:, 3 * i : 3 * i + 3] += b_d[:, 3 * leg : 3 * leg + 3]
        t = (k + 1) * PARAMS.dt_s
        x_des = np.array(
            [
                0,
                0,
                t * 0.1,
                t * 0.15,
                t * 0.02,
                0.45,
                0,
                0,
                0.1,
                0.15,
                0.02,
                0,
                -PARAMS.gravity_mps2,
            ]
        )
        rows_c.append(c.copy())
        rows_g.append(g.copy())
        targets.append(x_des)
    sw = np.sqrt(np.tile(w, H))
    big_g = np.vstack(rows_g) * sw[:, None]
    resid = (np.concatenate(rows_c) - np.concatenate(targets)) * sw
    hess = 2 * big_g.T @ big_g + PARAMS.force_regularization * np.eye(n)
    u = np.linalg.solve(hess, -2 * big_g.T @ resid).reshape(-1, 3)
    # Bounds inactive here (checked), so the QP optimum is this least-squares optimum.
    assert np.all(u[:, 2] > PARAMS.fz_min_factor * MG + 1)
    assert np.all(np.abs(u[:, :2]) < PARAMS.friction_coeff * u[:, 2:3])
    expected = np.zeros((H, 4, 3))
    for i, (k, leg) in enumerate(var):
        expected[k, leg] = u[i]
    np.testing.assert_allclose(sol.plan_forces_yaw, expected, atol=0.05)


def test_zero_order_hold_is_exact() -> None:
    mpc = ConvexMPC()
    roll, pitch = 0.1, -0.2
    a_d, b_d = discrete_model(mpc.params, roll, pitch, FEET)
    a_c, b_c = continuous_model(mpc.params, roll, pitch, FEET)
    aug = np.zeros((25, 25))
    aug[:13, :13] = a_c
    aug[:13, 13:] = b_c
    ref = scipy.linalg.expm(aug * PARAMS.dt_s)
    np.testing.assert_allclose(a_d, ref[:13, :13], atol=1e-12)
    np.testing.assert_allclose(b_d, ref[:13, 13:], atol=1e-12)


def test_inertia_rotation_convention() -> None:
    r = rotation_roll_pitch(0.2, -0.3)
    rx = np.array([[1, 0, 0], [0, np.cos(0.2), -np.sin(0.2)], [0, np.sin(0.2), np.cos(0.2)]])
    ry = np.array([[np.cos(-0.3), 0, np.sin(-0.3)], [0, 1, 0], [-np.sin(-0.3), 0, np.cos(-0.3)]])
    np.testing.assert_allclose(r, ry @ rx, atol=1e-12)


@pytest.mark.parametrize("solver", QP_SOLVERS)
def test_forces_satisfy_constraints_on_trot_states(solver: str) -> None:
    rng = np.random.default_rng(0)
    mpc = ConvexMPC(MPCParams(qp_solver=solver))
    sched = GaitScheduler(TROT)
    for k in range(60):
        t = 0.013 * k
        sched.update(t, sched.desired_leg_states == 0)
        schedule = sched.contact_schedule(H, PARAMS.dt_s)
        state = standing_state(
            roll_rad=rng.uniform(-0.1, 0.1),
            pitch_rad=rng.uniform(-0.1, 0.1),
            com_height_m=rng.uniform(0.4, 0.48),
            com_velocity_yaw=rng.uniform(-0.5, 0.5, 3),
            angular_velocity_yaw=rng.uniform(-0.5, 0.5, 3),
        )
        des = desired(
            com_velocity_yaw=rng.uniform(-0.5, 0.5, 2), yaw_rate_radps=rng.uniform(-0.3, 0.3)
        )
        feet = FEET + rng.uniform(-0.05, 0.05, FEET.shape)
        sol = mpc.solve(state, des, feet, schedule)
        assert sol.ok, sol.status
        check_constraints(sol.plan_forces_yaw, schedule)
        np.testing.assert_array_equal(sol.forces_yaw, sol.plan_forces_yaw[0])


@pytest.mark.parametrize("solver", QP_SOLVERS)
def test_swing_legs_get_exactly_zero(solver: str) -> None:
    mpc = ConvexMPC(MPCParams(qp_solver=solver))
    schedule = all_stance()
    schedule[:, [1, 2]] = False  # FL and RR swing: a trot diagonal
    sol = mpc.solve(standing_state(), desired(), FEET, schedule)
    assert sol.ok
    assert np.all(sol.forces_yaw[[1, 2]] == 0.0)
    assert np.all(sol.plan_forces_yaw[:, [1, 2]] == 0.0)
    assert sol.forces_yaw[:, 2].sum() == pytest.approx(MG, rel=0.05)


@pytest.mark.parametrize("solver", QP_SOLVERS)
def test_forward_velocity_command_pushes_forward(solver: str) -> None:
    mpc = ConvexMPC(MPCParams(qp_solver=solver))
    sol = mpc.solve(
        standing_state(), desired(com_velocity_yaw=np.array([0.5, 0.0])), FEET, all_stance()
    )
    assert sol.ok
    total = sol.forces_yaw.sum(axis=0)
    assert total[0] > 0.02 * MG
    assert abs(total[1]) < 0.2 * total[0]


@pytest.mark.parametrize("solver", QP_SOLVERS)
def test_lateral_velocity_command_pushes_sideways(solver: str) -> None:
    mpc = ConvexMPC(MPCParams(qp_solver=solver))
    sol = mpc.solve(
        standing_state(), desired(com_velocity_yaw=np.array([0.0, -0.4])), FEET, all_stance()
    )
    assert sol.ok
    assert sol.forces_yaw.sum(axis=0)[1] < -0.02 * MG


@pytest.mark.parametrize("solver", QP_SOLVERS)
def test_attitude_errors_give_restoring_moments(solver: str) -> None:
    mpc = ConvexMPC(MPCParams(qp_solver=solver))
    sol = mpc.solve(standing_state(roll_rad=0.1), desired(), FEET, all_stance())
    assert sol.ok
    assert net_moment(sol.forces_yaw)[0] < -1.0
    mpc.reset()
    sol = mpc.solve(standing_state(pitch_rad=-0.1), desired(), FEET, all_stance())
    assert sol.ok
    assert net_moment(sol.forces_yaw)[1] > 1.0
    mpc.reset()
    sol = mpc.solve(standing_state(), desired(yaw_rate_radps=0.3), FEET, all_stance())
    assert sol.ok
    assert net_moment(sol.forces_yaw)[2] > 0.5


@pytest.mark.parametrize("solver", QP_SOLVERS)
def test_height_error_changes_vertical_force(solver: str) -> None:
    mpc = ConvexMPC(MPCParams(qp_solver=solver))
    low = mpc.solve(standing_state(com_height_m=0.40), desired(), FEET, all_stance())
    high = mpc.solve(standing_state(com_height_m=0.50), desired(), FEET, all_stance())
    assert low.ok and high.ok
    assert low.forces_yaw[:, 2].sum() > MG * 1.1
    assert high.forces_yaw[:, 2].sum() < MG * 0.9


@pytest.mark.parametrize("solver", QP_SOLVERS)
def test_horizon_schedule_changes_the_solution(solver: str) -> None:
    constant = all_stance()
    constant[:, [1, 2]] = False
    varying = constant.copy()
    varying[4:, [1, 2]] = True  # FL/RR touch down after 0.1 s
    varying[6:, [0, 3]] = False  # and FR/RL lift off
    params = MPCParams(qp_solver=solver)
    a = ConvexMPC(params).solve(standing_state(roll_rad=0.05), desired(), FEET, constant)
    b = ConvexMPC(params).solve(standing_state(roll_rad=0.05), desired(), FEET, varying)
    assert a.ok and b.ok
    assert np.abs(a.forces_yaw - b.forces_yaw).max() > 1.0
    assert np.all(b.plan_forces_yaw[6:, [0, 3]] == 0.0)
    assert np.all(b.plan_forces_yaw[4:, [1, 2], 2] > 0.0)


@pytest.mark.parametrize("solver", QP_SOLVERS)
def test_non_finite_input_gives_not_ok(solver: str) -> None:
    mpc = ConvexMPC(MPCParams(qp_solver=solver))
    bad = standing_state(com_velocity_yaw=np.array([np.nan, 0.0, 0.0]))
    sol = mpc.solve(bad, desired(), FEET, all_stance())
    assert not sol.ok and "non-finite" in sol.status
    assert np.all(sol.forces_yaw == 0.0)
    feet = FEET.copy()
    feet[2, 1] = np.inf
    assert not mpc.solve(standing_state(), desired(), feet, all_stance()).ok
    assert not mpc.solve(standing_state(), desired(com_height_m=np.nan), FEET, all_stance()).ok
    # The controller recovers on the next good input.
    assert mpc.solve(standing_state(), desired(), FEET, all_stance()).ok


@pytest.mark.parametrize("solver", QP_SOLVERS)
def test_no_stance_leg_is_not_a_failure(solver: str) -> None:
    mpc = ConvexMPC(MPCParams(qp_solver=solver))
    sol = mpc.solve(standing_state(), desired(), FEET, np.zeros((H, 4), dtype=bool))
    assert sol.ok
    assert np.all(sol.forces_yaw == 0.0)


@pytest.mark.parametrize("solver", QP_SOLVERS)
def test_warm_start_reduces_iterations_and_reset(solver: str) -> None:
    mpc = ConvexMPC(MPCParams(qp_solver=solver))
    args = (
        standing_state(roll_rad=0.05),
        desired(com_velocity_yaw=np.array([0.3, 0.0])),
        FEET,
        all_stance(),
    )
    cold = mpc.solve(*args)
    warm = mpc.solve(*args)
    assert cold.ok and warm.ok
    assert warm.iterations < cold.iterations
    np.testing.assert_allclose(warm.forces_yaw, cold.forces_yaw, atol=0.5)
    mpc.reset()
    again = mpc.solve(*args)
    assert again.ok
    np.testing.assert_allclose(again.forces_yaw, cold.forces_yaw, atol=0.5)


def test_bad_shapes_and_params_raise() -> None:
    mpc = ConvexMPC()
    with pytest.raises(ConfigError):
        mpc.solve(standing_state(), desired(), FEET[:3], all_stance())
    with pytest.raises(ConfigError):
        mpc.solve(standing_state(), desired(), FEET, np.ones((5, 4), dtype=bool))
    with pytest.raises(ConfigError):
        MPCParams(weights=(1.0,) * 12)
    with pytest.raises(ConfigError):
        MPCParams(mass_kg=-1.0)


def test_composite_inertia_constant_matches_the_urdf() -> None:
    """LAIKAGO_COMPOSITE_INERTIA_KGM2 is the whole-body inertia of the standing URDF model."""
    pybullet = pytest.importorskip("pybullet")
    import pybullet_data

    from piars.envs.control.mpc import LAIKAGO_COMPOSITE_INERTIA_KGM2

    cid = pybullet.connect(pybullet.DIRECT)
    try:
        pybullet.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
        robot = pybullet.loadURDF(
            "laikago/laikago_toes_zup.urdf",
            [0, 0, 0.5],
            flags=pybullet.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=cid,
        )
        revolute = [
            j
            for j in range(pybullet.getNumJoints(robot, physicsClientId=cid))
            if pybullet.getJointInfo(robot, j, physicsClientId=cid)[2] == pybullet.JOINT_REVOLUTE
        ]
        for j, angle in zip(revolute, [0.0, 0.67, -1.25] * 4, strict=True):
            pybullet.resetJointState(robot, j, angle, physicsClientId=cid)
        parts = []
        for link in [-1, *range(pybullet.getNumJoints(robot, physicsClientId=cid))]:
            dyn = pybullet.getDynamicsInfo(robot, link, physicsClientId=cid)
            if link == -1:
                pos, orn = pybullet.getBasePositionAndOrientation(robot, physicsClientId=cid)
                pos, orn = pybullet.multiplyTransforms(pos, orn, dyn[3], dyn[4])
            else:
                state = pybullet.getLinkState(
                    robot, link, computeForwardKinematics=1, physicsClientId=cid
                )
                pos, orn = state[0], state[1]
            rot = np.array(pybullet.getMatrixFromQuaternion(orn)).reshape(3, 3)
            parts.append((dyn[0], np.array(pos), rot @ np.diag(dyn[2]) @ rot.T))
    finally:
        pybullet.disconnect(cid)
    mass = sum(m for m, _, _ in parts)
    com = sum(m * x for m, x, _ in parts) / mass
    inertia = sum(
        i + m * ((x - com) @ (x - com) * np.eye(3) - np.outer(x - com, x - com))
        for m, x, i in parts
    )
    assert mass == pytest.approx(PARAMS.mass_kg, abs=1e-6)
    np.testing.assert_allclose(np.diag(inertia), LAIKAGO_COMPOSITE_INERTIA_KGM2, atol=0.005)


def test_unsolved_qp_gives_not_ok_without_raising() -> None:
    # One ADMM iteration cannot converge from a cold start: the status is reported, not raised.
    mpc = ConvexMPC(MPCParams(qp_solver="osqp", max_iter=1))
    sol = mpc.solve(standing_state(roll_rad=0.1), desired(), FEET, all_stance())
    assert not sol.ok
    assert sol.status == "maximum iterations reached"
    assert np.all(sol.forces_yaw == 0.0)
    # The active-set solver needs several iterations when constraints bind.
    mpc = ConvexMPC(MPCParams(qp_solver="daqp", max_iter=1))
    hard = standing_state(roll_rad=0.3, angular_velocity_yaw=np.array([2.0, 0.0, 0.0]))
    sol = mpc.solve(hard, desired(com_velocity_yaw=np.array([1.5, 1.0])), FEET, all_stance())
    assert not sol.ok
    assert sol.status.startswith("daqp exit flag")
    assert np.all(sol.forces_yaw == 0.0)


def test_solvers_agree_on_random_trot_states() -> None:
    """DAQP (exact) and OSQP at tight tolerances plan the same forces, active bounds included."""
    rng = np.random.default_rng(3)
    daqp_mpc = ConvexMPC(MPCParams(qp_solver="daqp"))
    osqp_mpc = ConvexMPC(MPCParams(qp_solver="osqp", eps_abs=1e-9, eps_rel=1e-9, max_iter=200000))
    sched = GaitScheduler(TROT)
    active = 0
    for k in range(40):
        sched.update(0.013 * k, sched.desired_leg_states == 0)
        schedule = sched.contact_schedule(H, PARAMS.dt_s)
        state = standing_state(
            roll_rad=rng.uniform(-0.2, 0.2),
            pitch_rad=rng.uniform(-0.2, 0.2),
            com_velocity_yaw=rng.uniform(-1.0, 1.0, 3),
            angular_velocity_yaw=rng.uniform(-1.5, 1.5, 3),
        )
        des = desired(com_velocity_yaw=rng.uniform(-1.0, 1.0, 2))
        a = daqp_mpc.solve(state, des, FEET, schedule)
        b = osqp_mpc.solve(state, des, FEET, schedule)
        assert a.ok and b.ok, (a.status, b.status)
        np.testing.assert_allclose(a.plan_forces_yaw, b.plan_forces_yaw, atol=0.01)  # N
        fz = a.plan_forces_yaw[..., 2][schedule]
        active += int(np.any(np.isclose(fz, PARAMS.fz_min_factor * MG)))
    assert active >= 5  # the comparison covered solutions with active bounds


def test_daqp_recovers_from_a_stale_warm_start() -> None:
    """A warm start that marks every constraint active (infeasible as a working set) still
    gives the cold start's solution."""
    from piars.envs.control.qp_backends import DaqpStanceQP

    rng = np.random.default_rng(0)
    qp = DaqpStanceQP(8, PARAMS)
    m = rng.normal(size=(24, 24))
    p = m @ m.T + np.eye(24)
    rows, cols = np.tril_indices(24)
    q = 10.0 * rng.normal(size=24)
    cold = qp.solve(p[rows, cols], q, np.zeros(24), np.zeros(40))
    for stale in (-np.ones(40), np.ones(40)):
        warm = qp.solve(p[rows, cols], q, np.zeros(24), stale)
        assert cold.ok and warm.ok
        np.testing.assert_allclose(warm.x, cold.x, atol=1e-9)


# --- closed loop on a rigid body ------------------------------------------------------------
HIPS_XY = np.array([[0.2, -0.12], [0.2, 0.12], [-0.22, -0.12], [-0.22, 0.12]])


def _rot_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rpy(rot: np.ndarray) -> tuple[float, float, float]:
    return (
        float(np.arctan2(rot[2, 1], rot[2, 2])),
        float(np.arcsin(-rot[2, 0])),
        float(np.arctan2(rot[1, 0], rot[0, 0])),
    )


def _trot_rigid_body(seconds: float, vx_des: float, yaw_rate: float, roll0: float) -> np.ndarray:
    """Full nonlinear rigid body (URDF whole-body inertia, gyroscopic term) trotting under the
    MPC (default parameters, so with the model's inertia mismatch) at 250 Hz; stance feet fixed
    in the world, swing feet re-placed by a Raibert rule. Returns rows (t, roll, pitch, yaw, z,
    vx_yaw, vy_yaw)."""
    from piars.envs.control.gait import LegState
    from piars.envs.control.mpc import LAIKAGO_COMPOSITE_INERTIA_KGM2

    mpc = ConvexMPC()
    m, g = PARAMS.mass_kg, PARAMS.gravity_mps2
    inertia_body = np.diag(LAIKAGO_COMPOSITE_INERTIA_KGM2)
    pos, vel, omega = np.array([0.0, 0.0, 0.45]), np.zeros(3), np.zeros(3)
    rot = np.array(
        [[1, 0, 0], [0, np.cos(roll0), -np.sin(roll0)], [0, np.sin(roll0), np.cos(roll0)]]
    )
    feet = np.column_stack([HIPS_XY, np.zeros(4)])
    gait = GaitScheduler(TROT)
    dt = 0.001
    forces_world = np.zeros((4, 3))
    log = []
    for k in range(int(round(seconds / dt))):
        gait.update(k * dt, gait.desired_leg_states == LegState.STANCE)
        stance = gait.desired_leg_states == LegState.STANCE
        yaw_rot = _rot_z(_rpy(rot)[2])
        for leg in np.flatnonzero(~stance):
            hip = pos[:2] + yaw_rot[:2, :2] @ HIPS_XY[leg]
            v_des = yaw_rot[:2, :2] @ np.array([vx_des, 0.0])
            feet[leg, :2] = hip + vel[:2] * TROT.stance_duration_s / 2 + 0.03 * (vel[:2] - v_des)
        if k % 4 == 0:
            roll, pitch, _ = _rpy(rot)
            state = MPCState(roll, pitch, pos[2], yaw_rot.T @ vel, yaw_rot.T @ omega)
            des = desired(com_velocity_yaw=np.array([vx_des, 0.0]), yaw_rate_radps=yaw_rate)
            feet_yaw = (feet - pos) @ yaw_rot
            sol = mpc.solve(state, des, feet_yaw, gait.contact_schedule(H, PARAMS.dt_s))
            assert sol.ok, sol.status
            forces_world = sol.forces_yaw @ yaw_rot.T
        f = forces_world * stance[:, None]
        inertia_world = rot @ inertia_body @ rot.T
        torque = np.cross(feet - pos, f).sum(axis=0)
        omega_dot = np.linalg.solve(inertia_world, torque - np.cross(omega, inertia_world @ omega))
        vel = vel + (f.sum(axis=0) / m - np.array([0.0, 0.0, g])) * dt
        pos = pos + vel * dt
        omega = omega + omega_dot * dt
        angle = np.linalg.norm(omega) * dt
        if angle > 0:
            axis = omega / np.linalg.norm(omega)
            kx = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
            rot = (np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx) @ rot
        roll, pitch, yaw = _rpy(rot)
        v_yaw = _rot_z(yaw).T @ vel
        log.append((k * dt, roll, pitch, yaw, pos[2], v_yaw[0], v_yaw[1]))
    return np.array(log)


def test_closed_loop_trot_tracks_commands() -> None:
    log = _trot_rigid_body(seconds=2.0, vx_des=0.3, yaw_rate=0.2, roll0=0.1)
    late = log[log[:, 0] > 1.0]
    assert np.abs(late[:, 1]).max() < 0.02  # the initial 0.1 rad roll is gone
    assert np.abs(late[:, 2]).max() < 0.02
    assert np.abs(late[:, 4] - 0.45).max() < 0.01
    assert abs(late[:, 5].mean() - 0.3) < 0.05
    assert abs(late[:, 6].mean()) < 0.03
    yaw_rate = np.polyfit(late[:, 0], np.unwrap(late[:, 3]), 1)[0]
    assert yaw_rate == pytest.approx(0.2, abs=0.02)
