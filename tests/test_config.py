"""Typed configs: presets, dotted overrides, one-line errors naming field and allowed values."""

import pytest
import yaml

from piars import algorithm_registry as registry
from piars.algos.pi import default_pi_k
from piars.config import (
    available_presets,
    dump_config,
    load_config,
    parse_config,
    parse_override,
)
from piars.errors import ConfigError


def test_presets_exist_and_carry_the_paper_settings():
    assert {"swimmer_v1", "halfcheetah_v2t", "ars_mujoco_demo"} <= set(available_presets())
    sw = load_config("swimmer_v1")
    assert (sw.env.id, sw.ars.variant, sw.ars.num_directions, sw.ars.top_directions) == \
        ("Swimmer-v5", "V1", 1, 1)
    assert (sw.ars.step_size, sw.ars.noise_std) == (0.02, 0.01)
    hc = load_config("halfcheetah_v2t")
    assert (hc.ars.variant, hc.ars.num_directions, hc.ars.top_directions) == ("V2-t", 32, 4)
    assert (hc.ars.step_size, hc.ars.noise_std, hc.env.max_episode_steps) == (0.02, 0.03, 1000)


def test_overrides_use_dotted_paths_and_typed_values():
    cfg = load_config("ars_mujoco_demo", overrides=[
        "ars.num_directions=16", "ars.step_size=1e-3", "env.kwargs.reset_noise_scale=0.2",
        "seed=5", "backend.workers=null", "policy.searched=[weight]"])
    assert cfg.ars.num_directions == 16 and cfg.ars.step_size == 0.001
    assert cfg.env.kwargs == {"reset_noise_scale": 0.2}
    assert cfg.seed == 5 and cfg.backend.workers is None and cfg.policy.searched == ["weight"]
    assert parse_override("a.b=x=y") == ("a.b", "x=y")


def test_a_preset_description_names_the_overrides_that_changed_its_budget():
    plain = load_config("piars_quick").description
    changed = load_config("piars_quick", overrides=["ars.num_directions=16",
                                                    "train.max_episodes=5000"])
    assert changed.description == (
        f"{plain}; overrides: ars.num_directions=16 train.max_episodes=5000")
    assert load_config("piars_quick", overrides=["description=mine", "seed=3"]).description \
        == "mine"


def test_resolved_config_round_trips_through_yaml():
    import yaml

    cfg = load_config("halfcheetah_v2t", overrides=["ars.top_directions=8"])
    assert parse_config(yaml.safe_load(dump_config(cfg))) == cfg


@pytest.mark.parametrize(("override", "pattern"), [
    ("ars.num_dirs=3", r"unknown config key 'ars.num_dirs' \(allowed: variant, num_directions"),
    ("bogus.x=1", r"unknown config key 'bogus'"),
    ("ars.num_directions=abc", r"ars.num_directions='abc' has the wrong type \(allowed: an int"),
    ("ars.num_directions=2.5", r"ars.num_directions=2.5 has the wrong type"),
    ("ars.variant=V3", r"ars.variant='V3' .*allowed: one of 'V1', 'V1-t', 'V2', 'V2-t'"),
    ("ars.top_directions=40", r"ars.top_directions=40 must be between 1 and "
                              r"ars.num_directions=32"),
    ("ars.step_size=0", r"ars.step_size=0.0 must be positive"),
    ("ars.noise_std=-0.1", r"ars.noise_std=-0.1 must be positive"),
    ("env.id=NoSuchEnv-v0", r"env.id='NoSuchEnv-v0' is not a registered Gymnasium environment "
                            r"\(allowed: e.g."),
    ("backend.name=mpi", r"backend.name='mpi' .*allowed: one of 'serial', 'pool', 'ray'"),
    ("backend.workers=0", r"backend.workers=0 must be positive"),
    ("algo=ppo", r"algo='ppo' is unknown \(allowed: ars"),
    ("ars.record_fraction=2", r"ars.record_fraction=2.0 must be in \[0, 1\]"),
    ("policy.name=mlp", r"policy.name='mlp' is unknown \(allowed: linear"),
    ("ars.num_directions", r"must look like section.key=value"),
    ("env.id.x=1", r"env.id is not a section"),
])
def test_bad_input_is_one_line_naming_field_and_allowed_values(override, pattern):
    with pytest.raises(ConfigError, match=pattern) as info:
        load_config("halfcheetah_v2t", overrides=[override])
    assert "\n" not in str(info.value)


def test_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(config_file=tmp_path / "none.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("ars: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML at line"):
        load_config(config_file=bad)
    with pytest.raises(ConfigError, match=r"--preset 'nope' is unknown \(allowed: .*demo"):
        load_config("nope")
    good = tmp_path / "good.yaml"
    good.write_text("env:\n  id: Swimmer-v5\nars:\n  variant: V1\n  num_directions: 2\n")
    assert load_config(config_file=good).env.id == "Swimmer-v5"


def test_algorithms_can_register_their_own_sections():
    from dataclasses import dataclass

    @dataclass
    class PIConfig:
        k: int = 5
        lr: float = 1e-4

    import sys
    import types

    module = types.ModuleType("_piars_test_algo")
    module.PIConfig = PIConfig
    sys.modules["_piars_test_algo"] = module
    registry.register_algorithm("toy", "piars.algos.ars_algorithm:make_ars",
                                {"pi": "_piars_test_algo:PIConfig"})
    try:
        cfg = load_config("ars_mujoco_demo", overrides=["algo=toy", "pi.k=30"])
        assert cfg.pi == PIConfig(k=30)
        with pytest.raises(ConfigError, match="unknown config key 'pi.beta'"):
            load_config("ars_mujoco_demo", overrides=["algo=toy", "pi.beta=1"])
        with pytest.raises(ConfigError, match="unknown config key 'pi'"):
            load_config("ars_mujoco_demo", overrides=["pi.k=30"])  # algo ars has no pi section
    finally:
        registry.unregister_algorithm("toy")
        del sys.modules["_piars_test_algo"]


@pytest.mark.parametrize(("preset", "override", "pattern"), [
    ("piars_quick", "pi.k=0", r"pi.k: must be an integer >= 1"),
    ("piars_quick", "pi.reward_normalization=minmax",
     r"pi.reward_normalization: 'minmax'; allowed"),
    ("piars_quick", "replay.capacity_steps=1", r"replay.capacity_steps: must be >= 2"),
    ("ars_mujoco_demo", "sac.batch_size=0", r"sac\.batch_size"),
])
def test_algorithm_sections_are_checked_when_the_config_loads(preset, override, pattern):
    algo = "sac" if override.startswith("sac.") else "piars"
    with pytest.raises(ConfigError, match=pattern) as info:
        load_config(preset, overrides=[f"algo={algo}", override], validate_env=False)
    assert "\n" not in str(info.value)


INDOOR = "env.id=piars/IndoorNavigation-v0"


@pytest.mark.parametrize("preset", ["piars_quick", "piars_paper", "piars_demo"])
def test_pi_k_follows_the_task_unless_set(preset):
    # The paper (Appendix A.1): k = 30 on indoor navigation, 5 on every other task.
    assert load_config(preset, overrides=[INDOOR]).pi.k == 30
    assert load_config(preset).pi.k == 5  # uneven stepping stones
    for env_id in ("piars/QuincuncialPiles-v1", "piars/MovingPlatforms-v1"):
        assert load_config(preset, overrides=[f"env.id={env_id}"]).pi.k == 5
    assert load_config(preset, overrides=[INDOOR, "algo=pisac"]).pi.k == 30
    # An explicit pi.k wins, whichever order the overrides come in.
    assert load_config(preset, overrides=[INDOOR, "pi.k=7"]).pi.k == 7
    assert load_config(preset, overrides=["pi.k=7", INDOOR]).pi.k == 7


def test_the_run_folder_config_shows_the_resolved_pi_k():
    cfg = load_config("piars_quick", overrides=[INDOOR])
    dumped = yaml.safe_load(dump_config(cfg))  # what trainers write to config.yaml
    assert dumped["pi"]["k"] == 30
    # Read back (a resume), the k stays even if the task's default were different.
    assert parse_config(dumped).pi.k == 30
    dumped["env"]["id"] = "piars/UnevenSteppingStones-v1"
    assert parse_config(dumped).pi.k == 30
    assert default_pi_k("piars/IndoorNavigation-v0") == 30
    assert default_pi_k("piars/UnevenSteppingStones-v1") == 5


def test_presets_and_dumped_configs_carry_no_section_their_algorithm_ignores():
    import yaml

    from piars.config import preset_data

    assert "ars" in registry.ignored_sections("sac")
    for name in available_presets():
        cfg = load_config(name)
        ignored = set(registry.ignored_sections(cfg.algo))
        assert not ignored & set(preset_data(name)), name
        dumped = yaml.safe_load(dump_config(cfg))
        assert not ignored & set(dumped), name
        assert parse_config(dumped) == cfg, name  # the dump still reads back to the same config


def test_a_section_reads_as_an_attribute_with_its_defaults_when_the_config_has_none():
    from piars.algos.pi import PIConfig
    from piars.config import Config

    cfg = Config(algo="piars")  # built in code, not loaded: no pi section yet
    assert cfg.pi == PIConfig()
    cfg.pi.batch_size = 8
    assert cfg.pi.batch_size == 8  # the defaults are kept, so edits to them stay
    with pytest.raises(AttributeError):
        Config(algo="ars").pi  # noqa: B018  (ARS reads no pi section)
    cfg.pi.k = 0
    with pytest.raises(ConfigError, match="pi.k: must be an integer >= 1"):
        cfg.pi  # noqa: B018  (a section is checked when it is read)
