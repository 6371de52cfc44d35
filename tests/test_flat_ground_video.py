"""The flat-walk video entry point writes a playable file (MP4, or GIF on request)."""

import imageio.v2 as imageio
import pytest

from piars.errors import ConfigError
from piars.experiment import video


@pytest.mark.parametrize("name", ["walk.mp4", "walk.gif"])
def test_video_of_the_flat_walk(tmp_path, name):
    out = tmp_path / name
    assert video.main(["--env", "piars/FlatGround-v0", "--seconds", "0.5", "--out", str(out)]) == 0
    # (list() of an MP4 reader fails: its length hint is infinite)
    frames = imageio.mimread(out) if name.endswith(".gif") else [f for f in imageio.get_reader(out)]
    assert len(frames) == 11  # the reset frame and 10 policy steps
    assert frames[0].shape[:2] == (360, 480)
    assert frames[0].std() > 5  # not a blank image


def test_unknown_env_is_a_config_error():
    with pytest.raises(ConfigError, match="--env"):
        video.record("piars/NoSuchEnv-v0", 1.0, "x.mp4")
