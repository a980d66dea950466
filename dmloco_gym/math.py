"""Batched rigid-body helpers on numpy arrays (leading dimension = robots)."""

from __future__ import annotations

import numpy as np


def projected_gravity(quat: np.ndarray) -> np.ndarray:
    """Gravity direction in the body frame, -R^T e_z, from ``(w, x, y, z)`` quaternions (N, 4) -> (N, 3)."""
    w, x, y, z = quat[:, 0], quat[:, 1], quat[:, 2], quat[:, 3]
    out = np.empty((quat.shape[0], 3))
    out[:, 0] = 2.0 * (w * y - x * z)
    out[:, 1] = -2.0 * (y * z + w * x)
    out[:, 2] = 2.0 * (x * x + y * y) - 1.0
    return out


def yaw_from_quat(quat: np.ndarray) -> np.ndarray:
    """Heading angle (rad) of each quaternion, (N, 4) -> (N,)."""
    w, x, y, z = quat[:, 0], quat[:, 1], quat[:, 2], quat[:, 3]
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def world_to_yaw_frame(yaw: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Rotate world-frame (N, K, 3) vectors by -yaw about z (heading frame)."""
    cos, sin = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    out = vectors.copy()
    out[..., 0] = cos * vectors[..., 0] + sin * vectors[..., 1]
    out[..., 1] = -sin * vectors[..., 0] + cos * vectors[..., 1]
    return out
