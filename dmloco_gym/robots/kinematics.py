"""Leg kinematics of the Aliengo: forward and inverse kinematics and the foot Jacobian.

Foot positions are in the base frame, (..., 4, 3) in FEET order; joint angles (..., 4, 3) are
(hip, thigh, calf) per leg, matching the MuJoCo model's joints.
"""

from __future__ import annotations

import numpy as np

from dmloco_gym.robots import aliengo

SIDE: np.ndarray = np.array([1.0, -1.0, 1.0, -1.0])
"""+1 for left legs, -1 for right legs (FEET order)."""


def leg_ik(foot: np.ndarray) -> np.ndarray:
    """Joint angles (..., 4, 3) putting each foot at ``foot`` (..., 4, 3), metres, in the base
    frame. Unreachable targets are pulled onto the workspace boundary."""
    rel = foot - aliengo.HIP_POSITIONS
    x, y, z = rel[..., 0], rel[..., 1], rel[..., 2]
    l1 = aliengo.LEG_LINKS["hip_offset"] * SIDE
    l2, l3 = aliengo.LEG_LINKS["thigh"], aliengo.LEG_LINKS["calf"]
    yz2 = np.maximum(y * y + z * z, l1 * l1 + 1e-6)
    z_leg = -np.sqrt(yz2 - l1 * l1)
    hip = np.arctan2(z, y) - np.arctan2(z_leg, l1)
    reach2 = np.clip(x * x + z_leg * z_leg, (0.05) ** 2, (0.98 * (l2 + l3)) ** 2)
    cos_knee = np.clip((reach2 - l2 * l2 - l3 * l3) / (2 * l2 * l3), -1.0, 1.0)
    knee = -np.arccos(cos_knee)
    thigh = np.arctan2(-x, -z_leg) - np.arctan2(l3 * np.sin(knee), l2 + l3 * np.cos(knee))
    return np.stack([hip, thigh, knee], axis=-1)


def leg_jacobian(joints: np.ndarray, eps: float = 1e-5) -> np.ndarray:
    """d foot / d joints (..., 4, 3, 3) by central differences of :func:`leg_fk`."""
    columns = []
    for k in range(3):
        step = np.zeros(3)
        step[k] = eps
        columns.append((leg_fk(joints + step) - leg_fk(joints - step)) / (2 * eps))
    return np.stack(columns, axis=-1)


def leg_fk(joints: np.ndarray) -> np.ndarray:
    """Foot positions (..., 4, 3) in the base frame from joint angles (..., 4, 3)."""
    hip, thigh, knee = joints[..., 0], joints[..., 1], joints[..., 2]
    l1 = aliengo.LEG_LINKS["hip_offset"] * SIDE
    l2, l3 = aliengo.LEG_LINKS["thigh"], aliengo.LEG_LINKS["calf"]
    x = -l2 * np.sin(thigh) - l3 * np.sin(thigh + knee)
    z_leg = -l2 * np.cos(thigh) - l3 * np.cos(thigh + knee)
    y = l1 * np.cos(hip) - z_leg * np.sin(hip)
    z = l1 * np.sin(hip) + z_leg * np.cos(hip)
    return np.stack([x, y, z], axis=-1) + aliengo.HIP_POSITIONS


NOMINAL_FOOT_XY: np.ndarray = leg_fk(aliengo.DEFAULT_POSE.reshape(4, 3))[:, :2]
"""Planar foot positions (4, 2) of the default pose, base frame, metres."""
