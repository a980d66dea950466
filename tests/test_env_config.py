"""The env options: one validated config builds the simulation core."""

import gymnasium as gym
import numpy as np
import pytest

from dmloco_gym.envs import AliengoConfig
from dmloco_gym.envs.config import ActionConfig
from dmloco_gym.envs.core import AliengoBatch
from dmloco_gym.randomization import DomainRandomization
from dmloco_gym.tasks import TransitionTask, VelocityTask


def test_batch_is_built_from_the_config():
    config = AliengoConfig(task="multigait", kp=30.0, hip_scale=0.25, randomize=False, privileged_obs=True)
    batch = AliengoBatch(2, config)
    assert batch.config is config and isinstance(batch.task, VelocityTask) and batch.task.gait is None
    assert (batch.kp, batch.kd, batch.privileged_obs) == (30.0, config.kd, True)
    np.testing.assert_array_equal(batch.action_scales, ActionConfig(1.0, 0.25).scales())
    assert batch.randomization == DomainRandomization.nominal()
    with pytest.raises(ValueError, match="num_envs=0"):
        AliengoBatch(0, config)


def test_action_config_scales_hips_apart():
    np.testing.assert_array_equal(ActionConfig(0.5, 0.5).scales(), np.tile([0.25, 0.5, 0.5], 4))
    assert AliengoConfig(action_scale=0.5, hip_scale=0.5).action == ActionConfig(0.5, 0.5)


def test_episode_randomization_follows_randomize():
    ranges = DomainRandomization(friction=(0.8, 0.9))
    assert AliengoConfig().episode_randomization == DomainRandomization()
    assert AliengoConfig(randomization=ranges).episode_randomization == ranges
    assert AliengoConfig(randomization=ranges, randomize=False).episode_randomization == DomainRandomization.nominal()


@pytest.mark.parametrize(
    "options, message",
    [
        ({"kp": -1.0}, "kp=-1.0 must be a finite, non-negative gain"),
        ({"kd": float("nan")}, "kd=nan"),
        ({"action_scale": 0.0}, "action_scale=0.0 must be a positive number"),
        ({"initial_phase": -0.1}, r"initial_phase=-0.1 must be in \[0, 1\)"),
    ],
)
def test_bad_options_raise_naming_the_value(options, message):
    with pytest.raises(ValueError, match=message):
        AliengoConfig(**options)
    with pytest.raises(ValueError, match=message):
        gym.make("DMLoco-Trot-v0", **options)


def test_task_names_the_goal_schedule():
    # ``task`` is the goal schedule everywhere in the env layer: a name of ENV_IDS' kwargs or a Task
    assert isinstance(AliengoConfig(task="transition").task_object, TransitionTask)
    schedule = VelocityTask(gait="pace")
    assert gym.make("DMLoco-MultiGait-v0", task=schedule).unwrapped.batch.task is schedule
    with pytest.raises(TypeError, match=r"unknown Aliengo env option\(s\) \['speed'\]"):
        AliengoConfig.from_kwargs(speed=1.0)
