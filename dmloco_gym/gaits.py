"""The gait table: one home for what trot, bound, pace and pronk mean.

Rewards, metrics, the reference controller, the experts and the language corpus all read
this module; nothing else defines a gait.

A gait is a set of per-foot phase offsets relative to a global gait clock ``g`` in [0, 1).
Foot ``i`` is in stance while ``(g + offset_i) mod 1 < duty`` (Walk-These-Ways convention).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FEET: tuple[str, ...] = ("FL", "FR", "RL", "RR")
"""Foot order used everywhere: front-left, front-right, rear-left, rear-right."""

GAITS: tuple[str, ...] = ("trot", "bound", "pace", "pronk")
"""Gait order of the one-hot goal encoding (the paper's order)."""


@dataclass(frozen=True)
class Gait:
    """Timing of one periodic gait.

    :param name: gait name, one of :data:`GAITS`.
    :param offsets: phase offset of each foot in :data:`FEET` order, fraction of a cycle.
    :param frequency: step frequency in Hz.
    :param duty: fraction of the cycle a foot spends in stance.
    :param swing_height: apex height of a swinging foot above the ground, metres.
    """

    name: str
    offsets: tuple[float, float, float, float]
    frequency: float = 3.0
    duty: float = 0.5
    swing_height: float = 0.08


GAIT_TABLE: dict[str, Gait] = {
    # FL & RR together, FR & RL half a cycle later.
    "trot": Gait("trot", (0.0, 0.5, 0.5, 0.0)),
    # front pair together, rear pair half a cycle later.
    "bound": Gait("bound", (0.0, 0.0, 0.5, 0.5)),
    # left pair together, right pair half a cycle later.
    "pace": Gait("pace", (0.0, 0.5, 0.0, 0.5)),
    # all four together.
    "pronk": Gait("pronk", (0.0, 0.0, 0.0, 0.0)),
}

# Command ranges of the paper's velocity-tracking protocol.
VX_RANGE: tuple[float, float] = (-1.0, 1.0)
"""Forward velocity command range, m/s."""
VY_RANGE: tuple[float, float] = (-0.6, 0.6)
"""Lateral velocity command range, m/s."""
WZ_RANGE: tuple[float, float] = (-0.5, 0.5)
"""Yaw-rate command range, rad/s."""
COMMAND_RANGES: tuple[tuple[float, float], ...] = (VX_RANGE, VY_RANGE, WZ_RANGE)

GOAL_SIZE: int = 3 + len(GAITS)
"""Goal layout: ``[vx (m/s), vy (m/s), wz (rad/s), one-hot over GAITS]``."""


def _per_gait(attribute: str) -> np.ndarray:
    """One row per gait of :data:`GAITS` (index = gait index), read-only."""
    values = np.array([getattr(GAIT_TABLE[name], attribute) for name in GAITS], dtype=np.float64)
    values.setflags(write=False)
    return values


GAIT_OFFSETS: np.ndarray = _per_gait("offsets")
"""(gaits, 4) phase offset of each foot (FEET order), fraction of a cycle; row = gait index."""
GAIT_FREQUENCY: np.ndarray = _per_gait("frequency")
"""(gaits,) step frequency, Hz."""
GAIT_DUTY: np.ndarray = _per_gait("duty")
"""(gaits,) stance fraction of a cycle."""
GAIT_SWING_HEIGHT: np.ndarray = _per_gait("swing_height")
"""(gaits,) apex height of a swinging foot, metres."""


def gait_index(name: str) -> int:
    """Index of ``name`` in :data:`GAITS`; raises ``ValueError`` naming the bad gait."""
    try:
        return GAITS.index(name)
    except ValueError:
        raise ValueError(f"unknown gait {name!r}; expected one of {list(GAITS)}") from None


def resolve_gait(gait: str | int) -> int:
    """Gait index from a name or an index; raises ``ValueError`` naming a bad one."""
    if isinstance(gait, str):
        return gait_index(gait)
    if isinstance(gait, (int, np.integer)) and not isinstance(gait, bool) and 0 <= int(gait) < len(GAITS):
        return int(gait)
    raise ValueError(f"unknown gait {gait!r}; expected one of {list(GAITS)} or an index below {len(GAITS)}")


def gait_one_hot(name: str) -> np.ndarray:
    """One-hot vector over :data:`GAITS` for gait ``name``, shape (4,)."""
    one_hot = np.zeros(len(GAITS), dtype=np.float32)
    one_hot[gait_index(name)] = 1.0
    return one_hot


def make_goal(vx: float, vy: float, wz: float, gait: str) -> np.ndarray:
    """Goal vector ``[vx, vy, wz, one-hot]``, shape (GOAL_SIZE,), float32.

    Raises ``ValueError`` naming the value for a non-finite or out-of-range command or an
    unknown gait.
    """
    validate_command((vx, vy, wz))
    return np.concatenate([np.asarray([vx, vy, wz], dtype=np.float32), gait_one_hot(gait)])


def make_goals(commands: np.ndarray, gaits: np.ndarray) -> np.ndarray:
    """Batched goals ``[vx, vy, wz, one-hot]``, shape (N, GOAL_SIZE), float32.

    :param commands: (N, 3) velocity commands (m/s, m/s, rad/s), already validated.
    :param gaits: (N,) gait indices into :data:`GAITS`.
    """
    goals = np.zeros((len(commands), GOAL_SIZE))
    goals[:, :3] = commands
    goals[np.arange(len(commands)), 3 + np.asarray(gaits)] = 1.0
    return goals.astype(np.float32)


def split_goal(goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The inverse of :func:`make_goal`: ``(command, gait_index)`` of goals of shape (..., GOAL_SIZE).

    :return: ``command`` (..., 3), a view of the goal's first three entries, and ``gait_index``
        (...,) int64, the largest entry of the gait part (a decoded, not exactly one-hot goal
        decodes to its most likely gait).
    """
    goal = np.asarray(goal)
    if goal.ndim == 0 or goal.shape[-1] != GOAL_SIZE:
        raise ValueError(f"a goal has {GOAL_SIZE} entries [vx, vy, wz, one-hot gait], got shape {goal.shape}")
    return goal[..., :3], np.argmax(goal[..., 3:], axis=-1)


def validate_command(command) -> np.ndarray:
    """Check a ``(vx, vy, wz)`` command and return it as a float64 array of shape (3,)."""
    values = np.asarray(command, dtype=np.float64)
    if values.shape != (3,):
        raise ValueError(f"command must be (vx, vy, wz), got shape {values.shape}: {command!r}")
    for name, value, (low, high), unit in zip(("vx", "vy", "wz"), values, COMMAND_RANGES, ("m/s", "m/s", "rad/s")):
        if not np.isfinite(value):
            raise ValueError(f"command {name}={value} is not a finite number")
        if not low <= value <= high:
            raise ValueError(f"command {name}={value} is outside [{low}, {high}] {unit}")
    return values


def desired_contact(foot_phase: np.ndarray, duty: float | np.ndarray = 0.5, kappa: float = 0.07):
    """Smoothed desired stance indicator per foot, in [0, 1] (WTW's normal-CDF schedule).

    :param foot_phase: foot phases in [0, 1), any shape.
    :param duty: stance fraction, broadcastable to ``foot_phase``.
    :param kappa: width of the smoothing, fraction of a cycle.
    :return: array like ``foot_phase``; 1 means the foot should be on the ground.
    """
    from scipy.special import ndtr

    phase = np.mod(foot_phase, 1.0)
    # stance on [0, duty), swing on [duty, 1); smooth both edges and the wrap-around.
    rise = ndtr(phase / kappa) * (1.0 - ndtr((phase - duty) / kappa))
    wrap = ndtr((phase - 1.0) / kappa) * (1.0 - ndtr((phase - 1.0 - duty) / kappa))
    return rise + wrap
