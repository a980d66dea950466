"""CollectionSpec: defaults, read-only fields, and an error naming every bad value."""

import dataclasses

import pytest
from data_helpers import IdleDriver

from dmloco_algos.data.spec import KEEP_GAIT_ACCURACY, CollectionSpec
from dmloco_gym.registration import EPISODE_STEPS


def test_defaults_are_the_full_clean_collection():
    spec = CollectionSpec(75)
    assert (spec.seed, spec.steps, spec.keep_gait_accuracy) == (0, EPISODE_STEPS, KEEP_GAIT_ACCURACY)
    assert spec.action_noise == 0.0 and spec.align_phase and not spec.driven and spec.per_gait
    assert dict(spec.env_options) == {} and dict(spec.names) == {}
    assert (spec.batch, spec.max_attempts) == (64, 4)


def test_the_spec_is_frozen_and_copies_its_mappings():
    options = {"initial_phase": None}
    spec = CollectionSpec(1, env_options=options)
    options["initial_phase"] = 0.5
    assert spec.env_options == {"initial_phase": None}
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.steps = 10
    with pytest.raises(TypeError):
        spec.env_options["initial_phase"] = 0.5
    assert spec.replace(steps=10).steps == 10
    with pytest.raises(ValueError, match="steps=0"):
        spec.replace(steps=0)


def test_a_driver_is_named_by_its_class_unless_told():
    assert CollectionSpec(1, driver=IdleDriver()).driver_name == "IdleDriver"
    assert CollectionSpec(1, driver=IdleDriver(), driver_name="stage-1c").driver_name == "stage-1c"


@pytest.mark.parametrize(
    "fields, message",
    [
        ({"episodes_per_gait": 0}, "episodes_per_gait=0"),
        ({"episodes_per_gait": 2.5}, "episodes_per_gait=2.5"),
        ({"seed": -1}, "seed=-1"),
        ({"steps": 0}, "steps=0"),
        ({"steps": EPISODE_STEPS + 1}, f"steps={EPISODE_STEPS + 1}"),
        ({"batch": 0}, "batch=0"),
        ({"max_attempts": True}, "max_attempts=True"),
        ({"keep_gait_accuracy": 1.5}, "keep_gait_accuracy=1.5"),
        ({"action_noise": -0.1}, "action_noise=-0.1"),
        ({"action_noise": float("inf")}, "action_noise=inf"),
        ({"action_noise": 0.1, "driver": IdleDriver()}, "action_noise=0.1 with a driver"),
        ({"align_phase": False}, "align_phase=False needs a driver"),
        ({"driver_name": "x"}, "driver_name='x' without a driver"),
        ({"env_options": {"randomize": False}}, r"\['randomize'\] are set by the collection"),
        ({"env_options": {"gait": "pace"}}, r"\['gait'\] are set by the collection"),
        ({"env_options": {"initial_phse": 0.0}}, r"\['initial_phse'\] are not AliengoConfig fields"),
        ({"names": {"walk": "dmloco/w-v0"}}, r"keys \['walk'\]"),
        ({"names": {"multigait": "not an id"}}, r"names\['multigait'\]='not an id'"),
    ],
)
def test_bad_values_are_refused_by_name(fields, message):
    with pytest.raises(ValueError, match=message):
        CollectionSpec(**{"episodes_per_gait": 1, **fields})
