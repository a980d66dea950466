"""Every registered env: Gymnasium's checker, the spaces, the observation layout, bad actions, rendering."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from dmloco_gym.envs.observation import (
    ANG_VEL_SCALE,
    GOAL_SIZE,
    JOINT_VEL_SCALE,
    PRIVILEGED_SIZE,
    PRIVILEGED_SLICES,
    STATE_NOISE,
    STATE_SIZE,
    STATE_SLICES,
    decode_phase,
    encode_phase,
)
from dmloco_gym.gaits import GAITS, split_goal
from dmloco_gym.robots import aliengo


def test_check_env(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.spec.max_episode_steps == 500


def test_spaces_and_goal_layout(env_id):
    env = gym.make(env_id, privileged_obs=True)
    obs, info = env.reset(seed=3)
    assert obs["state"].shape == (STATE_SIZE,) and obs["goal"].shape == (7,)
    assert obs["privileged"].shape == (24,)
    assert env.observation_space.contains(obs)
    np.testing.assert_allclose(obs["goal"][:3], info["command"], atol=1e-6)
    assert obs["goal"][3:].sum() == 1.0 and GAITS[int(np.argmax(obs["goal"][3:]))] == GAITS[info["gait"]]
    command, gait = split_goal(obs["goal"])
    assert gait == info["gait"]
    np.testing.assert_allclose(command, info["command"], atol=1e-6)


def test_layout_slices_tile_the_observation():
    for slices, size in ((STATE_SLICES, STATE_SIZE), (PRIVILEGED_SLICES, PRIVILEGED_SIZE)):
        covered = np.concatenate([np.arange(size)[part] for part in slices.values()])
        np.testing.assert_array_equal(covered, np.arange(size))
    assert (STATE_SIZE, PRIVILEGED_SIZE, GOAL_SIZE) == (42, 24, 7)
    assert STATE_NOISE.shape == (STATE_SIZE,) and not STATE_NOISE[STATE_SLICES["last_action"]].any()


def test_observation_entries_sit_where_the_layout_says():
    env = gym.make("DMLoco-Pace-v0", privileged_obs=True, randomize=False)
    env.reset(seed=2)
    obs, *_, info = env.step(np.full(12, 0.1))
    state, privileged = obs["state"], obs["privileged"]
    np.testing.assert_allclose(state[STATE_SLICES["base_ang_vel"]], info["base_ang_vel"] * ANG_VEL_SCALE, rtol=1e-6)
    np.testing.assert_allclose(state[STATE_SLICES["last_action"]], 0.1, rtol=1e-6)
    q = env.unwrapped.batch.quantities
    np.testing.assert_allclose(state[STATE_SLICES["joint_pos"]], q.joint_pos[0] - aliengo.DEFAULT_POSE, rtol=1e-5)
    np.testing.assert_allclose(state[STATE_SLICES["joint_vel"]], q.joint_vel[0] * JOINT_VEL_SCALE, rtol=1e-5)
    np.testing.assert_allclose(privileged[PRIVILEGED_SLICES["base_lin_vel"]], info["base_lin_vel"], rtol=1e-5)
    np.testing.assert_allclose(privileged[PRIVILEGED_SLICES["desired_contact"]], info["desired_contact"], rtol=1e-5)
    phase = decode_phase(privileged[PRIVILEGED_SLICES["phase_sin"]], privileged[PRIVILEGED_SLICES["phase_cos"]])
    np.testing.assert_allclose(phase, info["gait_phase"], atol=1e-6)


def test_phase_features_round_trip():
    phase = np.linspace(0.0, 0.999, 50)
    np.testing.assert_allclose(decode_phase(*encode_phase(phase)), phase, atol=1e-12)


@pytest.mark.parametrize("action", [np.zeros(11), np.zeros((2, 12)), np.full(12, np.nan)])
def test_bad_actions_raise(action):
    env = gym.make("DMLoco-Trot-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.unwrapped.step(action)


def test_render_rgb_array():
    env = gym.make("DMLoco-Trot-v0", render_mode="rgb_array", width=96, height=64)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (64, 96, 3) and frame.dtype == np.uint8 and frame.std() > 0
    env.close()
