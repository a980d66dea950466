"""Observation and action spaces, and the input checks every env shares."""

from __future__ import annotations

from collections.abc import Sequence
from numbers import Integral
from typing import Any

import numpy as np
from gymnasium import spaces

from dmloco_gym.envs.observation import OBS_BOUND, PRIVILEGED_SIZE, STATE_SIZE
from dmloco_gym.gaits import COMMAND_RANGES, GAITS, resolve_gait, validate_command
from dmloco_gym.robots import aliengo


def observation_space(privileged: bool = False) -> spaces.Dict:
    """``Dict(state=(42,), goal=(7,)[, privileged=(24,)])``, float32.

    ``goal`` is bounded by the command ranges and [0, 1] for the gait one-hot.
    """
    goal_low = np.array([low for low, _ in COMMAND_RANGES] + [0.0] * len(GAITS), dtype=np.float32)
    goal_high = np.array([high for _, high in COMMAND_RANGES] + [1.0] * len(GAITS), dtype=np.float32)
    boxes = {
        "state": spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(STATE_SIZE,), dtype=np.float32),
        "goal": spaces.Box(goal_low, goal_high, dtype=np.float32),
    }
    if privileged:
        boxes["privileged"] = spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(PRIVILEGED_SIZE,), dtype=np.float32)
    return spaces.Dict(boxes)


def action_space() -> spaces.Box:
    """``Box(-1, 1, (12,))`` joint-target offsets in units of the action scale."""
    return spaces.Box(-1.0, 1.0, shape=(aliengo.NUM_JOINTS,), dtype=np.float32)


def check_actions(action: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """Return ``action`` as float64 of ``shape``; a wrong shape or a non-finite value raises."""
    array = np.asarray(action, dtype=np.float64)
    if array.shape != shape:
        raise ValueError(f"action has shape {array.shape}, expected {shape}")
    if not np.isfinite(array).all():
        bad = np.argwhere(~np.isfinite(array))[0]
        raise ValueError(f"action{list(bad)}={array[tuple(bad)]} is not finite")
    return array


def validated_goal(command: Sequence[float], gait: str | int) -> tuple[np.ndarray, int]:
    """A checked ``(vx, vy, wz)`` command and gait index; bad values raise ``ValueError``."""
    return validate_command(command), resolve_gait(gait)


def as_seed(seed: Any, name: str = "seed") -> int | None:
    """``seed`` as a Python int (numpy integers included) or ``None``; anything else, or a
    negative value, raises naming it."""
    if seed is None:
        return None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, Integral):
        raise TypeError(f"{name}={seed!r} must be an integer or None, not a {type(seed).__name__}")
    if seed < 0:
        raise ValueError(f"{name}={seed} must be a non-negative integer")
    return int(seed)
