"""Bad input gets one clear line and exit code 2; bad actions and broken physics are caught.

The command-line table runs the real `piars.cli.main`: each row is the arguments after
``piars train`` and the exact last line printed on stderr. Rows whose message lists allowed
values that other modules may extend (presets, algorithms, policies, environments) build that
list from the same registries the CLI reads, so the expected line is still exact.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pybullet
import pytest

import piars  # noqa: F401  (registers the piars environment ids)
from piars import cli
from piars.algorithm_registry import ALGORITHMS
from piars.config import ARSConfig, Config, available_presets
from piars.runtime.policies import POLICIES

PRESET = "swimmer_v1"  # num_directions=1, 16 searched parameters


def _allowed_keys(cls: type) -> str:
    import dataclasses

    return ", ".join(f.name for f in dataclasses.fields(cls) if f.name != "extra")


def _env_list() -> str:
    mujoco = sorted(k for k in gym.registry if k.endswith("-v5"))[:6]
    ours = sorted(k for k in gym.registry if k.startswith("piars/"))
    return ", ".join(ours + mujoco)


# (test id, argv after "train" with {tmp} for the test folder, expected last stderr line)
CASES: list[tuple[str, list[str], str]] = [
    ("unknown-preset", ["--preset", "nope"],
     "piars: error: --preset 'nope' is unknown (allowed: {presets})"),
    ("missing-config-file", ["--config", "{tmp}/missing.yaml"],
     "piars: error: config file '{tmp}/missing.yaml' does not exist"),
    ("config-not-yaml", ["--config", "{tmp}/bad.yaml"],
     "piars: error: config file '{tmp}/bad.yaml' is not valid YAML at line 2"),
    ("config-is-a-list", ["--config", "{tmp}/list.yaml"],
     "piars: error: config file '{tmp}/list.yaml' must hold a mapping of sections"),
    ("section-not-a-mapping", ["--config", "{tmp}/section.yaml"],
     "piars: error: ars=5 has the wrong type (allowed: ARSConfig)"),
    ("misspelt-key", ["--preset", PRESET, "ars.num_direction=4"],
     "piars: error: unknown config key 'ars.num_direction' (allowed: {ars_keys})"),
    ("unknown-section", ["--preset", PRESET, "foo.bar=1"],
     "piars: error: unknown config key 'foo' (allowed: {config_keys})"),
    ("zero-directions", ["--preset", PRESET, "ars.num_directions=0"],
     "piars: error: ars.num_directions=0 must be a positive integer"),
    ("directions-not-a-number", ["--preset", PRESET, "ars.num_directions=abc"],
     "piars: error: ars.num_directions='abc' has the wrong type (allowed: an integer)"),
    ("unknown-variant", ["--preset", PRESET, "ars.variant=V3"],
     "piars: error: ars.variant='V3' has the wrong type "
     "(allowed: one of 'V1', 'V1-t', 'V2', 'V2-t')"),
    ("negative-step-size", ["--preset", PRESET, "ars.step_size=-1"],
     "piars: error: ars.step_size=-1.0 must be positive"),
    ("zero-noise", ["--preset", PRESET, "ars.noise_std=0"],
     "piars: error: ars.noise_std=0.0 must be positive"),
    ("top-above-directions", ["--preset", "halfcheetah_v2t", "ars.top_directions=100"],
     "piars: error: ars.top_directions=100 must be between 1 and ars.num_directions=32"),
    ("record-fraction-above-one", ["--preset", PRESET, "ars.record_fraction=1.5"],
     "piars: error: ars.record_fraction=1.5 must be in [0, 1]"),
    ("adam-beta-one", ["--preset", PRESET, "ars.adam_beta1=1.0"],
     "piars: error: ars.adam_beta1=1.0 must be in [0, 1)"),
    ("unknown-optimizer", ["--preset", PRESET, "ars.optimizer=rmsprop"],
     "piars: error: ars.optimizer='rmsprop' has the wrong type (allowed: one of 'sgd', 'adam')"),
    ("noise-table-too-small", ["--preset", PRESET, "ars.noise_table_size=10"],
     "piars: error: ars.noise_table_size=10 must be at least the number of searched "
     "parameters (16)"),
    ("unknown-env", ["--preset", PRESET, "env.id=NoSuchEnv-v0"],
     "piars: error: env.id='NoSuchEnv-v0' is not a registered Gymnasium environment "
     "(allowed: e.g. {envs}, ...)"),
    ("zero-horizon", ["--preset", PRESET, "env.max_episode_steps=0"],
     "piars: error: env.max_episode_steps=0 must be positive"),
    ("zero-eval-every", ["--preset", PRESET, "eval.every=0"],
     "piars: error: eval.every=0 must be positive"),
    ("negative-eval-episodes", ["--preset", PRESET, "eval.episodes=-1"],
     "piars: error: eval.episodes=-1 must be 0 or more"),
    ("zero-workers", ["--preset", PRESET, "--workers", "0"],
     "piars: error: backend.workers=0 must be positive"),
    ("workers-not-a-number", ["--preset", PRESET, "--workers", "abc"],
     "piars train: error: argument --workers: invalid int value: 'abc'"),
    ("unknown-backend-flag", ["--preset", PRESET, "--backend", "gpu"],
     "piars train: error: argument --backend: invalid choice: 'gpu' "
     "(choose from 'serial', 'pool', 'ray')"),
    ("unknown-backend-key", ["--preset", PRESET, "backend.name=slurm"],
     "piars: error: backend.name='slurm' has the wrong type "
     "(allowed: one of 'serial', 'pool', 'ray')"),
    ("negative-iterations", ["--preset", PRESET, "train.max_iterations=-5"],
     "piars: error: train.max_iterations=-5 must be positive"),
    ("zero-wall-time", ["--preset", PRESET, "train.max_wall_s=0"],
     "piars: error: train.max_wall_s=0.0 must be positive"),
    ("zero-checkpoint-every", ["--preset", PRESET, "train.checkpoint_every=0"],
     "piars: error: train.checkpoint_every=0 must be positive"),
    ("zero-keep-checkpoints", ["--preset", PRESET, "train.keep_checkpoints=0"],
     "piars: error: train.keep_checkpoints=0 must be positive"),
    ("unknown-policy", ["--preset", PRESET, "policy.name=mlpx"],
     "piars: error: policy.name='mlpx' is unknown (allowed: {policies})"),
    ("unknown-algo", ["--preset", PRESET, "algo=ppo"],
     "piars: error: algo='ppo' is unknown (allowed: {algos})"),
    ("seed-not-a-number", ["--preset", PRESET, "seed=abc"],
     "piars: error: seed='abc' has the wrong type (allowed: an integer)"),
    ("override-empty-key", ["--preset", PRESET, "ars.=3"],
     "piars: error: override 'ars.=3' must look like section.key=value "
     "(e.g. ars.num_directions=16)"),
    ("override-into-a-value", ["--preset", PRESET, "ars.num_directions.x=3"],
     "piars: error: override 'ars.num_directions.x': ars.num_directions is not a section"),
    ("unknown-flag", ["--preset", PRESET, "--frobnicate"],
     "piars train: error: unrecognized argument: --frobnicate"),
    ("preset-and-config", ["--preset", PRESET, "--config", "{tmp}/bad.yaml"],
     "piars train: error: argument --config: not allowed with argument --preset"),
    ("run-dir-not-empty", ["--preset", PRESET, "--run-dir", "{tmp}/full"],
     "piars: error: --run-dir '{tmp}/full' already exists and is not empty "
     "(allowed: a new or empty folder, or --resume '{tmp}/full')"),
    ("resume-no-run-folder", ["--resume", "{tmp}/empty"],
     "piars: error: --resume '{tmp}/empty': no run folder there "
     "('{tmp}/empty/config.yaml' is missing)"),
    ("resume-with-run-dir", ["--resume", "{tmp}/empty", "--run-dir", "{tmp}/other"],
     "piars: error: --run-dir cannot be combined with --resume (the run folder is RUN_DIR)"),
    ("resume-changes-algorithm", ["--resume", "{tmp}/nockpt", "ars.step_size=0.1"],
     "piars: error: override 'ars.step_size' cannot change on --resume "
     "(allowed: train.*, backend.*)"),
    ("resume-without-checkpoint", ["--resume", "{tmp}/nockpt"],
     "piars: error: --resume '{tmp}/nockpt': no checkpoint in '{tmp}/nockpt/checkpoints'"),
]


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    (tmp_path / "bad.yaml").write_text("ars: [1, 2\n")
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    (tmp_path / "section.yaml").write_text("ars: 5\n")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("")
    (tmp_path / "empty").mkdir()
    (tmp_path / "nockpt").mkdir()
    (tmp_path / "nockpt" / "config.yaml").write_text("algo: ars\nenv:\n  id: Swimmer-v5\n")
    # A row logged, yet no checkpoint: not a failed start, which --resume would start again.
    (tmp_path / "nockpt" / "metrics.csv").write_text("iteration,episodes\n1,8\n")
    monkeypatch.chdir(tmp_path)  # nothing may land in the repository's runs/
    return tmp_path


def test_table_is_large_enough():
    assert len(CASES) >= 20
    assert len({c[0] for c in CASES}) == len(CASES)


@pytest.mark.parametrize(("argv", "expected"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_command_line_gives_one_line_and_exit_2(argv, expected, workdir, capsys):
    fill = dict(tmp=str(workdir), presets=", ".join(available_presets()),
                ars_keys=_allowed_keys(ARSConfig), config_keys=_allowed_keys(Config),
                envs=_env_list(), policies=", ".join(POLICIES), algos=", ".join(ALGORITHMS))
    args = ["train", *[a.format(**fill) for a in argv], "--no-progress"]
    try:
        code = cli.main(args)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert err and err[-1] == expected.format(**fill)
    if err[-1].startswith("piars: error:") and "unrecognized" not in err[-1]:
        assert len(err) == 1  # our own errors print no usage block
    assert not (workdir / "runs").exists()  # no run was started


def test_real_cli_process_exits_2(workdir):
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "piars.cli", "train", "--preset", PRESET,
                           "ars.num_directions=0"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip() == "piars: error: ars.num_directions=0 must be a positive integer"


# ------------------------------------------------------------ environments

PIARS_ENVS = sorted(k for k in gym.registry if k.startswith("piars/"))


def test_non_finite_action_is_refused_by_every_piars_env():
    assert len(PIARS_ENVS) >= 2
    for env_id in PIARS_ENVS:
        env = gym.make(env_id, disable_env_checker=True)
        try:
            env.reset(seed=0)
            for i, bad in enumerate((math.nan, math.inf, -math.inf)):
                action = np.zeros(env.action_space.shape)
                action[3 + i] = bad
                pattern = rf"^action\[{3 + i}\] \(\w+\) is -?(nan|inf): actions must be finite"
                with pytest.raises(ValueError, match=pattern):
                    env.step(action)
            # the refused action changed nothing: a good one still steps
            env.step(np.zeros(env.action_space.shape))
        finally:
            env.close()


def _kick_base(base, velocity: float) -> None:
    """Sets the base's x velocity behind the environment's back (a blown-up simulation)."""
    world = base.world
    if base.engine == "pybullet":
        pybullet.resetBaseVelocity(world.body_id, [velocity, 0.0, 0.0], [0.0, 0.0, 0.0],
                                   physicsClientId=world.client)
    else:
        world.data.qvel[0] = velocity


@pytest.mark.parametrize("engine", ["mujoco", "pybullet"])
@pytest.mark.parametrize("velocity", [1e6, math.nan])
def test_non_finite_physics_ends_the_episode_with_its_reason(velocity, engine):
    env = gym.make("piars/FlatGround-v0", disable_env_checker=True, engine=engine)
    try:
        obs, _ = env.reset(seed=1)
        base = env.unwrapped
        _kick_base(base, velocity)
        obs2, reward, terminated, truncated, info = env.step(np.zeros(env.action_space.shape))
        assert terminated and not truncated
        assert info["termination_reason"] == "non_finite_state"
        assert reward == 0.0
        # the last good observation comes back, not the broken state
        parts = obs2.values() if isinstance(obs2, dict) else [obs2]
        assert all(np.isfinite(np.asarray(v, np.float64)).all() for v in parts)
    finally:
        env.close()
