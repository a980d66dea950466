"""Minari I/O: the committed sample round-trips with its metadata; bad or missing data is named."""

import json

import numpy as np
import pytest

from dmloco_algos.data import minari_io
from dmloco_algos.data.collection import collect
from dmloco_algos.data.minari_io import SAMPLE_DATASET as SAMPLE_ID
from dmloco_algos.data.spec import CollectionSpec
from dmloco_algos.experts.reference import ReferenceController


def test_committed_sample_loads_offline_with_metadata_and_infos():
    dataset = minari_io.load(SAMPLE_ID)
    assert dataset.total_episodes == 4
    episode = next(dataset.iterate_episodes())
    steps = len(episode.actions)
    assert episode.observations["state"].shape == (steps + 1, 42)
    assert episode.observations["goal"].shape == (steps + 1, 7)
    for key in ("gait", "command", "foot_contact", "base_lin_vel", "randomization"):
        assert key in episode.infos
    assert set(episode.infos["randomization"]) >= {"kp_factor", "friction", "added_mass"}
    # the goal the policy saw is the command and gait in the infos
    np.testing.assert_allclose(episode.observations["goal"][:, :3], episode.infos["command"], atol=1e-6)
    metadata = dataset.storage.metadata
    assert metadata["author"] and metadata["description"] and metadata["code_permalink"]
    env = dataset.recover_environment()
    assert env.spec.id == "DMLoco-MultiGait-v0"
    assert set(env.observation_space.spaces) == {"state", "goal"}
    assert dataset.recover_environment(eval_env=True).spec.id == "DMLoco-MultiGait-v0"


def test_missing_and_corrupt_datasets_name_file_and_command(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    with pytest.raises(FileNotFoundError, match="dmloco collect"):
        minari_io.load("dmloco/aliengo-multigait-expert-v0")
    with pytest.raises(FileNotFoundError, match="dmloco collect --sample --policy reference"):
        minari_io.load(SAMPLE_ID)
    spec = CollectionSpec(1, steps=40, keep_gait_accuracy=0.0, per_gait=False, names={"multigait": "dmloco/broken-v0"})
    collect({"trot": ReferenceController()}, spec)
    data_file = next((tmp_path / "dmloco" / "broken-v0").rglob("main_data.hdf5"))
    data_file.write_bytes(b"not hdf5")
    with pytest.raises(OSError, match="main_data.hdf5"):
        minari_io.load("dmloco/broken-v0")
    meta = next((tmp_path / "dmloco" / "broken-v0").rglob("metadata.json"))
    assert json.loads(meta.read_text())  # metadata intact; the error is about the data file


def test_datasets_root_follows_minari(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    assert minari_io.datasets_root() == tmp_path
    monkeypatch.delenv("MINARI_DATASETS_PATH")
    assert minari_io.datasets_root() == minari_io.MINARI_DEFAULT_ROOT.expanduser()


def test_provenance_without_a_checkout_is_the_package_version(monkeypatch):
    from dmloco_gym import __version__

    assert "/blob/" in minari_io.code_permalink() and "/dmloco_algos/data/collection.py (commit " in (
        minari_io.code_permalink()
    )
    monkeypatch.setattr(minari_io, "checkout_root", lambda: None)  # an installed package: git is not asked
    assert minari_io.code_permalink().startswith(f"dmloco_algos/data/collection.py@dmloco-gym-{__version__}")


def test_dataset_ids_and_the_description_state_the_filter_used():
    assert minari_io.dataset_id("trot") == "dmloco/aliengo-trot-expert-v0"
    assert minari_io.dataset_id("multigait") == "dmloco/aliengo-multigait-expert-v0"
    with pytest.raises(ValueError, match="walk"):
        minari_io.dataset_id("walk")
    unfiltered = minari_io.describe(["trot"], 3, "test", CollectionSpec(3, steps=100, keep_gait_accuracy=0.0))
    assert "3 complete 2 s episodes" in unfiltered and ">= 0." in unfiltered and ">= 0.9" not in unfiltered
    dart = minari_io.describe(["trot", "pace"], 6, "test", CollectionSpec(3, action_noise=0.1))
    assert "(trot, pace)" in dart and "std 0.1 (DART)" in dart and ">= 0.9" in dart
