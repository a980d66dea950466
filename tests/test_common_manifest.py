"""The artifact manifest: every shipped file listed and checked at load; record, update, verify."""

import json

import pytest

from dmloco_algos.common.assets import ASSETS_DIR
from dmloco_algos.common.manifest import (
    REQUIRED_FIELDS,
    ArtifactError,
    file_sha256,
    read_manifest,
    record_artifact,
    update_artifact,
    verify_artifact,
    verify_if_shipped,
)


def test_every_shipped_file_has_a_matching_entry():
    artifacts = read_manifest()
    files = {entry["file"] for entry in artifacts.values()}
    shipped = {
        path.relative_to(ASSETS_DIR).as_posix()
        for path in ASSETS_DIR.rglob("*")
        if path.is_file() and path.suffix in (".zip", ".pt")
    }
    assert shipped == files
    for name, entry in artifacts.items():
        assert set(REQUIRED_FIELDS) <= set(entry), name
        verify_artifact(name)
    for gait in ("trot", "bound", "pace", "pronk"):
        entry = artifacts[f"expert-{gait}"]
        assert {"residual_scale", "config", "reward_stats", "evaluation"} <= set(entry)
    assert artifacts["dmloco-pretrained"]["steps"] == 6000
    assert sum(stage["steps"] for stage in artifacts["dmloco-pretrained"]["history"]) == 56000


@pytest.fixture
def manifest(tmp_path):
    (tmp_path / "model.pt").write_bytes(b"weights")
    return tmp_path / "manifest.json"


def test_record_then_verify(manifest):
    entry = record_artifact(
        "my-policy", manifest.parent / "model.pt", "kind-x", 10, 1.23, "make it", manifest=manifest, extra_field=[1]
    )
    assert entry["file"] == "model.pt" and entry["wall_time_s"] == 1.2 and entry["extra_field"] == [1]
    assert json.loads(manifest.read_text())["format_version"] == 1
    assert verify_artifact("my-policy", manifest=manifest)["sha256"] == file_sha256(manifest.parent / "model.pt")
    assert verify_if_shipped(manifest.parent / "model.pt", manifest=manifest)["name"] == "my-policy"
    assert update_artifact("my-policy", manifest=manifest, evaluation={"success": 1.0})["evaluation"] == {
        "success": 1.0
    }
    with pytest.raises(ArtifactError, match="cannot change"):
        update_artifact("my-policy", manifest=manifest, sha256="0" * 64)


def test_changed_file_names_itself_and_how_to_reship(manifest):
    path = manifest.parent / "model.pt"
    record_artifact("my-policy", path, "kind-x", None, None, "train it", manifest=manifest, ship_command="ship it")
    path.write_bytes(b"other weights")
    with pytest.raises(ArtifactError, match=r"model\.pt does not match its checksum.*re-ship it with `ship it`"):
        verify_if_shipped(path, manifest=manifest)


def test_unlisted_file_in_assets_is_refused_and_files_elsewhere_are_not_checked(manifest, tmp_path_factory):
    (manifest.parent / "stray.pt").write_bytes(b"?")
    record_artifact("my-policy", manifest.parent / "model.pt", "kind-x", 1, 1.0, "train it", manifest=manifest)
    with pytest.raises(ArtifactError, match=r"stray\.pt is in the package assets but not listed"):
        verify_if_shipped(manifest.parent / "stray.pt", manifest=manifest)
    elsewhere = tmp_path_factory.mktemp("user") / "mine.pt"
    elsewhere.write_bytes(b"mine")
    assert verify_if_shipped(elsewhere, manifest=manifest) is None
    with pytest.raises(ArtifactError, match="is not under"):
        record_artifact("mine", elsewhere, "kind-x", 1, 1.0, "train it", manifest=manifest)


def test_missing_entry_says_how_artifacts_are_recorded(manifest):
    with pytest.raises(ArtifactError, match="no entry 'nothing'.*dmloco ship-expert"):
        verify_artifact("nothing", manifest.parent / "model.pt", manifest=manifest)


def test_changed_shipped_policy_is_refused_at_load(tmp_path, monkeypatch):
    """The diffusion loader checks the manifest: a shipped file that changed is not silently used."""
    import dmloco_algos.common.manifest as manifest_module
    from dmloco_algos.diffusion.loading import load_pretrained

    assets = tmp_path / "assets"
    assets.mkdir()
    (assets / "dmloco_pretrained.pt").write_bytes((ASSETS_DIR / "dmloco_pretrained.pt").read_bytes() + b"x")
    (assets / "manifest.json").write_text((ASSETS_DIR / "manifest.json").read_text())
    monkeypatch.setattr(manifest_module, "MANIFEST_PATH", assets / "manifest.json")
    with pytest.raises(ArtifactError, match="dmloco_pretrained.pt does not match its checksum.*dmloco pretrain"):
        load_pretrained(assets / "dmloco_pretrained.pt")


def test_shipping_a_pretrained_policy_records_its_entry(tmp_path, monkeypatch):
    """``dmloco pretrain --ship PATH`` (``pretrain.ship``) records a file shipped into the assets, not one elsewhere."""
    import dmloco_algos.common.manifest as manifest_module
    from dmloco_algos.diffusion.checkpoint import FORMAT_VERSION
    from dmloco_algos.diffusion.pretrain import ship

    assets = tmp_path / "assets"
    monkeypatch.setattr(manifest_module, "MANIFEST_PATH", assets / "manifest.json")
    shipped = ship(ASSETS_DIR / "dmloco_pretrained.pt", assets / "dmloco_pretrained.pt", command="dmloco pretrain --x")
    entry = verify_if_shipped(shipped)
    assert entry["name"] == "dmloco-pretrained" and entry["kind"] == "dmloco-diffusion-policy"
    assert (
        entry["steps"] == 6000
        and entry["command"] == "dmloco pretrain --x"
        and entry["format_version"] == FORMAT_VERSION
    )
    ship(ASSETS_DIR / "dmloco_pretrained.pt", tmp_path / "mine.pt")
    assert set(read_manifest()) == {"dmloco-pretrained"}
