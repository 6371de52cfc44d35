"""Gymnasium registration of the piars environments.

Entry points load their factories lazily, so that ``import piars`` stays cheap: PyBullet is
imported only when an environment is made.

Each id's episode length is its task's time limit: the entry point (`TimedEntryPoint`) puts
Gymnasium's ``TimeLimit`` at ``time_limit_s / dt`` steps on the env it makes, so that
``env.spec.max_episode_steps`` and the episode the environment itself truncates
(``info["termination_reason"] == "time_limit"``) agree, for the default time limit and for a
``time_limit_s`` passed to ``gym.make``. The ids register ``max_episode_steps=None`` for that
(``gym.make``'s own ``TimeLimit`` would keep the registry's value whatever the time limit);
`default_episode_steps` gives an id's default length. ``gym.make(id, max_episode_steps=N)``
adds a shorter horizon on top (``TimeLimit`` truncates then); ``tests/test_gym_conventions.py``
checks the table against the factories' defaults.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym

POLICY_DT_S = 0.05  # LocomotionEnvConfig.policy_dt_s: one env step, 20 Hz

# id -> (entry point, the factory's default time_limit_s, kwargs). Every factory also takes
# engine="mujoco" | "pybullet" (piars.envs.physics).
#
# A version is an observation: the camera layout is part of it (Gymnasium's convention, a
# changed observation is a new version). -v1 pitches the front camera so that the cameras see
# where the feet land; -v0 keeps the first layout (front camera at 45 deg), on which the first
# learning campaign and the policy shipped from it were made. Tasks without cameras (flat
# ground) or whose cameras did not change (indoor navigation) have no -v1.
_PAPER = "piars.envs.paper_tasks"
_COURSE_TASKS: dict[str, tuple[str, float]] = {
    "UnevenSteppingStones": ("make_uneven_stepping_stones", 40.0),
    "EasySteppingStones": ("make_easy_stepping_stones", 40.0),
    "FourStoneCourse": ("make_four_stone_course", 15.0),
    "QuincuncialPiles": ("make_quincuncial_piles", 25.0),
    "MovingPlatforms": ("make_moving_platforms", 40.0),
}
CAMERA_LAYOUT_OF_VERSION = {"v0": "front45", "v1": "under60"}
_ENVIRONMENTS: dict[str, tuple[str, float, dict]] = {
    "piars/FlatGround-v0": ("piars.envs.flat_ground:make_flat_ground", 20.0, {}),
    **{f"piars/{name}-{version}": (f"{_PAPER}:{factory}", time_limit_s,
                                   {"camera_layout": layout})
       for version, layout in CAMERA_LAYOUT_OF_VERSION.items()
       for name, (factory, time_limit_s) in _COURSE_TASKS.items()},
    "piars/IndoorNavigation-v0": (f"{_PAPER}:make_indoor_navigation", 60.0, {}),
    # Privileged references, not tasks a robot can run: the true terrain heights ahead instead
    # of the cameras (piars.envs.height_scan).
    **{f"piars/{name}HeightScan-v0": ("piars.envs.height_scan:make_height_scan_reference",
                                      _COURSE_TASKS[name][1], {"task": name})
       for name in ("UnevenSteppingStones", "EasySteppingStones", "FourStoneCourse")},
}


def registered_camera_layout(env_id: str, kwargs: dict | None = None) -> str | None:
    """The camera layout an id's environments have (``kwargs`` may override it), or None for
    an id that is not a piars task with the locomotion cameras."""
    if env_id not in gym.registry:
        return None
    spec_kwargs = gym.spec(env_id).kwargs or {}
    if "camera_layout" not in spec_kwargs:
        return None
    return (kwargs or {}).get("camera_layout", spec_kwargs["camera_layout"])


def task_versions(task: str) -> list[str]:
    """The registered ids of ``piars/<task>``, oldest version first."""
    return [env_id for _, env_id in sorted(
        (int(k.rsplit("-v", 1)[1]), k) for k in gym.registry if k.startswith(f"piars/{task}-v"))]


def max_episode_steps(time_limit_s: float) -> int:
    """Policy steps in an episode of ``time_limit_s`` seconds: the env truncates at the first
    policy step whose time reaches the limit (within 1e-9 s)."""
    return max(1, math.ceil(time_limit_s / POLICY_DT_S - 1e-6))


def default_episode_steps(env_id: str) -> int | None:
    """The episode length of an id at its default time limit (policy steps); for ids that are
    not piars's, the registry's ``max_episode_steps``."""
    if env_id in _ENVIRONMENTS:
        return max_episode_steps(_ENVIRONMENTS[env_id][1])
    return gym.spec(env_id).max_episode_steps


class TimedEntryPoint:
    """A piars id's entry point: its factory (``"module:function"``, imported at the first
    make), then ``TimeLimit`` at the made env's own episode length."""

    def __init__(self, factory: str) -> None:
        self.factory = factory

    def __call__(self, **kwargs: Any) -> gym.Env:
        from gymnasium.envs.registration import load_env_creator
        from gymnasium.wrappers import TimeLimit

        env = load_env_creator(self.factory)(**kwargs)
        return TimeLimit(env, max_episode_steps(env.unwrapped.config.time_limit_s))

    def __repr__(self) -> str:
        return f"TimedEntryPoint({self.factory!r})"


def _register_all() -> None:
    for env_id, (entry_point, _, kwargs) in _ENVIRONMENTS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=TimedEntryPoint(entry_point),
                         max_episode_steps=None, kwargs=kwargs)


_register_all()
