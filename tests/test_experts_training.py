"""Gait experts: training, --resume, shipping into a sandboxed manifest and loading by name (tiny budgets)."""

import json

import pytest

import dmloco_algos.common.manifest as manifest
import dmloco_algos.experts.shipping as shipping
from dmloco_algos.cli import main
from dmloco_algos.experts.checkpoint import MARKER_NAME, read_marker
from dmloco_algos.experts.policy import load_expert
from dmloco_algos.registry import load_policy
from dmloco_gym.evaluation import evaluate_velocity


@pytest.fixture
def sandbox_assets(tmp_path, monkeypatch):
    """An empty assets folder with its own manifest, in place of the package's."""
    assets = tmp_path / "assets"
    monkeypatch.setattr(manifest, "MANIFEST_PATH", assets / "manifest.json")
    monkeypatch.setattr(shipping, "ASSETS", assets / "experts")
    return assets


def test_train_resume_ship_and_load_by_name(tmp_path, sandbox_assets, capsys):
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
    assert read_marker(run / "checkpoint.zip")["gait"] == "pace", f"every checkpoint carries {MARKER_NAME}"
    assert main(["train-expert", "--timesteps", "384", "--resume", *common]) == 0
    second = json.loads((run / "state.json").read_text())
    assert second["timesteps"] == 384, "resume continues the step count to the new total"
    assert second["wall_time_s"] >= first["wall_time_s"]
    assert main(["train-expert", "--timesteps", "512", "--resume", *common[:1], "trot", *common[2:]]) == 2
    assert "for gait 'pace', not 'trot'" in capsys.readouterr().err

    assert main(["ship-expert", "--gait", "pace", "--run-dir", str(run)]) == 0
    entry = manifest.artifact_entry("expert-pace")
    assert entry["steps"] == 384 and len(entry["sha256"]) == 64
    assert entry["file"] == "experts/pace.zip" and entry["kind"] == "dmloco-gait-expert"
    assert entry["config"]["reward_scales"] == {"contact_schedule_force": -1.0}
    assert entry["command"].startswith("dmloco train-expert --gait pace --timesteps 384 --num-envs 8")
    assert entry["residual_scale"] == 0.5 and entry["ship_command"] == f"dmloco ship-expert --gait pace --run-dir {run}"
    policy = load_policy("expert-pace")
    assert policy.privileged_obs and policy.history_length == 0
    result = evaluate_velocity(policy, gaits=["pace"], episodes=2)
    assert result["per_gait"]["pace"]["episodes"] == 2

    fresh = tmp_path / "elsewhere"  # a machine without the run: --resume starts from the shipped expert
    assert (
        main(["train-expert", "--timesteps", "512", "--resume", *common[:2], "--run-dir", str(fresh), *common[4:]]) == 0
    )
    assert json.loads((fresh / "state.json").read_text())["timesteps"] == 512

    (sandbox_assets / "experts" / "pace.zip").write_bytes(b"corrupted")
    with pytest.raises(ValueError, match="checksum.*dmloco ship-expert --gait pace"):
        load_policy("expert-pace")


def test_ship_refuses_a_run_of_another_gait(tmp_path, sandbox_assets):
    run = tmp_path / "run"
    args = ["--run-dir", str(run), "--num-envs", "8", "--n-steps", "16", "--batch-size", "64", "--n-epochs", "1"]
    assert main(["train-expert", "--gait", "bound", "--timesteps", "128", "--no-progress", *args]) == 0
    with pytest.raises(ValueError, match="is a bound expert"):
        shipping.ship_expert("trot", run)


def test_resume_without_checkpoint_says_how_to_start(tmp_path, sandbox_assets, capsys):
    args = ["train-expert", "--gait", "trot", "--run-dir", str(tmp_path / "run"), "--resume", "--timesteps", "10"]
    assert main([*args, "--no-progress"]) == 2
    assert "start without --resume" in capsys.readouterr().err


def test_missing_expert_names_the_training_command(sandbox_assets):
    with pytest.raises(FileNotFoundError, match="dmloco train-expert --gait bound"):
        load_expert("bound")


def test_bad_reward_scale_is_named(tmp_path, capsys):
    args = ["train-expert", "--gait", "trot", "--run-dir", str(tmp_path), "--timesteps", "10", "--no-progress"]
    assert main([*args, "--reward-scale", "speed=1"]) == 2
    assert "unknown reward term 'speed'" in capsys.readouterr().err
    assert main([*args, "--reward-scale", "survival"]) == 2
    assert "TERM=SCALE" in capsys.readouterr().err
