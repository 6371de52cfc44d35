"""Where a depth student parts from its teacher: the student drives, the oracle is asked at
every step (never executed), and the foothold x of each lift-off is compared.

    OPENBLAS_NUM_THREADS=1 python benchmarks/student_vs_teacher.py RUN_DIR --episodes 10 \
        --seed 2000 --time-limit-s 40 [--courses 4 6 12] [--verbose]

A lift-off is "forced" where the oracle's foothold x for the lifting leg departs by more than
`--forced-cm` from the stride it gives the standing legs at that step (the terrain asks for a
longer or a shorter step; `piars.algos.dagger.step_weights` weighs these with
`dagger.stride_change_weight`), "ordinary" otherwise. Courses are `piars eval`'s seeds
(`--seed`), the first `--episodes` of them or the indices in `--courses`. Prints one line per
course (how it ended, where, the last forced lift-off before the end) and the summary:
    RESULT forced_liftoffs=<n> forced_error_mm=<mean |student - oracle|> forced_shortfall=<mean
    share of the departure the student leaves out> ordinary_liftoffs=<n> ordinary_error_mm=<mean>
With --verbose, every lift-off of the last 40 steps of a course that was not crossed.

`--dataset-of DAGGER_RUN` instead counts the forced lift-offs among the labels of a DAgger run's
aggregated dataset (at its newest checkpoint), and how far they depart:
    RESULT liftoffs=<n> forced_share=<share> departure_cm_p50=<> p90=<> p95=<> p99=<>
"""

from __future__ import annotations

import argparse
import sys

from piars.runtime.threads import limit_threads

limit_threads()

import numpy as np  # noqa: E402
import torch  # noqa: E402

from piars.algos.dagger import FOOTHOLD_X_ACTIONS, stride_departures_cm  # noqa: E402
from piars.envs.oracle import ACTION_HIGH, ACTION_LOW, SteppingStoneOracle  # noqa: E402
from piars.experiment.checkpoint import latest_checkpoint, load_checkpoint  # noqa: E402
from piars.experiment.evaluate import episode_seeds, task_env_args  # noqa: E402
from piars.experiment.run_folder import load_trained_policy, make_policy_env  # noqa: E402

X_LOW_M, X_SPAN_M = ACTION_LOW[0], ACTION_HIGH[0] - ACTION_LOW[0]  # the foothold x range


def foothold_x_m(normalised: np.ndarray) -> np.ndarray:
    """Normalised foothold x entries (the action's [-1, 1]) -> metres."""
    return X_LOW_M + (np.clip(normalised, -1.0, 1.0) + 1.0) * 0.5 * X_SPAN_M


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run_dir", nargs="?", help="the student's run folder")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--courses", type=int, nargs="*", default=None,
                   help="indices of the courses to run (default: the first --episodes)")
    p.add_argument("--seed", type=int, default=2000)
    p.add_argument("--time-limit-s", type=float, default=40.0)
    p.add_argument("--forced-cm", type=float, default=2.0)
    p.add_argument("--verbose", action="store_true")
    p.add_argument("--dataset-of", default=None, metavar="DAGGER_RUN",
                   help="count the forced lift-offs in this DAgger run's dataset instead")
    args = p.parse_args(argv)
    if args.dataset_of is not None:
        return dataset_departures(args.dataset_of, args.forced_cm)
    if args.run_dir is None:
        p.error("RUN_DIR: the student's run folder (or --dataset-of DAGGER_RUN)")
    courses = args.courses if args.courses else list(range(args.episodes))
    if not courses or min(courses) < 0:
        p.error("--courses/--episodes: at least one course, indices >= 0")

    trained = load_trained_policy(args.run_dir)
    env_id, kwargs, max_steps = task_env_args(trained, None, args.time_limit_s)
    env = make_policy_env(env_id, kwargs, max_steps, trained.env_id)
    seeds = episode_seeds(args.seed, max(courses) + 1)
    x_entries = list(FOOTHOLD_X_ACTIONS)
    forced_err, forced_short, ordinary_err = [], [], []
    try:
        for k in courses:
            oracle = SteppingStoneOracle()
            obs, info = env.reset(seed=seeds[k])
            log = []  # (step, leg, student x m, oracle x m, oracle's stride m)
            step, done = 0, False
            while not done:
                action = np.asarray(trained.act(obs))
                label = oracle.act(env)
                lifting = np.flatnonzero(oracle.lifting_legs)
                standing = np.flatnonzero(~oracle.lifting_legs)
                student_x = foothold_x_m(action[x_entries])
                teacher_x = foothold_x_m(label[x_entries])
                stride = float(teacher_x[standing].mean()) if standing.size else np.nan
                for leg in lifting:
                    if np.isfinite(stride):
                        log.append((step, int(leg), float(student_x[leg]), float(teacher_x[leg]),
                                    stride))
                obs, _, terminated, truncated, info = env.step(action)
                step += 1
                done = terminated or truncated
            last_forced = None
            for s, _leg, student, teacher, stride in log:
                departure = teacher - stride
                error = abs(student - teacher)
                if abs(departure) > args.forced_cm / 100.0:
                    forced_err.append(error)
                    forced_short.append((teacher - student) / departure)
                    last_forced = s
                else:
                    ordinary_err.append(error)
            reason = "crossed" if info.get("success") else info.get("termination_reason", "time")
            gap = ("" if last_forced is None
                   else f", last forced lift-off {step - last_forced} steps before")
            distance = info.get("distance_travelled_m", float("nan"))
            print(f"course {k}: {reason} after {step} steps, {distance:.2f} m{gap}", flush=True)
            if args.verbose and not info.get("success"):
                for s, leg, student, teacher, stride in log:
                    if s >= step - 40:
                        print(f"  step {s} leg {leg}: student {student * 100:+.1f} cm, oracle "
                              f"{teacher * 100:+.1f} cm, stride {stride * 100:+.1f} cm")
    finally:
        env.close()
    mean = lambda values: float(np.mean(values)) if values else float("nan")  # noqa: E731
    print(f"RESULT forced_liftoffs={len(forced_err)} forced_error_mm={mean(forced_err) * 1e3:.1f} "
          f"forced_shortfall={mean(forced_short):.2f} ordinary_liftoffs={len(ordinary_err)} "
          f"ordinary_error_mm={mean(ordinary_err) * 1e3:.1f}")
    return 0


def dataset_departures(run_dir: str, forced_cm: float) -> int:
    """The departures from the stride of every labelled lift-off in a DAgger run's dataset."""
    payload = load_checkpoint(latest_checkpoint(run_dir), "dagger", side=True)
    replay = payload["state"]["algorithm"]["replay"]
    # the stored rows (an episode's last observation has no label and no lift-off)
    lifting = np.asarray(replay["lifting"], bool)
    departures = stride_departures_cm(torch.as_tensor(np.asarray(replay["actions"])),
                                      torch.as_tensor(lifting)).numpy()
    has_standing = (~lifting).any(axis=1)
    departure_cm = np.abs(departures)[lifting & has_standing[:, None]]
    q = np.quantile(departure_cm, [0.5, 0.9, 0.95, 0.99])
    print(f"RESULT liftoffs={departure_cm.size} "
          f"forced_share={float((departure_cm > forced_cm).mean()):.3f} "
          f"departure_cm_p50={q[0]:.2f} p90={q[1]:.2f} p95={q[2]:.2f} p99={q[3]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
