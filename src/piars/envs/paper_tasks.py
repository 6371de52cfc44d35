"""The paper's four visual-locomotion tasks and their sim-to-real variants: their task rules and
the factories of the registered environments (the interface every task follows is in
`piars.envs.task_interface`).

- Stone courses (uneven stepping stones, the easier variant, the four-stone course, quincuncial
  piles, moving platforms): :class:`CourseTask`, the forward reward of
  :class:`piars.envs.task_interface.ForwardTask`; success and the task reason "course_crossed"
  once the base passes the scene's finish line (onto the end platform or the last stone), or,
  where the scene names a ``finish_stone`` (the four-stone course), once all four feet stand on
  it.
- Indoor navigation: :class:`NavigationTask`, reward = progress in geodesic distance to the goal,
  d_{t-1} - d_t (metres per policy step); "goal_reached" within 0.5 m of the goal (straight-line
  distance of the base), which is also the success flag. Extra observation "goal": the goal
  relative to the base in the yaw-aligned frame (x ahead, y left), metres.

The ``make_*`` factories build the registered environments: scene + task + the two depth cameras
(:func:`piars.envs.sensors.cameras.default_cameras`; 3-frame stacks on moving platforms, the front
camera pitched up for navigation). ``camera_layout`` names the placement of the cameras on the
locomotion tasks (`piars.envs.sensors.cameras.CAMERA_LAYOUTS`): each registered version of a task
fixes one (``-v1``: "under60", ``-v0``: "front45"), and the env keeps its name in
``env.camera_layout``.
"""

from __future__ import annotations

import math
from dataclasses import replace

import gymnasium
import numpy as np

from piars.envs.locomotion_env import LocomotionEnv, LocomotionEnvConfig
from piars.envs.physics import DEFAULT_ENGINE
from piars.envs.randomization import DynamicsRandomization
from piars.envs.scene import Scene
from piars.envs.sensors.cameras import (
    DEFAULT_CAMERA_LAYOUT,
    DepthCamera,
    camera_layout,
    default_cameras,
)
from piars.envs.task_interface import ForwardTask, RobotState
from piars.envs.terrains.indoor_navigation import (
    INDOOR_NAVIGATION,
    IndoorNavigationConfig,
    IndoorNavigationScene,
)
from piars.envs.terrains.layout import Box
from piars.envs.terrains.moving_platforms import (
    MOVING_PLATFORMS,
    MovingPlatformsConfig,
    MovingPlatformsScene,
)
from piars.envs.terrains.quincuncial_piles import (
    QUINCUNCIAL_PILES,
    QuincuncialPilesConfig,
    QuincuncialPilesScene,
)
from piars.envs.terrains.stepping_stones import (
    EASY_STEPPING_STONES,
    FOUR_STONE_COURSE,
    UNEVEN_STEPPING_STONES,
    SteppingStonesConfig,
    SteppingStonesScene,
)
from piars.errors import ConfigError

TASK_REASONS = ("course_crossed", "goal_reached")


# A toe centre counts as on a stone's top when it is over the top face and no lower than this
# below it (the toe sphere's centre sits about 2 cm above the surface it stands on).
_ON_TOP_TOLERANCE_M = 0.01


def on_box_top(box: Box, point_world: np.ndarray) -> bool:
    """Whether a toe centre lies over ``box``'s top face and not below it."""
    c, s = math.cos(box.yaw_rad), math.sin(box.yaw_rad)
    dx = float(point_world[0]) - box.centre_world_m[0]
    dy = float(point_world[1]) - box.centre_world_m[1]
    local_x, local_y = c * dx + s * dy, -s * dx + c * dy
    return (abs(local_x) <= box.half_extents_m[0] and abs(local_y) <= box.half_extents_m[1]
            and float(point_world[2]) >= box.top_m - _ON_TOP_TOLERANCE_M)


class CourseTask(ForwardTask):
    """Forward walking over a course whose scene has a finish line (``scene.finish_x_m``).

    If the scene has a ``finish_stone`` (the four-stone course), the course is crossed once all
    four feet stand on it instead: every foot in contact is on its top and every foot in swing
    last touched down on it (in a trot two feet are in the air at almost every instant).
    """

    def __init__(self, max_speed_mps: float = 0.375, yaw_weight: float = 0.1) -> None:
        super().__init__(max_speed_mps=max_speed_mps, yaw_weight=yaw_weight)
        self.finish_x_m = math.inf
        self.finish_stone: Box | None = None
        self._feet_on_finish = np.zeros(4, dtype=bool)
        self._crossed = False

    def reset(self, env_state: RobotState, scene: Scene, rng: np.random.Generator) -> None:
        super().reset(env_state, scene, rng)
        finish = getattr(scene, "finish_x_m", None)
        if finish is None:
            raise ConfigError("CourseTask: the scene must have a finish_x_m (a stone course)")
        self.finish_x_m = float(finish)
        self.finish_stone = getattr(scene, "finish_stone", None)
        self._feet_on_finish[:] = False
        self._crossed = False

    def _reached_finish(self, now: RobotState) -> bool:
        if self.finish_stone is None:
            return float(now.base_position_world[0]) >= self.finish_x_m
        for leg in np.flatnonzero(now.foot_contacts):
            self._feet_on_finish[leg] = on_box_top(self.finish_stone,
                                                   now.foot_positions_world[leg])
        return bool(self._feet_on_finish.all())

    def terminated(self, now: RobotState) -> str | None:
        if self._reached_finish(now):
            self._crossed = True
            return "course_crossed"
        return None

    def success(self, now: RobotState) -> bool:
        if self.finish_stone is None:
            return self._crossed or float(now.base_position_world[0]) >= self.finish_x_m
        return self._crossed


class NavigationTask:
    """Reach a goal on the indoor floor; rewards progress along the geodesic distance."""

    def __init__(self, goal_radius_m: float = 0.5) -> None:
        if not goal_radius_m > 0.0:
            raise ConfigError(f"NavigationTask.goal_radius_m: must be > 0, got {goal_radius_m}")
        self.goal_radius_m = goal_radius_m
        self._scene: IndoorNavigationScene | None = None
        self.goal_xy_m = np.zeros(2)
        self._reached = False

    def reset(self, env_state: RobotState, scene: Scene, rng: np.random.Generator) -> None:
        if not isinstance(scene, IndoorNavigationScene):
            raise ConfigError("NavigationTask: the scene must be an IndoorNavigationScene")
        self._scene = scene
        self.goal_xy_m = np.asarray(scene.goal_xy_m, dtype=np.float64)
        self._reached = False

    def geodesic_distance_m(self, state: RobotState) -> float:
        p = state.base_position_world
        return self._scene.geodesic_distance_m(float(p[0]), float(p[1]))

    def goal_distance_m(self, state: RobotState) -> float:
        return float(np.hypot(*(self.goal_xy_m - state.base_position_world[:2])))

    def reward(self, prev: RobotState, now: RobotState, dt_s: float) -> float:
        return self.geodesic_distance_m(prev) - self.geodesic_distance_m(now)

    def terminated(self, now: RobotState) -> str | None:
        if self.goal_distance_m(now) <= self.goal_radius_m:
            self._reached = True
            return "goal_reached"
        return None

    def success(self, now: RobotState) -> bool:
        return self._reached or self.goal_distance_m(now) <= self.goal_radius_m

    def extra_observation(self, now: RobotState) -> dict[str, np.ndarray]:
        d = self.goal_xy_m - now.base_position_world[:2]
        c, s = math.cos(now.yaw_rad), math.sin(now.yaw_rad)
        return {"goal": np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]], dtype=np.float32)}

    def extra_observation_space(self) -> dict[str, gymnasium.spaces.Box]:
        return {"goal": gymnasium.spaces.Box(-np.inf, np.inf, (2,), np.float32)}


# ----------------------------------------------------------------------------------- factories
def _config(time_limit_s: float, randomize_dynamics: bool,
            config: LocomotionEnvConfig | None) -> LocomotionEnvConfig:
    cfg = config if config is not None else LocomotionEnvConfig()
    return replace(cfg, time_limit_s=time_limit_s,
                   randomization=cfg.randomization if randomize_dynamics
                   else DynamicsRandomization.off())


def _cameras(cameras: bool | tuple[DepthCamera, ...], layout: str, navigation: bool = False,
             frame_stack: int = 1) -> tuple[DepthCamera, ...]:
    camera_layout(layout)  # a bad name is refused even without cameras
    if cameras is True:
        return default_cameras(navigation=navigation, frame_stack=frame_stack, layout=layout)
    if cameras is False:
        return ()
    return tuple(cameras)


def _layout_name(cameras: bool | tuple[DepthCamera, ...], layout: str) -> str | None:
    """The env's ``camera_layout``: the layout's name for the default cameras, "custom" for
    cameras passed in, None without cameras."""
    if cameras is True:
        return layout
    return "custom" if cameras else None


def _stones(terrain: SteppingStonesConfig, time_limit_s: float, randomize_dynamics: bool,
            render_mode: str | None, config: LocomotionEnvConfig | None,
            cameras: bool | tuple[DepthCamera, ...], strict_actions: bool,
            engine: str, layout: str) -> LocomotionEnv:
    return LocomotionEnv(SteppingStonesScene(terrain), CourseTask(),
                         cameras=_cameras(cameras, layout),
                         config=_config(time_limit_s, randomize_dynamics, config),
                         render_mode=render_mode, strict_actions=strict_actions,
                         engine=engine, camera_layout=_layout_name(cameras, layout))


def make_uneven_stepping_stones(time_limit_s: float = 40.0, randomize_dynamics: bool = True,
                                render_mode: str | None = None,
                                config: LocomotionEnvConfig | None = None,
                                terrain: SteppingStonesConfig = UNEVEN_STEPPING_STONES,
                                cameras: bool | tuple[DepthCamera, ...] = True,
                                strict_actions: bool = False,
                                engine: str = DEFAULT_ENGINE,
                                camera_layout: str = DEFAULT_CAMERA_LAYOUT) -> LocomotionEnv:
    """`piars/UnevenSteppingStones-v1`: 12 stones, neighbour height offsets U[0.13, 0.2] m."""
    return _stones(terrain, time_limit_s, randomize_dynamics, render_mode, config, cameras,
                   strict_actions, engine, camera_layout)


def make_easy_stepping_stones(time_limit_s: float = 40.0, randomize_dynamics: bool = True,
                              render_mode: str | None = None,
                              config: LocomotionEnvConfig | None = None,
                              terrain: SteppingStonesConfig = EASY_STEPPING_STONES,
                              cameras: bool | tuple[DepthCamera, ...] = True,
                              strict_actions: bool = False,
                              engine: str = DEFAULT_ENGINE,
                              camera_layout: str = DEFAULT_CAMERA_LAYOUT) -> LocomotionEnv:
    """`piars/EasySteppingStones-v1`: the sim-to-real training course, offsets U[0.13, 0.16] m."""
    return _stones(terrain, time_limit_s, randomize_dynamics, render_mode, config, cameras,
                   strict_actions, engine, camera_layout)


def make_four_stone_course(time_limit_s: float = 15.0, randomize_dynamics: bool = True,
                           render_mode: str | None = None,
                           config: LocomotionEnvConfig | None = None,
                           terrain: SteppingStonesConfig = FOUR_STONE_COURSE,
                           cameras: bool | tuple[DepthCamera, ...] = True,
                           strict_actions: bool = False,
                           engine: str = DEFAULT_ENGINE,
                           camera_layout: str = DEFAULT_CAMERA_LAYOUT) -> LocomotionEnv:
    """`piars/FourStoneCourse-v1`: the physical course, four stones, gaps U[0.12, 0.18] m."""
    return _stones(terrain, time_limit_s, randomize_dynamics, render_mode, config, cameras,
                   strict_actions, engine, camera_layout)


def make_quincuncial_piles(time_limit_s: float = 25.0, randomize_dynamics: bool = True,
                           render_mode: str | None = None,
                           config: LocomotionEnvConfig | None = None,
                           terrain: QuincuncialPilesConfig = QUINCUNCIAL_PILES,
                           cameras: bool | tuple[DepthCamera, ...] = True,
                           strict_actions: bool = False,
                           engine: str = DEFAULT_ENGINE,
                           camera_layout: str = DEFAULT_CAMERA_LAYOUT) -> LocomotionEnv:
    """`piars/QuincuncialPiles-v1`: a 4 m field of 0.15 m piles on a rotated quincunx."""
    return LocomotionEnv(QuincuncialPilesScene(terrain), CourseTask(),
                         cameras=_cameras(cameras, camera_layout),
                         config=_config(time_limit_s, randomize_dynamics, config),
                         render_mode=render_mode, strict_actions=strict_actions,
                         engine=engine, camera_layout=_layout_name(cameras, camera_layout))


def make_moving_platforms(time_limit_s: float = 40.0, randomize_dynamics: bool = True,
                          render_mode: str | None = None,
                          config: LocomotionEnvConfig | None = None,
                          terrain: MovingPlatformsConfig = MOVING_PLATFORMS,
                          cameras: bool | tuple[DepthCamera, ...] = True,
                          strict_actions: bool = False,
                          engine: str = DEFAULT_ENGINE,
                          camera_layout: str = DEFAULT_CAMERA_LAYOUT) -> LocomotionEnv:
    """`piars/MovingPlatforms-v1`: 10 oscillating stones, 3-frame depth stacks."""
    return LocomotionEnv(MovingPlatformsScene(terrain), CourseTask(),
                         cameras=_cameras(cameras, camera_layout, frame_stack=3),
                         config=_config(time_limit_s, randomize_dynamics, config),
                         render_mode=render_mode, strict_actions=strict_actions,
                         engine=engine, camera_layout=_layout_name(cameras, camera_layout))


def make_indoor_navigation(time_limit_s: float = 60.0, randomize_dynamics: bool = True,
                           render_mode: str | None = None,
                           config: LocomotionEnvConfig | None = None,
                           terrain: IndoorNavigationConfig = INDOOR_NAVIGATION,
                           cameras: bool | tuple[DepthCamera, ...] = True,
                           strict_actions: bool = False,
                           engine: str = DEFAULT_ENGINE,
                           camera_layout: str = DEFAULT_CAMERA_LAYOUT) -> LocomotionEnv:
    """`piars/IndoorNavigation-v0`: reach a goal 3-10 m (geodesic) away on a generated floor."""
    return LocomotionEnv(IndoorNavigationScene(terrain),
                         NavigationTask(goal_radius_m=terrain.goal_radius_m),
                         cameras=_cameras(cameras, DEFAULT_CAMERA_LAYOUT, navigation=True),
                         config=_config(time_limit_s, randomize_dynamics, config),
                         render_mode=render_mode, strict_actions=strict_actions,
                         engine=engine,
                         camera_layout="navigation" if cameras is True else
                         _layout_name(cameras, "navigation"))
