"""A failure curriculum over the transition cells: more of the budget where the robot still falls.

Under uniform sampling one cell of the finetuning task (an ordered gait pair in one speed bin) is
1/36 of the transition episodes, about one episode per 64-robot iteration, so a transition that
fails at speed barely moves the gradient. :class:`FailureCurriculum` counts, per cell, the
rollout's transition episodes and their falls with exponential forgetting, and sets the task's
:attr:`~dmloco_gym.tasks.TransitionMixTask.cell_weights` to the smoothed fall rate, floored so
that no cell is forgotten. It sees only the training rollouts, never an evaluation seed.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

from dmloco_gym.tasks import TransitionMixTask, speed_bin, transition_cells


class FailureCurriculum:
    """Cell weights from the training rollouts' falls.

    weight(c) = max(floor, (falls(c) + 1) / (episodes(c) + 2)), where both counts decay by ``decay``
    each update (a cell never seen starts at the prior 1/2).

    :param speed_range: forward speeds of the transition episodes, m/s (the task's).
    :param speed_bins: equal speed bins of the cells (the task's).
    :param floor: smallest weight of a cell, in (0, 1].
    :param decay: factor on the counts per update, in (0, 1] (1: never forget).
    """

    def __init__(self, speed_range: tuple[float, float], speed_bins: int = 3, floor: float = 0.05, decay: float = 0.8):
        if not 0.0 < floor <= 1.0:
            raise ValueError(f"curriculum floor={floor} must be in (0, 1]")
        if not 0.0 < decay <= 1.0:
            raise ValueError(f"curriculum decay={decay} must be in (0, 1]")
        self.speed_range, self.speed_bins, self.floor, self.decay = speed_range, speed_bins, floor, decay
        self.cells = transition_cells(speed_bins)
        self._index = {cell: i for i, cell in enumerate(self.cells)}
        self.episodes = np.zeros(len(self.cells))
        self.falls = np.zeros(len(self.cells))

    def cell(self, first: int, second: int, speed: float) -> int | None:
        """The index of a transition episode's cell (``None`` if it is not one: no switch, or off the range)."""
        bin_ = speed_bin(speed, self.speed_range, self.speed_bins)
        if first == second or second < 0 or bin_ is None:
            return None
        return self._index[(first, second, bin_)]

    def update(self, episodes: Iterable[tuple[int, int, float, bool]]) -> None:
        """Count one rollout's ended episodes, each ``(first gait, second gait, speed, fell)``."""
        self.episodes *= self.decay
        self.falls *= self.decay
        for first, second, speed, fell in episodes:
            index = self.cell(first, second, speed)
            if index is not None:
                self.episodes[index] += 1.0
                self.falls[index] += float(fell)

    @property
    def fall_rates(self) -> np.ndarray:
        """The smoothed fall rate of every cell."""
        return (self.falls + 1.0) / (self.episodes + 2.0)

    @property
    def weights(self) -> np.ndarray:
        """The cells' sampling weights (not normalized)."""
        return np.maximum(self.floor, self.fall_rates)

    def steer(self, task: TransitionMixTask) -> None:
        """Set ``task``'s cell weights to this curriculum's (its next episodes draw from them)."""
        if task.speed_bins != self.speed_bins or tuple(task.speed_range) != tuple(self.speed_range):
            raise ValueError(
                f"the task's cells (speeds {task.speed_range}, {task.speed_bins} bins) are not the curriculum's "
                f"(speeds {self.speed_range}, {self.speed_bins} bins)"
            )
        task.cell_weights = tuple(float(w) for w in self.weights)

    def state_dict(self) -> dict[str, Any]:
        """The counts and settings, JSON-ready (checkpointed with the run)."""
        return {
            "speed_range": list(self.speed_range),
            "speed_bins": self.speed_bins,
            "floor": self.floor,
            "decay": self.decay,
            "episodes": self.episodes.tolist(),
            "falls": self.falls.tolist(),
        }

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> FailureCurriculum:
        curriculum = cls(tuple(state["speed_range"]), state["speed_bins"], state["floor"], state["decay"])
        curriculum.episodes = np.asarray(state["episodes"], dtype=np.float64)
        curriculum.falls = np.asarray(state["falls"], dtype=np.float64)
        if curriculum.episodes.shape != (len(curriculum.cells),) or curriculum.falls.shape != curriculum.episodes.shape:
            raise ValueError(
                f"curriculum state has {curriculum.episodes.shape} counts; expected {len(curriculum.cells)}"
            )
        return curriculum
