"""Domain randomization: values stay in their ranges, reach the model, and can be switched off."""

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

from dmloco_gym.randomization import DomainRandomization
from dmloco_gym.robots import aliengo


def test_sampled_values_stay_in_ranges_and_are_applied():
    ranges = DomainRandomization()
    env = gym.make("DMLoco-Trot-v0")
    for seed in range(25):
        _, info = env.reset(seed=seed)
        values = info["randomization"]
        for name, (low, high) in ranges.as_dict().items():
            assert np.all(low <= np.asarray(values[name])) and np.all(np.asarray(values[name]) <= high), name
        model = env.unwrapped.batch.models[0]
        kp = aliengo.KP * values["kp_factor"] * values["motor_strength"]
        np.testing.assert_allclose(model.actuator_gainprm[:, 0], kp)
        np.testing.assert_allclose(model.geom_friction[0, 0], values["friction"])


def test_randomize_off_gives_nominal_robot():
    env = gym.make("DMLoco-Trot-v0", randomize=False)
    _, info = env.reset(seed=0)
    assert info["randomization"]["kp_factor"] == 1.0 and info["randomization"]["added_mass"] == 0.0
    np.testing.assert_allclose(env.unwrapped.batch.models[0].actuator_gainprm[:, 0], aliengo.KP)


def test_invalid_range_raises():
    with pytest.raises(ValueError, match="friction=\\(1.0, 0.5\\)"):
        DomainRandomization(friction=(1.0, 0.5))


def test_action_delay_holds_previous_target():
    delayed = replace(DomainRandomization.nominal(), action_delay=(0.02, 0.02))
    env_lag = gym.make("DMLoco-Trot-v0", randomization=delayed)
    env_now = gym.make("DMLoco-Trot-v0", randomize=False)
    env_lag.reset(seed=0)
    env_now.reset(seed=0)
    step = np.tile([0.0, -0.6, 0.6], 4)
    obs_lag, *_ = env_lag.step(step)
    obs_now, *_ = env_now.step(step)
    # with a full control step of lag the first step still tracks the default pose
    assert np.abs(obs_lag["state"][6:18]).sum() < np.abs(obs_now["state"][6:18]).sum()


def test_observation_noise_changes_state_only_when_on():
    noisy = DomainRandomization(obs_noise=(1.0, 1.0))
    a, _ = gym.make("DMLoco-Trot-v0", randomization=noisy).reset(seed=0)
    b, _ = gym.make("DMLoco-Trot-v0").reset(seed=0)
    assert not np.allclose(a["state"][:30], b["state"][:30])
    np.testing.assert_array_equal(a["goal"], b["goal"])
