"""Where a gait wants each foot: the targets of the gait-shaped rewards and of clock-driven controllers.

Every function is batched over robots (leading axis N) and feet (FEET order), reads foot phases
of the gait clock in [0, 1) (stance on ``[0, duty)``, swing on ``[duty, 1)``, the convention of
:mod:`dmloco_gym.gaits`), and works in the heading frame (yaw-only, origin at the base).
"""

from __future__ import annotations

import numpy as np

from dmloco_gym.robots.kinematics import NOMINAL_FOOT_XY


def stance_progress(foot_phase: np.ndarray, duty: np.ndarray) -> np.ndarray:
    """How far each foot is through its stance, 0 at touch-down to 1 at lift-off (1 during swing).

    :param foot_phase: (N, 4) foot phases in [0, 1).
    :param duty: stance fraction, broadcastable to ``foot_phase`` (e.g. (N, 1)).
    """
    return np.clip(foot_phase / duty, 0.0, 1.0)


def swing_progress(foot_phase: np.ndarray, duty: np.ndarray) -> np.ndarray:
    """How far each foot is through its swing, 0 at lift-off to 1 at touch-down (0 during stance).

    :param foot_phase: (N, 4) foot phases in [0, 1).
    :param duty: stance fraction, broadcastable to ``foot_phase``.
    """
    return np.clip((foot_phase - duty) / (1.0 - duty), 0.0, 1.0)


def swing_profile(foot_phase: np.ndarray, duty: np.ndarray, height: np.ndarray) -> np.ndarray:
    """Desired foot height above the ground, metres (N, 4): 0 in stance, a half sine of ``height`` in swing.

    :param foot_phase: (N, 4) foot phases in [0, 1).
    :param duty: stance fraction, broadcastable to ``foot_phase``.
    :param height: apex height of the swing, metres, broadcastable to ``foot_phase``.
    """
    return np.where(foot_phase >= duty, height * np.sin(np.pi * swing_progress(foot_phase, duty)), 0.0)


def nominal_foot_velocity(command: np.ndarray) -> np.ndarray:
    """Planar velocity (N, 4, 2), m/s, that the command gives each foot of the default stance.

    ``v_foot = v_xy + wz x r_nominal``, with ``r_nominal`` the default pose's planar foot
    positions (:data:`~dmloco_gym.robots.kinematics.NOMINAL_FOOT_XY`).

    :param command: (N, 3) commands ``(vx, vy, wz)`` in m/s, m/s, rad/s.
    """
    return np.stack(
        [
            command[:, None, 0] - command[:, None, 2] * NOMINAL_FOOT_XY[None, :, 1],
            command[:, None, 1] + command[:, None, 2] * NOMINAL_FOOT_XY[None, :, 0],
        ],
        axis=-1,
    )


def raibert_targets(command: np.ndarray, foot_phase: np.ndarray, frequency: np.ndarray) -> np.ndarray:
    """Raibert-heuristic planar foot targets (N, 4, 2), metres: nominal stance shifted along the foot velocity.

    ``offset = (|1 - 2 phase| - 0.5) * v_foot / (2 f)``: half a stride ahead at touch-down, half
    behind at lift-off (Walk-These-Ways), with ``v_foot`` from :func:`nominal_foot_velocity`.

    :param command: (N, 3) commands.
    :param foot_phase: (N, 4) foot phases.
    :param frequency: (N,) gait frequencies, Hz.
    """
    shift = (np.abs(1.0 - 2.0 * np.mod(foot_phase, 1.0)) - 0.5) * (0.5 / frequency[:, None])
    velocity = nominal_foot_velocity(command)
    targets = np.broadcast_to(NOMINAL_FOOT_XY, (command.shape[0], 4, 2)).copy()
    targets[:, :, 0] += shift * velocity[..., 0]
    targets[:, :, 1] += shift * velocity[..., 1]
    return targets
