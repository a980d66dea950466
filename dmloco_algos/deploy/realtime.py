"""A 50 Hz real-time controller with deadline accounting, and the robot interface it drives.

:class:`RobotInterface` is all the controller knows of a robot: ``read_observation()`` (the
policy's observation, history included), ``write_joint_targets(radians)`` and a ``clock``
(:class:`Clock`: ``now()`` and ``sleep_until(t)``). :class:`MujocoRobot` implements it on a
DMLoco-Gym env; a real robot's driver is the second implementation (its clock is the wall clock,
its ``write_joint_targets`` sends the PD targets to the motor controllers).

Every tick k of :meth:`RealTimeController.run` is scheduled at ``t0 + k * period``:

1. read the observation, run the policy, map the action to joint targets
   (``default_pose + scale * action``); the *latency* is the time from the tick's start to here;
2. if the latency is within the *deadline* (``deadline_s``, default one period), write the
   targets; otherwise the tick **misses**: the late action is discarded and the robot **holds the
   last targets written** (a PD controller keeps tracking them; on the first tick that is the
   default pose), which is what a real robot's motor controllers do when no new command comes;
3. sleep until the next tick. A tick that cannot even start within its own period (the loop
   fell a whole period behind) is **skipped** and counts as a miss as well: the robot held its
   targets for that period too. Start jitter (actual start - scheduled start) is recorded.

:class:`DeadlineStats` reports p50 / p99 / max latency, jitter and the misses.

**Delay-aware mode** (``MujocoRobot(delay_aware=True)``): the action computed from the
observation at t is applied at t + latency, the simulation running on with the old targets
meanwhile (rounded up to whole 5 ms physics steps, at most two control periods), so the effect
of inference time on walking is simulated rather than assumed. Without it, the simulation waits
for the policy (zero latency, the evaluation protocol's assumption).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from dmloco_gym.policies import BatchPolicy
from dmloco_gym.robots import aliengo

__all__ = [
    "Clock",
    "DeadlineStats",
    "JointTargetMap",
    "MujocoRobot",
    "RealTimeController",
    "RobotInterface",
    "WallClock",
]


class Clock(Protocol):
    """Monotonic time in seconds, and a way to wait for a moment."""

    def now(self) -> float: ...

    def sleep_until(self, t: float) -> None: ...


class RobotInterface(Protocol):
    """What :class:`RealTimeController` needs of a robot (simulated or real)."""

    clock: Clock

    def read_observation(self) -> dict[str, np.ndarray]:
        """The policy's observation now: ``state`` (To, Ds) and ``goal`` (To, Dg) histories, newest last."""
        ...

    def write_joint_targets(self, targets: np.ndarray) -> None:
        """Send PD joint-position targets (12,) in radians (FL, FR, RL, RR x hip, thigh, calf); they hold until the next write."""
        ...


class WallClock:
    """``time.perf_counter`` with a sleep that wakes up on time (sleeps, then spins the last 0.5 ms)."""

    spin_s: float = 5e-4

    def now(self) -> float:
        return time.perf_counter()

    def sleep_until(self, t: float) -> None:
        remaining = t - time.perf_counter()
        if remaining > self.spin_s:
            time.sleep(remaining - self.spin_s)
        while time.perf_counter() < t:
            pass


@dataclass(frozen=True)
class JointTargetMap:
    """``target = default_pose + scale * clip(action, -1, 1)``, the env's action mapping, both ways.

    :param default_pose: (12,) radians.
    :param scale: (12,) radians per unit of action.
    """

    default_pose: np.ndarray = field(default_factory=lambda: aliengo.DEFAULT_POSE.copy())
    scale: np.ndarray = field(default_factory=lambda: _env_scales())

    def targets(self, action: np.ndarray) -> np.ndarray:
        """Action (12,) in [-1, 1] -> joint targets (12,), rad."""
        return self.default_pose + self.scale * np.clip(action, -1.0, 1.0)

    def action(self, targets: np.ndarray) -> np.ndarray:
        """Joint targets (12,), rad -> the action that gives them."""
        return (np.asarray(targets) - self.default_pose) / self.scale


def _env_scales() -> np.ndarray:
    from dmloco_gym.envs.config import ActionConfig

    return ActionConfig().scales()


@dataclass
class DeadlineStats:
    """Per-tick latency and start jitter (seconds), and the missed deadlines of a run.

    :param period: the control period, s.
    :param deadline: the latency budget of a tick, s.
    """

    period: float
    deadline: float
    latency: list[float] = field(default_factory=list)
    jitter: list[float] = field(default_factory=list)
    late: int = 0
    skipped: int = 0

    @property
    def ticks(self) -> int:
        """Ticks scheduled so far (run or skipped)."""
        return len(self.latency) + self.skipped

    @property
    def misses(self) -> int:
        """Ticks without a new action on time: late ones plus skipped ones."""
        return self.late + self.skipped

    def summary(self) -> dict[str, float]:
        """p50 / p99 / max latency and p99 / max jitter in ms, ticks, misses (late + skipped)."""
        latency = np.asarray(self.latency or [math.nan]) * 1e3
        jitter = np.asarray(self.jitter or [math.nan]) * 1e3
        return {
            "ticks": self.ticks,
            "misses": self.misses,
            "late": self.late,
            "skipped": self.skipped,
            "latency_p50_ms": float(np.percentile(latency, 50)),
            "latency_p99_ms": float(np.percentile(latency, 99)),
            "latency_max_ms": float(latency.max()),
            "jitter_p99_ms": float(np.percentile(jitter, 99)),
            "jitter_max_ms": float(jitter.max()),
            "period_ms": self.period * 1e3,
            "deadline_ms": self.deadline * 1e3,
        }

    def line(self) -> str:
        """One line for a live display."""
        s = self.summary()
        return (
            f"{s['ticks']} ticks, latency p50 {s['latency_p50_ms']:.2f} ms, p99 {s['latency_p99_ms']:.2f} ms, "
            f"max {s['latency_max_ms']:.2f} ms, jitter p99 {s['jitter_p99_ms']:.2f} ms, "
            f"misses {s['misses']} (late {s['late']}, skipped {s['skipped']})"
        )


class RealTimeController:
    """Runs ``policy`` against ``robot`` at ``1 / period`` Hz in the robot clock's time (see the module docstring).

    :param policy: a batched policy (called on a batch of one observation).
    :param robot: the robot interface.
    :param period: control period, s (0.02: 50 Hz).
    :param deadline_s: the latency budget of a tick, s (one period when None); a later action is a miss.
    :param mapping: action -> joint targets (the env's mapping by default).
    """

    def __init__(
        self,
        policy: BatchPolicy,
        robot: RobotInterface,
        period: float = aliengo.CONTROL_DT,
        deadline_s: float | None = None,
        mapping: JointTargetMap | None = None,
    ) -> None:
        if period <= 0:
            raise ValueError(f"period={period} s must be positive")
        deadline = period if deadline_s is None else deadline_s
        if not 0 < deadline <= period:
            raise ValueError(f"deadline_s={deadline_s} must be in (0, period={period}]")
        self.policy, self.robot, self.period, self.deadline = policy, robot, period, deadline
        self.mapping = mapping or JointTargetMap()

    def run(self, seconds: float, on_tick: Callable[[DeadlineStats], None] | None = None) -> DeadlineStats:
        """Control for ``seconds`` of robot-clock time; ``on_tick(stats)`` after every tick (live displays)."""
        clock = self.robot.clock
        stats = DeadlineStats(self.period, self.deadline)
        total = int(round(seconds / self.period))
        start = clock.now()
        tick = 0
        while tick < total:
            scheduled = start + tick * self.period
            now = clock.now()
            behind = int((now - scheduled) // self.period)
            if behind >= 1:  # this tick's whole period has passed: skip to the one now running
                skip = min(behind, total - tick)
                stats.skipped += skip
                tick += skip
                continue
            clock.sleep_until(scheduled)  # a no-op when late; a simulated robot steps up to the tick here
            stats.jitter.append(max(0.0, clock.now() - scheduled))
            self._tick(clock, scheduled, stats)
            if on_tick is not None:
                on_tick(stats)
            tick += 1
            clock.sleep_until(start + tick * self.period)
        return stats

    def _tick(self, clock: Clock, scheduled: float, stats: DeadlineStats) -> None:
        began = clock.now()
        observation = self.robot.read_observation()
        action = np.asarray(self.policy({key: value[None] for key, value in observation.items()}))[0]
        targets = self.mapping.targets(action)
        latency = clock.now() - began
        stats.latency.append(latency)
        if clock.now() - scheduled <= self.deadline:
            self.robot.write_joint_targets(targets)
        else:  # missed: the robot holds the last targets written
            stats.late += 1


class MujocoRobot:
    """A DMLoco-Gym env (single robot, history-wrapped) as a :class:`RobotInterface`, in wall-clock time.

    The simulation advances one control period at a time, up to each moment the controller waits
    for (its :attr:`clock`'s ``sleep_until`` steps the env first), so reading the observation at a
    tick costs nothing and a tick's latency is the policy's alone. Simulating costs CPU time that a
    real robot does not: a control step (~0.3 ms) and, after a fall, a reset (a language-goal env
    decodes its instruction again then) delay the next tick's start (recorded as jitter). Period k starts at the first read plus k periods; targets written during it
    apply from its start (zero latency, the default) or, with ``delay_aware``, from the first physics
    step after the write. A fall resets the env (counted in :attr:`falls`) and the run goes on.

    :param env: the env (``make_live_env`` / ``FrameHistory`` of a ``DMLoco-*`` env).
    :param seed: seed of the first reset.
    :param options: reset options (command, gait).
    :param delay_aware: apply targets at observation time + latency (see the module docstring).
    :param clock: the time source (:class:`WallClock`).
    :param mapping: joint targets -> env action.
    """

    def __init__(
        self,
        env: gym.Env,
        seed: int = 0,
        options: dict[str, Any] | None = None,
        delay_aware: bool = False,
        clock: Clock | None = None,
        mapping: JointTargetMap | None = None,
    ) -> None:
        self.env, self.delay_aware, self.options = env, delay_aware, options
        self.clock = _SimulationClock(self, clock or WallClock())
        self.mapping = mapping or JointTargetMap()
        self.observation, self.info = env.reset(seed=seed, options=options)
        self.falls = 0
        self.steps = 0
        self._action = np.zeros(aliengo.NUM_JOINTS)
        self._written_at: float | None = None  # seconds into the current period of this period's write
        self._origin: float | None = None

    @property
    def sim_time(self) -> float:
        """Simulated seconds since the first read."""
        return self.steps * aliengo.CONTROL_DT

    def read_observation(self) -> dict[str, np.ndarray]:
        """The observation at the start of the current period (the simulation is stepped in ``clock.sleep_until``)."""
        if self._origin is None:
            self._origin = self.clock.now()
        return self.observation

    def write_joint_targets(self, targets: np.ndarray) -> None:
        self._action = self.mapping.action(targets)
        origin = self.clock.now() if self._origin is None else self._origin
        self._written_at = self.clock.now() - origin - self.sim_time

    def advance_to(self, t: float) -> None:
        """Step the env through every control period that ends by clock time ``t``."""
        if self._origin is None:
            return
        while t - self._origin >= self.sim_time + aliengo.CONTROL_DT - 1e-9:
            self._step()

    def _step(self) -> None:
        if self.delay_aware:
            set_action_delay(self.env, self._written_at or 0.0)
        self.observation, _, terminated, truncated, self.info = self.env.step(self._action)
        self._written_at = None
        self.steps += 1
        if terminated or truncated:
            self.falls += int(terminated)
            self.observation, self.info = self.env.reset(options=self.options)


class _SimulationClock:
    """A clock whose ``sleep_until(t)`` first steps the robot's simulation up to ``t``."""

    def __init__(self, robot: MujocoRobot, base: Clock) -> None:
        self.robot, self.base = robot, base

    def now(self) -> float:
        return self.base.now()

    def sleep_until(self, t: float) -> None:
        self.robot.advance_to(t)
        self.base.sleep_until(t)


def set_action_delay(env: gym.Env, seconds: float) -> None:
    """Make the next ``env.step`` apply its action ``seconds`` late (the old targets before), in 5 ms physics steps.

    Uses the env's actuation-lag machinery (``DomainRandomization.action_delay``, normally fixed per
    episode) step by step; the delay is rounded up to whole physics steps and capped at its maximum.
    """
    from dmloco_gym.envs.core import _delay_index
    from dmloco_gym.randomization import MAX_DELAY_STEPS

    steps = min(math.ceil(max(seconds, 0.0) / aliengo.SIM_DT - 1e-9), MAX_DELAY_STEPS)
    env.unwrapped.batch._delay_index[0] = _delay_index(steps)


def run_realtime(
    policy: BatchPolicy,
    env: gym.Env,
    seconds: float,
    seed: int = 0,
    options: dict[str, Any] | None = None,
    delay_aware: bool = False,
    report_every_s: float = 1.0,
    report: Callable[[str], None] = print,
) -> tuple[DeadlineStats, MujocoRobot]:
    """Drive ``env`` with ``policy`` for ``seconds`` of wall-clock time at 50 Hz, reporting the latency live.

    :param report_every_s: a status line (latency percentiles, misses, falls) every this many seconds.
    :param report: where lines go (``print``).
    :return: the deadline statistics and the simulated robot (its ``falls``, ``steps``).
    """
    robot = MujocoRobot(env, seed=seed, options=options, delay_aware=delay_aware)
    policy.reset(None)
    every = max(1, int(round(report_every_s / aliengo.CONTROL_DT)))

    def live(stats: DeadlineStats) -> None:
        if stats.ticks % every == 0:
            report(f"t = {stats.ticks * aliengo.CONTROL_DT:6.1f} s  {stats.line()}, falls {robot.falls}")

    stats = RealTimeController(policy, robot).run(seconds, on_tick=live)
    return stats, robot


def latency_steps(latency_s: float) -> float:
    """``latency_s`` rounded up to whole 5 ms physics steps, in seconds (what a target written that late meets)."""
    return math.ceil(max(latency_s, 0.0) / aliengo.SIM_DT - 1e-9) * aliengo.SIM_DT


def evaluate_with_latency(
    policy: BatchPolicy,
    latency_s: float,
    episodes: int = 100,
    seed: int = 0,
    gaits: tuple[str, ...] | None = None,
    progress: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """The velocity protocol with every action applied ``latency_s`` late (the delay-aware mode, batched).

    The same episodes as ``dmloco evaluate`` (randomization on, the same seeds), with the env's
    actuation lag fixed to the latency rounded up to whole physics steps, on top of the default
    randomization: each action computed from the observation at t acts from t + latency, the
    previous one before. ``latency_s = 0`` is the ideal, zero-latency protocol.
    """
    from dmloco_gym.evaluation import evaluate_velocity
    from dmloco_gym.gaits import GAITS
    from dmloco_gym.randomization import DomainRandomization

    lag = latency_steps(latency_s)
    options = {"randomization": DomainRandomization(action_delay=(lag, lag))}
    result = evaluate_velocity(policy, gaits or GAITS, episodes, seed, True, progress, options)
    result["action_delay_s"] = lag
    return result
