"""The observation layout of the Aliengo envs: what sits where in ``state``, ``goal`` and ``privileged``.

Policies, experts and the simulation core all read this module; it depends on nothing but the
gait table. The ``goal`` layout (:data:`GOAL_SIZE`, :func:`~dmloco_gym.gaits.make_goal`,
:func:`~dmloco_gym.gaits.split_goal`) is the gait table's, re-exported here.
"""

from __future__ import annotations

import numpy as np

from dmloco_gym.gaits import GOAL_SIZE

# Observation scales (legged_gym / the authors' code).
ANG_VEL_SCALE: float = 0.25
"""``state`` holds the base angular velocity (rad/s) times this."""
JOINT_VEL_SCALE: float = 0.05
"""``state`` holds the joint velocities (rad/s) times this."""


def _contiguous(sizes: dict[str, int]) -> dict[str, slice]:
    slices, start = {}, 0
    for name, size in sizes.items():
        slices[name] = slice(start, start + size)
        start += size
    return slices


STATE_SLICES: dict[str, slice] = _contiguous(
    {"base_ang_vel": 3, "projected_gravity": 3, "joint_pos": 12, "joint_vel": 12, "last_action": 12}
)
"""Where each quantity sits in ``state``: base angular velocity x ANG_VEL_SCALE (3, rad/s),
projected gravity (3), joint position - default pose (12, rad), joint velocity x
JOINT_VEL_SCALE (12, rad/s), last action (12)."""
STATE_SIZE: int = STATE_SLICES["last_action"].stop
"""Size of ``state`` (42)."""

PRIVILEGED_SLICES: dict[str, slice] = _contiguous(
    {
        "base_lin_vel": 3,
        "base_height": 1,
        "foot_contact": 4,
        "foot_force": 4,
        "phase_sin": 4,
        "phase_cos": 4,
        "desired_contact": 4,
    }
)
"""Where each quantity sits in the ``privileged`` observation."""
PRIVILEGED_SIZE: int = PRIVILEGED_SLICES["desired_contact"].stop
"""``privileged`` (24): base linear velocity in the base frame (3, m/s), base height (1, m), foot
contacts (4, 0/1), foot normal forces / FOOT_FORCE_SCALE (4), sin and cos of the foot phases (8),
desired contacts (4)."""
FOOT_FORCE_SCALE: float = 100.0
"""``privileged`` holds the foot normal forces (N) divided by this."""

STATE_NOISE: np.ndarray = np.concatenate(
    [
        np.full(3, 0.2 * ANG_VEL_SCALE),
        np.full(3, 0.05),
        np.full(12, 0.01),
        np.full(12, 1.5 * JOINT_VEL_SCALE),
        np.zeros(12),
    ]
)
"""(STATE_SIZE,) half-width of the uniform noise on each scaled ``state`` entry at obs_noise = 1
(legged_gym's levels)."""
STATE_NOISE.setflags(write=False)

OBS_BOUND: float = 100.0
"""``state`` and ``privileged`` entries are clipped to +-OBS_BOUND (reached only in a crash)."""

__all__ = [
    "ANG_VEL_SCALE",
    "FOOT_FORCE_SCALE",
    "GOAL_SIZE",
    "JOINT_VEL_SCALE",
    "OBS_BOUND",
    "PRIVILEGED_SIZE",
    "PRIVILEGED_SLICES",
    "STATE_NOISE",
    "STATE_SIZE",
    "STATE_SLICES",
    "decode_phase",
    "encode_phase",
]


def encode_phase(foot_phase: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The ``phase_sin`` and ``phase_cos`` features of foot phases (any shape, cycles)."""
    angle = 2 * np.pi * foot_phase
    return np.sin(angle), np.cos(angle)


def decode_phase(phase_sin: np.ndarray, phase_cos: np.ndarray) -> np.ndarray:
    """Foot phases in [0, 1) from their ``phase_sin`` and ``phase_cos`` features (the inverse of :func:`encode_phase`)."""
    return np.mod(np.arctan2(phase_sin, phase_cos) / (2 * np.pi), 1.0)
