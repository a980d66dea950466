"""``dmloco collect``: flags map onto one CollectionSpec; combinations it cannot honour are refused."""

import argparse

import pytest
from data_helpers import IdleDriver

from dmloco_algos.cli import main
from dmloco_algos.data.cli import DEFAULT_EPISODES_PER_GAIT, refusals, register, spec_from_args
from dmloco_algos.data.minari_io import DAGGER_DATASET, DART_DATASET, SAMPLE_DATASET


def _args(*flags):
    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    return parser.parse_args(["collect", *flags])


def test_flags_map_onto_the_spec():
    spec = spec_from_args(_args())
    assert spec.episodes_per_gait == DEFAULT_EPISODES_PER_GAIT and spec.per_gait and not spec.names
    sample = spec_from_args(_args("--sample", "--seed", "3"))
    assert (sample.episodes_per_gait, sample.steps, sample.keep_gait_accuracy, sample.seed) == (1, 100, 0.0, 3)
    assert dict(sample.names) == {"multigait": SAMPLE_DATASET} and not sample.per_gait
    dart = spec_from_args(_args("--action-noise", "0.1", "--episodes-per-gait", "150"))
    assert (dart.action_noise, dart.episodes_per_gait, dict(dart.names)) == (0.1, 150, {"multigait": DART_DATASET})
    dagger = spec_from_args(_args("--driver", "stage-1c", "--no-align-phase"), driver=IdleDriver(history_length=3))
    assert dagger.driven and not dagger.align_phase and dagger.driver_name == "stage-1c"
    assert dict(dagger.names) == {"multigait": DAGGER_DATASET} and not dagger.per_gait
    second = spec_from_args(_args("--action-noise", "0.2", "--dataset-id", "dmloco/x-v0", "--random-initial-phase"))
    assert dict(second.names) == {"multigait": "dmloco/x-v0"} and dict(second.env_options) == {"initial_phase": None}
    with pytest.raises(ValueError, match="not an id"):
        spec_from_args(_args("--dataset-id", "not an id"))


@pytest.mark.parametrize(
    "flags, named",
    [
        (("--sample", "--action-noise", "0.1"), ["--sample", "--action-noise"]),
        (("--sample", "--driver", "dmloco-pretrained"), ["--sample", "--driver"]),
        (("--sample", "--no-align-phase"), ["--sample", "--no-align-phase"]),
        (("--sample", "--episodes-per-gait", "5"), ["--sample", "--episodes-per-gait"]),
        (("--no-align-phase",), ["--no-align-phase", "--driver"]),
        (("--driver", "dmloco-pretrained", "--action-noise", "0.1"), ["--action-noise", "--driver"]),
        (("--action-noise", "-0.1"), ["--action-noise -0.1"]),
        (("--action-noise", "nan"), ["--action-noise nan"]),
    ],
)
def test_combinations_collect_cannot_honour_are_refused_naming_the_flags(flags, named, capsys):
    message = " ".join(refusals(_args(*flags)))
    assert all(flag in message for flag in named), message
    assert main(["collect", *flags]) == 2  # refused before any policy is loaded or episode run
    error = capsys.readouterr().err
    assert all(flag in error for flag in named), error


@pytest.mark.parametrize(
    "flags",
    [
        (),
        ("--sample", "--policy", "reference", "--seed", "1", "--dataset-id", "dmloco/x-v0", "--random-initial-phase"),
        ("--action-noise", "0.1", "--dataset-id", "dmloco/x-v0"),
        ("--driver", "dmloco-pretrained", "--no-align-phase"),
        ("--sample", "--action-noise", "0"),
    ],
)
def test_honoured_combinations_pass(flags):
    assert refusals(_args(*flags)) == []
