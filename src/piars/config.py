"""Typed run configuration: dataclasses, YAML presets and ``key=value`` overrides.

A config is built from defaults, then a preset or YAML file, then overrides with dotted paths
(``ars.num_directions=16``, ``env.kwargs.reset_noise_scale=0.05``). Every bad value raises
`ConfigError` with one line naming the field and what it accepts. The common sections are the
dataclasses of this module; the sections beyond them (``pi``, ``replay``, ``sac``) are the
algorithms' own, defined beside their code, named by the algorithm's entry in
`piars.algorithm_registry`, and kept in `Config.extra`; ``cfg.pi`` reads one.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import gymnasium as gym
import yaml

import piars.envs  # noqa: F401  (registers the piars environment ids that check_env_id knows)
from piars.algorithm_registry import ALGORITHMS, algorithm_sections, ignored_sections
from piars.env_kwargs import check_env_kwargs
from piars.errors import ConfigError
from piars.normalization import NORMALIZER_CLIP
from piars.runtime.policies import POLICIES

VARIANTS = ("V1", "V1-t", "V2", "V2-t")


@dataclass
class EnvConfig:
    id: str = "HalfCheetah-v5"
    kwargs: dict[str, Any] = field(default_factory=dict)
    max_episode_steps: int = 1000      # the rollout horizon H


@dataclass
class PolicyConfig:
    name: str = "linear"
    kwargs: dict[str, Any] = field(default_factory=dict)
    searched: list[str] | None = None  # parameter-name prefixes ARS perturbs; None: all


@dataclass
class ARSConfig:
    variant: Literal["V1", "V1-t", "V2", "V2-t"] = "V2-t"
    num_directions: int = 32           # N: antithetic pairs per iteration (2N episodes)
    top_directions: int | None = None  # b: directions used in the step; None: all N
    step_size: float = 0.02            # alpha (the paper's "delta" in PI-ARS Sec. III-C)
    noise_std: float = 0.03            # nu (PI-ARS: sigma in Sec. III-C, delta in Algorithm 1)
    reward_shift: float = 0.0          # subtracted from every training reward (survival bonus)
    optimizer: Literal["sgd", "adam"] = "sgd"
    adam_beta1: float = 0.9
    adam_beta2: float = 0.999
    adam_eps: float = 1e-8
    noise_table_size: int = 10_000_000  # float32 entries; must be >= the searched parameters
    obs_clip: float | None = NORMALIZER_CLIP  # clip normalised observations (V2); null: none
    record_fraction: float = 0.0       # share of training rollouts returned as trajectories

    def validate(self) -> None:
        if self.num_directions < 1:
            raise ConfigError(f"ars.num_directions={self.num_directions} must be a positive "
                              f"integer")
        resolve_top_directions(self.variant, self.num_directions, self.top_directions)
        _positive("ars.step_size", self.step_size)
        _positive("ars.noise_std", self.noise_std)
        _positive("ars.noise_table_size", self.noise_table_size)
        if self.obs_clip is not None:
            _positive("ars.obs_clip", self.obs_clip)
        if not 0.0 <= self.record_fraction <= 1.0:
            raise ConfigError(f"ars.record_fraction={self.record_fraction} must be in [0, 1]")
        for name in ("adam_beta1", "adam_beta2"):
            beta = getattr(self, name)
            if not 0.0 <= beta < 1.0:
                raise ConfigError(f"ars.{name}={beta} must be in [0, 1)")
        _positive("ars.adam_eps", self.adam_eps)


@dataclass
class EvalConfig:
    every: int = 10                    # evaluate the unperturbed policy every k iterations
    episodes: int = 10
    # True: every evaluation replays the same episode seeds (the same courses), so the steps of
    # a learning curve show the policy changing rather than the terrain being redrawn.
    fixed_episodes: bool = False
    # The seed the evaluation courses derive from; None: the run's seed. One value shared by
    # several runs gives them all the same courses (a campaign's seeds and algorithms, and the
    # oracle's and action 0's lines on the plots).
    seed: int | None = None
    # The evaluation episodes' horizon in policy steps; None: env.max_episode_steps. Longer
    # than the training horizon lets a curve show courses crossed that a short training
    # episode cannot reach (12 uneven stones take the oracle about 29 s).
    max_episode_steps: int | None = None
    # True: evaluate the initial policy before the first iteration (a row at iteration 0,
    # episode 0), so a learning curve starts where the policy started.
    at_start: bool = False


@dataclass
class BackendConfig:
    name: Literal["serial", "pool", "ray"] = "pool"
    workers: int | None = None         # None: the CPU count
    ray_address: str | None = None     # None: start Ray on this machine


@dataclass
class TrainConfig:
    max_iterations: int | None = 1000
    max_episodes: int | None = None    # training episodes (2N per iteration); eval not counted
    max_wall_s: float | None = None
    target_eval_return: float | None = None  # stop at the first evaluation reaching it
    checkpoint_every: int = 10
    keep_checkpoints: int = 3
    progress: bool = True


def resolve_top_directions(variant: str, num_directions: int, top: int | None) -> int:
    """b for a variant: all directions for V1/V2, `top` (default all) for the -t variants."""
    if variant not in VARIANTS:
        raise ConfigError(f"ars.variant={variant!r} is unknown (allowed: {', '.join(VARIANTS)})")
    if top is None:
        return num_directions
    if top < 1 or top > num_directions:
        raise ConfigError(
            f"ars.top_directions={top} must be between 1 and ars.num_directions={num_directions}")
    if not variant.endswith("-t") and top != num_directions:
        raise ConfigError(
            f"ars.top_directions={top} needs a top-b variant (allowed with it: V1-t, V2-t), "
            f"or top_directions={num_directions} for {variant}")
    return top


@dataclass
class Config:
    description: str = ""  # one line; `piars presets` lists each preset's
    algo: str = "ars"
    seed: int = 0
    # A run folder whose newest checkpoint's network (and V2 observation normaliser) a fresh
    # start of this run begins from; a resume reads its own checkpoint instead.
    init_from: str | None = None
    env: EnvConfig = field(default_factory=EnvConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    ars: ARSConfig = field(default_factory=ARSConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    backend: BackendConfig = field(default_factory=BackendConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    extra: dict[str, Any] = field(default_factory=dict)  # sections registered by algorithms

    def __getattr__(self, name: str) -> Any:
        # The one way to read an algorithm's section, like the common ones: cfg.pi.k,
        # cfg.replay, cfg.sac. A config built in code without it gets the section's defaults
        # (kept, so that edits to them stay); the section is checked on every read, since such
        # a config never went through `validate`.
        extra = self.__dict__.get("extra")
        section = extra.get(name) if isinstance(extra, dict) else None
        if section is None:
            entry = ALGORITHMS.get(self.__dict__.get("algo"))
            if entry is None or name not in entry.sections or not isinstance(extra, dict):
                raise AttributeError(f"{type(self).__name__!r} object has no attribute "
                                     f"{name!r}")
            section = extra[name] = algorithm_sections(self.algo)[name]()
        _check_section(section)
        return section


def _check_section(section: Any) -> None:
    check = getattr(section, "validate", None)
    if callable(check):
        check()


# ---------------------------------------------------------------- parsing

def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        names = " or ".join(_type_name(a) for a in args)
        return f"{names} or null" if len(args) < len(typing.get_args(tp)) else names
    if origin is list:
        return f"a list of {_type_name(typing.get_args(tp)[0])}"
    if origin is dict:
        return "a mapping"
    if tp is Any:
        return "any value"
    return {int: "an integer", float: "a number", str: "a string", bool: "true or false"}.get(
        tp, getattr(tp, "__name__", str(tp)))


def _convert(value: Any, tp: Any, path: str) -> Any:
    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(value, arg, path)
            except ConfigError:
                continue
        raise _type_error(path, value, tp)
    if origin is Literal:
        if value in typing.get_args(tp):
            return value
        raise _type_error(path, value, tp)
    if origin is list:
        if not isinstance(value, list | tuple):
            raise _type_error(path, value, tp)
        (item,) = typing.get_args(tp)
        return [_convert(v, item, f"{path}[{i}]") for i, v in enumerate(value)]
    if origin is dict:
        if not isinstance(value, dict):
            raise _type_error(path, value, tp)
        return dict(value)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise _type_error(path, value, tp)
        return from_dict(tp, value, path)
    if tp is bool:
        if isinstance(value, bool):
            return value
    elif tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, float) and value.is_integer():  # 1e6 written for a count
            return int(value)
    elif tp is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, str):  # YAML 1.1 reads "1e-3" as a string
            try:
                return float(value)
            except ValueError:
                pass
    elif tp is str:
        if isinstance(value, str):
            return value
    raise _type_error(path, value, tp)


def _type_error(path: str, value: Any, tp: Any) -> ConfigError:
    return ConfigError(f"{path}={value!r} has the wrong type (allowed: {_type_name(tp)})")


def from_dict(cls: type, data: dict[str, Any], path: str = "") -> Any:
    """Build dataclass `cls` from `data`, rejecting unknown keys and wrong types."""
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    values = {}
    for key, value in data.items():
        dotted = f"{path}.{key}" if path else str(key)
        if key not in hints:
            allowed = ", ".join(n for n in names if n != "extra")
            raise ConfigError(f"unknown config key {dotted!r} (allowed: {allowed})")
        values[key] = _convert(value, hints[key], dotted)
    return cls(**values)


def to_dict(cfg: Any) -> dict[str, Any]:
    out = dataclasses.asdict(cfg)
    extra = out.pop("extra", {}) or {}
    out.update(extra)
    return out


def parse_config(data: dict[str, Any]) -> Config:
    """A `Config` from a plain mapping; sections not in `Config` must be registered by `algo`."""
    if not isinstance(data, dict):
        raise ConfigError("config must be a mapping of sections (allowed keys: "
                          + ", ".join(f.name for f in dataclasses.fields(Config)
                                      if f.name != "extra") + ")")
    data = dict(data)
    algo = data.get("algo", Config.algo)
    sections = algorithm_sections(algo) if isinstance(algo, str) else {}
    extra = {}
    for name, section_cls in sections.items():
        section = _with_task_defaults(data.pop(name, None) or {}, section_cls, data.get("env"))
        extra[name] = from_dict(section_cls, section, name)
    data.pop("extra", None)
    cfg = from_dict(Config, data)
    cfg.extra = extra
    return cfg


def _with_task_defaults(section: Any, section_cls: type, env: Any) -> Any:
    """``section`` with the values its class takes from the task (``task_defaults(env_id)``,
    e.g. the PI horizon k) where the config leaves them unset or null."""
    task_defaults = getattr(section_cls, "task_defaults", None)
    if task_defaults is None or not isinstance(section, dict):
        return section  # nothing to fill (or malformed: from_dict names the field)
    env_id = env.get("id", EnvConfig.id) if isinstance(env, dict) else EnvConfig.id
    if not isinstance(env_id, str):
        return section  # from_dict reports env.id
    filled = {key: value for key, value in task_defaults(env_id).items()
              if section.get(key) is None}
    return {**section, **filled}


def set_dotted(data: dict[str, Any], dotted: str, value: Any) -> None:
    keys = dotted.split(".")
    node = data
    for i, key in enumerate(keys[:-1]):
        child = node.get(key)
        if child is None:
            child = node[key] = {}
        if not isinstance(child, dict):
            raise ConfigError(f"override {dotted!r}: {'.'.join(keys[:i + 1])} is not a section")
        node = child
    node[keys[-1]] = value


def parse_override(text: str) -> tuple[str, Any]:
    key, sep, raw = text.partition("=")
    if not sep or not key or any(not part for part in key.split(".")):
        raise ConfigError(f"override {text!r} must look like section.key=value "
                          "(e.g. ars.num_directions=16)")
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError:
        value = raw
    return key, value


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    for text in overrides:
        key, value = parse_override(text)
        set_dotted(data, key, value)
    return data


def available_presets() -> list[str]:
    root = resources.files("piars") / "configs"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".yaml"))


def preset_descriptions() -> dict[str, str]:
    """Each preset's name and its one-line ``description``."""
    return {name: str(preset_data(name).get("description", "")) for name in available_presets()}


def read_yaml(path: Path | str) -> dict[str, Any]:
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ConfigError(f"config file {str(path)!r} does not exist") from None
    except OSError as exc:
        raise ConfigError(f"config file {str(path)!r} cannot be read: {exc.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"config file {str(path)!r} is not valid YAML{where}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"config file {str(path)!r} must hold a mapping of sections")
    return data


def preset_data(name: str) -> dict[str, Any]:
    presets = available_presets()
    if name not in presets:
        raise ConfigError(f"--preset {name!r} is unknown (allowed: {', '.join(presets)})")
    with resources.as_file(resources.files("piars") / "configs" / f"{name}.yaml") as path:
        return read_yaml(path)


def load_config(preset: str | None = None, config_file: str | Path | None = None,
                overrides: list[str] | None = None, validate_env: bool = True) -> Config:
    """Defaults <- preset or file <- overrides, parsed and validated."""
    if preset is not None and config_file is not None:
        raise ConfigError("give either --preset or --config, not both")
    data: dict[str, Any] = {}
    if preset is not None:
        data = preset_data(preset)
    elif config_file is not None:
        data = read_yaml(config_file)
    overrides = list(overrides or [])
    data = apply_overrides(data, overrides)
    if data.get("description") and overrides and not any(
            parse_override(text)[0] == "description" for text in overrides):
        # A preset's one line names its own budget; say what the overrides changed.
        data["description"] = f"{data['description']}; overrides: {' '.join(overrides)}"
    cfg = parse_config(data)
    validate(cfg, check_env=validate_env)
    return cfg


def validate(cfg: Config, check_env: bool = True) -> None:
    """Checks across fields and against the outside world (the environment registry)."""
    if cfg.algo not in ALGORITHMS:
        raise ConfigError(f"algo={cfg.algo!r} is unknown "
                          f"(allowed: {', '.join(ALGORITHMS)})")
    cfg.ars.validate()
    _positive("env.max_episode_steps", cfg.env.max_episode_steps)
    _positive("eval.every", cfg.eval.every)
    if cfg.eval.max_episode_steps is not None:
        _positive("eval.max_episode_steps", cfg.eval.max_episode_steps)
    if cfg.eval.episodes < 0:
        raise ConfigError(f"eval.episodes={cfg.eval.episodes} must be 0 or more")
    if cfg.backend.workers is not None:
        _positive("backend.workers", cfg.backend.workers)
    t = cfg.train
    for name in ("max_iterations", "max_episodes", "max_wall_s"):
        if getattr(t, name) is not None:
            _positive(f"train.{name}", getattr(t, name))
    _positive("train.checkpoint_every", t.checkpoint_every)
    _positive("train.keep_checkpoints", t.keep_checkpoints)
    if cfg.policy.name not in POLICIES:
        raise ConfigError(f"policy.name={cfg.policy.name!r} is unknown "
                          f"(allowed: {', '.join(POLICIES)})")
    for section in cfg.extra.values():  # the algorithm's own sections (pi, replay, sac)
        _check_section(section)
    if check_env:
        check_env_id(cfg.env.id)
        check_env_kwargs(cfg.env.id, cfg.env.kwargs)


def _positive(name: str, value: float) -> None:
    if value <= 0:
        raise ConfigError(f"{name}={value} must be positive")


def check_env_id(env_id: str) -> None:
    if env_id not in gym.registry:
        mujoco = sorted(k for k in gym.registry if k.endswith("-v5"))[:6]
        ours = sorted(k for k in gym.registry if k.startswith("piars/"))
        raise ConfigError(f"env.id={env_id!r} is not a registered Gymnasium environment "
                          f"(allowed: e.g. {', '.join(ours + mujoco)}, ...)")


def dump_config(cfg: Config) -> str:
    data = to_dict(cfg)
    for name in ignored_sections(cfg.algo):
        data.pop(name, None)
    return yaml.safe_dump(data, sort_keys=False)
