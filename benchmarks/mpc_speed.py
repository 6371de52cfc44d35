"""Convex MPC speed on representative trotting states: build and solve time per call.

Runs the trot gait scheduler at the MPC rate (every 4 ms) over a few gait cycles with a smoothly
varying walking state and moving feet, and prints median and p90 of build, solve and total time.
Run with one BLAS thread:  OPENBLAS_NUM_THREADS=1 python benchmarks/mpc_speed.py
"build" is the model, discretisation and condensing up to the QP solver's call; "solve" is the
solver's update (with its factorisation) plus the iterations; "total" is their sum (wall
clock), "cpu" the thread CPU time of the whole call (robust to other processes on a shared machine).
"""

from __future__ import annotations

import argparse
import os
import time
import timeit
from dataclasses import replace

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from piars.envs.control.gait import TROT, GaitScheduler, LegState
from piars.envs.control.mpc import ConvexMPC, MPCDesired, MPCParams, MPCState
from piars.envs.control.state_estimation import COMVelocityEstimator
from piars.envs.control.swing import swing_foot_state

NOMINAL_FEET = np.array(
    [[0.17, -0.12, -0.45], [0.17, 0.12, -0.45], [-0.24, -0.12, -0.45], [-0.24, 0.12, -0.45]]
)


def trot_inputs(num_calls: int, period_s: float, seed: int):
    """Smooth trotting states: forward speed ~0.3 m/s, small attitude oscillations, noise.

    Contacts follow the schedule, except that 30 % of swings touch down early (from phase 0.8)
    and 20 % of stances lose contact near their end, as on real ground; these events change
    the number of force variables in the horizon.
    """
    rng = np.random.default_rng(seed)
    gait = GaitScheduler(TROT)
    speed = 0.3
    early_from = np.full(4, 2.0)
    lose_from = np.full(4, 2.0)
    for k in range(num_calls):
        t = (k + 1) * period_s
        scheduled = gait.desired_leg_states == LegState.STANCE
        phase = gait.normalized_phase
        contacts = np.where(scheduled, phase < lose_from, phase >= early_from)
        gait.update(t, contacts)
        for leg in np.flatnonzero(gait.lifted_off):
            early_from[leg] = rng.uniform(0.8, 1.0) if rng.random() < 0.3 else 2.0
            lose_from[leg] = rng.uniform(0.9, 1.0) if rng.random() < 0.2 else 2.0
        phase = gait.normalized_phase
        swing = gait.desired_leg_states == LegState.SWING
        feet = NOMINAL_FEET.copy()
        # Stance feet slide back under the moving base; swing feet move forward again.
        half_step = 0.5 * speed * TROT.stance_duration_s
        feet[:, 0] += np.where(
            swing, -half_step + 2 * half_step * phase, half_step - 2 * half_step * phase
        )
        feet[:, 2] += np.where(swing, 0.08 * np.sin(np.pi * phase), 0.0)
        feet += rng.normal(0.0, 0.002, feet.shape)
        w = 2 * np.pi / 0.5
        state = MPCState(
            roll_rad=0.02 * np.sin(w * t),
            pitch_rad=0.01 * np.cos(w * t),
            com_height_m=0.45 + 0.005 * np.sin(2 * w * t),
            com_velocity_yaw=np.array(
                [speed + 0.05 * np.sin(w * t), 0.03 * np.cos(w * t), 0.02 * np.sin(2 * w * t)]
            ),
            angular_velocity_yaw=np.array([0.2 * np.cos(w * t), -0.1 * np.sin(w * t), 0.02])
            + rng.normal(0, 0.02, 3),
        )
        desired = MPCDesired(0.45, np.array([speed, 0.0]), 0.0, 0.0, 0.0)
        yield state, desired, feet, gait.contact_schedule(10, 0.025)


def random_inputs(num_calls: int, seed: int):
    """Hard case for the warm start: independent random states and commands on a trot schedule
    sampled every 13 ms (attitude +-0.1 rad, height 0.40-0.48 m, velocities +-0.5 m/s, rates
    +-0.5 rad/s, feet +-5 cm around nominal)."""
    rng = np.random.default_rng(seed)
    gait = GaitScheduler(TROT)
    for k in range(num_calls):
        gait.update(0.013 * k, gait.desired_leg_states == LegState.STANCE)
        state = MPCState(
            roll_rad=rng.uniform(-0.1, 0.1),
            pitch_rad=rng.uniform(-0.1, 0.1),
            com_height_m=rng.uniform(0.4, 0.48),
            com_velocity_yaw=rng.uniform(-0.5, 0.5, 3),
            angular_velocity_yaw=rng.uniform(-0.5, 0.5, 3),
        )
        desired = MPCDesired(
            0.45, rng.uniform(-0.5, 0.5, 2), 0.0, 0.0, float(rng.uniform(-0.3, 0.3))
        )
        feet = NOMINAL_FEET + rng.uniform(-0.05, 0.05, NOMINAL_FEET.shape)
        yield state, desired, feet, gait.contact_schedule(10, 0.025)


VARIANTS = {
    "default": {},
    "osqp": {"qp_solver": "osqp"},
    "resetup": {"max_qp_instances": 1},
    "osqp_scaling10": {"qp_solver": "osqp", "osqp_scaling": 10},
    "osqp_eps_rel1e-4": {"qp_solver": "osqp", "eps_rel": 1e-4},
}


def summarize(name: str, build: list, solve: list, cpu: list, iters: list) -> None:
    build_ms = 1e3 * np.asarray(build)
    solve_ms = 1e3 * np.asarray(solve)
    rows = (
        ("build", build_ms),
        ("solve", solve_ms),
        ("total", build_ms + solve_ms),
        ("cpu", 1e3 * np.asarray(cpu)),
    )
    print(f"[{name}]")
    for label, v in rows:
        print(
            f"  {label:6s} median {np.median(v):.3f} ms   p90 {np.percentile(v, 90):.3f} ms   "
            f"p99 {np.percentile(v, 99):.3f} ms   mean {v.mean():.3f} ms"
        )
    print(
        f"  solver iterations: median {np.median(iters):.0f}, p90 {np.percentile(iters, 90):.0f}, "
        f"max {max(iters)}"
    )


def component_times(repeats: int = 2000) -> None:
    """Per-call cost of the other controller pieces (best of 5 runs of `repeats` calls)."""
    gait = GaitScheduler(TROT)
    contacts = np.ones(4, dtype=bool)
    clock = [0.0]

    def gait_update() -> None:
        clock[0] += 0.001
        gait.update(clock[0], contacts)

    liftoff = np.array([-0.05, -0.12, -0.45])
    landing = np.array([0.10, -0.11, -0.42])
    up = np.array([0.02, -0.01, 1.0])
    estimator = COMVelocityEstimator()
    rot = np.eye(3)
    acc = np.array([0.1, 0.0, 9.81])
    gyro = np.array([0.01, 0.02, 0.0])
    feet = NOMINAL_FEET.copy()
    feet_vel = np.full((4, 3), -0.3)
    stance = np.array([True, False, False, True])
    pieces = {
        "GaitScheduler.update": gait_update,
        "GaitScheduler.contact_schedule": lambda: gait.contact_schedule(10, 0.025),
        "swing_foot_state": lambda: swing_foot_state(0.3, liftoff, landing, 0.08, up, 0.2),
        "COMVelocityEstimator.update": lambda: estimator.update(
            0.001, acc, rot, gyro, feet, feet_vel, stance
        ),
    }
    for name, fn in pieces.items():
        best = min(timeit.repeat(fn, number=repeats, repeat=5)) / repeats
        print(f"{name:34s} {1e6 * best:7.1f} us per call")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=3000)
    parser.add_argument("--period-s", type=float, default=0.004)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--variants",
        default="default",
        help=f"comma-separated, run interleaved call by call: {', '.join(VARIANTS)}",
    )
    parser.add_argument(
        "--states",
        choices=("trot", "random"),
        default="trot",
        help="trot: smooth trotting states every 4 ms; random: independent random states",
    )
    parser.add_argument(
        "--components",
        action="store_true",
        help="also time the gait scheduler, swing trajectory and velocity estimator",
    )
    parser.add_argument(
        "--accuracy",
        action="store_true",
        help="also compare step-0 forces with a 1e-9 tolerance solve of the same states",
    )
    args = parser.parse_args()
    names = args.variants.split(",")
    for name in names:
        if name not in VARIANTS:
            parser.error(f"unknown variant {name!r}; choose from {', '.join(VARIANTS)}")
    params = {name: replace(MPCParams(), **VARIANTS[name]) for name in names}
    for name in names:
        print(f"{name}: {VARIANTS[name] or 'MPCParams() defaults'}")
    print(f"defaults: {MPCParams()}")
    mpcs = {name: ConvexMPC(params[name]) for name in names}
    if args.states == "trot":
        inputs = list(trot_inputs(args.calls, args.period_s, args.seed))
    else:
        inputs = list(random_inputs(args.calls, args.seed))
    counts = np.array([int(x[3].sum()) for x in inputs])
    print(
        f"{len(inputs)} calls, first 50 not counted; stance leg-steps per horizon: "
        f"{dict(zip(*np.unique(counts, return_counts=True), strict=True))}, "
        f"changes {np.count_nonzero(np.diff(counts))}; "
        f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}"
    )
    stats = {name: ([], [], [], []) for name in names}
    forces = {name: [] for name in names}
    failures = dict.fromkeys(names, 0)
    for k, (state, desired, feet, schedule) in enumerate(inputs):
        # Interleaved call by call, so that other load on the machine hits every variant alike.
        for name in names:
            c0 = time.thread_time()
            sol = mpcs[name].solve(state, desired, feet, schedule)
            c1 = time.thread_time()
            failures[name] += not sol.ok
            forces[name].append(sol.forces_yaw)
            if k >= 50:  # skip the first calls (one-time solver setups)
                build, solve, cpu, iters = stats[name]
                build.append(sol.build_time_s)
                solve.append(sol.solve_time_s)
                cpu.append(c1 - c0)
                iters.append(sol.iterations)
    for name in names:
        summarize(name, *stats[name])
        print(f"  failures {failures[name]}")
    if args.components:
        component_times()
    if args.accuracy:
        exact = ConvexMPC(
            MPCParams(qp_solver="osqp", eps_abs=1e-9, eps_rel=1e-9, max_iter=200000)
        )
        f_exact = [exact.solve(*x).forces_yaw for x in inputs]
        for name in names:
            err = np.array(forces[name]) - np.array(f_exact)
            leg = np.abs(err).max(axis=(1, 2))
            net = np.abs(err.sum(axis=1)).max(axis=1)
            for label, v in (("per-leg force", leg), ("net force", net)):
                print(
                    f"[{name}] step-0 {label} error vs 1e-9 solve: median {np.median(v):.4f} N, "
                    f"p99 {np.percentile(v, 99):.4f} N, max {np.max(v):.4f} N"
                )


if __name__ == "__main__":
    main()
