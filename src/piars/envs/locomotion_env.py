"""One Gymnasium environment for every locomotion task: a scene, a task and optional cameras.

Physics: ``engine="mujoco"`` or ``"pybullet"`` (`piars.envs.physics`); the same terrain,
robot, controller, cameras and task on either.

Action: Box(-1, 1, (20,)), the controller's high-level command (`piars.envs.control.controller`,
action 0 = nominal forward trot). Entries outside [-1, 1] are clipped to the bounds; NaN or inf
raises ValueError naming the entry; ``strict_actions=True`` raises on out-of-bound entries too
(for debugging a policy). One env step is `policy_dt_s` (50 ms = 50 physics steps, 20 Hz).
Observation: a dict with "proprio" (48,) float32, one key per camera (its name,
`camera.output_shape` = (C, 24, 32) float32 metres, C stacked frames, oldest first) and the
task's extra keys. The full reference is docs/ENV_API.md. "proprio", in order:
    0      estimated CoM height above the ground under the stance feet, m
    1-2    roll, pitch from the IMU, rad
    3-5    estimated CoM velocity, yaw-aligned frame, m/s
    6-7    gyroscope roll and pitch rates, rad/s (base frame)
    8-19   foot positions in the base frame, FR FL RR RL x (x, y, z), from the joint encoders, m
    20-23  foot contacts (1 = contact)
    24-27  gait phases in [-1, 1) (stance phase, or swing phase - 1)
    28-47  previous action (normalised)
Everything the policy sees comes from the noisy sensors and the estimators, never ground truth.

Episodes end (`terminated`) with `info["termination_reason"]` one of TERMINATION_REASONS, or a
task reason; they are truncated at `time_limit_s` with reason "time_limit".
- "fell": base less than 0.15 m above the ground under it (the scene's height at the base x, y;
  over a gap, the last finite one);
- "roll" |roll| > 0.3 rad; "pitch" |pitch| > 1 rad;
- "invalid_joints": a knee bent backwards past straight;
- "body_contact": any link other than a lower leg or toe touches the world;
- "qp_failure": the MPC QP failed; "non_finite_state": the simulation blew up. In both cases the
  failing command never reaches the simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import gymnasium
import numpy as np
from gymnasium import spaces

from piars.envs.control.controller import (
    ACTION_DIM,
    ACTION_NAMES,
    ControllerConfig,
    LocomotionController,
    decode_action,
)
from piars.envs.kernels import install_notice
from piars.envs.physics import DEFAULT_ENGINE, check_engine, make_world
from piars.envs.physics.settings import PhysicsSettings, whole_steps
from piars.envs.randomization import DynamicsRandomization
from piars.envs.rendering import (
    CameraView,
    compose_frame,
    depth_inset,
    draw_markers,
    task_markers,
    video_view,
)
from piars.envs.robot import kinematics
from piars.envs.robot.laikago import Laikago, SensorNoise
from piars.envs.robot.motor import MotorParams
from piars.envs.scene import Scene
from piars.envs.task_interface import RobotState, Task
from piars.errors import ConfigError

PROPRIO_DIM = 48
TERMINATION_REASONS = ("fell", "roll", "pitch", "invalid_joints", "body_contact", "qp_failure",
                       "non_finite_state", "time_limit")
MIN_COM_HEIGHT_M = 0.15
MAX_ROLL_RAD = 0.3
MAX_PITCH_RAD = 1.0


@dataclass(frozen=True)
class LocomotionEnvConfig:
    physics: PhysicsSettings = field(default_factory=PhysicsSettings)
    motor: MotorParams = field(default_factory=MotorParams)
    sensor_noise: SensorNoise = field(default_factory=SensorNoise)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    randomization: DynamicsRandomization | None = field(default_factory=DynamicsRandomization)
    policy_dt_s: float = 0.05
    time_limit_s: float = 20.0
    settle_s: float = 0.3
    lores_visuals: bool = True
    # 1 (default): every reset is a fresh world with the robot loaded again, and a seed
    # reproduces an episode bit for bit. N > 1 (PyBullet; MuJoCo always builds afresh, which
    # is cheap): keep the robot's body for N - 1 resets and clear only the scene's bodies; a
    # reset then costs 0.14 s instead of 0.4-0.7 s (loaded machine), but Bullet's carried-over
    # solver caches make a seed's episode differ by ~1e-4 in the observations after 1 s.
    full_reset_every: int = 1
    render_width_px: int = 480
    render_height_px: int = 360

    def __post_init__(self) -> None:
        if not self.policy_dt_s > 0:
            raise ConfigError(f"policy_dt_s must be > 0, got {self.policy_dt_s}")
        if self.physics.time_step_s is not None:  # else checked once the engine fills it in
            if whole_steps(self.policy_dt_s, self.physics.time_step_s) is None:
                raise ConfigError(f"policy_dt_s must be a positive multiple of the physics time "
                                  f"step {self.physics.time_step_s}, got {self.policy_dt_s}")
        if not self.time_limit_s > 0:
            raise ConfigError(f"time_limit_s must be > 0, got {self.time_limit_s}")
        if self.full_reset_every < 1:
            raise ConfigError(f"full_reset_every must be >= 1, got {self.full_reset_every}")
        if not 0 <= self.settle_s <= 5:
            raise ConfigError(f"settle_s must be in [0, 5], got {self.settle_s}")

    def for_engine(self, engine: str) -> LocomotionEnvConfig:
        """This config with the engine's physics time step filled in (and checked)."""
        physics = self.physics.for_engine(engine)
        return self if physics is self.physics else replace(self, physics=physics)

    @property
    def physics_steps_per_policy_step(self) -> int:
        if self.physics.time_step_s is None:
            raise ConfigError("physics.time_step_s is the engine's: call for_engine(engine) first")
        return whole_steps(self.policy_dt_s, self.physics.time_step_s)


class LocomotionEnv(gymnasium.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, scene: Scene, task: Task, cameras=(), config: LocomotionEnvConfig | None
                 = None, render_mode: str | None = None, strict_actions: bool = False,
                 engine: str = DEFAULT_ENGINE, camera_layout: str | None = None) -> None:
        self.engine = check_engine(engine)
        install_notice()  # the first reset after installing compiles: say so, in one line
        # The name of the cameras' placement (`piars.envs.sensors.cameras.CAMERA_LAYOUTS`), or
        # None without cameras: what a policy's observations depend on beyond their shapes.
        self.camera_layout = camera_layout if cameras else None
        self.scene = scene
        self.task = task
        self.cameras = tuple(cameras)
        self._last_depth: dict[str, np.ndarray] = {}
        self.config = (config if config is not None else LocomotionEnvConfig()).for_engine(
            self.engine)
        if render_mode == "human":
            raise ConfigError(f"render_mode='human' is not available: piars simulates headless "
                              f"(engine={self.engine!r} renders offscreen, no window); use "
                              f"render_mode='rgb_array' and show env.render()'s frames (e.g. "
                              f"gymnasium.wrappers.HumanRendering)")
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.strict_actions = bool(strict_actions)
        self.metadata = dict(self.metadata, render_fps=int(round(1.0 / self.config.policy_dt_s)))
        self.action_space = spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        obs = {"proprio": spaces.Box(-np.inf, np.inf, (PROPRIO_DIM,), np.float32)}
        for cam in self.cameras:
            far = float(getattr(getattr(cam, "config", None), "far_m", np.inf))
            obs[cam.name] = spaces.Box(0.0, far, tuple(cam.output_shape), np.float32)
        obs.update(task.extra_observation_space())
        self.observation_space = spaces.Dict(obs)
        self.world = make_world(self.engine, self.config.physics, self.config.lores_visuals)
        self._closed = False
        self.robot: Laikago | None = None
        self.controller: LocomotionController | None = None
        self.dynamics = None
        self._state: RobotState | None = None
        self._last_obs: dict | None = None
        self._previous_action = np.zeros(ACTION_DIM)
        self._proprio = np.zeros(PROPRIO_DIM, dtype=np.float32)
        self._ground_height_m = 0.0
        self._resets_since_full = 0

    # ------------------------------------------------------------------ reset
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._check_open()
        super().reset(seed=seed)
        rng = self.np_random
        cfg = self.config
        world = self.world
        reuse = self.robot is not None and self._resets_since_full < cfg.full_reset_every - 1
        self._resets_since_full = self._resets_since_full + 1 if reuse else 0
        world.reset(keep_robot=reuse)
        spawn = self.scene.build(world, rng)
        randomization = cfg.randomization or DynamicsRandomization.off()
        sample = randomization.sample(rng)
        self.dynamics = sample
        motor = MotorParams(cfg.motor.swing_kp, cfg.motor.kd_per_leg, cfg.motor.torque_limit_nm,
                            min(0.05, cfg.motor.latency_s + sample.latency_s))
        robot = Laikago(world, cfg.physics, motor,
                        cfg.sensor_noise.scaled(sample.sensor_noise_scale))
        robot.load(np.asarray(spawn.position_world, dtype=float), float(spawn.yaw_rad))
        world.finalize()
        robot.set_mass_scale(sample.base_mass_scale, sample.leg_mass_scale, sample.inertia_scale)
        robot.set_foot_friction(sample.foot_friction * cfg.physics.foot_friction)
        robot.set_motor_model(sample.motor_strength, sample.motor_gain_scale)
        robot.settle(cfg.settle_s)
        self.robot = robot
        self.controller = LocomotionController(robot, cfg.controller, cfg.physics.time_step_s)
        self._ground_height_m = self._ground_under(robot.base_position_world, 0.0)
        self._start_xy = robot.base_position_world[:2].copy()
        self._previous_action = np.zeros(ACTION_DIM)
        self._time_s = 0.0
        self._physics_steps = 0
        self._state = self._robot_state()
        self.task.reset(self._state, self.scene, rng)
        for cam in self.cameras:
            cam.reset()
        # One controller update fills the estimator-based observation before the first action.
        self.controller.set_action(self._previous_action)
        robot.read_state()
        self.controller.update(rng)
        obs = self._observation(rng)
        self._last_obs = obs
        return obs, self._info(False)

    # ------------------------------------------------------------------- step
    def step(self, action):
        self._check_open()
        if self.controller is None:
            raise RuntimeError("call reset() before step()")
        action = self._checked_action(action)
        ctrl = self.controller
        robot = self.robot
        ctrl.set_action(action)
        reason, steps_done = self._run_physics(self.config.physics_steps_per_policy_step)
        dt = self.config.physics.time_step_s
        self._previous_action = action.copy()
        prev = self._state
        rng = self.np_random
        if reason == "non_finite_state":
            obs = self._last_obs
            reward = 0.0
        else:
            robot.read_state()
            if not robot.state_is_finite():
                reason = "non_finite_state"
                obs, reward = self._last_obs, 0.0
            else:
                self._ground_height_m = self._ground_under(robot.base_position_world,
                                                           self._ground_height_m)
                self._state = self._robot_state()
                if reason is None:
                    reason = self._check_termination()
                if reason is None:
                    reason = self.task.terminated(self._state)
                elapsed = max(steps_done, 1) * dt
                reward = float(self.task.reward(prev, self._state, elapsed))
                obs = self._observation(rng)
                self._last_obs = obs
        truncated = False
        if reason is None and self._time_s >= self.config.time_limit_s - 1e-9:
            truncated = True
            reason = "time_limit"
        terminated = reason is not None and not truncated
        info = self._info(reason is not None)
        if reason is not None:
            info["termination_reason"] = reason
            if reason == "qp_failure" and ctrl.failure:
                info["qp_status"] = ctrl.failure
        return obs, reward, terminated, truncated, info

    def _run_physics(self, steps: int) -> tuple[str | None, int]:
        """Runs ``steps`` physics steps: a controller update at every control tick (with the
        termination checks), the physics world holding its motor command in between. Returns
        the reason the episode must end (or None) and the steps done."""
        ctrl = self.controller
        robot = self.robot
        world = self.world
        rng = self.np_random
        dt = self.config.physics.time_step_s
        done = 0
        while done < steps:
            if ctrl.update_due:
                robot.read_state()
                if not robot.state_is_finite():
                    return "non_finite_state", done
                failure = ctrl.update(rng)
                if failure is not None:
                    return failure, done
                # Non-finite joint readings or commands are never sent to the simulator.
                if not world.set_motor_command(ctrl.motor_command):
                    return "non_finite_state", done
                reason = self._check_termination()
                if reason is not None:
                    return reason, done
            chunk = min(ctrl.steps_to_next_update, steps - done)
            advanced = world.advance(chunk)
            ctrl.advance_clock(advanced)
            done += advanced
            self._physics_steps += advanced
            self._time_s += advanced * dt
            self.scene.update(world, self._time_s)
            if advanced < chunk:
                return "non_finite_state", done
        return None, done

    # -------------------------------------------------------------- internals
    def _checked_action(self, action) -> np.ndarray:
        """The action as float64, clipped to [-1, 1]; NaN/inf (and, strict, out of bounds) raise."""
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (ACTION_DIM,):
            raise ValueError(f"action must have shape ({ACTION_DIM},) like action_space "
                             f"{self.action_space}, got {a.shape}")
        if self.strict_actions:
            decode_action(a)  # a ConfigError (ValueError) names the first entry out of bounds
        finite = np.isfinite(a)
        if not finite.all():  # (strict: decode_action raised already)
            i = int(np.flatnonzero(~finite)[0])
            raise ValueError(f"action[{i}] ({ACTION_NAMES[i]}) is {float(a[i])}: actions must be "
                             f"finite (action_space {self.action_space})")
        return np.clip(a, -1.0, 1.0)

    def _ground_under(self, position_world, previous: float) -> float:
        h = float(self.scene.ground_height_m(float(position_world[0]), float(position_world[1])))
        return h if math.isfinite(h) else previous

    def _check_termination(self) -> str | None:
        robot = self.robot
        if robot.body_contact:
            return "body_contact"
        if robot.invalid_joints():
            return "invalid_joints"
        if robot.base_position_world[2] - self._ground_height_m < MIN_COM_HEIGHT_M:
            return "fell"
        rot = robot.rot_world_from_base
        roll = math.atan2(rot[2, 1], rot[2, 2])
        pitch = -math.asin(max(-1.0, min(1.0, rot[2, 0])))
        if abs(roll) > MAX_ROLL_RAD:
            return "roll"
        if abs(pitch) > MAX_PITCH_RAD:
            return "pitch"
        return None

    def _robot_state(self) -> RobotState:
        r = self.robot
        rot = r.rot_world_from_base.copy()
        rpy = r.rpy()
        cy, sy = math.cos(rpy[2]), math.sin(rpy[2])
        rot_yaw_t = np.array([[cy, sy, 0.0], [-sy, cy, 0.0], [0.0, 0.0, 1.0]])
        feet_base = kinematics.foot_positions_base(r.joint_angles)
        return RobotState(
            time_s=self._time_s,
            base_position_world=r.base_position_world.copy(),
            base_quaternion_xyzw=r.base_quaternion_xyzw.copy(),
            rpy_rad=rpy,
            rot_world_from_base=rot,
            base_velocity_world=r.base_velocity_world.copy(),
            base_velocity_yaw=rot_yaw_t @ r.base_velocity_world,
            angular_velocity_world=r.base_angular_velocity_world.copy(),
            angular_velocity_base=rot.T @ r.base_angular_velocity_world,
            joint_angles_rad=r.joint_angles.copy(),
            foot_positions_base=feet_base,
            foot_positions_world=r.base_position_world + feet_base @ rot.T,
            foot_contacts=r.foot_contacts.copy(),
            ground_height_m=self._ground_height_m,
        )

    def _observation(self, rng) -> dict:
        ctrl = self.controller
        s = ctrl.sensors
        p = self._proprio
        p[0] = ctrl.com_height_m
        p[1:3] = s.rpy_rad[:2]
        p[3:6] = ctrl.velocity_yaw
        p[6:8] = s.gyro_base_radps[:2]
        p[8:20] = ctrl.foot_positions_base.reshape(12)
        p[20:24] = s.foot_contacts
        p[24:28] = ctrl.gait.phase_observation()
        p[28:48] = self._previous_action
        obs = {"proprio": p.copy()}
        r = self.robot
        for cam in self.cameras:
            obs[cam.name] = np.asarray(
                cam.observe(self.world, r.base_position_world, r.base_quaternion_xyzw, rng),
                dtype=np.float32)
            self._last_depth[cam.name] = obs[cam.name]  # what render() insets
        for key, value in self.task.extra_observation(self._state).items():
            obs[key] = np.asarray(value, dtype=np.float32)
        return obs

    def _info(self, done: bool) -> dict:
        state = self._state
        pos = state.base_position_world
        return {
            "base_position": pos.copy(),
            "distance_travelled_m": float(np.linalg.norm(pos[:2] - self._start_xy)),
            "success": bool(self.task.success(state)),
            # from the step count: the running sum that the scene and the time limit read
            # drifts in the last digits (2.9699999999999807 for 2.97 s)
            "time_s": round(self._physics_steps * self.config.physics.time_step_s, 9),
        }

    def robot_state(self) -> RobotState:
        """The ground-truth state at the end of the last step (for tests, oracles, videos)."""
        return self._state

    def video_view(self) -> CameraView:
        """The camera of this task's videos, as engine-neutral numbers (`video_view`)."""
        goal = getattr(self.task, "goal_xy_m", None)
        return video_view(self.robot.base_position_world, goal)

    def camera_image(self, view: CameraView, robot_mask: bool = False
                     ) -> tuple[np.ndarray, np.ndarray | None]:
        """The scene through ``view`` at the render size: RGB (H, W, 3) and, if asked, which
        pixels show the robot (H, W) bool. The one engine-specific call of the videos."""
        cfg = self.config
        w, h = cfg.render_width_px, cfg.render_height_px
        args = (np.asarray(view.eye_world), np.asarray(view.target_world),
                np.asarray(view.up_world), view.fov_deg, w, h)
        rgb = self.world.render_rgb(*args)
        mask = self.world.robot_pixel_mask(*args) if robot_mask else None
        return np.ascontiguousarray(rgb), mask

    def render(self):
        if self.render_mode is None:
            # as Gymnasium's own environments do: a None frame would otherwise pass unnoticed
            env_id = self.spec.id if self.spec is not None else type(self).__name__
            gymnasium.logger.warn(
                "You are calling render method without specifying any render mode. You can "
                f'specify the render_mode at initialization, e.g. gym.make("{env_id}", '
                'render_mode="rgb_array")')
            return None
        if self.robot is None:
            return None
        cfg = self.config
        view = self.video_view()
        rgb, _ = self.camera_image(view)
        clip_from_world = view.clip_from_world(cfg.render_width_px / cfg.render_height_px)
        draw_markers(rgb, clip_from_world,
                     task_markers(self.task, self.scene, self.robot.base_position_world))
        insets = [(name, depth_inset(image)) for name, image in self._last_depth.items()]
        return compose_frame(rgb, insets, None, None)

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("the environment is closed: make a new one with gymnasium.make")

    def close(self) -> None:
        if not self._closed:
            self.world.close()
            self._closed = True
        super().close()
