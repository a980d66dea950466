"""Observation history for the single and the vector env; language goals through ``split_goal``."""

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from dmloco_gym.gaits import GAITS, make_goal
from dmloco_gym.wrappers import FrameHistory, LanguageGoalWrapper, VectorFrameHistory


def test_frame_history_single_env():
    env = FrameHistory(gym.make("DMLoco-Trot-v0"), history_length=4)
    obs, _ = env.reset(seed=0)
    assert obs["state"].shape == (4, 42) and obs["goal"].shape == (4, 7)
    assert not obs["state"][:3].any(), "zero-filled after reset"
    assert env.observation_space.contains(obs)
    first = obs["state"][-1].copy()
    obs, *_ = env.step(np.zeros(12))
    np.testing.assert_array_equal(obs["state"][-2], first)
    obs, _ = env.reset(seed=1)
    assert not obs["state"][:3].any()


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_vector_history_clears_on_autoreset(mode):
    venv = gym.make_vec(
        "DMLoco-Trot-v0", num_envs=2, vectorization_mode="vector_entry_point", max_episode_steps=3, autoreset_mode=mode
    )
    env = VectorFrameHistory(venv, history_length=5)
    env.reset(seed=0)
    steps = 3 if mode == AutoresetMode.SAME_STEP else 4
    for _ in range(steps):
        obs, *_, info = env.step(np.zeros((2, 12)))
    assert not obs["state"][:, :4].any(), "a restarted episode starts from an empty history"
    assert obs["state"][:, 4].any()
    if mode == AutoresetMode.SAME_STEP:
        assert info["final_obs"][0]["state"].shape == (5, 42)


@dataclass
class _Decoded:
    goal: np.ndarray
    gait: str
    recognized: bool = True
    reason: str = "test"


class _KeywordEncoder:
    """A stand-in encoder: the gait is the last word, the command fixed."""

    def interpret(self, text: str) -> _Decoded:
        gait = text.split()[-1]
        return _Decoded(make_goal(0.4, 0.0, -0.1, gait), gait)

    def encode(self, texts):
        return np.stack([self.interpret(text).goal for text in texts])


def test_language_wrapper_commands_the_decoded_goal():
    env = LanguageGoalWrapper(gym.make("DMLoco-MultiGait-v0"), _KeywordEncoder())
    obs, info = env.reset(seed=0, options={"instruction": "walk forward in a bound"})
    assert GAITS[info["gait"]] == "bound" and info["language"]["gait"] == "bound"
    np.testing.assert_allclose(info["command"], [0.4, 0.0, -0.1], atol=1e-6)
    decoded = env.set_instruction("now a pronk")
    assert decoded.gait == "pronk"
    obs, *_, info = env.step(np.zeros(12))
    assert GAITS[info["gait"]] == "pronk" and info["language"]["instruction"] == "now a pronk"
    np.testing.assert_array_equal(obs["goal"], make_goal(0.4, 0.0, -0.1, "pronk"))
