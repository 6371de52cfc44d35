"""Simulated depth cameras modelled on the paper's robot (docs/TASKS.md).

Two cameras ride on the Laikago base:

- ``depth_front``: an Intel D435 (87 x 58 deg field of view), placed for the locomotion tasks by
  the env version's camera layout (:data:`CAMERA_LAYOUTS`: on the -v1 ids under the chassis
  nose, pitched down 60 deg, so that it sees where the front feet land; on the -v0 ids on the
  front face, pitched 45 deg, seeing the ground only from about 0.41 m ahead) and on the front
  face pitched 8 deg for navigation (its optical axis meets the floor about 3 m ahead);
- ``depth_rear``: an Intel L515 (70 x 55 deg) under the belly (5 cm behind the base centre on the
  -v1 ids), looking straight down at the feet, its 70 deg (image width) along the robot's length.

Each frame is a 64x48 planar depth image from the physics world (`PhysicsWorld.depth_image`:
PyBullet's CPU renderer ``ER_TINY_RENDERER`` with its depth buffer linearised, or MuJoCo's
``mj_multiRay``, one ray per pixel), given sensor noise, and sent through
:func:`piars.envs.depth.process_depth`, the same function the robot uses on its 640x480 frames.
64x48 is the lowest resolution at which the in-painting and the INTER_AREA 2x2 averaging still do
what they do on the robot (a hole of one rendered pixel is a quarter of an output pixel).

Camera frame: the optical axis is the base x axis turned down by ``pitch_down_rad`` about the base
y axis; image up is the base z axis turned the same way, then both turned by ``roll_rad`` about
the optical axis. The front camera has no roll (image right is the base -y axis); the belly camera
(pitch 90 deg, roll -90 deg) has image up = robot-left and image right = robot-forward, like the
reference's cameras.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from piars.envs.depth import (
    OUTPUT_HEIGHT_PX,
    OUTPUT_WIDTH_PX,
    DepthNoiseParams,
    DepthRange,
    add_sensor_noise,
    process_depth,
)
from piars.envs.physics.world import DepthView, PhysicsWorld
from piars.envs.robot.laikago import rotation_from_quaternion
from piars.errors import ConfigError

# The renderer's far plane lies beyond the camera's range so that "nothing within range" can be
# told apart from a surface at the far limit: those pixels go missing, as on a RealSense.
_RENDER_FAR_FACTOR = 2.0


@dataclass(frozen=True)
class DepthCameraConfig:
    """One depth camera: optics, range, mount on the base, render resolution, frame stacking."""

    name: str
    horizontal_fov_deg: float
    vertical_fov_deg: float
    near_m: float
    far_m: float
    mount_position_base_m: tuple[float, float, float]
    pitch_down_rad: float
    roll_rad: float = 0.0  # about the optical axis, applied after the pitch
    render_width_px: int = 64
    render_height_px: int = 48
    frame_stack: int = 1
    noise: DepthNoiseParams = field(default_factory=DepthNoiseParams)
    # Whether the robot's own body can come into view (the belly camera sees the legs, and so
    # does a front camera pitched down past about 60 deg; at 45 deg it never does).
    sees_robot: bool = True

    def __post_init__(self) -> None:
        for name in ("horizontal_fov_deg", "vertical_fov_deg"):
            if not 0.0 < getattr(self, name) < 170.0:
                raise ConfigError(
                    f"DepthCameraConfig.{name}: must be in (0, 170) deg, got {getattr(self, name)}")
        DepthRange(self.near_m, self.far_m)  # validates the range
        if self.render_width_px < OUTPUT_WIDTH_PX or self.render_height_px < OUTPUT_HEIGHT_PX:
            raise ConfigError(
                f"DepthCameraConfig.render_width_px/render_height_px: must be at least "
                f"{OUTPUT_WIDTH_PX}x{OUTPUT_HEIGHT_PX}, got "
                f"{self.render_width_px}x{self.render_height_px}")
        if self.frame_stack < 1:
            raise ConfigError(
                f"DepthCameraConfig.frame_stack: must be >= 1, got {self.frame_stack}")
        if len(self.mount_position_base_m) != 3:
            raise ConfigError(
                "DepthCameraConfig.mount_position_base_m: must be (x, y, z) in metres")


# The mounts (base frame, metres). The chassis spans x in [-0.30, 0.28] and z in [-0.11, 0.08]:
# by default the D435 sits just in front of its front face, the L515 just below its belly; a
# camera layout may move them (`CameraLayout`).
FRONT_MOUNT_POSITION_BASE_M = (0.29, 0.0, -0.03)
BELLY_MOUNT_POSITION_BASE_M = (0.0, 0.0, -0.12)
FRONT_PITCH_NAVIGATION_RAD = math.radians(8.0)


@dataclass(frozen=True)
class CameraLayout:
    """How the two cameras are placed on the locomotion tasks. A different layout is a different
    observation, so each layout has its own environment versions (`piars.envs`)."""

    name: str
    front_pitch_down_rad: float
    front_sees_robot: bool  # a steep or low front camera sees the front legs
    description: str
    front_mount_base_m: tuple[float, float, float] = FRONT_MOUNT_POSITION_BASE_M
    belly_mount_base_m: tuple[float, float, float] = BELLY_MOUNT_POSITION_BASE_M


CAMERA_LAYOUTS: dict[str, CameraLayout] = {
    layout.name: layout for layout in (
        CameraLayout("front45", math.radians(45.0), False,
                     "the -v0 ids: the front camera sees the ground from 0.41 m ahead, the "
                     "belly camera to 0.23 m; the front feet land between, unseen"),
        CameraLayout("front70", math.radians(70.0), True,
                     "a trial, no id: the front camera on the chassis face pitched 70 deg sees "
                     "0.22 to 0.77 m ahead, the belly camera -0.23 to 0.23 m; the feet land at "
                     "both edges of the belly view"),
        CameraLayout("under60", math.radians(60.0), True,
                     "the -v1 ids: the front camera under the chassis nose, pitched 60 deg, "
                     "sees 0.16 to 0.68 m ahead, the belly camera 5 cm back -0.28 to 0.18 m: "
                     "both see every foothold whole",
                     front_mount_base_m=(0.15, 0.0, -0.12),
                     belly_mount_base_m=(-0.05, 0.0, -0.12)),
    )}
DEFAULT_CAMERA_LAYOUT = "under60"
FRONT_PITCH_LOCOMOTION_RAD = CAMERA_LAYOUTS[DEFAULT_CAMERA_LAYOUT].front_pitch_down_rad


def camera_layout(name: str) -> CameraLayout:
    """The layout called ``name``; a ConfigError names the known ones."""
    try:
        return CAMERA_LAYOUTS[name]
    except (KeyError, TypeError):
        raise ConfigError(f"camera_layout: must be one of {sorted(CAMERA_LAYOUTS)}, got "
                          f"{name!r}") from None


def d435_front_config(pitch_down_rad: float = FRONT_PITCH_LOCOMOTION_RAD, far_m: float = 3.0,
                      frame_stack: int = 1, noise: DepthNoiseParams | None = None,
                      sees_robot: bool | None = None,
                      mount_position_base_m: tuple[float, float, float] =
                      FRONT_MOUNT_POSITION_BASE_M) -> DepthCameraConfig:
    """The front camera: D435 field of view 87 x 58 deg, minimum range 0.2 m. ``sees_robot``
    None: whether a camera at this pitch on the chassis face can see the front legs (pitched
    past 60 deg)."""
    if sees_robot is None:
        sees_robot = pitch_down_rad > math.radians(60.0)
    return DepthCameraConfig(
        name="depth_front", horizontal_fov_deg=87.0, vertical_fov_deg=58.0, near_m=0.2,
        far_m=far_m, mount_position_base_m=tuple(mount_position_base_m),
        pitch_down_rad=pitch_down_rad, frame_stack=frame_stack,
        noise=DepthNoiseParams() if noise is None else noise, sees_robot=sees_robot)


def l515_belly_config(frame_stack: int = 1, noise: DepthNoiseParams | None = None,
                      mount_position_base_m: tuple[float, float, float] =
                      BELLY_MOUNT_POSITION_BASE_M) -> DepthCameraConfig:
    """The belly camera: L515 field of view 70 x 55 deg, minimum range 0.25 m, looking down.

    The L515 is a lidar: its error grows much more slowly with depth than a stereo camera's.
    """
    return DepthCameraConfig(
        name="depth_rear", horizontal_fov_deg=70.0, vertical_fov_deg=55.0, near_m=0.25,
        far_m=3.0, mount_position_base_m=tuple(mount_position_base_m),
        pitch_down_rad=math.pi / 2.0, roll_rad=-math.pi / 2.0, frame_stack=frame_stack,
        noise=(DepthNoiseParams(std_base_m=0.003, std_quadratic_per_m=0.001,
                                edge_dropout_probability=0.1) if noise is None else noise))


def projection_matrix(horizontal_fov_deg: float, vertical_fov_deg: float, near_m: float,
                      far_m: float) -> list[float]:
    """OpenGL perspective matrix (column-major, as PyBullet wants it) with separate fields of view.

    ``computeProjectionMatrixFOV`` ties the horizontal field of view to the aspect ratio of the
    image; the D435's 87 x 58 deg does not match 4:3 pixels, so the matrix is built directly.
    """
    fx = 1.0 / math.tan(math.radians(horizontal_fov_deg) / 2.0)
    fy = 1.0 / math.tan(math.radians(vertical_fov_deg) / 2.0)
    a = (far_m + near_m) / (near_m - far_m)
    b = 2.0 * far_m * near_m / (near_m - far_m)
    return [fx, 0.0, 0.0, 0.0, 0.0, fy, 0.0, 0.0, 0.0, 0.0, a, -1.0, 0.0, 0.0, b, 0.0]


def linearise_depth_buffer(z_buffer: np.ndarray, near_m: float, far_m: float) -> np.ndarray:
    """Window-space depth in [0, 1] -> planar depth along the optical axis, metres (float32)."""
    z = np.asarray(z_buffer, dtype=np.float32)
    return (far_m * near_m / (far_m - (far_m - near_m) * z)).astype(np.float32, copy=False)


class DepthCamera:
    """A depth camera fixed to the robot base; ``observe`` returns the policy's image."""

    def __init__(self, config: DepthCameraConfig) -> None:
        self.config = config
        self.name = config.name
        self.depth_range = DepthRange(config.near_m, config.far_m)
        self._render_far_m = config.far_m * _RENDER_FAR_FACTOR
        p = config.pitch_down_rad
        self._mount_base = np.asarray(config.mount_position_base_m, dtype=np.float64)
        forward = np.array([math.cos(p), 0.0, -math.sin(p)])
        up = np.array([math.sin(p), 0.0, math.cos(p)])
        r = config.roll_rad
        self._forward_base = forward
        self._up_base = up * math.cos(r) + np.cross(forward, up) * math.sin(r)
        self._frames: deque[np.ndarray] = deque(maxlen=config.frame_stack)
        # Always channels first, (C, 24, 32) with C = frame_stack, so that every task's images
        # have the same rank (what CNN feature extractors expect).
        self.output_shape: tuple[int, int, int] = (config.frame_stack, OUTPUT_HEIGHT_PX,
                                                   OUTPUT_WIDTH_PX)

    def pose_world(self, base_position_world, base_orientation_quat_xyzw
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Camera position, optical-axis direction and image-up direction in the world frame."""
        rotation = rotation_from_quaternion(base_orientation_quat_xyzw)
        eye = np.asarray(base_position_world, dtype=np.float64) + rotation @ self._mount_base
        return eye, rotation @ self._forward_base, rotation @ self._up_base

    def render_depth_m(self, world: PhysicsWorld, base_position_world,
                       base_orientation_quat_xyzw) -> np.ndarray:
        """Raw planar depth (render_height_px, render_width_px) float32 metres, before the pipeline.

        Pixels that see nothing within twice the far range read as the render far plane.
        """
        eye, forward, up = self.pose_world(base_position_world, base_orientation_quat_xyzw)
        return world.depth_image(self.depth_view(eye, forward, up))

    def depth_view(self, eye_world: np.ndarray, forward_world: np.ndarray,
                   up_world: np.ndarray) -> DepthView:
        """What the physics world needs to render this camera from a pose."""
        c = self.config
        return DepthView(eye_world, forward_world, up_world, c.horizontal_fov_deg,
                         c.vertical_fov_deg, c.near_m, self._render_far_m, c.render_width_px,
                         c.render_height_px, c.sees_robot)

    def reset(self) -> None:
        """Forgets the frame stack; the next observation repeats its first frame."""
        self._frames.clear()

    def process(self, raw_depth_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Noise then the shared pipeline: one (24, 32) frame."""
        noisy = add_sensor_noise(raw_depth_m, rng, self.config.noise, self.depth_range)
        return process_depth(noisy, self.depth_range)

    def observe(self, world: PhysicsWorld, base_position_world, base_orientation_quat_xyzw,
                rng: np.random.Generator) -> np.ndarray:
        """Renders, adds noise, runs the pipeline and stacks: ``output_shape`` (C, 24, 32)
        float32 metres, oldest frame first."""
        frame = self.process(
            self.render_depth_m(world, base_position_world, base_orientation_quat_xyzw), rng)
        if self.config.frame_stack == 1:
            return frame[np.newaxis]  # a view: the frame is new each step
        if not self._frames:
            for _ in range(self.config.frame_stack - 1):
                self._frames.append(frame)
        self._frames.append(frame)
        return np.stack(self._frames, axis=0)


def default_cameras(navigation: bool = False, frame_stack: int = 1,
                    layout: str = DEFAULT_CAMERA_LAYOUT) -> tuple[DepthCamera, ...]:
    """The paper's pair: the D435 in front (pitched by ``layout`` for the locomotion tasks, up
    for navigation) and the L515 under the belly."""
    chosen = camera_layout(layout)
    if navigation:
        # Navigation has its own placement, whatever the layout: the front camera looks ahead
        # from the chassis face, the belly camera under the base centre.
        front = d435_front_config(pitch_down_rad=FRONT_PITCH_NAVIGATION_RAD, far_m=6.0,
                                  frame_stack=frame_stack, sees_robot=False)
        belly = l515_belly_config(frame_stack=frame_stack)
    else:
        front = d435_front_config(pitch_down_rad=chosen.front_pitch_down_rad,
                                  frame_stack=frame_stack, sees_robot=chosen.front_sees_robot,
                                  mount_position_base_m=chosen.front_mount_base_m)
        belly = l515_belly_config(frame_stack=frame_stack,
                                  mount_position_base_m=chosen.belly_mount_base_m)
    return DepthCamera(front), DepthCamera(belly)
