"""The native vector env: equality with single envs, the two autoreset modes."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

N = 3


def _actions(steps, n):
    return np.random.default_rng(5).uniform(-0.6, 0.6, size=(steps, n, 12))


@pytest.mark.parametrize("env_id", ["DMLoco-MultiGait-v0", "DMLoco-Transition-v0"])
def test_vector_env_equals_single_envs(env_id):
    steps = 40
    actions = _actions(steps, N)
    venv = gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point")
    vobs, _ = venv.reset(seed=11)
    vector_states, vector_rewards = [vobs["state"]], []
    for t in range(steps):
        vobs, reward, *_ = venv.step(actions[t])
        vector_states.append(vobs["state"])
        vector_rewards.append(reward)
    for i in range(N):
        env = gym.make(env_id)
        obs, _ = env.reset(seed=11 + i)
        np.testing.assert_array_equal(obs["state"], vector_states[0][i])
        for t in range(steps):
            obs, reward, terminated, truncated, _ = env.step(actions[t, i])
            np.testing.assert_array_equal(obs["state"], vector_states[t + 1][i])
            assert reward == vector_rewards[t][i]
            if terminated or truncated:
                break


def test_next_step_autoreset_and_truncation():
    venv = gym.make_vec("DMLoco-Trot-v0", num_envs=2, vectorization_mode="vector_entry_point", max_episode_steps=5)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    venv.reset(seed=0)
    for _ in range(5):
        _, _, terminated, truncated, info = venv.step(np.zeros((2, 12)))
    assert truncated.all() and not terminated.any()
    _, reward, terminated, truncated, info = venv.step(np.zeros((2, 12)))
    assert (info["step"] == 0).all() and (reward == 0).all() and not (terminated | truncated).any()


def test_same_step_autoreset_reports_final_obs():
    venv = gym.make_vec(
        "DMLoco-Trot-v0",
        num_envs=2,
        vectorization_mode="vector_entry_point",
        max_episode_steps=3,
        autoreset_mode=AutoresetMode.SAME_STEP,
    )
    venv.reset(seed=0)
    for _ in range(3):
        obs, _, _, truncated, info = venv.step(np.zeros((2, 12)))
    assert truncated.all() and info["_final_obs"].all()
    assert info["final_obs"][0]["state"].shape == (42,)
    assert (info["step"] == 0).all(), "the returned observation starts the next episode"
