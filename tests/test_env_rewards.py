"""Reward bookkeeping, and the gait targets the gait-shaped terms (and clock-driven experts) share."""

import gymnasium as gym
import numpy as np
import pytest

from dmloco_gym.gait_targets import (
    nominal_foot_velocity,
    raibert_targets,
    stance_progress,
    swing_profile,
    swing_progress,
)
from dmloco_gym.rewards import GAIT_REWARD_SCALES
from dmloco_gym.robots.kinematics import NOMINAL_FOOT_XY


@pytest.mark.parametrize("reward", ["tracking", "gait"])
def test_reward_terms_sum_to_reward(reward):
    env = gym.make("DMLoco-Bound-v0", reward=reward)
    env.reset(seed=0)
    rng = np.random.default_rng(1)
    for _ in range(40):
        _, r, terminated, truncated, info = env.step(rng.uniform(-1, 1, 12))
        terms = {k: v for k, v in info.items() if k.startswith("reward_")}
        assert terms, "reward terms must be reported in info"
        assert r == pytest.approx(sum(terms.values()), abs=1e-9)
        if terminated:
            break
    if reward == "gait":
        assert set(terms) == {f"reward_{name}" for name in GAIT_REWARD_SCALES}


def test_zero_scale_removes_term_and_unknown_term_raises():
    env = gym.make("DMLoco-Trot-v0", reward_scales={"survival": 0.0})
    env.reset(seed=0)
    *_, info = env.step(np.zeros(12))
    assert "reward_survival" not in info
    with pytest.raises(ValueError, match="unknown reward term 'speed'"):
        gym.make("DMLoco-Trot-v0", reward_scales={"speed": 1.0})


def test_swing_profile_is_a_half_sine_over_the_swing():
    phase = np.array([[0.0, 0.25, 0.5, 0.75]])
    height = swing_profile(phase, np.full((1, 1), 0.5), np.full((1, 1), 0.08))
    np.testing.assert_allclose(height, [[0.0, 0.0, 0.0, 0.08]], atol=1e-12)
    np.testing.assert_allclose(swing_progress(phase, 0.5), [[0.0, 0.0, 0.0, 0.5]])
    np.testing.assert_allclose(stance_progress(phase, 0.5), [[0.0, 0.5, 1.0, 1.0]])


def test_foot_velocity_of_a_command():
    command = np.array([[0.5, -0.2, 0.0], [0.0, 0.0, 0.4]])
    velocity = nominal_foot_velocity(command)
    np.testing.assert_allclose(velocity[0], np.broadcast_to([0.5, -0.2], (4, 2)))
    # a pure turn moves each foot perpendicular to its position: v = wz x r
    np.testing.assert_allclose(np.sum(velocity[1] * NOMINAL_FOOT_XY, axis=1), 0.0, atol=1e-12)


def test_raibert_targets_place_feet_half_a_stride_ahead_at_touch_down():
    command = np.array([[0.6, 0.0, 0.0]])
    frequency = np.array([3.0])
    touch_down = raibert_targets(command, np.zeros((1, 4)), frequency)
    lift_off = raibert_targets(command, np.full((1, 4), 0.5), frequency)
    half_stride = 0.6 / (4 * 3.0)
    np.testing.assert_allclose(touch_down[0, :, 0] - NOMINAL_FOOT_XY[:, 0], half_stride)
    np.testing.assert_allclose(lift_off[0, :, 0] - NOMINAL_FOOT_XY[:, 0], -half_stride)
    np.testing.assert_allclose(touch_down[0, :, 1], NOMINAL_FOOT_XY[:, 1])


def test_gait_reward_reads_the_shared_targets():
    env = gym.make("DMLoco-Trot-v0", reward="gait", randomize=False)
    env.reset(seed=0, options={"command": (0.5, 0.0, 0.2)})
    *_, info = env.step(np.zeros(12))
    q = env.unwrapped.batch.quantities
    expected = raibert_targets(q.command, q.foot_phase, q.gait_frequency)
    np.testing.assert_array_equal(q.raibert_targets, expected)
    placement = np.sum(np.square(q.foot_pos_heading[:, :, :2] - expected), axis=(1, 2))
    assert info["reward_raibert_placement"] == pytest.approx(GAIT_REWARD_SCALES["raibert_placement"] * placement[0])
