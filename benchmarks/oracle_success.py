"""Solvability check: success rate of the scripted oracle, the sensor-limited oracle and
action 0, per engine.

    OPENBLAS_NUM_THREADS=1 python benchmarks/oracle_success.py --episodes 50 --engine mujoco \
        --policies oracle sensor_oracle image_oracle action0

Runs each policy on each course for N episodes (seeds 0..N-1, or with `--final-courses SEED`
the campaign's final evaluation courses `piars.experiment.evaluate.episode_seeds(SEED, N)`;
the same terrains for every policy and engine) and prints the success rate, the mean final x,
the termination reasons and the mean episode length, then one line per course, engine and
policy:
    RESULT course=<id> engine=<name> policy=<oracle|sensor_oracle|image_oracle|action0> success=<x>
        mean_final_x=<m> cpu_s_per_sim_s=<x>
(the last on the same line: CPU seconds of this process per simulated second).
`sensor_oracle` is the oracle's planner limited to what the course id's cameras see in their
current frames (`piars.envs.oracle.SensorLimitedOracle`; -v0 and -v1 ids differ in the camera
layout): it says whether a policy that sees these frames could cross. `image_oracle` plans on
the policy's own 24x32 images instead (`piars.envs.oracle.ImageLimitedOracle`: each query
answered by the nearest pixel's back-projected point, the legs' pixels left out): beside
`sensor_oracle` it says what the images' resolution costs. Dynamics randomisation
stays on (the training default); the env's own cameras are off (the sensor oracle renders the
layout's rays itself, without the sensor noise and pipeline that no policy here reads).
`--friction-cone pyramid|cone` overrides each engine's default (`PhysicsSettings.friction_cone`:
MuJoCo's elliptic cone, Bullet's pyramid). Goals: the oracle crosses uneven stepping stones in
at least 90 % of 50 courses on MuJoCo; so does the sensor-limited oracle on the -v1 cameras, on
both engines, and on the four-stone course it comes within 10 points of the full oracle.
"""

from __future__ import annotations

import argparse
import collections
import math
import time
from dataclasses import replace

from piars.runtime.threads import limit_threads

limit_threads()

import numpy as np  # noqa: E402

from piars.envs import paper_tasks, registered_camera_layout  # noqa: E402
from piars.envs.locomotion_env import LocomotionEnvConfig  # noqa: E402
from piars.envs.oracle import (  # noqa: E402
    NOMINAL_FOOTHOLDS_XY,
    ImageLimitedOracle,
    OracleParams,
    SensorLimitedOracle,
    SteppingStoneOracle,
)
from piars.envs.physics import ENGINES  # noqa: E402
from piars.envs.physics.settings import PhysicsSettings  # noqa: E402
from piars.envs.sensors.cameras import (  # noqa: E402
    CAMERA_LAYOUTS,
    FRONT_MOUNT_POSITION_BASE_M,
    DepthCamera,
    d435_front_config,
    default_cameras,
)
from piars.envs.terrain_view import scene_heights_m  # noqa: E402
from piars.experiment.evaluate import episode_seeds  # noqa: E402

_FACTORIES = {
    "UnevenSteppingStones": paper_tasks.make_uneven_stepping_stones,
    "FourStoneCourse": paper_tasks.make_four_stone_course,
    "EasySteppingStones": paper_tasks.make_easy_stepping_stones,
}
COURSES = {f"piars/{name}-{version}": make for name, make in _FACTORIES.items()
           for version in ("v0", "v1")}
POLICIES = ("oracle", "sensor_oracle", "image_oracle", "action0")


def sensor_cameras(course: str, front_pitch_deg: float | None = None,
                   belly_mount_x_m: float | None = None,
                   front_mount_m: tuple[float, float] | None = None,
                   layout: str | None = None) -> tuple[DepthCamera, ...]:
    """The course id's cameras (or the named ``layout``'s), or a trial variation of them: the
    front camera at another pitch (on the chassis face it sees the legs when pitched past 60
    deg) or mounted elsewhere (x, z in the base frame; it then renders the robot), the belly
    camera moved along x."""
    front, belly = default_cameras(layout=layout or registered_camera_layout(course))
    if front_pitch_deg is not None:
        mount = front.config.mount_position_base_m
        front = DepthCamera(d435_front_config(
            pitch_down_rad=math.radians(front_pitch_deg), mount_position_base_m=mount,
            sees_robot=None if tuple(mount) == FRONT_MOUNT_POSITION_BASE_M else True))
    if front_mount_m is not None:
        mount = front.config.mount_position_base_m
        front = DepthCamera(replace(front.config, sees_robot=True, mount_position_base_m=(
            front_mount_m[0], mount[1], front_mount_m[1])))
    if belly_mount_x_m is not None:
        mount = belly.config.mount_position_base_m
        belly = DepthCamera(replace(belly.config,
                                    mount_position_base_m=(belly_mount_x_m, *mount[1:])))
    return front, belly


class _ExplainingOracle:
    """Mixed into an oracle limited to what the cameras show: it notes every foothold it plans:
    the leg, where it lies from the base (x, y in the yaw frame), whether the current frames saw
    it, the height planned and the true ground there (-inf: a gap). The first foothold planned
    on ground that is not there, or not within 1 cm of the planned height, is what a loss
    starts with (`first_wrong_foothold`).
    """

    def __init__(self, params: OracleParams | None = None, cameras=None, **options) -> None:
        super().__init__(params, cameras=cameras, **options)
        self.footholds: list[tuple[int, float, float, bool, float, float]] = []
        self._env = None

    def act(self, env) -> np.ndarray:
        self._env = env  # (_choose_group reads the scene and the robot through it)
        return super().act(env)

    def _choose_group(self, terrain, rot, base_xy, group, wanted):
        offsets_x, surfaces = super()._choose_group(terrain, rot, base_xy, group, wanted)
        robot = self._env.unwrapped.robot
        for leg, offset_x, surface in zip(group, offsets_x, surfaces, strict=True):
            toe = base_xy + rot @ (NOMINAL_FOOTHOLDS_XY[leg] + (offset_x, wanted[1]))
            true = float(scene_heights_m(self._env.unwrapped.scene, toe[:1], toe[1:])[0])
            seen = bool(terrain.seen(toe[:1], toe[1:])[0])
            from_base = rot.T @ (toe - robot.base_position_world[:2])
            self.footholds.append((int(leg), float(from_base[0]), float(from_base[1]), seen,
                                   float(surface), true))
        return offsets_x, surfaces

    def first_wrong_foothold(self) -> tuple[str, float, float] | None:
        """(kind, x, y from the base) of the first foothold planned on ground not as planned."""
        for leg, x, y, seen, planned, true in self.footholds:
            if not math.isfinite(true) or abs(true - planned) > 0.01:
                kind = (f"{'front' if leg < 2 else 'hind'} foot planned on "
                        f"{'seen' if seen else 'unseen'} ground")
                return kind, x, y
        return None


class ExplainedSensorOracle(_ExplainingOracle, SensorLimitedOracle):
    """The sensor-limited oracle noting its footholds."""


class ExplainedImageOracle(_ExplainingOracle, ImageLimitedOracle):
    """The image-limited oracle noting its footholds."""


def make_policy(name: str, course: str, cameras: tuple[DepthCamera, ...],
                params: OracleParams | None = None, explain: bool = False,
                image_reach: float = 0.75):
    """``act(env)`` for a policy name; the sensor oracle sees through ``cameras``; both
    oracles plan with ``params`` (None: the defaults). ``explain``: the sensor oracle notes
    its footholds (`ExplainedSensorOracle`)."""
    if name == "oracle":
        return SteppingStoneOracle(params).act
    if name == "image_oracle":
        make = ExplainedImageOracle if explain else ImageLimitedOracle
        return make(params, cameras=cameras, reach=image_reach).act
    if name == "sensor_oracle":
        make = ExplainedSensorOracle if explain else SensorLimitedOracle
        return make(params, cameras=cameras).act
    return lambda env: np.zeros(20)


def run(make, policy, seeds: list[int], engine: str, verbose: bool = False,
        friction_cone: str | None = None, time_step_s: float | None = None) -> dict:
    physics = PhysicsSettings(friction_cone=friction_cone, time_step_s=time_step_s)
    config = replace(LocomotionEnvConfig(), physics=physics)
    env = make(cameras=False, engine=engine, config=config)
    reasons: collections.Counter = collections.Counter()
    causes: collections.Counter = collections.Counter()
    explainer = getattr(policy, "__self__", None)
    explainer = explainer if isinstance(explainer, _ExplainingOracle) else None
    successes, distances, lengths = 0, [], []
    cpu0 = time.process_time()
    for seed in seeds:
        env.reset(seed=seed)
        if explainer is not None:
            explainer.footholds.clear()
        while True:
            action = policy(env)
            _, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        successes += bool(info["success"])
        distances.append(float(info["base_position"][0]))
        lengths.append(float(info["time_s"]))
        reasons[info["termination_reason"]] += 1
        cause = ""
        if explainer is not None and not info["success"]:
            first = explainer.first_wrong_foothold()
            if first is None:
                causes["no foothold planned on ground not as planned"] += 1
                cause = "; no foothold planned on ground not as planned"
            else:
                causes[first[0]] += 1
                cause = (f"; starts with a {first[0]} at x {first[1]:+.3f}, y {first[2]:+.3f} m "
                         "from the base")
        if verbose:
            print(f"  seed {seed}: {info['termination_reason']} at "
                  f"{info['time_s']:.1f} s, x {distances[-1]:.2f} m{cause}", flush=True)
    cpu_s = time.process_time() - cpu0
    env.close()
    return {"success_rate": successes / len(seeds), "mean_x_m": float(np.mean(distances)),
            "mean_length_s": float(np.mean(lengths)), "reasons": dict(reasons),
            "cpu_s_per_sim_s": cpu_s / float(np.sum(lengths)), "loss_causes": dict(causes)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--final-courses", type=int, default=None, metavar="SEED",
                        help="the campaign's final evaluation courses of this seed (2000 in "
                             "benchmarks/campaign.py) instead of seeds 0..N-1")
    parser.add_argument("--courses", nargs="*", default=["piars/UnevenSteppingStones-v1",
                                                         "piars/FourStoneCourse-v1"],
                        choices=sorted(COURSES))
    parser.add_argument("--engine", nargs="+", default=["mujoco"], choices=ENGINES,
                        help="one or more engines, run on the same seeds")
    parser.add_argument("--policies", nargs="+", default=["oracle", "action0"],
                        choices=POLICIES)
    parser.add_argument("--verbose", action="store_true", help="a line per episode")
    parser.add_argument("--front-pitch-deg", type=float, default=None,
                        help="sensor_oracle only: try the front camera at this pitch instead of "
                             "the course id's layout")
    parser.add_argument("--camera-layout", choices=sorted(CAMERA_LAYOUTS), default=None,
                        help="sensor_oracle only: a named layout instead of the course id's "
                             "(piars.envs.sensors.cameras.CAMERA_LAYOUTS)")
    parser.add_argument("--front-mount-m", type=float, nargs=2, default=None,
                        metavar=("X", "Z"),
                        help="sensor_oracle only: try the front camera mounted at this x and z "
                             "(base frame; it then renders the robot)")
    parser.add_argument("--belly-mount-x-m", type=float, default=None,
                        help="sensor_oracle only: try the belly camera at this x (base frame)")
    parser.add_argument("--plan-horizon-s", type=float, default=None,
                        help="both oracles: how far ahead the speed planner checks landings "
                             f"(default {OracleParams.plan_horizon_s})")
    parser.add_argument("--explain-losses", action="store_true",
                        help="sensor_oracle and image_oracle: what each lost course starts "
                             "with (the first foothold planned on ground not as planned: front "
                             "or hind, seen or not)")
    parser.add_argument("--safety-margin-m", type=float, default=None,
                        help="both oracles: how far inside an edge a toe centre must land "
                             f"(default {OracleParams.safety_margin_m})")
    parser.add_argument("--image-reach", type=float, default=0.75,
                        help="image_oracle only: how far from a pixel's point its height counts, "
                             "in pixel spacings (DepthImageTerrain's reach)")
    parser.add_argument("--friction-cone", choices=["pyramid", "cone"], default=None,
                        help="default: the engine's (MuJoCo elliptic cone, Bullet pyramid)")
    parser.add_argument("--time-step-s", type=float, default=None,
                        help="physics time step (default: the engine's, ENGINE_TIME_STEP_S)")
    args = parser.parse_args()
    changed = {name: value for name, value in (("plan_horizon_s", args.plan_horizon_s),
                                                ("safety_margin_m", args.safety_margin_m))
               if value is not None}
    params = OracleParams(**changed) if changed else None
    seeds = (list(range(args.seed, args.seed + args.episodes)) if args.final_courses is None
             else episode_seeds(args.final_courses, args.episodes))
    for course in args.courses:
        for engine in args.engine:
            for name in args.policies:
                t0 = time.perf_counter()
                cameras = sensor_cameras(course, args.front_pitch_deg, args.belly_mount_x_m,
                                         args.front_mount_m, args.camera_layout)
                policy = make_policy(name, course, cameras, params, args.explain_losses,
                                     args.image_reach)
                result = run(COURSES[course], policy, seeds, engine, args.verbose,
                             args.friction_cone, args.time_step_s)
                print(f"{course:30s} {engine:8s} {name:13s} episodes {args.episodes:3d}  success "
                      f"{result['success_rate']:.2f}  mean final x {result['mean_x_m']:.2f} m  "
                      f"mean length {result['mean_length_s']:.1f} s  reasons "
                      f"{result['reasons']}  ({time.perf_counter() - t0:.0f} s)", flush=True)
                if result["loss_causes"]:
                    print(f"  losses start with: {result['loss_causes']}", flush=True)
                print(f"RESULT course={course} engine={engine} policy={name} "
                      f"success={result['success_rate']:.3f} "
                      f"mean_final_x={result['mean_x_m']:.3f} "
                      f"cpu_s_per_sim_s={result['cpu_s_per_sim_s']:.3f}", flush=True)


if __name__ == "__main__":
    main()
