"""DMLoco-lang (dmloco_algos.language.policy), the language wrapper and the language commands of ``dmloco``."""

from __future__ import annotations

import numpy as np

from dmloco_algos.language import EncoderConfig, GoalHead, LanguageGoalEncoder
from dmloco_gym.gaits import GOAL_SIZE


def test_language_policy_exposes_its_encoder():
    from dmloco_algos.experts.reference import reference_controller
    from dmloco_algos.language import LanguagePolicy

    encoder = LanguageGoalEncoder(GoalHead(EncoderConfig()))
    inner = reference_controller()
    policy = LanguagePolicy(inner, encoder)
    assert policy.encoder is encoder
    assert (policy.privileged_obs, policy.history_length) == (inner.privileged_obs, inner.history_length)


def test_language_evaluation_needs_an_encoder(capsys):
    from dmloco_algos.cli import main

    assert main(["evaluate", "--policy", "reference", "--task", "language", "--episodes", "1"]) == 2
    assert "needs a policy with a language encoder" in capsys.readouterr().err


class _StubEncoder:
    """Decodes "pronk" to a pronk in place and anything else to a 0.4 m/s trot."""

    def interpret(self, text):
        from types import SimpleNamespace

        from dmloco_gym.gaits import make_goal

        gait, vx = ("pronk", 0.0) if "pronk" in text else ("trot", 0.4)
        return SimpleNamespace(goal=make_goal(vx, 0.0, 0.0, gait), gait=gait, recognized=True, reason="stub")


def test_language_wrapper_sets_the_goal_through_a_history_wrapper():
    import gymnasium as gym

    import dmloco_gym  # noqa: F401
    from dmloco_gym.wrappers import FrameHistory, LanguageGoalWrapper

    env = LanguageGoalWrapper(FrameHistory(gym.make("DMLoco-MultiGait-v0"), 5), _StubEncoder())
    observation, info = env.reset(seed=0, options={"instruction": "trot forward"})
    assert observation["goal"].shape == (5, GOAL_SIZE)
    np.testing.assert_allclose(observation["goal"][-1], _StubEncoder().interpret("trot").goal, atol=1e-6)
    assert info["language"]["instruction"] == "trot forward"
    env.set_instruction("now pronk")
    observation, _, _, _, info = env.step(np.zeros(12, dtype=np.float32))
    np.testing.assert_allclose(observation["goal"][-1], _StubEncoder().interpret("pronk").goal, atol=1e-6)
    assert info["language"]["gait"] == "pronk"
    env.close()


def test_dmloco_run_decodes_the_instruction(capsys):
    from dmloco_algos.cli import main

    assert main(["run", "--policy", "reference", "--instruction", "pronk in place", "--seconds", "0.1"]) == 0
    printed = capsys.readouterr().out
    assert "pronk in place" in printed and "pronk, understood" in printed
