"""The 50 Hz real-time controller: deadline accounting on a simulated clock, holding the last targets, MuJoCo backend."""

import gymnasium as gym
import numpy as np
import pytest

from dmloco_algos.deploy.realtime import (
    JointTargetMap,
    MujocoRobot,
    RealTimeController,
    WallClock,
    evaluate_with_latency,
    latency_steps,
    set_action_delay,
)
from dmloco_gym.robots import aliengo
from dmloco_gym.wrappers import FrameHistory

PERIOD = aliengo.CONTROL_DT


class FakeClock:
    """Time that passes only when someone sleeps or a policy 'computes'."""

    def __init__(self) -> None:
        self.t = 100.0

    def now(self) -> float:
        return self.t

    def sleep_until(self, t: float) -> None:
        self.t = max(self.t, t)


class FakeRobot:
    def __init__(self, clock: FakeClock) -> None:
        self.clock = clock
        self.writes: list[tuple[float, np.ndarray]] = []

    def read_observation(self) -> dict[str, np.ndarray]:
        return {"state": np.zeros((4, 42), np.float32), "goal": np.zeros((4, 7), np.float32)}

    def write_joint_targets(self, targets: np.ndarray) -> None:
        self.writes.append((self.clock.now(), targets))


class SlowPolicy:
    """Takes ``latencies[i % len]`` seconds of the fake clock on call i; returns the call index as its action."""

    privileged_obs, history_length = False, 4

    def __init__(self, clock: FakeClock, latencies: list[float]) -> None:
        self.clock, self.latencies, self.calls = clock, latencies, 0

    def __call__(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        self.clock.t += self.latencies[self.calls % len(self.latencies)]
        self.calls += 1
        return np.full((1, 12), 0.01 * self.calls)

    def reset(self, mask=None) -> None:
        pass


def run(latencies: list[float], seconds: float = 1.0, deadline_s: float | None = None):
    clock = FakeClock()
    robot = FakeRobot(clock)
    policy = SlowPolicy(clock, latencies)
    stats = RealTimeController(policy, robot, PERIOD, deadline_s).run(seconds)
    return stats, robot, policy


def test_fast_policy_meets_every_deadline():
    stats, robot, _ = run([0.001])
    assert stats.ticks == 50 and stats.misses == 0 and len(robot.writes) == 50
    summary = stats.summary()
    assert summary["latency_p50_ms"] == pytest.approx(1.0) and summary["latency_max_ms"] == pytest.approx(1.0)


def test_slow_policy_misses_every_deadline_and_skips_the_periods_it_overran():
    stats, robot, policy = run([0.030])  # 30 ms per action at 50 Hz
    # ticks at 0, 20 (late start at 30), 40 skipped (the loop is at 60), 60, 80 (starts 90), 100 skipped, ...
    assert stats.ticks == 50 and stats.misses == 50 and not robot.writes
    assert stats.skipped == 50 - policy.calls and stats.late == policy.calls
    assert stats.late == 34 and stats.skipped == 16


def test_every_third_action_late_is_counted_and_the_last_targets_are_held():
    stats, robot, policy = run([0.002, 0.002, 0.025])
    assert stats.late == policy.calls // 3 and stats.misses == stats.late + stats.skipped
    assert len(robot.writes) == policy.calls - stats.late  # a late action is never written
    late_calls = {i for i in range(policy.calls) if i % 3 == 2}
    written = [round(float(targets[1] - JointTargetMap().default_pose[1]) / 0.01) for _, targets in robot.writes]
    assert not late_calls & {w - 1 for w in written}  # the late actions' targets never reach the robot


def test_tighter_deadline_counts_actions_later_than_the_budget():
    stats, _, _ = run([0.004, 0.012], deadline_s=0.010)
    assert stats.late == 25 and stats.skipped == 0


def test_deadline_beyond_the_period_is_refused():
    with pytest.raises(ValueError, match="deadline_s=0.03"):
        RealTimeController(SlowPolicy(FakeClock(), [0.0]), FakeRobot(FakeClock()), PERIOD, 0.03)


def test_joint_target_map_round_trips_the_env_mapping():
    mapping = JointTargetMap()
    action = np.linspace(-0.9, 0.9, 12)
    assert np.allclose(mapping.action(mapping.targets(action)), action)
    assert np.allclose(mapping.targets(np.zeros(12)), aliengo.DEFAULT_POSE)


def _robot(delay_aware: bool) -> MujocoRobot:
    env = FrameHistory(gym.make("DMLoco-Trot-v0", randomize=False, max_episode_steps=1000), 4)
    return MujocoRobot(env, seed=0, delay_aware=delay_aware)


class ZeroPolicy:
    privileged_obs, history_length = False, 4

    def __call__(self, observation):
        return np.zeros((1, 12))

    def reset(self, mask=None):
        pass


def test_mujoco_robot_keeps_simulated_time_with_the_wall_clock():
    robot = _robot(delay_aware=True)
    stats = RealTimeController(ZeroPolicy(), robot).run(0.2)
    assert stats.ticks == 10 and stats.misses == 0
    assert robot.steps in (9, 10)  # the last period is stepped at the next read or sleep
    assert isinstance(robot.clock.base, WallClock)


def test_action_delay_applies_old_targets_for_the_latency():
    robot = _robot(delay_aware=True)
    set_action_delay(robot.env, 0.003)  # 3 ms: the first 5 ms physics step keeps the old target
    assert robot.env.unwrapped.batch._delay_index[0].tolist() == [1, 0, 0, 0]
    set_action_delay(robot.env, 0.0)
    assert robot.env.unwrapped.batch._delay_index[0].tolist() == [0, 0, 0, 0]


def test_latency_is_applied_in_whole_physics_steps():
    assert latency_steps(0.0) == 0.0
    assert latency_steps(0.0012) == pytest.approx(0.005)
    assert latency_steps(0.005) == pytest.approx(0.005)
    assert latency_steps(0.0051) == pytest.approx(0.010)


def test_velocity_protocol_with_latency_runs_with_the_delay_set():
    result = evaluate_with_latency(ZeroPolicy(), 0.0012, episodes=1, gaits=("trot",))
    assert result["action_delay_s"] == pytest.approx(0.005)
    assert set(result["per_gait"]) == {"trot"}
