"""Episodes: seeding, the gait clock at reset, reset options and goal changes, goal schedules."""

import gymnasium as gym
import numpy as np
import pytest

from dmloco_gym.gaits import GAITS


def test_same_seed_same_trajectory():
    def run(seed):
        env = gym.make("DMLoco-MultiGait-v0")
        obs, _ = env.reset(seed=seed)
        states = [obs["state"]]
        rng = np.random.default_rng(0)
        for _ in range(30):
            obs, *_ = env.step(rng.uniform(-0.5, 0.5, 12))
            states.append(obs["state"])
        return np.array(states), obs["goal"]

    a, goal_a = run(7)
    b, goal_b = run(7)
    c, _ = run(8)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(goal_a, goal_b)
    assert not np.allclose(a, c)


def test_gait_clock_starts_at_the_initial_phase():
    gait_offsets = np.array([0.0, 0.0, 0.5, 0.5])  # bound
    _, info = gym.make("DMLoco-Bound-v0").reset(seed=4)
    np.testing.assert_allclose(info["gait_phase"], gait_offsets)
    phases = {
        float(gym.make("DMLoco-Bound-v0", initial_phase=None).reset(seed=s)[1]["gait_phase"][0]) for s in range(3)
    }
    assert len(phases) == 3
    _, info = gym.make("DMLoco-Bound-v0", initial_phase=0.25).reset(seed=4)
    np.testing.assert_allclose(info["gait_phase"], np.mod(gait_offsets + 0.25, 1.0))
    with pytest.raises(ValueError, match="initial_phase=1.5"):
        gym.make("DMLoco-Bound-v0", initial_phase=1.5)


@pytest.mark.parametrize(
    "command, message",
    [
        ((float("nan"), 0.0, 0.0), "vx=nan"),
        ((0.0, float("inf"), 0.0), "vy=inf"),
        ((1.5, 0.0, 0.0), r"vx=1.5 is outside \[-1.0, 1.0\]"),
        ((0.0, 0.0, -0.7), "wz=-0.7"),
    ],
)
def test_bad_commands_raise(command, message):
    env = gym.make("DMLoco-Trot-v0")
    with pytest.raises(ValueError, match=message):
        env.reset(seed=0, options={"command": command})
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.unwrapped.set_goal(command, "trot")


def test_unknown_gait_raises():
    with pytest.raises(ValueError, match="unknown gait 'gallop'"):
        gym.make("DMLoco-Trot-v0", gait="gallop")
    env = gym.make("DMLoco-MultiGait-v0")
    with pytest.raises(ValueError, match="unknown gait 'canter'"):
        env.reset(seed=0, options={"gait": "canter"})


def test_reset_options_and_set_goal():
    env = gym.make("DMLoco-MultiGait-v0")
    obs, info = env.reset(seed=0, options={"gait": "pace", "command": (0.3, -0.2, 0.1)})
    assert GAITS[info["gait"]] == "pace"
    np.testing.assert_allclose(obs["goal"], [0.3, -0.2, 0.1, 0, 0, 1, 0], atol=1e-6)
    env.unwrapped.set_goal((0.0, 0.0, 0.5), "pronk")
    obs, *_ = env.step(np.zeros(12))
    np.testing.assert_allclose(obs["goal"], [0.0, 0.0, 0.5, 0, 0, 0, 1], atol=1e-6)


def test_single_axis_sampling():
    env = gym.make("DMLoco-Trot-v0", command_sampling="single_axis")
    for seed in range(20):
        _, info = env.reset(seed=seed)
        assert np.count_nonzero(info["command"]) <= 1
        assert np.all((info["command"][:2] == 0) | (np.abs(info["command"][:2]) >= 0.2))


def test_transition_changes_gait_inside_episode():
    env = gym.make("DMLoco-Transition-v0", switch_time=0.1)
    obs, info = env.reset(seed=0, options={"pair": ("trot", "bound"), "speed": 0.5})
    assert GAITS[info["gait"]] == "trot" and info["command"][0] == 0.5
    for _ in range(6):
        obs, *_, info = env.step(np.zeros(12))
    assert GAITS[info["gait"]] == "bound"
    with pytest.raises(ValueError, match="unknown gait 'walk'"):
        env.reset(seed=0, options={"pair": ("walk", "trot")})
