"""Goal schedules: which velocity command and gait a robot is asked for, and when it changes.

A task draws, at every reset, a :class:`GoalSchedule`: the first goal and an optional list of
goal changes at given control steps. The environments apply the changes; ``set_goal`` on an env
changes the goal by hand (transitions, language, teleoperation).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from dmloco_gym.gaits import COMMAND_RANGES, GAITS, VY_RANGE, gait_index, resolve_gait, validate_command
from dmloco_gym.robots.aliengo import CONTROL_DT

TRANSITION_PAIRS: tuple[tuple[str, str], ...] = (
    ("trot", "bound"),
    ("bound", "pace"),
    ("pace", "pronk"),
    ("pronk", "trot"),
)
"""The paper's four gait-transition pairs."""

TRANSITION_SPEEDS: tuple[float, ...] = (0.1, 0.5, 1.0)
"""The paper's three transition speeds, m/s (forward)."""

MIN_PLANAR_SPEED: float = 0.2
"""Single-axis sampling zeroes planar commands slower than this (the authors' data rule)."""


@dataclass(frozen=True)
class GoalChange:
    """A goal that takes effect at control step ``step`` of the episode."""

    step: int
    command: tuple[float, float, float]
    gait: int


@dataclass(frozen=True)
class GoalSchedule:
    """One episode's goals: the first goal and the changes that follow it (sorted by step).

    ``horizon``: the episode's own time limit in control steps (``truncated`` there, before the
    env's limit when shorter); ``None``: only the env's limit.
    """

    command: tuple[float, float, float]
    gait: int
    changes: tuple[GoalChange, ...] = field(default_factory=tuple)
    horizon: int | None = None


def sample_command(rng: np.random.Generator, mode: str = "uniform") -> tuple[float, float, float]:
    """Draw a ``(vx, vy, wz)`` command from the paper's ranges.

    :param mode: ``"uniform"``: every component uniform in its range (the evaluation protocol);
        ``"single_axis"``: one of vx, vy, wz non-zero, planar speeds under
        :data:`MIN_PLANAR_SPEED` zeroed (like the authors' expert data).
    """
    if mode == "uniform":
        return tuple(float(rng.uniform(low, high)) for low, high in COMMAND_RANGES)
    if mode == "single_axis":
        command = [0.0, 0.0, 0.0]
        axis = int(rng.integers(3))
        low, high = COMMAND_RANGES[axis]
        value = float(rng.uniform(low, high))
        if axis < 2 and abs(value) < MIN_PLANAR_SPEED:
            value = 0.0
        command[axis] = value
        return tuple(command)
    raise ValueError(f"unknown command sampling mode {mode!r}; expected 'uniform' or 'single_axis'")


def _option_goal(options: dict[str, Any]) -> tuple[tuple[float, float, float] | None, int | None]:
    command = options.get("command")
    gait = options.get("gait")
    if command is not None:
        command = tuple(float(v) for v in validate_command(command))
    if gait is not None:
        gait = resolve_gait(gait)
    return command, gait


class Task:
    """Base class: draws the goals of one episode.

    ``reset(options=...)`` of the envs passes its options here (e.g. ``{"gait": "bound",
    "command": (vx, vy, wz)}`` pins the first goal of a velocity task). A subclass lists the
    keys it reads in :attr:`reset_options`; the envs refuse any other key before resetting.
    """

    name: str = "task"
    reset_options: ClassVar[frozenset[str]] = frozenset()
    """The ``reset(options=...)`` keys :meth:`sample` reads."""

    def check_options(self, options: Mapping[str, Any] | None) -> None:
        """Raise ``ValueError`` naming a reset-option key this task does not read, or a bad value."""
        unknown = sorted(set(options or {}) - self.reset_options)
        if unknown:
            raise ValueError(
                f"unknown reset option(s) {unknown} for the {self.name!r} task; "
                f"expected some of {sorted(self.reset_options)}"
            )

    def sample(self, rng: np.random.Generator, options: dict[str, Any] | None = None) -> GoalSchedule:
        raise NotImplementedError


@dataclass
class VelocityTask(Task):
    """One gait, one command per episode (``DMLoco-<Gait>-v0``); optionally resampled.

    :param gait: the gait, or ``None`` to draw one per episode (``DMLoco-MultiGait-v0``).
    :param command_sampling: ``"uniform"`` or ``"single_axis"`` (see :func:`sample_command`).
    :param resample_interval: seconds between new commands (and gaits, when ``gait`` is None);
        ``None`` keeps one goal for the whole episode.
    :param episode_seconds: episode length used to lay out resampling, seconds.
    """

    gait: str | None = None
    command_sampling: str = "uniform"
    resample_interval: float | None = None
    episode_seconds: float = 10.0
    reset_options: ClassVar[frozenset[str]] = frozenset({"gait", "command"})

    def __post_init__(self) -> None:
        if self.gait is not None:
            gait_index(self.gait)
        sample_command(np.random.default_rng(0), self.command_sampling)  # validates the mode
        interval = self.resample_interval
        if interval is not None and not (np.isfinite(interval) and interval > 0):
            raise ValueError(f"resample_interval={interval} must be positive, finite seconds or None")
        self.name = "velocity" if self.gait is not None else "multigait"

    def check_options(self, options: Mapping[str, Any] | None) -> None:
        super().check_options(options)
        _option_goal(dict(options or {}))

    def _draw_gait(self, rng: np.random.Generator) -> int:
        return gait_index(self.gait) if self.gait is not None else int(rng.integers(len(GAITS)))

    def sample(self, rng: np.random.Generator, options: dict[str, Any] | None = None) -> GoalSchedule:
        command, gait = _option_goal(options or {})
        if gait is None:
            gait = self._draw_gait(rng)
        if command is None:
            command = sample_command(rng, self.command_sampling)
        changes = []
        if self.resample_interval is not None:
            every = max(1, int(round(self.resample_interval / CONTROL_DT)))
            last = int(round(self.episode_seconds / CONTROL_DT))
            for step in range(every, last, every):
                changes.append(GoalChange(step, sample_command(rng, self.command_sampling), self._draw_gait(rng)))
        return GoalSchedule(command, gait, tuple(changes))


@dataclass
class TransitionTask(Task):
    """Gait transitions inside the episode (``DMLoco-Transition-v0``).

    The robot walks forward at ``speed`` in the first gait of a pair and is switched to the
    second gait at ``switch_time``. Options: ``{"pair": ("trot", "bound"), "speed": 0.5}``;
    either left out is drawn from :data:`TRANSITION_PAIRS` and :data:`TRANSITION_SPEEDS`.

    :param pairs: the pairs to draw from.
    :param speeds: the forward speeds to draw from, m/s.
    :param switch_time: seconds into the episode at which the gait changes.
    """

    pairs: Sequence[tuple[str, str]] = TRANSITION_PAIRS
    speeds: Sequence[float] = TRANSITION_SPEEDS
    switch_time: float = 5.0
    name: str = "transition"
    reset_options: ClassVar[frozenset[str]] = frozenset({"pair", "speed"})

    def __post_init__(self) -> None:
        if not (np.isfinite(self.switch_time) and self.switch_time > 0):
            raise ValueError(f"switch_time={self.switch_time} must be positive, finite seconds")
        for pair in self.pairs:
            self._check_pair(pair)
        for speed in self.speeds:
            validate_command((speed, 0.0, 0.0))

    @staticmethod
    def _check_pair(pair: Any) -> tuple[int, int]:
        if isinstance(pair, str):
            pair = tuple(part.strip() for part in pair.replace("->", ",").split(","))
        if len(pair) != 2:
            raise ValueError(f"transition pair {pair!r} must name two gaits, e.g. ('trot', 'bound')")
        return gait_index(pair[0]), gait_index(pair[1])

    def check_options(self, options: Mapping[str, Any] | None) -> None:
        super().check_options(options)
        options = options or {}
        if options.get("pair") is not None:
            self._check_pair(options["pair"])
        if options.get("speed") is not None:
            validate_command((options["speed"], 0.0, 0.0))

    def sample(self, rng: np.random.Generator, options: dict[str, Any] | None = None) -> GoalSchedule:
        options = options or {}
        pair = options.get("pair")
        first, second = self._check_pair(pair if pair is not None else self.pairs[int(rng.integers(len(self.pairs)))])
        speed = options.get("speed")
        speed = float(self.speeds[int(rng.integers(len(self.speeds)))] if speed is None else speed)
        command = tuple(float(v) for v in validate_command((speed, 0.0, 0.0)))
        step = int(round(self.switch_time / CONTROL_DT))
        return GoalSchedule(command, first, (GoalChange(step, command, second),))


@dataclass
class TransitionMixTask(Task):
    """Goal schedules for DPPO: gait switches at random times, at random forward speeds.

    Each episode is, with probability ``velocity_share``, an omnidirectional velocity-protocol
    episode (gait and command drawn as in ``DMLoco-MultiGait-v0``, no switch), so that tracking in
    every direction is not forgotten; otherwise it walks forward at a speed uniform in
    ``speed_range`` in a first gait and switches to a second one (any ordered pair of different
    gaits) at a time uniform in ``first_switch``, then, with probability ``second_switch_share``,
    to a third gait ``second_gap`` seconds later.

    :param velocity_share: share of velocity-protocol episodes, in [0, 1].
    :param velocity_horizon: the velocity episodes' own time limit, seconds (their
        :attr:`GoalSchedule.horizon`): shorter episodes put more starts from standing into the same
        samples. ``None``: they run to the env's limit, as the transition episodes do.
    :param goal_pool: fixed ``((vx, vy, wz), gait)`` goals (e.g. the language corpus' training
        instructions: commands at the ranges' edges, on one axis, as people give them); each is
        validated.
    :param goal_pool_share: share of the velocity episodes whose goal is drawn uniformly from
        ``goal_pool`` instead of the protocol's, in [0, 1] (above 0 needs a pool).
    :param speed_range: forward speeds of transition episodes, m/s.
    :param first_switch: window of the first switch, seconds after reset.
    :param second_switch_share: share of transition episodes with a second switch, in [0, 1].
    :param second_gap: window of the time from the first switch to the second, seconds.
    :param cell_weights: sampling weights of the transition cells (:func:`transition_cells`: every
        ordered gait pair times ``speed_bins`` equal bins of ``speed_range``), one per cell, e.g.
        from a failure curriculum; the pair and speed bin of a transition episode are drawn from
        them and the speed is uniform in its bin. ``None``: pairs and speeds uniform. The weights
        may be replaced between episodes (``task.cell_weights = ...``).
    :param speed_bins: the number of speed bins of the cells.
    :param velocity_weights: sampling weights of the velocity cells (:func:`velocity_cells`: every
        gait times ``lateral_bins`` equal bins of the lateral command range), one per cell; a
        velocity episode's gait and lateral bin are drawn from them, its ``vx`` and ``wz`` as in the
        protocol and its ``vy`` uniform in its bin. ``None``: gait and command uniform (the protocol).
    :param lateral_bins: the number of lateral-speed bins of the velocity cells.
    """

    velocity_share: float = 0.2
    velocity_horizon: float | None = None
    goal_pool: Sequence[tuple[Sequence[float], int | str]] = ()
    goal_pool_share: float = 0.0
    speed_range: tuple[float, float] = (0.1, 1.0)
    first_switch: tuple[float, float] = (1.0, 2.0)
    second_switch_share: float = 0.5
    second_gap: tuple[float, float] = (1.5, 2.5)
    cell_weights: Sequence[float] | None = None
    speed_bins: int = 3
    velocity_weights: Sequence[float] | None = None
    lateral_bins: int = 4
    name: str = "transition-mix"

    def __post_init__(self) -> None:
        for share in ("velocity_share", "second_switch_share", "goal_pool_share"):
            if not 0.0 <= getattr(self, share) <= 1.0:
                raise ValueError(f"{share}={getattr(self, share)} must be in [0, 1]")
        if self.velocity_horizon is not None and not 0.0 < self.velocity_horizon < np.inf:
            raise ValueError(f"velocity_horizon={self.velocity_horizon} must be a positive number of seconds or None")
        if self.goal_pool_share > 0.0 and not self.goal_pool:
            raise ValueError(f"goal_pool_share={self.goal_pool_share} needs a non-empty goal_pool")
        self.goal_pool = tuple(
            (tuple(float(v) for v in validate_command(command)), resolve_gait(gait)) for command, gait in self.goal_pool
        )
        for window in ("speed_range", "first_switch", "second_gap"):
            low, high = getattr(self, window)
            if not 0.0 <= low <= high:
                raise ValueError(f"{window}=({low}, {high}) must satisfy 0 <= low <= high")
        for speed in self.speed_range:
            validate_command((speed, 0.0, 0.0))
        for bins in ("speed_bins", "lateral_bins"):
            if getattr(self, bins) < 1:
                raise ValueError(f"{bins}={getattr(self, bins)} must be at least 1")
        if self.cell_weights is not None:
            check_cell_weights(self.cell_weights, self.speed_bins)
        if self.velocity_weights is not None:
            check_velocity_weights(self.velocity_weights, self.lateral_bins)

    def _draw_velocity(self, rng: np.random.Generator) -> GoalSchedule:
        """A velocity-protocol episode: one gait and command, no switch, ``velocity_horizon`` long."""
        horizon = None if self.velocity_horizon is None else _step(self.velocity_horizon)
        if self.goal_pool_share > 0.0 and rng.uniform() < self.goal_pool_share:
            command, gait = self.goal_pool[int(rng.integers(len(self.goal_pool)))]
            return GoalSchedule(command, gait, horizon=horizon)
        if self.velocity_weights is None:
            gait = int(rng.integers(len(GAITS)))
            return GoalSchedule(sample_command(rng, "uniform"), gait, horizon=horizon)
        weights = check_velocity_weights(self.velocity_weights, self.lateral_bins)
        gait, bin_ = velocity_cells(self.lateral_bins)[int(rng.choice(len(weights), p=weights))]
        vx, _, wz = sample_command(rng, "uniform")
        edges = speed_bin_edges(VY_RANGE, self.lateral_bins)
        return GoalSchedule((vx, float(rng.uniform(edges[bin_], edges[bin_ + 1])), wz), gait, horizon=horizon)

    def _draw_cell(self, rng: np.random.Generator) -> tuple[int, int, float]:
        """First gait, second gait and forward speed of a transition episode."""
        if self.cell_weights is None:
            speed = float(rng.uniform(*self.speed_range))
            first = int(rng.integers(len(GAITS)))
            return first, _other_gait(rng, first), speed
        weights = check_cell_weights(self.cell_weights, self.speed_bins)
        first, second, bin_ = transition_cells(self.speed_bins)[int(rng.choice(len(weights), p=weights))]
        edges = speed_bin_edges(self.speed_range, self.speed_bins)
        return first, second, float(rng.uniform(edges[bin_], edges[bin_ + 1]))

    def sample(self, rng: np.random.Generator, options: dict[str, Any] | None = None) -> GoalSchedule:
        if rng.uniform() < self.velocity_share:
            return self._draw_velocity(rng)
        first, second, speed = self._draw_cell(rng)
        command = (speed, 0.0, 0.0)
        switch = _step(rng.uniform(*self.first_switch))
        changes = [GoalChange(switch, command, second)]
        if rng.uniform() < self.second_switch_share:
            changes.append(GoalChange(switch + _step(rng.uniform(*self.second_gap)), command, _other_gait(rng, second)))
        return GoalSchedule(command, first, tuple(changes))


def transition_cells(speed_bins: int) -> list[tuple[int, int, int]]:
    """The cells of :class:`TransitionMixTask`'s curriculum: ``(first gait, second gait, speed bin)``
    for every ordered pair of different gaits and every speed bin, in a fixed order."""
    gaits = range(len(GAITS))
    return [(a, b, k) for a in gaits for b in gaits if a != b for k in range(speed_bins)]


def velocity_cells(lateral_bins: int) -> list[tuple[int, int]]:
    """The velocity cells of :class:`TransitionMixTask`: ``(gait, lateral bin)`` for every gait and
    every equal bin of :data:`~dmloco_gym.gaits.VY_RANGE`, in a fixed order."""
    return [(g, k) for g in range(len(GAITS)) for k in range(lateral_bins)]


def speed_bin_edges(speed_range: Sequence[float], speed_bins: int) -> np.ndarray:
    """The ``speed_bins + 1`` edges of the equal speed bins of ``speed_range`` (m/s)."""
    return np.linspace(float(speed_range[0]), float(speed_range[1]), speed_bins + 1)


def speed_bin(speed: float, speed_range: Sequence[float], speed_bins: int) -> int | None:
    """The bin of ``speed`` among :func:`speed_bin_edges` (the top edge in the last bin), ``None`` off the range."""
    edges = speed_bin_edges(speed_range, speed_bins)
    if not edges[0] - 1e-6 <= speed <= edges[-1] + 1e-6:
        return None
    return int(np.clip(np.searchsorted(edges, speed, side="right") - 1, 0, speed_bins - 1))


def check_cell_weights(weights: Sequence[float], speed_bins: int) -> np.ndarray:
    """``weights`` normalized to sum 1; ``ValueError`` unless one finite, non-negative weight per transition cell."""
    return _normalized_weights("cell_weights", weights, len(transition_cells(speed_bins)), "transition cell")


def check_velocity_weights(weights: Sequence[float], lateral_bins: int) -> np.ndarray:
    """``weights`` normalized to sum 1; ``ValueError`` unless one finite, non-negative weight per velocity cell."""
    return _normalized_weights("velocity_weights", weights, len(velocity_cells(lateral_bins)), "velocity cell")


def _normalized_weights(name: str, weights: Sequence[float], cells: int, cell: str) -> np.ndarray:
    array = np.asarray(weights, dtype=np.float64)
    if array.shape != (cells,):
        raise ValueError(f"{name} has shape {array.shape}; expected ({cells},): one per {cell}")
    if not np.all(np.isfinite(array)) or np.any(array < 0) or array.sum() <= 0:
        raise ValueError(f"{name} must be finite, non-negative and not all zero, got {array.tolist()}")
    return array / array.sum()


def _other_gait(rng: np.random.Generator, gait: int) -> int:
    """A gait index other than ``gait``, uniformly."""
    return (gait + 1 + int(rng.integers(len(GAITS) - 1))) % len(GAITS)


def _step(seconds: float) -> int:
    return max(1, int(round(seconds / CONTROL_DT)))


def make_task(task: str | Task, gait: str | None = None, **kwargs: Any) -> Task:
    """A :class:`Task` from its name (``"velocity"``, ``"multigait"``, ``"transition"``) or as is."""
    if isinstance(task, Task):
        return task
    if task == "velocity":
        if gait is None:
            raise ValueError("task 'velocity' needs a gait, e.g. gait='trot'")
        return VelocityTask(gait=gait, **kwargs)
    if task == "multigait":
        return VelocityTask(gait=None, **kwargs)
    if task == "transition":
        return TransitionTask(**kwargs)
    if task == "transition-mix":
        return TransitionMixTask(**kwargs)
    raise ValueError(f"unknown task {task!r}; expected 'velocity', 'multigait', 'transition' or 'transition-mix'")
