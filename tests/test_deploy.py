"""piars.deploy: the fixed-rate loop's timing, log record and replay, the simulator as a robot."""

import numpy as np
import pytest

from piars.deploy import ControlLoop, LogRecorder, ReplayRobot, Robot, SensorReading, SimRobot
from piars.deploy.policy import _FrameStacks
from piars.deploy.replay_robot import load_log
from piars.errors import ConfigError


class FakeClock:
    def __init__(self):
        self.now = 0.0
        self.slept = []

    def __call__(self):
        return self.now

    def sleep(self, dt):
        self.slept.append(dt)
        self.now += dt


class CountingRobot(Robot):
    """A robot whose sensors cost ``read_s`` on the fake clock; it stops after ``limit`` steps."""

    policy_dt_s = 0.05

    def __init__(self, clock, read_s=0.0, limit=None):
        self.clock, self.read_s, self.limit = clock, read_s, limit
        self.commands = []
        self.reads = 0

    def read_sensors(self):
        self.clock.now += self.read_s
        self.reads += 1
        frame = np.full((48, 64), 1.0, np.float32)
        return SensorReading(frame, frame, np.zeros(48, np.float32), self.clock.now)

    def send_command(self, command):
        self.commands.append((self.clock.now, np.asarray(command).copy()))

    def stop_reason(self):
        return "done" if self.limit is not None and len(self.commands) >= self.limit else None


def busy_policy(clock, durations_s):
    durations = iter(durations_s)

    def policy(reading):
        clock.now += next(durations)
        return np.zeros(20, np.float32)

    return policy


def test_loop_keeps_the_period_and_counts_overruns():
    clock = FakeClock()
    robot = CountingRobot(clock, read_s=0.001)
    # policy times: fast, fast, one overrun (70 ms > 50 ms), fast again
    policy = busy_policy(clock, [0.002, 0.002, 0.07, 0.002, 0.002, 0.002])
    stats = ControlLoop(robot, policy, clock=clock, sleep=clock.sleep).run(max_steps=6)
    assert stats.steps == 6 and stats.overruns == 1 and stats.stopped_by == "max_steps"
    ticks = [t for t, _ in robot.commands]
    # the loop starts after reset's reading (1 ms); step 0 uses that reading, later steps read
    # for 1 ms; each policy call takes 2 ms
    assert ticks[0] == pytest.approx(0.003)
    assert ticks[1] == pytest.approx(0.054)
    # after the overrun the next step starts at once, then the 50 ms schedule resumes
    assert ticks[3] - ticks[2] == pytest.approx(0.003)
    assert ticks[4] - ticks[3] == pytest.approx(0.05)
    assert stats.policy_ms["max"] == pytest.approx(70.0)
    assert stats.policy_ms["p50"] == pytest.approx(2.0)
    assert stats.period_ms["p50"] == pytest.approx(50.0)
    assert stats.rate_hz == pytest.approx(20.0)
    assert "overruns" in stats.table()


def test_loop_stops_on_robot_reason_and_duration():
    clock = FakeClock()
    robot = CountingRobot(clock, limit=3)
    stats = ControlLoop(robot, busy_policy(clock, [0.001] * 10), clock=clock,
                        sleep=clock.sleep).run()
    assert stats.steps == 3 and stats.stopped_by == "done"
    clock = FakeClock()
    robot = CountingRobot(clock)
    stats = ControlLoop(robot, busy_policy(clock, [0.001] * 100), rate_hz=10.0, clock=clock,
                        sleep=clock.sleep).run(duration_s=0.45)
    assert stats.stopped_by == "duration" and stats.steps == 5


def test_non_realtime_loop_never_sleeps():
    clock = FakeClock()
    robot = CountingRobot(clock, limit=4)
    stats = ControlLoop(robot, busy_policy(clock, [0.01, 0.2, 0.01, 0.01]), realtime=False,
                        clock=clock, sleep=clock.sleep).run()
    assert clock.slept == [] and stats.steps == 4 and stats.overruns == 1


def test_loop_rejects_bad_rate():
    with pytest.raises(ConfigError):
        ControlLoop(CountingRobot(FakeClock()), lambda r: np.zeros(20), rate_hz=0.0)


def test_log_round_trip_and_replay(tmp_path):
    rng = np.random.default_rng(0)
    recorder = LogRecorder(0.05)
    readings = []
    for t in range(3):
        r = SensorReading(rng.random((30, 40), dtype=np.float32),
                          rng.random((30, 40), dtype=np.float32),
                          rng.random(48, dtype=np.float32), 0.05 * t,
                          rng.random(2, dtype=np.float32))
        readings.append(r)
        recorder.add(r, np.full(20, t, np.float32))
    path = recorder.save(tmp_path / "log.npz")
    replay = ReplayRobot(path)
    assert replay.length == 3 and replay.policy_dt_s == pytest.approx(0.05)
    seen = []
    stats = ControlLoop(replay, lambda r: (seen.append(r), -r.proprio[:20])[1],
                        realtime=False).run()
    assert stats.steps == 3 and stats.stopped_by == "log_end"
    for original, got in zip(readings, seen, strict=True):
        np.testing.assert_array_equal(original.depth_front_m, got.depth_front_m)
        np.testing.assert_array_equal(original.goal, got.goal)
        assert got.time_s == pytest.approx(original.time_s)
    np.testing.assert_array_equal(replay.sent_commands,
                                  -np.stack([r.proprio[:20] for r in readings]))
    np.testing.assert_array_equal(replay.recorded_commands[:, 0], [0, 1, 2])
    with pytest.raises(RuntimeError):
        replay.read_sensors()


def test_load_log_rejects_other_files(tmp_path):
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ConfigError, match="format"):
        load_log(tmp_path / "other.npz")
    with pytest.raises(ConfigError, match="does not exist"):
        load_log(tmp_path / "none.npz")
    with pytest.raises(ConfigError):
        LogRecorder().arrays()


def test_sim_robot_gives_raw_frames_and_ends_with_the_episode():
    robot = SimRobot("piars/EasySteppingStones-v1", seed=2, raw_size_px=(80, 60),
                     env_kwargs={"time_limit_s": 0.2})
    with robot:
        stats = ControlLoop(robot, lambda r: np.zeros(20, np.float32), realtime=False).run(
            max_steps=50)
        assert stats.stopped_by == "time_limit" and stats.steps == 4
        reading = robot.read_sensors()
        assert reading.depth_front_m.shape == (60, 80)
        assert reading.depth_rear_m.shape == (60, 80)
        assert reading.proprio.shape == (48,) and reading.goal is None
        # raw frames: sensor noise leaves holes (0) that the pipeline must fill
        assert (reading.depth_front_m == 0).any() or (reading.depth_rear_m == 0).any()
        np.testing.assert_array_equal(reading.proprio, robot.last_observation["proprio"])
        assert robot.episode_return != 0.0
        with pytest.raises(RuntimeError):
            robot.send_command(np.zeros(20, np.float32))
        robot.reset()
        assert robot.stop_reason() is None
    with pytest.raises(ConfigError):
        SimRobot("piars/FlatGround-v0")


def test_frame_stacks_start_full_of_the_first_frame():
    stacks = _FrameStacks(3)
    stacks.push("a0", "b0")
    assert list(stacks.front) == ["a0", "a0", "a0"]
    stacks.push("a1", "b1")
    assert list(stacks.front) == ["a0", "a0", "a1"] and list(stacks.rear) == ["b0", "b0", "b1"]
