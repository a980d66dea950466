"""Training the language goal encoder (dmloco_algos.language.train) and ``dmloco train-language``."""

from __future__ import annotations

import inspect
import json
from pathlib import Path

import pytest

from dmloco_algos.language import EncoderConfig, EncoderTrainConfig, LanguageGoalEncoder, train_language_encoder
from dmloco_gym.language import write_corpus


@pytest.fixture(scope="module")
def tiny_corpus(tmp_path_factory) -> Path:
    """100 instructions (80 / 10 / 10) and 25 distractors."""
    directory = tmp_path_factory.mktemp("corpus")
    write_corpus(directory, n=100)
    return directory


@pytest.mark.slow
def test_training_entry_point_runs(tmp_path: Path):
    write_corpus(tmp_path / "corpus", n=200)
    metrics = train_language_encoder(
        tmp_path / "corpus", tmp_path / "encoder.pt", training=EncoderTrainConfig(seed=0, epochs=2), cache_dir=None
    )
    assert {"val", "test"} <= metrics.keys()
    assert 0.0 <= metrics["test"]["gait_accuracy"] <= 1.0
    assert LanguageGoalEncoder.load(tmp_path / "encoder.pt").config == EncoderConfig()


@pytest.mark.parametrize(
    ("field", "value"),
    [("epochs", 0), ("batch_size", 0), ("learning_rate", 0.0), ("weight_decay", -1.0), ("gait_weight", -0.5)],
)
def test_train_config_validation(field, value):
    with pytest.raises(ValueError, match=field):
        EncoderTrainConfig(**{field: value})


def test_training_saves_nothing_unless_asked():
    assert inspect.signature(train_language_encoder).parameters["out_path"].default is None


def test_train_language_arguments_map_to_the_configs():
    from dmloco_algos.cli import build_parser
    from dmloco_algos.common.config_cli import config_from_args

    defaults = build_parser().parse_args(["train-language"])
    assert config_from_args(EncoderTrainConfig, defaults) == EncoderTrainConfig()
    assert config_from_args(EncoderConfig, defaults) == EncoderConfig()
    args = build_parser().parse_args(
        ["train-language", "--epochs", "3", "--learning-rate", "0.01", "--hidden", "32", "--readout", "sentence"]
    )
    assert config_from_args(EncoderTrainConfig, args) == EncoderTrainConfig(epochs=3, learning_rate=0.01)
    assert config_from_args(EncoderConfig, args) == EncoderConfig(hidden=32, readout="sentence")


def test_dmloco_train_language_on_a_tiny_corpus(tiny_corpus: Path, tmp_path: Path, capsys):
    from dmloco_algos.cli import main

    out, metrics_path = tmp_path / "encoder.pt", tmp_path / "metrics.json"
    argv = ["train-language", "--corpus-dir", str(tiny_corpus), "--out", str(out), "--json", str(metrics_path)]
    assert main([*argv, "--epochs", "2", "--hidden", "16", "--projection", "16", "--no-cache", "--no-progress"]) == 0
    assert LanguageGoalEncoder.load(out).config == EncoderConfig(hidden=16, projection=16)
    metrics = json.loads(metrics_path.read_text())
    assert {"val", "test", "config", "training"} <= metrics.keys() and "history" not in metrics
    assert metrics["training"]["epochs"] == 2 and metrics["test"]["n_instructions"] == 10
    assert 0.0 <= metrics["test"]["gait_accuracy"] <= 1.0
    printed = capsys.readouterr().out
    assert "test: gait accuracy" in printed and str(out) in printed


def test_dmloco_train_language_refuses_a_bad_config(tiny_corpus: Path, tmp_path: Path, capsys):
    from dmloco_algos.cli import main

    assert (
        main(["train-language", "--corpus-dir", str(tiny_corpus), "--out", str(tmp_path / "e.pt"), "--epochs", "0"])
        == 2
    )
    assert "epochs=0" in capsys.readouterr().err
    assert not (tmp_path / "e.pt").exists()
