"""The gait table's contracts: goal encoding and decoding, the per-gait arrays, the registered ids."""

import gymnasium as gym
import numpy as np
import pytest

import dmloco_gym
from dmloco_gym.gaits import (
    GAIT_DUTY,
    GAIT_FREQUENCY,
    GAIT_OFFSETS,
    GAIT_SWING_HEIGHT,
    GAIT_TABLE,
    GAITS,
    GOAL_SIZE,
    make_goal,
    make_goals,
    split_goal,
)
from dmloco_gym.registration import ENV_IDS, env_id


def test_split_goal_inverts_make_goal():
    goals = np.stack([make_goal(0.1 * i, -0.1, 0.2, gait) for i, gait in enumerate(GAITS)])
    command, gait = split_goal(goals)
    np.testing.assert_allclose(command, [[0.1 * i, -0.1, 0.2] for i in range(len(GAITS))], rtol=1e-6)
    np.testing.assert_array_equal(gait, np.arange(len(GAITS)))
    single_command, single_gait = split_goal(goals[2])
    assert single_gait == 2 and single_command.shape == (3,)
    np.testing.assert_array_equal(make_goals(command, gait), goals)


def test_split_goal_decodes_a_soft_one_hot_and_any_batch_shape():
    goal = np.zeros((2, 5, GOAL_SIZE))
    goal[..., 3:] = [0.1, 0.2, 0.6, 0.1]
    assert split_goal(goal)[1].shape == (2, 5) and (split_goal(goal)[1] == GAITS.index("pace")).all()
    with pytest.raises(ValueError, match=r"got shape \(3, 6\)"):
        split_goal(np.zeros((3, 6)))


def test_per_gait_arrays_follow_the_table_and_are_read_only():
    for i, name in enumerate(GAITS):
        gait = GAIT_TABLE[name]
        np.testing.assert_array_equal(GAIT_OFFSETS[i], gait.offsets)
        assert (GAIT_FREQUENCY[i], GAIT_DUTY[i], GAIT_SWING_HEIGHT[i]) == (gait.frequency, gait.duty, gait.swing_height)
    with pytest.raises(ValueError, match="read-only"):
        GAIT_DUTY[0] = 0.6


def test_env_id_names_every_registered_env():
    assert [env_id(gait) for gait in GAITS] == [
        "DMLoco-Trot-v0",
        "DMLoco-Bound-v0",
        "DMLoco-Pace-v0",
        "DMLoco-Pronk-v0",
    ]
    assert {env_id(name) for name in (*GAITS, "multigait", "transition")} == set(ENV_IDS) == set(dmloco_gym.ENV_IDS)
    assert all(name in gym.registry for name in ENV_IDS)
    with pytest.raises(ValueError, match="unknown gait or task 'gallop'"):
        env_id("gallop")
