"""A failure curriculum over the finetuning task's cells: more of the budget where the robot still falls.

Under uniform sampling one cell of the finetuning task (an ordered gait pair in one speed bin) is
1/36 of the transition episodes, about one episode per 64-robot iteration, so a transition that
fails at speed barely moves the gradient. :class:`FailureCurriculum` counts, per cell, the
rollout's transition episodes and their falls with exponential forgetting, and sets the task's
:attr:`~dmloco_gym.tasks.TransitionMixTask.cell_weights` to the smoothed fall rate, floored so
that no cell is forgotten. With ``lateral_bins`` it does the same over the velocity episodes'
cells (a gait and a bin of the lateral command, :func:`~dmloco_gym.tasks.velocity_cells`) and
sets :attr:`~dmloco_gym.tasks.TransitionMixTask.velocity_weights`. It sees only the training
rollouts, never an evaluation seed.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

from dmloco_algos.dppo.stats import EndedEpisode
from dmloco_gym.gaits import VY_RANGE
from dmloco_gym.tasks import TransitionMixTask, speed_bin, transition_cells, velocity_cells


class DecayedFallRates:
    """Per-cell episode and fall counts that decay by ``decay`` per update, and their floored weights.

    weight(c) = max(floor, (falls(c) + 1) / (episodes(c) + 2)) (a cell never seen starts at the prior 1/2).
    """

    def __init__(self, cells: int, floor: float, decay: float) -> None:
        self.floor, self.decay = floor, decay
        self.episodes = np.zeros(cells)
        self.falls = np.zeros(cells)

    def decay_counts(self) -> None:
        self.episodes *= self.decay
        self.falls *= self.decay

    def add(self, index: int, fell: bool) -> None:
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

    def load_counts(self, episodes: Any, falls: Any, what: str) -> None:
        """Set both counts from a checkpoint; ``ValueError`` if their shape is not this one's."""
        episodes, falls = np.asarray(episodes, dtype=np.float64), np.asarray(falls, dtype=np.float64)
        if episodes.shape != self.episodes.shape or falls.shape != self.episodes.shape:
            raise ValueError(f"curriculum state has {episodes.shape} {what} counts; expected {self.episodes.shape}")
        self.episodes, self.falls = episodes, falls


class FailureCurriculum:
    """Cell weights from the training rollouts' falls, for the transition cells and optionally the velocity cells.

    :param speed_range: forward speeds of the transition episodes, m/s (the task's).
    :param speed_bins: equal speed bins of the transition cells (the task's).
    :param floor: smallest weight of a cell, in (0, 1].
    :param decay: factor on the counts per update, in (0, 1] (1: never forget).
    :param lateral_bins: equal bins of the lateral command per gait in the velocity cells (the
        task's); 0: no velocity curriculum (the task's velocity episodes stay uniform). An episode
        counts as a velocity episode when its gait never changed and its command has a lateral or
        turning part (a transition episode's command is purely forward, even when it falls before
        its switch).
    """

    def __init__(
        self,
        speed_range: tuple[float, float],
        speed_bins: int = 3,
        floor: float = 0.05,
        decay: float = 0.8,
        lateral_bins: int = 0,
    ):
        if not 0.0 < floor <= 1.0:
            raise ValueError(f"curriculum floor={floor} must be in (0, 1]")
        if not 0.0 < decay <= 1.0:
            raise ValueError(f"curriculum decay={decay} must be in (0, 1]")
        if lateral_bins < 0:
            raise ValueError(f"curriculum lateral_bins={lateral_bins} must be >= 0 (0: no velocity curriculum)")
        self.speed_range, self.speed_bins, self.floor, self.decay = speed_range, speed_bins, floor, decay
        self.lateral_bins = lateral_bins
        self.cells = transition_cells(speed_bins)
        self._index = {cell: i for i, cell in enumerate(self.cells)}
        self.transition = DecayedFallRates(len(self.cells), floor, decay)
        self._velocity_index = {cell: i for i, cell in enumerate(velocity_cells(lateral_bins))}
        self.velocity = DecayedFallRates(len(self._velocity_index), floor, decay) if lateral_bins else None

    @property
    def episodes(self) -> np.ndarray:
        """The transition cells' decayed episode counts."""
        return self.transition.episodes

    @property
    def falls(self) -> np.ndarray:
        """The transition cells' decayed fall counts."""
        return self.transition.falls

    @property
    def fall_rates(self) -> np.ndarray:
        """The smoothed fall rate of every transition cell."""
        return self.transition.fall_rates

    @property
    def weights(self) -> np.ndarray:
        """The transition cells' sampling weights (not normalized)."""
        return self.transition.weights

    def cell(self, first: int, second: int, speed: float) -> int | None:
        """The index of a transition episode's cell (``None`` if it is not one: no switch, or off the range)."""
        bin_ = speed_bin(speed, self.speed_range, self.speed_bins)
        if first == second or second < 0 or bin_ is None:
            return None
        return self._index[(first, second, bin_)]

    def velocity_cell(self, episode: EndedEpisode) -> int | None:
        """The index of a velocity episode's cell (``None`` if it is not one, or without velocity cells)."""
        if not self.lateral_bins or episode.second >= 0 or (episode.lateral == 0.0 and episode.turn == 0.0):
            return None
        bin_ = speed_bin(episode.lateral, VY_RANGE, self.lateral_bins)
        return None if bin_ is None else self._velocity_index[(episode.first, bin_)]

    def update(self, episodes: Iterable[EndedEpisode]) -> None:
        """Count one rollout's ended episodes."""
        self.transition.decay_counts()
        if self.velocity is not None:
            self.velocity.decay_counts()
        for episode in episodes:
            index = self.cell(episode.first, episode.second, episode.speed)
            if index is not None:
                self.transition.add(index, episode.fell)
            index = self.velocity_cell(episode)
            if index is not None:
                self.velocity.add(index, episode.fell)

    def steer(self, task: TransitionMixTask) -> None:
        """Set ``task``'s cell weights (and velocity weights) to this curriculum's: its next episodes draw from them."""
        if task.speed_bins != self.speed_bins or tuple(task.speed_range) != tuple(self.speed_range):
            raise ValueError(
                f"the task's cells (speeds {task.speed_range}, {task.speed_bins} bins) are not the curriculum's "
                f"(speeds {self.speed_range}, {self.speed_bins} bins)"
            )
        task.cell_weights = tuple(float(w) for w in self.transition.weights)
        if self.velocity is not None:
            if task.lateral_bins != self.lateral_bins:
                raise ValueError(
                    f"the task's velocity cells ({task.lateral_bins} lateral bins) are not the curriculum's "
                    f"({self.lateral_bins})"
                )
            task.velocity_weights = tuple(float(w) for w in self.velocity.weights)

    def state_dict(self) -> dict[str, Any]:
        """The counts and settings, JSON-ready (checkpointed with the run)."""
        state = {
            "speed_range": list(self.speed_range),
            "speed_bins": self.speed_bins,
            "floor": self.floor,
            "decay": self.decay,
            "episodes": self.transition.episodes.tolist(),
            "falls": self.transition.falls.tolist(),
        }
        if self.velocity is not None:
            state.update(
                lateral_bins=self.lateral_bins,
                velocity_episodes=self.velocity.episodes.tolist(),
                velocity_falls=self.velocity.falls.tolist(),
            )
        return state

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> FailureCurriculum:
        """The curriculum of :meth:`state_dict` (a state without velocity cells: one with none)."""
        lateral_bins = int(state.get("lateral_bins", 0))
        curriculum = cls(tuple(state["speed_range"]), state["speed_bins"], state["floor"], state["decay"], lateral_bins)
        curriculum.transition.load_counts(state["episodes"], state["falls"], "transition")
        if curriculum.velocity is not None:
            curriculum.velocity.load_counts(state["velocity_episodes"], state["velocity_falls"], "velocity")
        return curriculum
