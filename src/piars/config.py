"""Typed run configuration: dataclasses, YAML presets and ``key=value`` overrides.

A config is built from defaults, then a preset or YAML file, then overrides with dotted paths
(``ars.num_directions=16``, ``env.kwargs.reset_noise_scale=0.05``). Every bad value raises
`ConfigError` with one line naming the field and what it accepts. Every section is a dataclass
of this module; the sections beyond the common ones (``pi``, ``replay``, ``sac``) belong to the
algorithms that read them (`ALGORITHM_SECTIONS`) and live in `Config.extra`.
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
from piars.env_kwargs import check_env_kwargs
from piars.errors import ConfigError
from piars.moments import NORMALIZER_CLIP
from piars.nets.pi_heads import CRITICS as PI_CRITICS
from piars.plugins import resolve
from piars.runtime.policies import POLICIES
from piars.runtime.replay import DEPTH_FORMATS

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


REDUCTIONS = ("sum", "mean")
REWARD_NORMALIZATIONS = ("running", "none")
# How pi.max_grad_norm clips: "global", the norm of all gradients together; "per_tensor", each
# parameter tensor's gradient on its own (as the authors' released code does).
GRAD_CLIPS = ("global", "per_tensor")


@dataclass
class PIConfig:
    """PI settings (section ``pi``); defaults are the paper's.

    ``k``: the default here is 5; a run config that does not set ``pi.k`` gets the task's k
    from `default_pi_k` when it loads (30 for indoor navigation).
    """

    k: int = 5
    batch_size: int = 512
    learning_rate: float = 1e-4
    steps_per_iteration: int = 2
    # "dot": f = dot(z^past, z^future), only z^past normalised (the paper's). "cosine": both
    # normalised and divided by ``temperature`` (logits capped at +-1/temperature).
    critic: str = "dot"
    temperature: float = 1.0
    reward_weight: float = 1.0
    reduction: str = "sum"
    max_grad_norm: float | None = None
    grad_clip: str = "global"
    # An L2 penalty weight_decay * sum(p^2) / 2 over the encoder and the auxiliary networks,
    # added to the loss before the gradients are clipped (not AdamW's decoupled decay).
    weight_decay: float = 0.0
    # "running": the reward loss sees (r - mean) / std with the running moments of every reward
    # sampled so far, so its weight against InfoNCE does not depend on the task's reward units
    # (per-step progress rewards of ~0.01 m otherwise make it vanish). "none": raw rewards.
    reward_normalization: str = "running"

    def validate(self) -> None:
        if int(self.k) < 1:
            raise ConfigError(f"pi.k: must be an integer >= 1, got {self.k}")
        if int(self.batch_size) < 2:
            raise ConfigError(f"pi.batch_size: InfoNCE needs in-batch negatives, so >= 2, "
                              f"got {self.batch_size}")
        if not self.learning_rate > 0:
            raise ConfigError(f"pi.learning_rate: must be > 0, got {self.learning_rate}")
        if int(self.steps_per_iteration) < 0:
            raise ConfigError(f"pi.steps_per_iteration: must be >= 0, "
                              f"got {self.steps_per_iteration}")
        if self.critic not in PI_CRITICS:
            raise ConfigError(f"pi.critic: {self.critic!r}; allowed: {', '.join(PI_CRITICS)}")
        if not self.temperature > 0:
            raise ConfigError(f"pi.temperature: must be > 0, got {self.temperature}")
        if self.critic == "dot" and self.temperature != 1.0:
            raise ConfigError(f"pi.temperature: only pi.critic=cosine uses a temperature "
                              f"(the dot critic learns its scale); got {self.temperature} "
                              f"with pi.critic=dot")
        if not self.reward_weight >= 0:
            raise ConfigError(f"pi.reward_weight: must be >= 0, got {self.reward_weight}")
        if self.reduction not in REDUCTIONS:
            raise ConfigError(f"pi.reduction: {self.reduction!r}; allowed: {', '.join(REDUCTIONS)}")
        if self.reward_normalization not in REWARD_NORMALIZATIONS:
            raise ConfigError(f"pi.reward_normalization: {self.reward_normalization!r}; "
                              f"allowed: {', '.join(REWARD_NORMALIZATIONS)}")
        if self.max_grad_norm is not None and not self.max_grad_norm > 0:
            raise ConfigError(f"pi.max_grad_norm: must be > 0 or null, got {self.max_grad_norm}")
        if self.grad_clip not in GRAD_CLIPS:
            raise ConfigError(f"pi.grad_clip: {self.grad_clip!r}; allowed: {', '.join(GRAD_CLIPS)}")
        if not self.weight_decay >= 0:
            raise ConfigError(f"pi.weight_decay: must be >= 0, got {self.weight_decay}")


@dataclass
class ReplayConfig:
    """The replay buffer of recorded rollouts (section ``replay``)."""

    capacity_steps: int = 100_000      # stored observations; 336 MB with two 24x32 cameras
    depth_format: str = "uint16_mm"    # uint16_mm, float16 or float32
    min_valid_starts: int = 1          # PI steps wait until the buffer holds this many starts

    def validate(self) -> None:
        if int(self.capacity_steps) < 2:
            raise ConfigError(f"replay.capacity_steps: must be >= 2, got {self.capacity_steps}")
        if self.depth_format not in DEPTH_FORMATS:
            raise ConfigError(f"replay.depth_format: {self.depth_format!r}; allowed: "
                              f"{', '.join(DEPTH_FORMATS)}")
        if int(self.min_valid_starts) < 1:
            raise ConfigError(f"replay.min_valid_starts: must be >= 1, "
                              f"got {self.min_valid_starts}")


SAC_ENCODERS = ("paper", "identity")
SAC_ACTIVATIONS = ("tanh", "relu")


@dataclass
class SACConfig:
    """SAC settings (config section ``sac``); defaults follow Haarnoja et al. 2018 and
    stable-baselines3, except the actor's hidden sizes, which are the paper's head."""

    steps_per_iteration: int = 1000    # env steps per logged iteration (whole episodes)
    batch_size: int = 256
    learning_rate: float = 3e-4        # actor, critic (with phi) and temperature
    gamma: float = 0.99
    tau: float = 0.005
    learning_starts: int = 100         # uniform random actions for the first env steps
    train_freq: int = 1                # env steps between rounds of gradient steps
    gradient_steps: int = 1            # gradient steps per round
    critic_hidden: list[int] = field(default_factory=lambda: [256, 256])
    actor_hidden: list[int] | None = None   # None: policy.head_hidden (the paper's 64, 32)
    actor_activation: str = "tanh"     # the paper's head uses tanh
    encoder: str = "paper"             # paper: phi; identity: the flat observation
    init_alpha: float = 1.0
    learn_alpha: bool = True
    target_entropy: float | None = None  # None: -dim(A)
    log_std_min: float = -20.0
    log_std_max: float = 2.0
    max_grad_norm: float | None = None
    pi_every: int = 1                  # PI-SAC: one PI step every pi_every SAC steps

    def validate(self) -> None:
        for name in ("steps_per_iteration", "batch_size", "train_freq", "gradient_steps",
                     "pi_every"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"sac.{name}: must be an integer >= 1, "
                                  f"got {getattr(self, name)}")
        if int(self.learning_starts) < 0:
            raise ConfigError(f"sac.learning_starts: must be >= 0, got {self.learning_starts}")
        if not self.learning_rate > 0:
            raise ConfigError(f"sac.learning_rate: must be > 0, got {self.learning_rate}")
        if not 0.0 <= self.gamma <= 1.0:
            raise ConfigError(f"sac.gamma: must be in [0, 1], got {self.gamma}")
        if not 0.0 < self.tau <= 1.0:
            raise ConfigError(f"sac.tau: must be in (0, 1], got {self.tau}")
        if not self.init_alpha > 0:
            raise ConfigError(f"sac.init_alpha: must be > 0, got {self.init_alpha}")
        if not self.log_std_min < self.log_std_max:
            raise ConfigError(f"sac.log_std_min: must be < sac.log_std_max, got "
                              f"{self.log_std_min} and {self.log_std_max}")
        if self.max_grad_norm is not None and not self.max_grad_norm > 0:
            raise ConfigError(f"sac.max_grad_norm: must be > 0 or null, got {self.max_grad_norm}")
        if self.encoder not in SAC_ENCODERS:
            raise ConfigError(f"sac.encoder: {self.encoder!r}; allowed: {', '.join(SAC_ENCODERS)}")
        if self.actor_activation not in SAC_ACTIVATIONS:
            raise ConfigError(f"sac.actor_activation: {self.actor_activation!r}; allowed: "
                              f"{', '.join(SAC_ACTIVATIONS)}")
        for name in ("critic_hidden", "actor_hidden"):
            sizes = getattr(self, name)
            if sizes is None and name == "actor_hidden":
                continue
            if not sizes or any(int(h) < 1 for h in sizes):
                raise ConfigError(f"sac.{name}: a non-empty list of sizes >= 1, got {sizes}")


# algo -> the sections it reads beyond the common ones; `register_algorithm_sections` adds one
ALGORITHM_SECTIONS: dict[str, dict[str, Any]] = {
    "ars": {},
    "ars_e2e": {},
    "piars": {"pi": PIConfig, "replay": ReplayConfig},
    "sac": {"sac": SACConfig, "replay": ReplayConfig},
    "pisac": {"sac": SACConfig, "replay": ReplayConfig, "pi": PIConfig},
}


# algo -> the common sections it never reads: its dumped config (config.yaml, --print-config)
# leaves them out, and its presets must not set them (SAC steps one env in the learner).
IGNORED_SECTIONS: dict[str, tuple[str, ...]] = {
    "sac": ("ars", "backend"),
    "pisac": ("ars", "backend"),
}


def register_algorithm_sections(algo: str, sections: dict[str, Any]) -> None:
    """The sections of a new algorithm: name -> dataclass or "module:Dataclass"."""
    ALGORITHM_SECTIONS[algo] = dict(sections)


def algorithm_sections(algo: str) -> dict[str, type]:
    if algo not in ALGORITHM_SECTIONS:
        raise ConfigError(f"algo={algo!r} is unknown (allowed: {', '.join(ALGORITHM_SECTIONS)})")
    return {name: resolve(cls, f"config section {name!r} of algo={algo}")
            for name, cls in ALGORITHM_SECTIONS[algo].items()}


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
        # Algorithm sections read like the built-in ones: cfg.pi.k, cfg.replay, cfg.sac.
        extra = self.__dict__.get("extra") or {}
        if name in extra:
            return extra[name]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")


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
    if "pi" in sections and "k" in {f.name for f in dataclasses.fields(sections["pi"])}:
        data = _with_task_pi_k(data)
    extra = {}
    for name, section_cls in sections.items():
        extra[name] = from_dict(section_cls, data.pop(name, None) or {}, name)
    data.pop("extra", None)
    cfg = from_dict(Config, data)
    cfg.extra = extra
    return cfg


# The PI horizon k per task (paper Appendix A.1): 30 on indoor navigation, whose task needs a
# longer planning horizon, 5 on every other task.
INDOOR_NAVIGATION_PI_K = 30
DEFAULT_PI_K = 5


def default_pi_k(env_id: str) -> int:
    """k = 30 on indoor navigation (whatever the engine or version), 5 on every other task."""
    task = env_id.rpartition("/")[2]
    return INDOOR_NAVIGATION_PI_K if task.startswith("IndoorNavigation") else DEFAULT_PI_K


def _with_task_pi_k(data: dict[str, Any]) -> dict[str, Any]:
    """``data`` with ``pi.k`` set to the task's k when the config does not set it."""
    pi = data.get("pi")
    if pi is None:
        pi = {}
    if not isinstance(pi, dict) or pi.get("k") is not None:
        return data  # set explicitly (or malformed: from_dict names the field)
    env = data.get("env")
    env_id = env.get("id", EnvConfig.id) if isinstance(env, dict) else EnvConfig.id
    if not isinstance(env_id, str):
        return data  # from_dict reports env.id
    return {**data, "pi": {**pi, "k": default_pi_k(env_id)}}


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
    if cfg.algo not in ALGORITHM_SECTIONS:
        raise ConfigError(f"algo={cfg.algo!r} is unknown "
                          f"(allowed: {', '.join(ALGORITHM_SECTIONS)})")
    a = cfg.ars
    if a.num_directions < 1:
        raise ConfigError(f"ars.num_directions={a.num_directions} must be a positive integer")
    resolve_top_directions(a.variant, a.num_directions, a.top_directions)
    _positive("ars.step_size", a.step_size)
    _positive("ars.noise_std", a.noise_std)
    _positive("ars.noise_table_size", a.noise_table_size)
    if a.obs_clip is not None:
        _positive("ars.obs_clip", a.obs_clip)
    if not 0.0 <= a.record_fraction <= 1.0:
        raise ConfigError(f"ars.record_fraction={a.record_fraction} must be in [0, 1]")
    for name in ("adam_beta1", "adam_beta2"):
        beta = getattr(a, name)
        if not 0.0 <= beta < 1.0:
            raise ConfigError(f"ars.{name}={beta} must be in [0, 1)")
    _positive("ars.adam_eps", a.adam_eps)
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
        check = getattr(section, "validate", None)
        if callable(check):
            check()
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
    for name in IGNORED_SECTIONS.get(cfg.algo, ()):
        data.pop(name, None)
    return yaml.safe_dump(data, sort_keys=False)
