"""Gait experts: a ``.zip`` says what it is (dmloco.json, manifest sha256, run state.json); others are refused."""

import json
import zipfile

import pytest
from stable_baselines3 import PPO

from dmloco_algos.common.assets import ASSETS_DIR
from dmloco_algos.experts.checkpoint import (
    EXPERT_KIND,
    MARKER_NAME,
    identify_expert_file,
    read_marker,
    save_expert_checkpoint,
)
from dmloco_algos.experts.config import ExpertConfig
from dmloco_algos.experts.policy import ExpertPolicy
from dmloco_algos.registry import load_policy
from dmloco_gym.gaits import GAITS


@pytest.fixture(scope="module")
def plain_model():
    """A tiny plain SB3 PPO model (not an expert)."""
    return PPO("MlpPolicy", "Pendulum-v1", n_steps=16, batch_size=16, device="cpu", policy_kwargs={"net_arch": [4]})


def test_saved_expert_carries_its_marker_and_still_loads_in_sb3(tmp_path, plain_model):
    path = save_expert_checkpoint(
        plain_model, tmp_path / "checkpoint.zip", ExpertConfig(gait="bound", residual_scale=0.3)
    )
    marker = read_marker(path)
    assert marker["kind"] == EXPERT_KIND and marker["gait"] == "bound" and marker["residual_scale"] == 0.3
    assert PPO.load(path, device="cpu").observation_space == plain_model.observation_space
    identity = identify_expert_file(path)
    assert (identity.gait, identity.residual_scale, identity.source) == ("bound", 0.3, MARKER_NAME)


def test_plain_sb3_zip_is_refused_naming_the_file(tmp_path, plain_model):
    path = tmp_path / "ppo_pendulum.zip"
    plain_model.save(path)
    with pytest.raises(ValueError, match=r"ppo_pendulum\.zip is not a DMLoco gait expert.*dmloco-gait-expert"):
        load_policy(str(path))


def test_not_a_zip_is_refused(tmp_path):
    path = tmp_path / "checkpoint.zip"
    path.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="is not a zip file"):
        load_policy(str(path))


def test_marker_of_another_kind_is_refused(tmp_path, plain_model):
    path = tmp_path / "other.zip"
    plain_model.save(path)
    with zipfile.ZipFile(path, "a") as archive:
        archive.writestr(MARKER_NAME, json.dumps({"kind": "something-else", "format_version": 1}))
    with pytest.raises(ValueError, match="kind='something-else'"):
        identify_expert_file(path)


def test_run_checkpoint_without_marker_takes_gait_and_scale_from_state_json(tmp_path, plain_model):
    """A run written before the marker: `dmloco evaluate --policy runs/experts/<gait>/checkpoint.zip`."""
    run = tmp_path / "runs" / "experts" / "pace"
    run.mkdir(parents=True)
    plain_model.save(run / "checkpoint.zip")
    config = {**ExpertConfig(gait="pace", residual_scale=0.25).__dict__}
    (run / "state.json").write_text(json.dumps({"config": config, "timesteps": 16, "wall_time_s": 1.0}))
    policy = load_policy(str(run / "checkpoint.zip"))
    assert isinstance(policy, ExpertPolicy), "the residual comes with its reference controller"
    assert policy.residual_scale == 0.25 and policy.privileged_obs
    assert identify_expert_file(run / "checkpoint.zip").source == str(run / "state.json")


@pytest.mark.parametrize("gait", GAITS)
def test_shipped_experts_are_recognised_by_their_manifest_sha256(gait, tmp_path):
    copy = tmp_path / "checkpoint.zip"  # e.g. a run directory laid out from the shipped expert
    copy.write_bytes((ASSETS_DIR / "experts" / f"{gait}.zip").read_bytes())
    identity = identify_expert_file(copy)
    assert identity.gait == gait and identity.residual_scale == 0.5
    assert identity.source == f"manifest entry 'expert-{gait}'"
