"""Offline pretraining: run files, exact resume, finetuning from a checkpoint, the CLI, evaluation of the result."""

import argparse
import dataclasses
import json
import math

import numpy as np
import pytest
import torch
from diffusion_helpers import SAMPLE, TINY, as_version_1, random_history, tiny_pretrain_config

from dmloco_algos.diffusion import DiffusionPolicy, PretrainConfig, count_parameters, load_pretrained
from dmloco_algos.diffusion.checkpoint import read_checkpoint
from dmloco_algos.diffusion.pretrain import pretrain, read_summary, ship
from dmloco_gym.evaluation import evaluate_velocity


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A tiny policy pretrained on the committed sample dataset."""
    run_dir = tmp_path_factory.mktemp("pretrain")
    pretrain(tiny_pretrain_config(steps=20), run_dir, progress=False)
    return run_dir


def test_pretrain_writes_checkpoint_summary_and_tensorboard(tiny_run):
    summary = read_summary(tiny_run)
    assert summary["step"] == 20 and math.isfinite(summary["train_loss"]) and math.isfinite(summary["val_loss"])
    assert summary["wall_time_s"] > 0 and summary["peak_memory_mb"] > 0
    assert summary["train_episodes"] == 3 and summary["val_episodes"] == 1  # split by episodes
    assert list((tiny_run / "tb").rglob("events.out.tfevents.*"))
    policy = DiffusionPolicy.load_checkpoint(tiny_run / "policy.pt")
    assert policy.layout.history_length == 4 and policy.metadata["dataset"] == SAMPLE
    run_policy = DiffusionPolicy.load_checkpoint(
        tiny_run / "checkpoint.pt"
    )  # the run checkpoint holds the same EMA policy
    obs = random_history(2)
    np.testing.assert_array_equal(
        run_policy.predict(obs, deterministic=True)[0], policy.predict(obs, deterministic=True)[0]
    )


def test_resume_after_a_kill_repeats_the_uninterrupted_run(tmp_path):
    """On one thread, with every draw from the checkpointed generator, the match is exact."""
    config = tiny_pretrain_config()
    pretrain(config, tmp_path / "whole", progress=False)
    pretrain(config, tmp_path / "killed", progress=False, halt_at_step=6)  # last checkpoint: step 4
    saved = torch.load(tmp_path / "killed" / "checkpoint.pt", weights_only=True)
    assert saved["step"] == 4
    with pytest.raises(ValueError, match="trained with batch_size=32, not 16"):
        pretrain(tiny_pretrain_config(batch_size=16), tmp_path / "killed", resume=True, progress=False)
    pretrain(config, tmp_path / "killed", resume=True, progress=False)

    whole, resumed = read_summary(tmp_path / "whole"), read_summary(tmp_path / "killed")
    assert resumed["step"] == whole["step"] == 12
    assert resumed["history"] == whole["history"]  # same losses at every log point
    a = torch.load(tmp_path / "whole" / "checkpoint.pt", weights_only=True)
    b = torch.load(tmp_path / "killed" / "checkpoint.pt", weights_only=True)
    for part in ("model", "ema"):
        weights_a = a[part] if part == "model" else a[part]["weights"]
        weights_b = b[part] if part == "model" else b[part]["weights"]
        assert all(torch.equal(weights_a[key], weights_b[key]) for key in weights_a), part
    assert a["lr_scheduler"]["last_epoch"] == b["lr_scheduler"]["last_epoch"] == 12
    with pytest.raises(FileNotFoundError, match="without --resume"):
        pretrain(config, tmp_path / "nothing", resume=True, progress=False)


def test_a_version_1_run_checkpoint_keeps_its_history_length(tiny_run, tmp_path):
    """Runs written before the rename store ``state_horizon`` in their config: resuming reads it."""
    state = torch.load(tiny_run / "checkpoint.pt", weights_only=True)
    torch.save(as_version_1(state), tmp_path / "v1.pt")
    assert "state_horizon" in torch.load(tmp_path / "v1.pt", weights_only=True)["config"]
    config = PretrainConfig.from_dict(read_checkpoint(tmp_path / "v1.pt")["config"])
    assert config == tiny_pretrain_config(steps=20) and config.history_length == 4


def test_init_from_starts_at_the_checkpoint_and_refuses_another_layout(tiny_run, tmp_path):
    source = DiffusionPolicy.load_checkpoint(tiny_run / "policy.pt")
    # learning rate 0: the finetuned network is the one it started from, normalizer included
    config = tiny_pretrain_config(
        steps=2, learning_rate=0.0, init_from=str(tiny_run / "checkpoint.pt"), dataset=f"{SAMPLE},{SAMPLE}"
    )
    path = pretrain(config, tmp_path / "finetune", progress=False)
    finetuned = DiffusionPolicy.load_checkpoint(path)
    for key, value in source.network.state_dict().items():
        torch.testing.assert_close(finetuned.network.state_dict()[key], value)
    for key, value in source.normalizer.state_dict().items():
        assert torch.equal(finetuned.normalizer.state_dict()[key], value), key
    assert read_summary(tmp_path / "finetune")["train_episodes"] > read_summary(tiny_run)["train_episodes"]  # pooled
    with pytest.raises(ValueError, match="history_length=4 but the data gives 5"):
        pretrain(tiny_pretrain_config(history_length=5, init_from=str(path)), tmp_path / "other", progress=False)
    with pytest.raises(ValueError, match="unet kernel_size"):
        other_network = dataclasses.replace(TINY, kernel_size=3)
        pretrain(tiny_pretrain_config(init_from=str(path), unet=other_network), tmp_path / "other", progress=False)


def test_cli_pretrains_and_ships(tmp_path):
    from dmloco_algos.diffusion.cli import register

    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    ship_path = tmp_path / "shipped.pt"
    args = parser.parse_args(
        [
            "pretrain",
            "--dataset",
            SAMPLE,
            "--run-dir",
            str(tmp_path / "run"),
            "--steps",
            "2",
            "--batch-size",
            "4",
            "--state-horizon",
            "2",
            "--no-progress",
            "--ship",
            str(ship_path),
        ]
    )
    assert args.action_horizon == 1 and args.seed == 0
    assert args.run(args) == 0
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["step"] == 2
    shipped = DiffusionPolicy.load_checkpoint(ship_path)
    assert shipped.layout.history_length == 2 and count_parameters(shipped.network) > 4e6  # the default network
    assert ship(tmp_path / "run", tmp_path / "again.pt").exists()


def test_batched_adapter_runs_in_evaluate_velocity(tiny_run):
    policy = load_pretrained(tiny_run / "policy.pt")
    result = evaluate_velocity(policy, gaits=("trot",), episodes=1, seed=0)
    assert result["total"]["episodes"] == 1
    assert 0.0 <= result["total"]["success_rate"] <= 1.0
