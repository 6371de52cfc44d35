"""A scripted oracle for the stone courses: it reads the true terrain and picks safe footholds.

The stone courses' solvability check and a reference line for learning curves;
:class:`SensorLimitedOracle` is the same planner limited to what the cameras see now. Neither is
a policy the robot could run (they read ground truth: the base pose and velocity, the gait clock
and the scene's ``ground_height_m``), and they are not tuned to be optimal.

Per policy step:
1. plan a cruise speed (from ``speeds_mps``, nearest the preferred one) at which every landing
   of every leg over the next ``plan_horizon_s`` has a safe spot within the foothold range; a
   gap wider than that range can only be crossed with the right timing, so the speed sets it;
2. turn the speed, and a drift back to the course's centre line, into the foothold offset the
   controller's inverse-Raibert rule needs;
3. for the legs lifting off during the step (a trot pair), predict the base position at
   touchdown and pick the x offsets nearest that offset whose toe point and margin lie on one
   surface, keeping the pair's mean offset, which sets the controller's target speed;
4. lift the swing and adjust the landing height towards a higher or lower surface;
5. turn the base back to yaw 0 with the twist command.
On a course that ends on a ``finish_stone`` (crossed once all four feet stand on it), the
cruise speed falls off near the stone so that the robot stops with its feet centred on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from piars.envs.control.controller import (
    ACTION_DIM,
    ACTION_HIGH,
    ACTION_LOW,
    NOMINAL_FOOTHOLDS_XY,
)
from piars.envs.terrain_view import (
    DepthFrame,
    DepthImageTerrain,
    Terrain,
    TrueTerrain,
    VisibleTerrain,
    policy_image_frame,
)
from piars.errors import ConfigError

_MID = 0.5 * (ACTION_LOW + ACTION_HIGH)
_HALF = 0.5 * (ACTION_HIGH - ACTION_LOW)
# A pixel of the policy's image nearer by this with the robot rendered than without shows
# (part of) the robot.
ROBOT_PIXEL_DEPTH_M = 0.01


@dataclass(frozen=True)
class OracleParams:
    cruise_speed_mps: float = 0.35
    # Of the toe centre from an edge: the toe is a 3 cm sphere, so a centre just inside the edge
    # still stands; larger margins make the gaps wider than the foothold range (0.15 m).
    safety_margin_m: float = 0.005
    centre_gain_per_s: float = 0.5  # lateral speed per metre off the centre line
    yaw_gain_per_s: float = 1.5
    search_step_m: float = 0.005
    desired_velocity_weight: float = 0.5
    speed_keeping_weight: float = 6.0  # on the pair's mean offset against each leg's own
    # Speed planning: candidate cruise speeds and how far ahead landings are checked.
    speeds_mps: tuple[float, ...] = (0.25, 0.3, 0.35, 0.4, 0.45)
    plan_horizon_s: float = 2.0
    profile_step_m: float = 0.005
    # Stopping on a finish stone: speed per metre from the stopping point, and the slowest
    # backwards speed when the robot has overshot it.
    stop_gain_per_s: float = 1.5
    max_reverse_speed_mps: float = 0.1

    def __post_init__(self) -> None:
        if not 0.0 < self.cruise_speed_mps <= 1.0:
            raise ConfigError(f"OracleParams.cruise_speed_mps: must be in (0, 1], got "
                              f"{self.cruise_speed_mps}")
        if not self.safety_margin_m >= 0.0 or not self.search_step_m > 0.0:
            raise ConfigError("OracleParams.safety_margin_m/search_step_m: must be >= 0 / > 0")


def normalise(command: np.ndarray) -> np.ndarray:
    """Physical command (20,) -> normalised action in [-1, 1]."""
    return np.clip((np.asarray(command, dtype=np.float64) - _MID) / _HALF, -1.0, 1.0)


class SteppingStoneOracle:
    """``act(env)`` -> the 20-d normalised action for the env's current state."""

    def __init__(self, params: OracleParams | None = None) -> None:
        self.params = params if params is not None else OracleParams()
        p = self.params
        self._x_offsets = np.arange(ACTION_LOW[0], ACTION_HIGH[0] + 1e-9, p.search_step_m)
        m = p.safety_margin_m
        self._profile_layout = None
        # the legs that lift off during the policy step of the latest `act` (they read its
        # foothold and swing height; the others do not)
        self.lifting_legs = np.zeros(4, dtype=bool)
        self._profile_x = np.zeros(0)
        self._profile_safe = np.zeros(0, dtype=bool)
        self._probes = np.array([[0, 0], [m, 0], [-m, 0], [0, m], [0, -m], [m, m], [m, -m],
                                 [-m, m], [-m, -m]], dtype=np.float64)

    def _terrain(self, env, stance_height_m: float) -> Terrain:
        """What the planner may know of the ground this step: here all of it."""
        return TrueTerrain(env.unwrapped.scene)

    def act(self, env) -> np.ndarray:
        base_env = env.unwrapped
        state = base_env.robot_state()
        scene = base_env.scene
        gait = base_env.controller.gait
        p = self.params
        # The stance feet stand on known ground (their heights follow from the kinematics).
        feet_world = state.foot_positions_world
        contact = state.foot_contacts
        stance_height = (np.mean([scene.ground_height_m(*f[:2]) for f in feet_world[contact]])
                         if contact.any() else state.ground_height_m)
        if not math.isfinite(stance_height):
            stance_height = state.ground_height_m
        terrain = self._terrain(env, float(stance_height))
        yaw = state.yaw_rad
        c, s = math.cos(yaw), math.sin(yaw)
        rot = np.array([[c, -s], [s, c]])
        position = state.base_position_world[:2]
        velocity_world = state.base_velocity_world[:2]
        velocity_yaw = rot.T @ velocity_world
        # The base accelerates towards the controller's target velocity over a swing: predict
        # with the mean of the two.
        desired_world = rot @ np.asarray(base_env.controller.desired_velocity_xy, dtype=float)
        predicted_world = (1.0 - p.desired_velocity_weight) * velocity_world + (
            p.desired_velocity_weight * desired_world)
        t_swing = gait.swing_duration_s
        t_stance = gait.stance_duration_s
        cycle = t_swing + t_stance
        offsets_s = np.asarray(gait.params.initial_phases) * cycle
        in_cycle = np.mod(gait.time_s + offsets_s, cycle)
        t_lift = np.where(in_cycle < t_stance, t_stance - in_cycle, cycle - in_cycle + t_stance)
        # Desired yaw-frame velocity: a cruise speed at which no upcoming landing is forced
        # into a gap, and a drift back to the centre line y = 0.
        cruise = self._plan_speed(terrain, position[0], t_lift, t_swing, cycle)
        stone = getattr(scene, "finish_stone", None)
        if stone is not None:
            # Stop with the middle of the four nominal footholds over the stone's centre.
            stop_x = stone.centre_world_m[0] - float(NOMINAL_FOOTHOLDS_XY[:, 0].mean())
            cruise = float(np.clip(p.stop_gain_per_s * (stop_x - position[0]),
                                   -p.max_reverse_speed_mps, cruise))
        v_lateral_world = -p.centre_gain_per_s * position[1]
        v_goal = rot.T @ np.array([cruise, v_lateral_world])
        gain = np.array([0.25, 0.1])  # the controller's inverse-Raibert gains
        wanted = gain * (v_goal - velocity_yaw) + 0.5 * t_swing * velocity_yaw
        wanted = np.clip(wanted, ACTION_LOW[:2], ACTION_HIGH[:2])
        command = _MID.copy()
        command[[0, 3, 6, 9]] = wanted[0]
        command[[1, 4, 7, 10]] = wanted[1]
        # Only legs lifting off during the coming policy step take this command; the legs of a
        # trot pair lift together and are chosen jointly (see _choose_group).
        soon = np.flatnonzero(t_lift <= base_env.config.policy_dt_s + 1e-3)
        # which legs take this step's command (what a student learning from it weighs most)
        self.lifting_legs[:] = False
        self.lifting_legs[soon] = True
        for group in _groups(soon, t_lift):
            base_at_landing = position + predicted_world * (t_lift[group[0]] + t_swing)
            offsets_x, surfaces = self._choose_group(terrain, rot, base_at_landing, group,
                                                     wanted)
            for leg, offset_x, surface in zip(group, offsets_x, surfaces, strict=True):
                command[3 * leg] = offset_x
                rise = surface - stance_height if math.isfinite(surface) else 0.0
                command[3 * leg + 2] = float(np.clip(rise, ACTION_LOW[2], ACTION_HIGH[2]))
                command[12 + leg] = ACTION_HIGH[12] if rise > 0.02 else _MID[12]
        command[19] = float(np.clip(-p.yaw_gain_per_s * yaw, ACTION_LOW[19], ACTION_HIGH[19]))
        action = normalise(command)
        assert action.shape == (ACTION_DIM,)
        return action

    def _profile(self, terrain: Terrain, x_now: float) -> tuple[np.ndarray, np.ndarray]:
        """Safe landing points along the course centre line: over the whole course, cached per
        terrain, where the terrain is fixed; from 1 m behind to 3 m ahead, every step, where it
        is what the cameras see now."""
        layout = terrain.layout
        if terrain.fixed and layout is not None and layout is self._profile_layout:
            return self._profile_x, self._profile_safe
        if terrain.fixed:
            finish = getattr(terrain, "finish_x_m", None) or 10.0
            xs = np.arange(-1.0, finish + 3.0, self.params.profile_step_m)
        else:
            step = self.params.profile_step_m
            start = step * math.floor((x_now - 1.0) / step)
            xs = start + step * np.arange(int(round(4.0 / step)))
        m = self.params.safety_margin_m
        probes_x = (xs[:, None] + np.array([-m, 0.0, m])[None, :]).ravel()
        heights = terrain.heights_m(probes_x, np.zeros_like(probes_x)).reshape(xs.size, 3)
        finite = np.isfinite(heights).all(axis=1)
        spread = np.ptp(np.where(np.isfinite(heights), heights, 0.0), axis=1)
        safe = finite & (spread < 1e-3)
        if terrain.fixed:
            self._profile_layout, self._profile_x, self._profile_safe = layout, xs, safe
        return xs, safe

    def _plan_speed(self, terrain: Terrain, x_now: float, t_lift: np.ndarray, t_swing: float,
                    cycle: float) -> float:
        """The cruise speed nearest the preferred one whose landings all have a safe point in
        reach (the action's foothold range), checked over the planning horizon; the earliest
        forced landing counts most."""
        p = self.params
        xs, safe = self._profile(terrain, x_now)
        # Prefix sums give the number of safe points in any window in O(1).
        cum = np.concatenate([[0], np.cumsum(safe)])
        step = p.profile_step_m
        need = max(int(0.02 / step), 1)  # at least 2 cm of safe landing in reach
        best, best_cost = p.cruise_speed_mps, math.inf
        for v in p.speeds_mps:
            cost = abs(v - p.cruise_speed_mps)
            for leg in range(4):
                t = t_lift[leg] + t_swing
                while t < p.plan_horizon_s:
                    centre = x_now + v * t + NOMINAL_FOOTHOLDS_XY[leg, 0]
                    lo = int(np.clip((centre + ACTION_LOW[0] - xs[0]) / step, 0, xs.size))
                    hi = int(np.clip((centre + ACTION_HIGH[0] - xs[0]) / step, 0, xs.size))
                    if cum[hi] - cum[lo] < need:
                        cost += 10.0 * (p.plan_horizon_s - t + 0.1)
                    t += cycle
            if cost < best_cost:
                best, best_cost = v, cost
        return best

    def _safe_surfaces(self, terrain: Terrain, rot, base_xy, leg: int, offset_y: float
                       ) -> np.ndarray:
        """Surface height (or -inf) for every candidate x offset of one leg: the height of the
        toe point where it and its margin probes lie on one surface (within 1 mm)."""
        nominal = NOMINAL_FOOTHOLDS_XY[leg]
        toes = np.array([base_xy + rot @ (nominal + (ox, offset_y)) for ox in self._x_offsets])
        x = (toes[:, 0:1] + self._probes[None, :, 0]).ravel()
        y = (toes[:, 1:2] + self._probes[None, :, 1]).ravel()
        heights = terrain.heights_m(x, y).reshape(toes.shape[0], self._probes.shape[0])
        finite = np.isfinite(heights).all(axis=1)
        spread = np.ptp(np.where(finite[:, None], heights, 0.0), axis=1)
        one_surface = finite & (spread <= 1e-3)
        return np.where(one_surface, heights[:, 0], -math.inf)

    def _choose_group(self, terrain: Terrain, rot, base_xy, group, wanted) -> tuple[list, list]:
        """x offsets for legs that lift off together: all safe if possible, each near ``wanted``,
        and their mean near ``wanted`` too, because the controller sets the base velocity from
        the mean foothold offset of the swinging legs (a lopsided choice changes the speed and
        spoils the landing prediction)."""
        xs = self._x_offsets
        surfaces = [self._safe_surfaces(terrain, rot, base_xy, leg, wanted[1]) for leg in group]
        costs = []
        for surface in surfaces:
            safe = np.isfinite(surface)
            # Unsafe offsets are allowed only as a last resort.
            costs.append(np.abs(xs - wanted[0]) + np.where(safe, 0.0, 10.0))
        if len(group) == 1:
            i = int(np.argmin(costs[0]))
            return [float(xs[i])], [float(surfaces[0][i])]
        total = (costs[0][:, None] + costs[1][None, :]
                 + self.params.speed_keeping_weight
                 * np.abs(0.5 * (xs[:, None] + xs[None, :]) - wanted[0]))
        i, j = np.unravel_index(int(np.argmin(total)), total.shape)
        chosen = [(int(i), 0), (int(j), 1)]
        return ([float(xs[k]) for k, _ in chosen],
                [float(surfaces[n][k]) for k, n in chosen])


class SensorLimitedOracle(SteppingStoneOracle):
    """The oracle's planner restricted, at every policy step, to what the depth cameras see now.

    The terrain it plans on (`piars.envs.terrain_view.VisibleTerrain`) is the true ground where
    a ray of the current frame of some camera reaches it, and the height the stance feet stand
    on everywhere else; no earlier frame is kept, as the policy keeps none. The frames are
    rendered from the cameras' own rays at the robot's actual pose (before sensor noise).

    ``cameras``: the depth cameras whose rays count; None takes the env's own (an env made with
    ``cameras=False`` then needs them passed: ``default_cameras(layout=...)`` of
    `piars.envs.sensors.cameras`, the layout of the id being `registered_camera_layout(id)`).
    """

    def __init__(self, params: OracleParams | None = None, cameras=None) -> None:
        super().__init__(params)
        self.cameras = None if cameras is None else tuple(cameras)
        self.last_terrain: Terrain | None = None

    def _cameras(self, env) -> tuple:
        """The cameras whose rays count: the ones passed, else the env's own."""
        return self.cameras if self.cameras is not None else tuple(env.unwrapped.cameras)

    def frames(self, env) -> list[DepthFrame]:
        """The current frame of every camera, rendered at the robot's pose."""
        base_env = env.unwrapped
        cameras = self._cameras(env)
        if not cameras:
            raise ConfigError("SensorLimitedOracle: the env has no cameras (made with "
                              "cameras=False): pass the cameras whose rays count, e.g. "
                              "cameras=default_cameras(layout='under60')")
        robot = base_env.robot
        frames = []
        for camera in cameras:
            eye, forward, up = camera.pose_world(robot.base_position_world,
                                                 robot.base_quaternion_xyzw)
            view = camera.depth_view(eye, forward, up)
            frames.append(DepthFrame(view, base_env.world.depth_image(view),
                                     camera.config.far_m))
        return frames

    def _terrain(self, env, stance_height_m: float) -> Terrain:
        self.last_terrain = VisibleTerrain(env.unwrapped.scene, self.frames(env),
                                           stance_height_m)
        return self.last_terrain


class ImageLimitedOracle(SensorLimitedOracle):
    """The oracle's planner on the policy's own 24x32 depth images (before sensor noise).

    The terrain (`piars.envs.terrain_view.DepthImageTerrain`) is the images' pixels
    back-projected to points, each query answered by the nearest one: a foothold is placed no
    better than the images resolve. Beside the sensor-limited oracle, which reads true heights
    wherever a ray reaches, it separates what the cameras' view allows from what the images'
    resolution allows. The stance height still comes from the feet (as the policy's
    proprioception gives the body's height over them).

    One choice of its own: its safe-surface test asks the probes' heights to agree within 1 mm
    like the oracle's; on a flat top every pixel's point agrees to float precision, and a pixel
    straddling an edge (between two surfaces) fails it, which is the point.
    ``reach``: how far from a pixel's point its height counts, in pixel spacings
    (`DepthImageTerrain`).
    """

    def __init__(self, params: OracleParams | None = None, cameras=None,
                 reach: float = 0.75) -> None:
        super().__init__(params, cameras)
        self.reach = float(reach)

    def image_frames(self, env) -> list[DepthFrame]:
        """Each camera's current frame as the policy's image (no sensor noise), with the
        pixels that show the robot's own legs marked as seeing nothing: the legs still hide
        the ground behind them, but their points are not ground (a policy learns that; the
        planner would take a toe for a stone)."""
        base_env = env.unwrapped
        images = []
        for frame, camera in zip(self.frames(env), self._cameras(env), strict=True):
            image = policy_image_frame(frame.view, frame.depth_m, camera.depth_range)
            if frame.view.sees_robot:
                ground_only = replace(frame.view, sees_robot=False)
                without = policy_image_frame(ground_only,
                                             base_env.world.depth_image(ground_only),
                                             camera.depth_range)
                robot = image.depth_m < without.depth_m - ROBOT_PIXEL_DEPTH_M
                image.depth_m[robot] = image.range_far_m
            images.append(image)
        return images

    def _terrain(self, env, stance_height_m: float) -> Terrain:
        layout = getattr(env.unwrapped.scene, "layout", None)
        self.last_terrain = DepthImageTerrain(self.image_frames(env), stance_height_m,
                                              self.reach, layout=layout)
        return self.last_terrain


def _groups(legs: np.ndarray, t_lift: np.ndarray) -> list[list[int]]:
    """Legs with the same lift-off time (trot pairs), at most two per group."""
    groups: list[list[int]] = []
    for leg in legs:
        for group in groups:
            if abs(t_lift[group[0]] - t_lift[leg]) < 1e-3 and len(group) < 2:
                group.append(int(leg))
                break
        else:
            groups.append([int(leg)])
    return groups
