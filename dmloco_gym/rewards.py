"""Reward terms, one small function each, evaluated for a batch of robots.

Every term maps a :class:`~dmloco_gym.quantities.StepQuantities` to an (N,) array. The reward
is ``sum(scale[name] * term(q))`` over the non-zero scales, and each signed, scaled term is
reported in ``info`` as ``reward_<name>``; they add up to the reward exactly.

Two presets:

* :data:`DEFAULT_REWARD_SCALES` - the paper's finetuning reward: velocity tracking, survival
  and a fall penalty.
* :data:`GAIT_REWARD_SCALES` - a Walk-These-Ways style gait-shaped reward for training gait
  experts: tracking, the contact schedule (foot force in swing, foot speed in stance),
  Raibert foot placement, swing height, orientation, smoothness, torques, joint limits and
  collisions.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from dmloco_gym.quantities import StepQuantities

TRACKING_SIGMA: float = 0.25
"""Width of the exponential tracking kernels, (m/s)^2 and (rad/s)^2."""

DEFAULT_REWARD_SCALES: dict[str, float] = {
    "tracking_lin_vel": 1.0,
    "tracking_ang_vel": 0.5,
    "survival": 0.25,
    "fall": -10.0,
}

GAIT_REWARD_SCALES: dict[str, float] = {
    "tracking_lin_vel": 2.0,
    "tracking_ang_vel": 1.0,
    # a large survival bonus keeps the per-step reward of a walking robot positive, so that the
    # shaping penalties never make an early fall the better deal
    "survival": 1.0,
    "fall": -10.0,
    "contact_schedule_force": -0.2,
    "contact_schedule_vel": -0.2,
    "raibert_placement": -5.0,
    "swing_height": -15.0,
    "orientation": -2.0,
    "lin_vel_z": -0.2,
    "ang_vel_xy": -0.02,
    "action_rate": -0.01,
    "torques": -1e-5,
    "joint_limits": -10.0,
    "collision": -0.25,
}

REWARD_PRESETS: dict[str, dict[str, float]] = {"tracking": DEFAULT_REWARD_SCALES, "gait": GAIT_REWARD_SCALES}


def tracking_lin_vel(q: StepQuantities) -> np.ndarray:
    """exp(-|v_xy - v*_xy|^2 / sigma), base-frame planar velocity."""
    error = np.sum(np.square(q.command[:, :2] - q.base_lin_vel[:, :2]), axis=1)
    return np.exp(-error / TRACKING_SIGMA)


def tracking_ang_vel(q: StepQuantities) -> np.ndarray:
    """exp(-(wz - wz*)^2 / sigma), base yaw rate."""
    return np.exp(-np.square(q.command[:, 2] - q.base_ang_vel[:, 2]) / TRACKING_SIGMA)


def survival(q: StepQuantities) -> np.ndarray:
    """1 for every step that does not end in a fall."""
    return (~q.fallen).astype(np.float64)


def fall(q: StepQuantities) -> np.ndarray:
    """1 on the step the robot falls (or the simulation diverges)."""
    return q.fallen.astype(np.float64)


def contact_schedule_force(q: StepQuantities) -> np.ndarray:
    """Foot force where the gait wants the foot in the air: sum (1 - C) (1 - exp(-F^2/100))."""
    return np.sum((1.0 - q.desired_contact) * (1.0 - np.exp(-np.square(q.foot_force) / 100.0)), axis=1)


def contact_schedule_vel(q: StepQuantities) -> np.ndarray:
    """Foot speed where the gait wants the foot on the ground: sum C (1 - exp(-|v|^2/10))."""
    speed2 = np.sum(np.square(q.foot_vel_world), axis=2)
    return np.sum(q.desired_contact * (1.0 - np.exp(-speed2 / 10.0)), axis=1)


def raibert_placement(q: StepQuantities) -> np.ndarray:
    """Squared planar distance of each foot from its Raibert-heuristic target, summed, m^2."""
    return np.sum(np.square(q.foot_pos_heading[:, :, :2] - q.raibert_targets), axis=(1, 2))


def swing_height(q: StepQuantities) -> np.ndarray:
    """Squared error to the swing-height profile, weighted by how much a foot should swing."""
    error = np.square(q.foot_pos_world[:, :, 2] - q.swing_height_targets)
    return np.sum((1.0 - q.desired_contact) * error, axis=1)


def orientation(q: StepQuantities) -> np.ndarray:
    """|g_xy|^2 of the projected gravity: 0 when level."""
    return np.sum(np.square(q.projected_gravity[:, :2]), axis=1)


def lin_vel_z(q: StepQuantities) -> np.ndarray:
    """Vertical base speed squared."""
    return np.square(q.base_lin_vel[:, 2])


def ang_vel_xy(q: StepQuantities) -> np.ndarray:
    """Roll and pitch rates squared."""
    return np.sum(np.square(q.base_ang_vel[:, :2]), axis=1)


def action_rate(q: StepQuantities) -> np.ndarray:
    """Squared change of the action since the previous step."""
    return np.sum(np.square(q.action - q.previous_action), axis=1)


def torques(q: StepQuantities) -> np.ndarray:
    """Squared joint torques, N^2 m^2."""
    return np.sum(np.square(q.torques), axis=1)


def joint_limits(q: StepQuantities) -> np.ndarray:
    """How far joints are past 90 % of their range, rad, summed."""
    low, high = q.soft_joint_limits
    return np.sum(np.clip(low - q.joint_pos, 0.0, None) + np.clip(q.joint_pos - high, 0.0, None), axis=1)


def collision(q: StepQuantities) -> np.ndarray:
    """Number of calves touching the ground."""
    return q.calf_contacts.sum(axis=1).astype(np.float64)


REWARD_TERMS: dict[str, Callable[[StepQuantities], np.ndarray]] = {
    fn.__name__: fn
    for fn in (
        tracking_lin_vel,
        tracking_ang_vel,
        survival,
        fall,
        contact_schedule_force,
        contact_schedule_vel,
        raibert_placement,
        swing_height,
        orientation,
        lin_vel_z,
        ang_vel_xy,
        action_rate,
        torques,
        joint_limits,
        collision,
    )
}


def resolve_scales(preset: str, overrides: Mapping[str, float] | None = None) -> dict[str, float]:
    """The preset's scales merged with ``overrides``; unknown names raise ``ValueError``.

    A scale of 0 removes a term (it is neither computed nor reported).
    """
    if preset not in REWARD_PRESETS:
        raise ValueError(f"unknown reward {preset!r}; expected one of {sorted(REWARD_PRESETS)}")
    scales = dict(REWARD_PRESETS[preset])
    for name, value in (overrides or {}).items():
        if name not in REWARD_TERMS:
            raise ValueError(f"unknown reward term {name!r}; expected one of {sorted(REWARD_TERMS)}")
        if not np.isfinite(value):
            raise ValueError(f"reward scale {name}={value} is not finite")
        scales[name] = float(value)
    return {name: value for name, value in scales.items() if value != 0.0}


def compute_rewards(q: StepQuantities, scales: Mapping[str, float]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Total reward (N,) and the signed, scaled terms keyed ``reward_<name>``."""
    terms = {f"reward_{name}": scale * REWARD_TERMS[name](q) for name, scale in scales.items()}
    total = np.sum(list(terms.values()), axis=0) if terms else np.zeros(q.num_envs)
    return total, terms
