"""Exported artifacts: round trip, parity with the eager policy, refusal of corrupt or mismatched ones, skipped backends."""

import json
import shutil

import numpy as np
import pytest
import torch
from diffusion_helpers import random_history, tiny_policy

from dmloco_algos.cli import main
from dmloco_algos.deploy.artifact import ARTIFACT_FILE, ArtifactError, ArtifactSpec, read_spec, sha256_of
from dmloco_algos.deploy.backends import BACKENDS, OnnxRunner, TensorRTBackend, backend
from dmloco_algos.deploy.export import BackendUnavailable, export_policy, weights_sha256
from dmloco_algos.deploy.graph import DeterministicChain, FlatChain
from dmloco_algos.deploy.probes import eager_actions
from dmloco_algos.deploy.runtime import load_artifact
from dmloco_algos.registry import load_policy

PROBE_STEPS = 8


@pytest.fixture(scope="module")
def policy():
    return tiny_policy(history_length=4, seed=0)


@pytest.fixture(scope="module")
def artifact(policy, tmp_path_factory):
    return export_policy(policy, tmp_path_factory.mktemp("deploy") / "tiny-onnx", "onnx", probe_steps=PROBE_STEPS)


@pytest.fixture
def copy_of(artifact, tmp_path):
    def make():
        target = tmp_path / "copy"
        shutil.copytree(artifact, target)
        return target

    return make


def test_export_round_trip_matches_eager_on_new_histories(policy, artifact):
    exported = load_artifact(artifact)
    history = random_history(16, history_length=4, seed=3)
    history["state"][:4, :3] = 0.0  # zero-filled histories, as right after a reset
    history["goal"][:4, :3] = 0.0
    expected = eager_actions(policy, history["state"], history["goal"])
    assert np.abs(exported.actions(history["state"], history["goal"]) - expected).max() <= 1e-4
    for row in range(4):  # batch 1, the real-time case
        one = exported.actions(history["state"][row : row + 1], history["goal"][row : row + 1])
        assert np.abs(one - expected[row : row + 1]).max() <= 1e-4


def test_artifact_records_layout_grid_normalizers_and_parity(policy, artifact):
    spec = read_spec(artifact)
    assert spec.backend == "onnx" and spec.layout["history_length"] == 4
    assert spec.ddim_grid["timesteps"] == [80, 60, 40, 20, 0] and spec.ddim_grid["eta"] == 0.0
    assert spec.normalizer["state"]["center"] == policy.normalizer.state.center.tolist()
    assert np.allclose(spec.action["scale"][:3], [0.5, 1.0, 1.0])
    assert set(spec.sha256) == {"policy.onnx", "probes.npz"}
    assert spec.parity["probes"] == PROBE_STEPS and spec.parity["reset_probes"] >= 2  # two zero-filled starts
    assert spec.parity["max_abs_diff_batch1"] <= 1e-4
    assert spec.source["weights_sha256"] == weights_sha256(policy)


def test_flat_graph_equals_the_policy_arithmetic(policy):
    history = {key: torch.as_tensor(value) for key, value in random_history(5, history_length=4, seed=1).items()}
    with torch.no_grad():
        reference = policy.predict_action(history, deterministic=True)["action"]
        generic = DeterministicChain(policy)(history["state"], history["goal"])
        flat = FlatChain(policy)(history["state"], history["goal"])
    # the eager policy recomputes FiLM in every step (DPPO's arithmetic, bit for bit with training);
    # the graph precomputes it for the whole chain: the same algebra, so equal to float rounding
    assert (generic - reference).abs().max() <= 1e-6
    assert (flat - reference).abs().max() <= 1e-5


def test_every_group_norm_affine_is_folded_into_its_layer_norm(artifact):
    import onnx

    from dmloco_algos.deploy.onnx_passes import fold_group_norm_affine

    model = onnx.load(str(artifact / "policy.onnx"))
    norms = [node for node in model.graph.node if node.op_type == "LayerNormalization"]
    assert norms and all(node.input[1].endswith("_folded_scale") for node in norms)
    assert fold_group_norm_affine(model) == 0  # nothing left to fold; parity is checked at export


def test_registry_loads_an_artifact_folder_as_a_batch_policy(artifact):
    batch = load_policy(str(artifact))
    assert batch.history_length == 4 and not batch.privileged_obs
    history = random_history(3, history_length=4)
    assert batch(history).shape == (3, 12)


def test_corrupt_model_file_is_refused(copy_of):
    folder = copy_of()
    model = folder / "policy.onnx"
    data = bytearray(model.read_bytes())
    data[len(data) // 2] ^= 0xFF
    model.write_bytes(bytes(data))
    with pytest.raises(ArtifactError, match="corrupt or was replaced"):
        load_artifact(folder)


def test_edited_spec_is_refused(copy_of):
    folder = copy_of()
    data = json.loads((folder / ARTIFACT_FILE).read_text())
    data["layout"]["history_length"] = 30
    (folder / ARTIFACT_FILE).write_text(json.dumps(data))
    with pytest.raises(ArtifactError, match="edited after export"):
        load_artifact(folder)


def _resign(folder, **changes):
    """Rewrite the spec with valid digests after changing fields or files (a consistent-looking forgery)."""
    data = json.loads((folder / ARTIFACT_FILE).read_text())
    data.pop("spec_sha256")
    data.update(changes)
    data["sha256"] = {name: sha256_of(folder / name) for name in data["sha256"]}
    (folder / ARTIFACT_FILE).write_text(json.dumps(ArtifactSpec(**data).to_dict()))


def test_model_of_another_layout_is_refused(copy_of, tmp_path):
    other = export_policy(tiny_policy(history_length=3), tmp_path / "other", "onnx", probe_steps=2)
    folder = copy_of()
    shutil.copy(other / "policy.onnx", folder / "policy.onnx")
    _resign(folder)
    with pytest.raises(ArtifactError, match="do not belong together"):
        load_artifact(folder)


def test_model_of_other_weights_is_refused_by_its_probes(copy_of, tmp_path):
    other_policy = tiny_policy(history_length=4, seed=1)
    other = export_policy(other_policy, tmp_path / "other", "onnx", probe_steps=2)
    folder = copy_of()
    shutil.copy(other / "policy.onnx", folder / "policy.onnx")
    _resign(folder)
    with pytest.raises(ArtifactError, match="disagrees with the eager policy"):
        load_artifact(folder)


def test_artifact_of_another_checkpoint_is_refused(artifact, tmp_path):
    checkpoint = tiny_policy(history_length=4, seed=2).save_checkpoint(tmp_path / "other.pt")
    with pytest.raises(ArtifactError, match="exported from other weights"):
        load_artifact(artifact, checkpoint=checkpoint)


def test_export_refuses_a_backend_that_disagrees(policy, tmp_path, monkeypatch):
    original = OnnxRunner.__call__
    monkeypatch.setattr(OnnxRunner, "__call__", lambda self, s, g: original(self, s, g) + 1e-3)
    with pytest.raises(ArtifactError, match="disagrees with the eager policy"):
        export_policy(policy, tmp_path / "bad", "onnx", probe_steps=2)
    assert not (tmp_path / "bad").exists() and not list(tmp_path.iterdir())  # no half-written folder


def test_tensorrt_without_a_gpu_is_skipped_cleanly(policy, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert "no CUDA GPU" in TensorRTBackend().unavailable()
    with pytest.raises(BackendUnavailable, match="tensorrt"):
        export_policy(policy, tmp_path / "trt", "tensorrt")
    assert main(["export", "--policy", "dmloco-pretrained", "--backend", "tensorrt", "--out", str(tmp_path / "t")]) == 0
    assert "skipped: no CUDA GPU" in capsys.readouterr().err
    assert not (tmp_path / "t").exists()


def test_tensorrt_package_missing_is_named(monkeypatch):
    import importlib.util

    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name: None if name == "tensorrt" else real(name))
    assert "tensorrt package is not installed" in TensorRTBackend().unavailable()


def test_unknown_backend_is_named():
    with pytest.raises(ValueError, match="unknown backend 'tflite'"):
        backend("tflite")
    assert set(BACKENDS) == {"onnx", "inductor", "tensorrt", "eager"}


@pytest.mark.slow  # the torch.export-based ONNX exporter: ~1 min on a busy 2-core machine
def test_action_chunks_export_through_the_generic_chain(tmp_path):
    chunked = tiny_policy(history_length=4, action_horizon=4, seed=0)
    exported = load_artifact(export_policy(chunked, tmp_path / "chunks", "onnx", probe_steps=2))
    history = random_history(3, history_length=4, seed=5)
    actions = exported.actions(history["state"], history["goal"])
    assert actions.shape == (3, 4, 12)
    assert np.abs(actions - eager_actions(chunked, history["state"], history["goal"])).max() <= 1e-4
