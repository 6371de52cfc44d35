"""Checks ``env.kwargs`` against the environment's constructor when a config loads.

``gym.make(id, **kwargs)`` hands the keyword arguments to the registered entry point; a typo
or a wrong type would otherwise surface only when the first rollout builds its environment,
as a long traceback from deep inside the factory. This module reads the entry point's
signature (following ``**kwargs`` up the class hierarchy, as Gymnasium's MuJoCo environments
pass theirs to ``MujocoEnv``) and names the bad key or value in one line.
"""

from __future__ import annotations

import difflib
import inspect
import math
import types
import typing
from collections.abc import Callable, Mapping
from typing import Any, Literal

import gymnasium as gym
from gymnasium.envs.registration import load_env_creator

from piars.envs import TimedEntryPoint, default_episode_steps
from piars.envs import max_episode_steps as steps_of_time_limit
from piars.envs.physics import ENGINES
from piars.errors import ConfigError

# Keywords that gym.make itself takes (they never reach the entry point); max_episode_steps is
# the config's env.max_episode_steps, which piars passes to gym.make on its own.
MAKE_KEYWORDS = ("disable_env_checker",)
# The factories' own checks of these names, run here so that a bad value is caught before a
# run folder is written.
ENGINE_KEY = "engine"
TIME_LIMIT_KEY = "time_limit_s"


def _entry_point(env_id: str) -> Callable[..., Any] | None:
    spec = gym.spec(env_id)
    entry = spec.entry_point
    if isinstance(entry, TimedEntryPoint):  # a piars id: its factory's signature
        entry = entry.factory
    if entry is None:
        return None
    try:
        return load_env_creator(entry) if isinstance(entry, str) else entry
    except (ImportError, AttributeError):
        return None  # gym.make will report it with its own message


def _parameters(creator: Callable[..., Any]) -> tuple[dict[str, Any], bool]:
    """The keyword parameters ``creator`` accepts, name -> annotation (``Any`` if unknown),
    and whether it accepts any keyword (a ``**kwargs`` that leads nowhere known)."""
    params: dict[str, Any] = {}
    targets = ([c for c in inspect.getmro(creator) if "__init__" in vars(c)]
               if inspect.isclass(creator) else [creator])
    for target in targets:
        if target in (object, gym.Env) or (inspect.isclass(target)
                                           and issubclass(gym.Env, target)):
            return params, False  # the chain ends at Env, which takes no arguments
        function = target.__init__ if inspect.isclass(target) else target
        try:
            signature = inspect.signature(function)
        except (TypeError, ValueError):
            return params, True
        try:
            hints = typing.get_type_hints(function)
        except Exception:  # an annotation that does not resolve: check names, not types
            hints = {}
        open_ended = False
        for name, p in signature.parameters.items():
            if p.kind is p.VAR_KEYWORD:
                open_ended = True
            elif p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and name != "self":
                params.setdefault(name, hints.get(name, Any))
        if not open_ended:
            return params, False
        if not inspect.isclass(creator):
            return params, True  # a function's **kwargs: its callees are unknown
    return params, True


def _matches(value: Any, tp: Any) -> bool:
    origin = typing.get_origin(tp)
    if tp is Any or tp is inspect.Parameter.empty:
        return True
    if tp is type(None) or tp is None:
        return value is None
    if origin in (typing.Union, types.UnionType):
        return any(_matches(value, a) for a in typing.get_args(tp))
    if origin is Literal:
        return value in typing.get_args(tp)
    if origin in (tuple, list):
        if not isinstance(value, tuple | list):
            return False
        args = [a for a in typing.get_args(tp) if a is not Ellipsis]
        return not args or all(_matches(v, args[0]) for v in value)
    if origin is dict or tp is dict:
        return isinstance(value, Mapping)
    if tp is bool:
        return isinstance(value, bool)
    if tp is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if tp is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if isinstance(tp, type):
        return isinstance(value, tp)
    return True  # a generic or forward reference this check does not know: let it through


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        names = [_type_name(a) for a in args if a is not type(None)]
        return " or ".join(names) + (" or null" if type(None) in args else "")
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if origin in (tuple, list):
        return "a list"
    if origin is dict or tp is dict:
        return "a mapping"
    named = {int: "an integer", float: "a number", str: "a string", bool: "true or false"}
    if tp in named:
        return named[tp]
    return f"a {getattr(tp, '__name__', str(tp))} (set from Python, not YAML)"


def check_env_kwargs(env_id: str, kwargs: Mapping[str, Any]) -> None:
    """Raise a one-line `ConfigError` for a key the environment does not take (with the
    closest names), a value of the wrong type, or a bad engine or time limit."""
    if "max_episode_steps" in kwargs:
        raise ConfigError("env.kwargs.max_episode_steps: set env.max_episode_steps instead "
                          "(the rollout horizon piars passes to gym.make)")
    creator = _entry_point(env_id)
    if creator is None:
        return
    params, open_ended = _parameters(creator)
    for key, value in kwargs.items():
        field = f"env.kwargs.{key}"
        if key in MAKE_KEYWORDS:
            continue
        if key not in params:
            if open_ended:
                continue
            close = difflib.get_close_matches(str(key), list(params), n=3, cutoff=0.6)
            hint = f"did you mean {' or '.join(close)}? " if close else ""
            raise ConfigError(f"{field} is not a keyword of {env_id} ({hint}allowed: "
                              f"{', '.join(params) or 'none'})")
        if not _matches(value, params[key]):
            raise ConfigError(f"{field}={value!r} has the wrong type for {env_id} "
                              f"(allowed: {_type_name(params[key])})")
        if key == ENGINE_KEY and env_id.startswith("piars/"):
            if value not in ENGINES:
                raise ConfigError(f"{field}={value!r} is unknown (allowed: "
                                  f"{', '.join(ENGINES)})")
        if key == TIME_LIMIT_KEY and env_id.startswith("piars/") and not (
                math.isfinite(value) and value > 0):
            raise ConfigError(f"{field}={value!r} must be a positive number of seconds")


def episode_steps(env_id: str, kwargs: Mapping[str, Any],
                  max_episode_steps: int | None) -> int | None:
    """The horizon to give gym.make: ``max_episode_steps`` (None: the registry's), or fewer
    when ``time_limit_s`` ends a piars episode sooner, so that ``env.spec.max_episode_steps``
    is the episode's length (the registry's value is the default time limit's)."""
    time_limit_s = kwargs.get(TIME_LIMIT_KEY)
    if not env_id.startswith("piars/") or not isinstance(time_limit_s, int | float):
        return max_episode_steps
    steps = steps_of_time_limit(time_limit_s)
    if max_episode_steps is None:
        max_episode_steps = default_episode_steps(env_id)
    return steps if max_episode_steps is None else min(max_episode_steps, steps)
