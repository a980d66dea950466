"""The finetuning task: short episodes built around real in-episode gait transitions."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from dmloco_gym import tasks
from dmloco_gym.gaits import GAITS, validate_command
from dmloco_gym.robots.aliengo import CONTROL_DT


@dataclass
class TransitionMixTask(tasks.Task):
    """Goal schedules for DPPO: gait switches at random times, at random forward speeds.

    Each episode is, with probability ``velocity_share``, an omnidirectional velocity-protocol
    episode (gait and command drawn as in ``DMLoco-MultiGait-v0``, no switch), so that tracking in
    every direction is not forgotten; otherwise it walks forward at a speed uniform in
    ``speed_range`` in a first gait and switches to a second one (any ordered pair of different
    gaits) at a time uniform in ``first_switch``, then, with probability ``second_switch_share``,
    to a third gait ``second_gap`` seconds later.

    :param velocity_share: share of velocity-protocol episodes, in [0, 1].
    :param speed_range: forward speeds of transition episodes, m/s.
    :param first_switch: window of the first switch, seconds after reset.
    :param second_switch_share: share of transition episodes with a second switch, in [0, 1].
    :param second_gap: window of the time from the first switch to the second, seconds.
    """

    velocity_share: float = 0.2
    speed_range: tuple[float, float] = (0.1, 1.0)
    first_switch: tuple[float, float] = (1.0, 2.0)
    second_switch_share: float = 0.5
    second_gap: tuple[float, float] = (1.5, 2.5)
    name: str = "transition-mix"

    def __post_init__(self) -> None:
        for share in ("velocity_share", "second_switch_share"):
            if not 0.0 <= getattr(self, share) <= 1.0:
                raise ValueError(f"{share}={getattr(self, share)} must be in [0, 1]")
        for window in ("speed_range", "first_switch", "second_gap"):
            low, high = getattr(self, window)
            if not 0.0 <= low <= high:
                raise ValueError(f"{window}=({low}, {high}) must satisfy 0 <= low <= high")
        for speed in self.speed_range:
            validate_command((speed, 0.0, 0.0))

    def sample(self, rng: np.random.Generator, options: dict[str, Any] | None = None) -> tasks.GoalSchedule:
        if rng.uniform() < self.velocity_share:
            gait = int(rng.integers(len(GAITS)))
            return tasks.GoalSchedule(tasks.sample_command(rng, "uniform"), gait)
        command = (float(rng.uniform(*self.speed_range)), 0.0, 0.0)
        first = int(rng.integers(len(GAITS)))
        second = _other_gait(rng, first)
        switch = _step(rng.uniform(*self.first_switch))
        changes = [tasks.GoalChange(switch, command, second)]
        if rng.uniform() < self.second_switch_share:
            changes.append(
                tasks.GoalChange(switch + _step(rng.uniform(*self.second_gap)), command, _other_gait(rng, second))
            )
        return tasks.GoalSchedule(command, first, tuple(changes))


def _other_gait(rng: np.random.Generator, gait: int) -> int:
    """A gait index other than ``gait``, uniformly."""
    return (gait + 1 + int(rng.integers(len(GAITS) - 1))) % len(GAITS)


def _step(seconds: float) -> int:
    return max(1, int(round(seconds / CONTROL_DT)))
