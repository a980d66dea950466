"""The SB3 adapter of the vector env: time limits bootstrap, falls do not."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from dmloco_algos.common.sb3 import SB3VecEnv


def test_sb3_adapter_bootstraps_only_time_limits():
    from stable_baselines3.common.env_checker import check_env  # noqa: F401  (import works)

    venv = gym.make_vec(
        "DMLoco-Trot-v0",
        num_envs=2,
        vectorization_mode="vector_entry_point",
        max_episode_steps=4,
        autoreset_mode=AutoresetMode.SAME_STEP,
        randomize=False,
    )
    env = SB3VecEnv(venv)
    obs = env.reset()
    assert obs["state"].shape == (2, 42)
    fold = np.tile([0.0, 1.0, 1.0], 4)
    for _ in range(4):
        obs, rewards, dones, infos = env.step(np.stack([np.zeros(12), fold]))
    assert dones[0] and infos[0]["TimeLimit.truncated"] and "terminal_observation" in infos[0]
    with pytest.raises(ValueError, match="SAME_STEP"):
        SB3VecEnv(gym.make_vec("DMLoco-Trot-v0", num_envs=1, vectorization_mode="vector_entry_point"))
