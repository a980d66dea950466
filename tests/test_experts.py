"""Gait experts: residual composition, --resume, shipping and loading by name (tiny budgets)."""

import json

import numpy as np
import pytest

import dmloco_algos.experts.residual as experts
from dmloco_algos.cli import main
from dmloco_algos.registry import load_policy
from dmloco_gym.evaluation import evaluate_velocity


def test_compose_action_bounds_the_residual():
    reference = np.array([[0.9, -0.2]])
    np.testing.assert_allclose(experts.compose_action(reference, np.array([[1.0, 5.0]]), 0.5), [[1.0, 0.3]])


def test_train_resume_ship_and_load_by_name(tmp_path, monkeypatch, capsys):
    run = tmp_path / "run"
    common = [
        "--gait",
        "pace",
        "--run-dir",
        str(run),
        "--num-envs",
        "8",
        "--n-steps",
        "16",
        "--batch-size",
        "64",
        "--n-epochs",
        "1",
        "--checkpoint-every",
        "128",
        "--no-progress",
        "--reward-scale",
        "contact_schedule_force=-1.0",
    ]
    assert main(["train-expert", "--timesteps", "128", *common]) == 0
    first = json.loads((run / "state.json").read_text())
    assert first["timesteps"] == 128 and (run / "checkpoint.zip").exists()
    assert main(["train-expert", "--timesteps", "384", "--resume", *common]) == 0
    second = json.loads((run / "state.json").read_text())
    assert second["timesteps"] == 384, "resume continues the step count to the new total"
    assert second["wall_time_s"] >= first["wall_time_s"]
    assert main(["train-expert", "--timesteps", "512", "--resume", *common[:1], "trot", *common[2:]]) == 2
    assert "for gait 'pace', not 'trot'" in capsys.readouterr().err

    monkeypatch.setattr(experts, "ASSETS", tmp_path / "assets")
    monkeypatch.setattr(experts, "MANIFEST", tmp_path / "assets" / "manifest.json")
    assert main(["ship-expert", "--gait", "pace", "--run-dir", str(run)]) == 0
    manifest = json.loads(experts.MANIFEST.read_text())
    assert manifest["pace"]["timesteps"] == 384 and len(manifest["pace"]["sha256"]) == 64
    assert manifest["pace"]["config"]["reward_scales"] == {"contact_schedule_force": -1.0}
    policy = load_policy("expert-pace")
    assert policy.privileged_obs and policy.history_length == 0
    result = evaluate_velocity(policy, gaits=["pace"], episodes=2)
    assert result["per_gait"]["pace"]["episodes"] == 2

    fresh = tmp_path / "elsewhere"  # a machine without the run: --resume starts from the shipped expert
    assert (
        main(["train-expert", "--timesteps", "512", "--resume", *common[:2], "--run-dir", str(fresh), *common[4:]]) == 0
    )
    assert json.loads((fresh / "state.json").read_text())["timesteps"] == 512

    (tmp_path / "assets" / "pace.zip").write_bytes(b"corrupted")
    with pytest.raises(ValueError, match="checksum"):
        load_policy("expert-pace")


def test_resume_without_checkpoint_says_how_to_start(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(experts, "ASSETS", tmp_path / "nothing-shipped")
    monkeypatch.setattr(experts, "MANIFEST", tmp_path / "nothing-shipped" / "manifest.json")
    args = ["train-expert", "--gait", "trot", "--run-dir", str(tmp_path), "--resume", "--timesteps", "10"]
    assert main([*args, "--no-progress"]) == 2
    assert "start without --resume" in capsys.readouterr().err


def test_missing_expert_names_the_training_command(tmp_path, monkeypatch):
    monkeypatch.setattr(experts, "ASSETS", tmp_path)
    with pytest.raises(FileNotFoundError, match="dmloco train-expert --gait bound"):
        experts.load_expert("bound")


def test_bad_reward_scale_is_named(tmp_path, capsys):
    args = ["train-expert", "--gait", "trot", "--run-dir", str(tmp_path), "--timesteps", "10", "--no-progress"]
    assert main([*args, "--reward-scale", "speed=1"]) == 2
    assert "unknown reward term 'speed'" in capsys.readouterr().err
    assert main([*args, "--reward-scale", "survival"]) == 2
    assert "TERM=SCALE" in capsys.readouterr().err
