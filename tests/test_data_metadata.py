"""Datasets tell the truth: env specs with the collection's options, complete Minari metadata, a current sample."""

import json
import os
import shutil
import subprocess

import minari
import pytest

from dmloco_algos.data import minari_io
from dmloco_algos.data.cli import SAMPLE_SPEC
from dmloco_algos.data.collection import collect
from dmloco_algos.data.spec import CollectionSpec
from dmloco_algos.experts.reference import ReferenceController


@pytest.fixture(scope="module")
def random_phase_dataset(tmp_path_factory):
    """A tiny dataset collected as ``--random-initial-phase`` does (initial_phase=None)."""
    root = tmp_path_factory.mktemp("datasets")
    previous = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    spec = CollectionSpec(
        1,
        steps=40,
        keep_gait_accuracy=0.0,
        per_gait=False,
        names={"multigait": "dmloco/phase-v0"},
        env_options={"initial_phase": None},
    )
    dataset = collect({"trot": ReferenceController()}, spec)["dmloco/phase-v0"]
    yield dataset, root
    if previous is None:
        del os.environ["MINARI_DATASETS_PATH"]
    else:
        os.environ["MINARI_DATASETS_PATH"] = previous


def test_env_specs_record_the_options_the_data_was_collected_with(random_phase_dataset):
    dataset, _ = random_phase_dataset
    for eval_env in (False, True):
        env = dataset.recover_environment(eval_env=eval_env)
        assert env.spec.kwargs["initial_phase"] is None and env.spec.kwargs["randomize"] is True
        assert env.spec.max_episode_steps == 40
        assert env.unwrapped.config.initial_phase is None
        env.close()


def test_metadata_is_complete_and_honest(random_phase_dataset):
    dataset, root = random_phase_dataset
    metadata = dataset.storage.metadata
    assert "author_email" not in metadata, "no made-up address"
    assert "/blob/" in metadata["code_permalink"] and "(commit " in metadata["code_permalink"]
    assert "working tree" in metadata["code_permalink"] or "installed package" in metadata["code_permalink"]
    assert any(req.startswith("dmloco-gym==") for req in metadata["requirements"])
    assert metadata["ref_min_score"] == metadata["ref_max_score"]  # the reference controller demonstrated
    assert metadata["num_episodes_average_score"] == 8
    assert "initial_phase=None" in metadata["description"]
    namespace = json.loads((root / "dmloco" / "namespace_metadata.json").read_text())
    assert "Aliengo" in namespace["description"] and namespace["rebuild_commands"]


def test_the_committed_sample_is_what_its_command_writes(monkeypatch):
    import dmloco_gym

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(dmloco_gym.DATASETS_DIR))
    dataset = minari_io.load(minari_io.SAMPLE_DATASET)
    episode = next(dataset.iterate_episodes())
    assert episode.infos["expert_action"].shape == (len(episode.actions) + 1, 12)
    spec = CollectionSpec(**SAMPLE_SPEC)
    gaits = ["trot", "bound", "pace", "pronk"]
    assert dataset.storage.metadata["description"] == minari_io.describe(gaits, 4, "reference", spec)
    assert dataset.recover_environment().spec.max_episode_steps == spec.steps


def test_minari_show_works_from_the_command_line_without_dmloco_gym(tmp_path):
    """``minari show`` is Minari's own CLI (dmloco_gym is never imported): it needs only the folder."""
    executable = shutil.which("minari")
    if executable is None:
        pytest.skip("the minari command is not on PATH")
    env = {key: value for key, value in os.environ.items() if key != "MINARI_DATASETS_PATH"}
    env["MINARI_DATASETS_PATH"] = str(minari_io.checkout_root() / "datasets")
    env["COLUMNS"] = "200"
    result = subprocess.run(
        [executable, "show", minari_io.SAMPLE_DATASET], env=env, capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert "DMLoco-MultiGait-v0" in result.stdout and "expert_action" in result.stdout
    assert minari.__version__
