"""Episode ends: falls and diverged simulations terminate with a reason, the time limit truncates."""

import gymnasium as gym
import numpy as np

from dmloco_gym.envs.termination import TERMINATION_REASONS, TerminationReason, diverged, reason_messages


def test_fall_is_terminated_with_reason():
    env = gym.make("DMLoco-Trot-v0", randomize=False)
    env.reset(seed=0)
    # fold every leg: the trunk drops onto the ground
    fold = np.tile([0.0, 1.0, 1.0], 4)
    for _ in range(200):
        _, r, terminated, truncated, info = env.step(fold)
        if terminated:
            break
    assert terminated and not truncated, "a fall must be a termination"
    assert info["termination_reason"].startswith("fall")
    assert info["reward_fall"] < 0
    reason = TerminationReason(int(env.unwrapped.batch.termination_reason[0]))
    assert info["termination_reason"] == reason.message and not reason.diverged


def test_time_limit_is_truncation():
    env = gym.make("DMLoco-Trot-v0", randomize=False, max_episode_steps=20)
    env.reset(seed=0)
    for _ in range(20):
        _, _, terminated, truncated, info = env.step(np.zeros(12))
        assert not terminated
    assert truncated and info["termination_reason"] == ""


def test_diverged_simulation_ends_episode_with_reason():
    env = gym.make("DMLoco-Trot-v0")
    env.reset(seed=0)
    env.unwrapped.batch.state[0, 25] = np.nan  # corrupt a joint velocity
    obs, _, terminated, _, info = env.step(np.zeros(12))
    assert terminated
    assert info["termination_reason"].startswith("diverged")
    assert all(np.isfinite(v).all() for v in obs.values())
    assert TerminationReason(int(env.unwrapped.batch.termination_reason[0])).diverged


def test_reason_values_and_messages_are_stable():
    # info["termination_reason"] strings are part of the env's interface (evaluation JSONs count them)
    assert TERMINATION_REASONS == (
        "",
        "fall: trunk, hip or thigh touched the ground",
        "fall: trunk tilted past 1.0 rad",
        "fall: base below 0.2 m",
        "diverged: non-finite simulation state",
        "diverged: MuJoCo reset an unstable simulation",
    )
    assert [int(reason) for reason in TerminationReason] == list(range(len(TERMINATION_REASONS)))
    reasons = np.array([int(reason) for reason in TerminationReason])
    assert list(reason_messages(reasons)) == [reason.message for reason in TerminationReason]
    assert list(diverged(reasons)) == [reason.diverged for reason in TerminationReason]
    assert [reason.name for reason in TerminationReason if reason.diverged] == ["NON_FINITE", "UNSTABLE"]
