"""The MuJoCo implementation of :class:`piars.envs.physics.world.PhysicsWorld`, in three parts:
building the model, with the moving platforms' servos and the contact settings
(`piars.envs.physics.mujoco_model`); stepping and state I/O, with the motor model in the
actuators (`piars.envs.physics.mujoco_step`); rendering (`piars.envs.physics.mujoco_render`).
"""

from __future__ import annotations

# MUJOCO_GL: the package's __init__ chose EGL before this import if there is no display.
import mujoco
import numpy as np

from piars.envs.physics.mujoco_model import ROBOT_PREFIX, MuJoCoModel
from piars.envs.physics.mujoco_render import MuJoCoRendering
from piars.envs.physics.mujoco_step import MuJoCoStepping
from piars.envs.physics.mujoco_video import VideoModel
from piars.envs.physics.settings import PhysicsSettings
from piars.envs.physics.world import MotorCommand
from piars.envs.robot.motor import NUM_MOTORS
from piars.envs.terrains.layout import MovingBox


class MuJoCoWorld(MuJoCoModel, MuJoCoStepping, MuJoCoRendering):
    """One MuJoCo model + data per episode: a terrain, one Laikago, the motor actuators."""

    engine = "mujoco"

    def __init__(self, physics: PhysicsSettings, lores_visuals: bool = True) -> None:
        self.physics = physics
        self.time_step_s = physics.time_step_s
        self.model: mujoco.MjModel | None = None
        self.data: mujoco.MjData | None = None
        self._spec: mujoco.MjSpec | None = None
        self._closed = False
        self._renderer: mujoco.Renderer | None = None
        self._renderer_model: mujoco.MjModel | None = None
        # What the videos draw: this episode's model with meshes, lights and textures.
        self._video = VideoModel(ROBOT_PREFIX, lores_visuals)
        self._moving: list[MovingBox] = []
        self._time_s = 0.0
        self._torque_limit_nm = 30.0
        self._strength = np.ones(NUM_MOTORS)
        self._gain_scale = 1.0
        self._latency_s = 0.0
        self._command: MotorCommand | None = None
        self._external_force_base: np.ndarray | None = None
        self._ray_cache: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        self._robot_pose: tuple[np.ndarray, float] | None = None

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("the environment is closed: make a new one")

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self._video.close()
        self._closed = True
        self.model = None
        self.data = None
