"""Config dataclasses as CLI arguments: one mapping, used by train-expert and pretrain."""

import argparse
from dataclasses import dataclass, field

import pytest

from dmloco_algos.cli import build_parser
from dmloco_algos.common.config_cli import add_config_arguments, config_flags, config_from_args, param_docs
from dmloco_algos.diffusion.config import PretrainConfig
from dmloco_algos.experts.config import ExpertConfig


@dataclass
class Toy:
    """A config.

    :param rate: step size, 100 % at most
        (continued here).
    :param sizes: hidden sizes.
    :param betas: two betas.
    :param fast: go fast.
    :param name: a name.
    :param table: not a flag.
    """

    rate: float = 0.5
    sizes: list[int] = field(default_factory=lambda: [4, 2])
    betas: tuple[float, float] = (0.9, 0.99)
    fast: bool = False
    name: str = "x"
    table: dict[str, float] = field(default_factory=dict)


def toy_parser(**kwargs) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser()
    add_config_arguments(parser, Toy, skip=("table",), **kwargs)
    return parser


def test_types_defaults_and_help_come_from_the_dataclass():
    assert param_docs(Toy)["rate"] == "step size, 100 % at most (continued here)."
    args = toy_parser().parse_args([])
    assert config_from_args(Toy, args) == Toy()
    args = toy_parser().parse_args(["--rate", "0.1", "--sizes", "8", "--betas", "0.5", "0.6", "--fast", "--name", "y"])
    config = config_from_args(Toy, args, table={"a": 1.0})
    assert config == Toy(rate=0.1, sizes=[8], betas=(0.5, 0.6), fast=True, name="y", table={"a": 1.0})
    assert "step size, 100 % at most" in toy_parser().format_help()


def test_flags_round_trip_and_renamed_flags():
    config = Toy(rate=0.1, betas=(0.5, 0.6), fast=True)
    flags = config_flags(config, skip=("table",), flags={"rate": "--lr"})
    assert flags == ["--lr 0.1", "--betas 0.5 0.6", "--fast"]
    args = toy_parser(flags={"rate": "--lr"}).parse_args(" ".join(flags).split())
    assert config_from_args(Toy, args) == config


def test_unsupported_and_unknown_fields_are_named():
    with pytest.raises(TypeError, match=r"Toy.table.*skip it"):
        add_config_arguments(argparse.ArgumentParser(), Toy)
    with pytest.raises(ValueError, match=r"no field\(s\) \['nope'\]"):
        add_config_arguments(argparse.ArgumentParser(), Toy, only=("nope",))


PRETRAIN_FLAGS = {
    "--dataset": "dataset",
    "--steps": "steps",
    "--batch-size": "batch_size",
    "--learning-rate": "learning_rate",
    "--state-horizon": "history_length",
    "--action-horizon": "action_horizon",
    "--warmup-steps": "warmup_steps",
    "--init-from": "init_from",
    "--checkpoint-every": "checkpoint_every",
    "--seed": "seed",
}


def _options(command: str) -> dict[str, argparse.Action]:
    parser = build_parser()
    subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return {flag: action for action in subparsers.choices[command]._actions for flag in action.option_strings}


def test_pretrain_keeps_every_flag_and_default():
    options, defaults = _options("pretrain"), PretrainConfig()
    for flag, name in PRETRAIN_FLAGS.items():
        assert options[flag].dest == name and options[flag].default == getattr(defaults, name), flag
    assert {"--run-dir", "--resume", "--ship", "--no-progress"} <= set(options)
    args = build_parser().parse_args(["pretrain", "--state-horizon", "10", "--learning-rate", "1e-4"])
    assert config_from_args(PretrainConfig, args) == PretrainConfig(history_length=10, learning_rate=1e-4)


def test_train_expert_flags_cover_the_config():
    options, defaults = _options("train-expert"), ExpertConfig()
    for name in ("timesteps", "num_envs", "learning_rate", "residual_scale", "checkpoint_every", "seed"):
        flag = "--" + name.replace("_", "-")
        assert options[flag].default == getattr(defaults, name) and options[flag].type is type(getattr(defaults, name))
