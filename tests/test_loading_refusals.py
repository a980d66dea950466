"""Policy files that cannot be used are refused when loaded, naming the file, never mid-run.

Damaged files (empty, truncated, random bytes, a directory), zips that are experts only by name,
and diffusion checkpoints made for another observation layout; plus the metadata a saved policy
keeps.
"""

import json
import zipfile

import pytest
import torch
from diffusion_helpers import TINY, tiny_policy

from dmloco_algos.cli import main
from dmloco_algos.common.assets import ASSETS_DIR
from dmloco_algos.diffusion import DiffusionPolicy, ObservationLayout
from dmloco_algos.diffusion.checkpoint import read_checkpoint
from dmloco_algos.diffusion.loading import env_frame_layout, load_pretrained
from dmloco_algos.experts.checkpoint import MARKER_NAME, marker
from dmloco_algos.experts.config import ExpertConfig
from dmloco_algos.registry import load_policy

SHIPPED_EXPERT = ASSETS_DIR / "experts" / "trot.zip"


@pytest.fixture(scope="module")
def checkpoint_bytes(tmp_path_factory) -> bytes:
    path = tmp_path_factory.mktemp("policy") / "policy.pt"
    tiny_policy().save_checkpoint(path)
    return path.read_bytes()


@pytest.mark.parametrize(
    "content, reason",
    [(b"", "it ends before its data"), ("half", "PytorchStreamReader"), (bytes(range(256)) * 4, "not a pickle")],
    ids=["empty", "truncated", "random"],
)
def test_damaged_pt_files_are_named(content, reason, checkpoint_bytes, tmp_path, capsys):
    path = tmp_path / "policy.pt"
    path.write_bytes(checkpoint_bytes[: len(checkpoint_bytes) // 2] if content == "half" else content)
    with pytest.raises(ValueError, match="not a readable diffusion-policy checkpoint") as error:
        read_checkpoint(path)
    assert str(path) in str(error.value) and reason in str(error.value)
    assert main(["evaluate", "--policy", str(path), "--gait", "trot", "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"dmloco: error: {path}") and "Traceback" not in err


@pytest.mark.parametrize("suffix", [".pt", ".zip"])
def test_a_directory_is_not_a_policy_file(suffix, tmp_path, capsys):
    folder = tmp_path / f"policy{suffix}"
    folder.mkdir()
    with pytest.raises(ValueError, match=f"{folder} is a directory"):
        load_policy(str(folder))
    assert main(["demo", "--policy", str(folder), "--seconds", "0.1"]) == 2
    assert f"{folder} is a directory" in capsys.readouterr().err
    if suffix == ".pt":
        with pytest.raises(ValueError, match=f"{folder} is a directory"):
            read_checkpoint(folder)


def _marked_expert(path, keep: float) -> None:
    """A copy of the shipped trot expert with a ``dmloco.json`` marker, its ``policy.pth`` cut to ``keep``."""
    with zipfile.ZipFile(SHIPPED_EXPERT) as source, zipfile.ZipFile(path, "w") as target:
        for info in source.infolist():
            data = source.read(info.filename)
            target.writestr(info, data[: int(len(data) * keep)] if info.filename == "policy.pth" else data)
        target.writestr(MARKER_NAME, json.dumps(marker(ExpertConfig())))


def test_a_damaged_expert_zip_is_named(tmp_path, capsys):
    path = tmp_path / "checkpoint.zip"
    _marked_expert(path, keep=0.5)
    with pytest.raises(ValueError, match=f"{path} .* is not a readable .zip policy"):
        load_policy(str(path))
    for size in (0, 2_000, 100_000, 1_000_000):  # cut: no zip directory, or only an inner member's
        path.write_bytes(SHIPPED_EXPERT.read_bytes()[:size])
        assert main(["evaluate", "--policy", str(path), "--gait", "trot", "--episodes", "1"]) == 2
        assert capsys.readouterr().err.startswith(f"dmloco: error: {path}")


def test_an_intact_marked_expert_still_loads(tmp_path):
    path = tmp_path / "checkpoint.zip"
    _marked_expert(path, keep=1.0)
    assert callable(load_policy(str(path)))


@pytest.mark.parametrize(
    "field, value", [("state_dim", 45), ("goal_dim", 5), ("action_dim", 8)], ids=["state", "goal", "action"]
)
def test_a_pt_for_another_layout_is_refused_before_evaluate_runs(field, value, tmp_path, capsys):
    torch.manual_seed(0)
    path = tmp_path / f"{field}.pt"
    DiffusionPolicy.build(ObservationLayout(history_length=4, **{field: value}), TINY).save_checkpoint(path)
    expected = env_frame_layout()[field]
    message = f"{path} was trained for {field}={value} but the DMLoco envs give {expected}"
    with pytest.raises(ValueError, match=message):
        load_pretrained(path)
    assert main(["evaluate", "--policy", str(path), "--gait", "trot", "--episodes", "1"]) == 2
    captured = capsys.readouterr()
    assert message in captured.err and "| trot |" not in captured.out


def test_a_pt_for_the_env_layout_loads(tmp_path):
    path = tmp_path / "policy.pt"
    tiny_policy(history_length=3).save_checkpoint(path)
    assert load_pretrained(path).history_length == 3  # the env's history is built from the policy's
    assert env_frame_layout() == {"state_dim": 42, "goal_dim": 7, "action_dim": 12}


def test_save_keeps_a_loaded_policys_metadata(tmp_path):
    source = tiny_policy()
    provenance = {"dataset": "dmloco/aliengo-sample-v0", "step": 12, "val_loss": 0.5}
    source.save_checkpoint(tmp_path / "policy.pt", metadata=provenance)
    loaded = DiffusionPolicy.load_checkpoint(tmp_path / "policy.pt")
    assert loaded.metadata == provenance
    loaded.save(tmp_path / "sb3.pt")
    assert DiffusionPolicy.load(tmp_path / "sb3.pt", device="cpu").metadata == provenance
    loaded.save_checkpoint(tmp_path / "again.pt", fp16=True)
    assert read_checkpoint(tmp_path / "again.pt")["metadata"] == provenance


@pytest.mark.parametrize(
    "field, value",
    [
        ("gamma", 2.0),
        ("gamma", 0.0),
        ("gae_lambda", 1.5),
        ("residual_scale", -5.0),
        ("residual_scale", 0.0),
        ("learning_rate", 0.0),
        ("clip_range", float("inf")),
        ("ent_coef", -0.1),
        ("n_steps", 0),
        ("batch_size", 1),
        ("num_envs", 0),
        ("n_epochs", 0),
        ("checkpoint_every", 0),
        ("seed", -1),
        ("net_arch", []),
    ],
)
def test_expert_config_refuses_values_ppo_cannot_use(field, value):
    with pytest.raises(ValueError, match=f"{field}="):
        ExpertConfig(**{field: value})


def test_expert_config_keeps_the_shipped_values():
    assert ExpertConfig(gamma=1.0, gae_lambda=0.0, residual_scale=1.0, ent_coef=0.0, batch_size=2).gamma == 1.0
