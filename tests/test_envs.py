"""Every registered env: Gymnasium's checker, seeding, spaces, input errors, reward bookkeeping."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from dmloco_gym.envs.core import STATE_SIZE
from dmloco_gym.gaits import GAITS
from dmloco_gym.rewards import GAIT_REWARD_SCALES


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


@pytest.mark.parametrize("action", [np.zeros(11), np.zeros((2, 12)), np.full(12, np.nan)])
def test_bad_actions_raise(action):
    env = gym.make("DMLoco-Trot-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.unwrapped.step(action)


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


def test_render_rgb_array():
    env = gym.make("DMLoco-Trot-v0", render_mode="rgb_array", width=96, height=64)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (64, 96, 3) and frame.dtype == np.uint8 and frame.std() > 0
    env.close()
