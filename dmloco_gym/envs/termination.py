"""When an episode ends early: a fall or a diverged simulation, and which of them."""

from __future__ import annotations

from enum import IntEnum

import numpy as np

from dmloco_gym.quantities import StepQuantities
from dmloco_gym.robots.aliengo import CONTROL_DT

FALL_TILT: float = 1.0
"""A fall: trunk tilted more than this many radians from upright."""
FALL_HEIGHT: float = 0.2
"""A fall: base lower than this many metres."""
MAX_JOINT_SPEED: float = 100.0
"""A joint faster than this (rad/s) means the simulation diverged."""


class TerminationReason(IntEnum):
    """Why an episode terminated; ``NONE`` while it runs. Later reasons take precedence."""

    NONE = 0
    GROUND_CONTACT = 1
    TILT = 2
    LOW_BASE = 3
    NON_FINITE = 4
    UNSTABLE = 5

    @property
    def message(self) -> str:
        """The ``info["termination_reason"]`` text (empty for ``NONE``)."""
        return TERMINATION_REASONS[self]

    @property
    def diverged(self) -> bool:
        """A diverged simulation rather than a fall."""
        return self >= TerminationReason.NON_FINITE


TERMINATION_REASONS: tuple[str, ...] = (
    "",
    "fall: trunk, hip or thigh touched the ground",
    f"fall: trunk tilted past {FALL_TILT} rad",
    f"fall: base below {FALL_HEIGHT} m",
    "diverged: non-finite simulation state",
    "diverged: MuJoCo reset an unstable simulation",
)
"""``info["termination_reason"]`` values, indexed by :class:`TerminationReason`."""
_MESSAGES = np.array(TERMINATION_REASONS, dtype=object)


def termination_reasons(q: StepQuantities, step_count: np.ndarray) -> np.ndarray:
    """The :class:`TerminationReason` (as int64, (N,)) of every robot after a step.

    :param q: the step's quantities.
    :param step_count: (N,) control steps since each robot's reset, this step included.
    """
    reasons = np.zeros(q.num_envs, dtype=np.int64)
    expected_time = step_count * CONTROL_DT
    finite = np.isfinite(q.state).all(axis=1) & np.isfinite(q.sensordata).all(axis=1)
    unstable = (np.abs(q.state[:, 0] - expected_time) > 1e-6) | (
        np.abs(np.nan_to_num(q.joint_vel, nan=0.0)).max(axis=1) > MAX_JOINT_SPEED
    )
    with np.errstate(invalid="ignore"):
        reasons[q.base_height < FALL_HEIGHT] = TerminationReason.LOW_BASE
        reasons[q.projected_gravity[:, 2] > -np.cos(FALL_TILT)] = TerminationReason.TILT
        reasons[q.ground_contacts.any(axis=1)] = TerminationReason.GROUND_CONTACT
    reasons[unstable] = TerminationReason.UNSTABLE
    reasons[~finite] = TerminationReason.NON_FINITE
    return reasons


def diverged(reasons: np.ndarray) -> np.ndarray:
    """(N,) bool: which of the ``reasons`` (N,) are a diverged simulation."""
    return reasons >= TerminationReason.NON_FINITE


def reason_messages(reasons: np.ndarray) -> np.ndarray:
    """The ``info["termination_reason"]`` strings (N,) object of ``reasons`` (N,)."""
    return _MESSAGES[reasons]
