"""piars eval and piars render on a tiny PI-ARS run folder."""

import json

import numpy as np
import pytest
import yaml

from piars.cli import main
from piars.config import load_config
from piars.envs.rendering import chase_view, overhead_view, project_px
from piars.experiment import pretrained
from piars.experiment.evaluate import episode_seeds, evaluate_run
from piars.experiment.pretrained import (
    available,
    metadata,
    package_policy,
    pretrained_name,
    shipped_for,
)
from piars.experiment.render import LEG_COLORS_RGB, compose_frame, render_run
from piars.experiment.runner import Runner
from piars.runtime.rollout import RolloutSpec

ENV_ID = "piars/EasySteppingStones-v1"


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory):
    """(run folder, the engine's own unperturbed return for the first eval seed)."""
    run_dir = tmp_path_factory.mktemp("eval") / "run"
    cfg = load_config("piars_tiny", overrides=[
        "seed=4", f"env.id={ENV_ID}", "env.kwargs.time_limit_s=0.3", "env.max_episode_steps=4"])
    with Runner(cfg, run_dir) as runner:
        runner.train()
        seed = episode_seeds(0, 1)[0]
        (engine,) = runner.algorithm.search.run([RolloutSpec(0, 0, -1, seed, train=False)])
    return run_dir, engine.raw_return


def test_eval_writes_json_and_matches_the_training_rollouts(trained_run):
    run_dir, engine_return = trained_run
    summary = evaluate_run(run_dir, episodes=2, seed=0)
    data = json.loads((run_dir / "eval.json").read_text())
    assert data["task"] == ENV_ID and data["episodes"] == 2 and data["iteration"] == 1
    returns = np.array([r["episode_return"] for r in data["results"]])
    # the first episode is the engine's own unperturbed rollout from the same seed
    assert returns[0] == pytest.approx(engine_return, abs=1e-9)
    assert data["return_mean"] == pytest.approx(returns.mean())
    assert data["return_sem"] == pytest.approx(returns.std(ddof=1) / np.sqrt(2))
    assert sum(data["termination_counts"].values()) == 2
    assert 0.0 <= data["success_rate"] <= 1.0
    assert all(r["distance_m"] >= 0.0 for r in data["results"])
    # horizon 4 steps of the training config, shorter than the 0.3 s time limit (6 steps)
    assert data["termination_counts"] == {"max_episode_steps": 2}
    assert summary.table().startswith(ENV_ID)
    again = evaluate_run(run_dir, episodes=2, seed=0, write=False)
    assert [r.episode_return for r in again.results] == list(returns)


def test_eval_cli_on_another_task(trained_run, capsys):
    import torch

    run_dir, _ = trained_run
    torch.set_num_threads(2)  # what a fresh process on two cores starts with
    code = main(["eval", str(run_dir), "--task", "piars/FourStoneCourse-v1", "--episodes", "1",
                 "--time-limit-s", "0.2", "--seed", "3"])
    assert code == 0
    out = capsys.readouterr().out
    assert "success rate" in out and "time_limit" in out
    data = json.loads((run_dir / "eval-piars_FourStoneCourse-v1.json").read_text())
    assert data["task"] == "piars/FourStoneCourse-v1"
    assert data["termination_counts"] == {"time_limit": 1}
    assert data["results"][0]["steps"] == 4
    assert torch.get_num_threads() == 1  # it rolls out as a worker does: one torch thread


def test_eval_on_the_other_engine(trained_run):
    run_dir, _ = trained_run
    summary = evaluate_run(run_dir, episodes=1, seed=0, engine="pybullet")
    data = json.loads((run_dir / "eval-pybullet.json").read_text())
    assert data["engine"] == "pybullet" and summary.episodes == 1
    assert data["termination_counts"] == {"max_episode_steps": 1}
    mujoco = evaluate_run(run_dir, episodes=1, seed=0, write=False)  # the training engine
    assert summary.results[0].episode_return != mujoco.results[0].episode_return


@pytest.mark.parametrize("args, message", [
    (["--episodes", "0"], "--episodes"),
    (["--task", "piars/Nope-v0"], "env.id"),
    (["--task", "piars/MovingPlatforms-v1"], "observation"),  # 3-frame stacks: incompatible
    # Same shapes, other camera layout: the policy would read the images wrongly.
    (["--task", "piars/FourStoneCourse-v0"], "cameras are laid out as 'front45'"),
    (["--time-limit-s", "-1"], "--time-limit-s"),
    (["--engine", "ode"], "--engine"),
])
def test_eval_cli_errors(trained_run, capsys, args, message):
    run_dir, _ = trained_run
    assert main(["eval", str(run_dir), *args]) == 2
    assert message in capsys.readouterr().err


def test_render_writes_a_video(trained_run, tmp_path):
    import imageio.v2 as imageio

    run_dir, _ = trained_run
    path = render_run(run_dir, tmp_path / "walk.gif", seconds=0.2)
    frames = imageio.mimread(path)
    assert len(frames) >= 4 and frames[0].shape[:2] == (360, 480)
    assert main(["render", str(run_dir), "--seconds", "0.1"]) == 0
    assert (run_dir / "videos").is_dir() and any((run_dir / "videos").iterdir())


def test_compose_frame_draws_footholds_and_insets():
    view = np.zeros((120, 200, 3), np.uint8)
    inset = np.full((24, 32, 3), 200, np.uint8)
    points = np.array([[100.0, 80.0], [150.0, 80.0], [np.nan, 0.0], [50.0, 100.0]])
    frame = compose_frame(view, [("front", inset), ("rear", inset)], points,
                          np.array([True, False, True, True]))
    assert tuple(frame[80, 100]) == LEG_COLORS_RGB[0]          # swinging leg: filled dot
    assert tuple(frame[80, 150]) == (0, 0, 0)                  # standing leg: a ring
    assert tuple(frame[80, 150 + 6]) != (0, 0, 0)
    assert tuple(frame[10, 10]) == (200, 200, 200)             # front inset, top left
    assert tuple(frame[10, 200 - 10]) == (200, 200, 200)       # rear inset, top right


@pytest.mark.parametrize("engine", ["mujoco", "pybullet"])
def test_video_camera_projects_its_target_to_the_centre(engine):
    from physics_worlds import box_world

    world = box_world(engine)
    try:
        target = np.array([1.0, 2.0, 0.5])
        for view in (chase_view(target), overhead_view(target, np.array([4.0, 2.0]))):
            rgb = world.render_rgb(np.asarray(view.eye_world), np.asarray(view.target_world),
                                   np.asarray(view.up_world), view.fov_deg, 160, 120)
            assert rgb.shape == (120, 160, 3) and rgb.dtype == np.uint8
            (x, y), = project_px(view.clip_from_world(160 / 120), 160, 120, target[None])
            assert x == pytest.approx(80.0, abs=0.5) and y == pytest.approx(60.0, abs=0.5)
    finally:
        world.close()


def test_a_packaged_policy_acts_and_evaluates_like_its_run(trained_run, tmp_path, monkeypatch,
                                                           capsys):
    run_dir, _ = trained_run
    root = tmp_path / "pretrained"
    dest = package_policy(run_dir, "tiny_stones", root=root, info={"measured": "in a test"},
                          description="seed 0 of a test run")
    (slim,) = (dest / "checkpoints").glob("*.pt")
    full = sorted((run_dir / "checkpoints").glob("ckpt_*.pt"))[-1]
    assert slim.stat().st_size < full.stat().st_size / 2  # no replay, optimiser or PI nets
    assert available(root) == ["tiny_stones"]
    assert metadata("tiny_stones", root)["measured"] == "in a test"
    shipped_config = yaml.safe_load((dest / "config.yaml").read_text())
    run_config = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert shipped_config["description"] == "seed 0 of a test run"
    assert {**shipped_config, "description": None} == {**run_config, "description": None}
    original = evaluate_run(run_dir, episodes=2, seed=5, write=False)
    shipped = evaluate_run(dest, episodes=2, seed=5, write=False)
    assert [r.episode_return for r in shipped.results] == [r.episode_return
                                                           for r in original.results]
    monkeypatch.setattr(pretrained, "PRETRAINED_DIR", root)
    assert main(["eval", "--pretrained", "tiny_stones", "--episodes", "1"]) == 0
    assert "success rate" in capsys.readouterr().out
    assert not (dest / "eval.json").exists()  # a shipped policy's folder is not written to
    assert main(["render", "--pretrained", "tiny_stones", "--seconds", "0.1",
                 "--out", str(tmp_path / "shipped.gif")]) == 0
    assert (tmp_path / "shipped.gif").stat().st_size > 0
    assert main(["eval", "--pretrained", "nope"]) == 2
    assert "allowed: tiny_stones" in capsys.readouterr().err
    assert main(["eval", str(run_dir), "--pretrained", "tiny_stones"]) == 2
    assert "exactly one" in capsys.readouterr().err


def test_shipped_policy_names_follow_the_task_ids():
    assert pretrained_name("piars/UnevenSteppingStones-v0") == "uneven_stepping_stones"
    assert pretrained_name("piars/QuincuncialPiles-v0") == "quincuncial_piles"
    # a later camera layout's policy never takes the name of the first one's
    assert pretrained_name("piars/UnevenSteppingStones-v1") == "uneven_stepping_stones_v1"


def test_the_demo_films_the_layouts_searched_policy_then_the_student(tmp_path):
    root = tmp_path / "pretrained"
    for name in ("uneven_stepping_stones", "uneven_stepping_stones_student"):
        (root / name).mkdir(parents=True)
        (root / name / "config.yaml").write_text("algo: piars\n")
    # no -v1 policy shipped: the first layout's, then the student
    assert shipped_for("piars/UnevenSteppingStones-v1", root) == [
        "uneven_stepping_stones", "uneven_stepping_stones_student"]
    (root / "uneven_stepping_stones_v1").mkdir()
    (root / "uneven_stepping_stones_v1" / "config.yaml").write_text("algo: piars\n")
    assert shipped_for("piars/UnevenSteppingStones-v1", root) == [
        "uneven_stepping_stones_v1", "uneven_stepping_stones_student"]
    assert shipped_for("piars/UnevenSteppingStones-v0", root) == [
        "uneven_stepping_stones", "uneven_stepping_stones_student"]
    assert shipped_for("piars/QuincuncialPiles-v0", root) == []


def test_eval_shows_a_progress_bar_on_stderr(trained_run, capsys):
    run_dir, _ = trained_run
    assert main(["eval", str(run_dir), "--episodes", "2"]) == 0
    captured = capsys.readouterr()
    assert "2/2" in captured.err and "episode" in captured.err
    assert "2/2" not in captured.out  # the table alone on stdout
    assert main(["eval", str(run_dir), "--episodes", "1", "--no-progress"]) == 0
    assert "1/1" not in capsys.readouterr().err


def test_render_films_several_episodes_into_one_video(trained_run, tmp_path):
    import imageio.v2 as imageio

    run_dir, _ = trained_run
    one = imageio.mimread(render_run(run_dir, tmp_path / "one.gif", seconds=0.1))
    assert main(["render", str(run_dir), "--seconds", "0.1", "--episodes", "3",
                 "--out", str(tmp_path / "three.gif")]) == 0
    three = imageio.mimread(tmp_path / "three.gif")
    assert len(three) == 3 * len(one)


def test_render_refuses_a_video_format_it_cannot_write_before_filming(trained_run, tmp_path,
                                                                        capsys):
    run_dir, _ = trained_run
    assert main(["render", str(run_dir), "--out", str(tmp_path / "x.webm")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and ".webm" in err[0] and ".mp4, .gif" in err[0]
    assert not (tmp_path / "x.webm").exists()
    assert main(["render", str(run_dir), "--episodes", "0"]) == 2
    assert "--episodes" in capsys.readouterr().err


def test_a_policy_on_its_own_older_version_is_evaluated_without_gymnasiums_warning(
        tmp_path):
    import warnings

    import gymnasium as gym

    cfg = load_config("piars_tiny", overrides=[
        "env.id=piars/EasySteppingStones-v0", "env.kwargs.time_limit_s=0.1",
        "env.max_episode_steps=2", "eval.episodes=1"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # training on -v0 is warned of
        with Runner(cfg, tmp_path / "run") as runner:
            runner.train()
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        evaluate_run(tmp_path / "run", episodes=1, write=False)  # its own version: silent
    with pytest.warns(DeprecationWarning, match="is out of date"):  # a user's own make: warned
        gym.make("piars/EasySteppingStones-v0", cameras=False).close()
