"""The one index of shipped artifacts: ``dmloco_algos/assets/manifest.json``, checked at load.

Every file shipped in ``dmloco_algos/assets`` (the gait experts, the pretrained diffusion policy,
the language encoder, later the DPPO policy) has an entry under a name (``expert-trot``,
``dmloco-pretrained``, ``language-encoder``, ...)::

    {"format_version": 1,
     "artifacts": {"expert-trot": {"file": "experts/trot.zip",      # relative to the manifest's folder
                                   "kind": "dmloco-gait-expert",    # what the file is
                                   "sha256": "b0e4...",             # checked at every load
                                   "steps": 7500480,                # training steps (env steps / optimizer steps)
                                   "wall_time_s": 4394.4,           # training time, cumulative over resumes
                                   "command": "dmloco train-expert --gait trot ...",   # what made it
                                   "ship_command": "dmloco ship-expert --gait trot",   # what records it here
                                   ...}}}                           # what the loader needs (residual_scale, ...)

Each file keeps its own format version inside it (the diffusion checkpoint's ``format_version``,
the encoder's, the expert zip's ``dmloco.json`` marker); the manifest says which files are shipped
and that they are the ones that were measured. :func:`record_artifact` writes an entry (atomically),
:func:`verify_artifact` refuses a file whose sha256 differs from its entry.
"""

from __future__ import annotations

import hashlib
import json
from functools import lru_cache
from pathlib import Path
from typing import Any

from dmloco_algos.common.assets import ASSETS_DIR
from dmloco_gym.io import atomic_write_json

MANIFEST_FORMAT_VERSION: int = 1
"""Version of the manifest's own layout (``{"format_version", "artifacts": {name: entry}}``)."""
MANIFEST_PATH: Path = ASSETS_DIR / "manifest.json"
"""The shipped manifest; every function here takes ``manifest=`` to use another (tests, forks)."""
REQUIRED_FIELDS: tuple[str, ...] = ("file", "kind", "sha256", "steps", "wall_time_s", "command")
"""Fields every entry has (``steps`` / ``wall_time_s`` may be null where they were not recorded)."""


class ArtifactError(ValueError):
    """A shipped artifact that is missing from the manifest or differs from its entry."""


def _manifest_path(manifest: str | Path | None) -> Path:
    return Path(manifest) if manifest is not None else MANIFEST_PATH


def read_manifest(manifest: str | Path | None = None) -> dict[str, dict[str, Any]]:
    """Artifact name -> entry (empty when the manifest file does not exist)."""
    path = _manifest_path(manifest)
    if not path.exists():
        return {}
    data = json.loads(path.read_text())
    if data.get("format_version") != MANIFEST_FORMAT_VERSION:
        raise ArtifactError(
            f"{path} has format_version={data.get('format_version')!r}; this code reads {MANIFEST_FORMAT_VERSION}"
        )
    return data["artifacts"]


def artifact_entry(name: str, manifest: str | Path | None = None) -> dict[str, Any] | None:
    """The entry of ``name``, or None when the manifest has none."""
    return read_manifest(manifest).get(name)


def artifact_path(name: str, manifest: str | Path | None = None) -> Path:
    """Where the artifact ``name`` lives (its entry's ``file``, relative to the manifest's folder)."""
    entry = artifact_entry(name, manifest)
    if entry is None:
        raise ArtifactError(f"no artifact {name!r} in {_manifest_path(manifest)}")
    return _manifest_path(manifest).parent / entry["file"]


def file_sha256(path: str | Path) -> str:
    """Hex sha256 of a file's bytes (cached per path, size and modification time)."""
    path = Path(path).resolve()
    stat = path.stat()
    return _sha256(str(path), stat.st_size, stat.st_mtime_ns)


@lru_cache(maxsize=64)
def _sha256(path: str, size: int, mtime_ns: int) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def find_by_sha256(sha256: str, kind: str | None = None, manifest: str | Path | None = None) -> dict[str, Any] | None:
    """The entry (with its ``name`` added) whose file has this sha256 (and ``kind``), or None.

    Recognises a copy of a shipped file anywhere (e.g. a run directory laid out from it).
    """
    for name, entry in read_manifest(manifest).items():
        if entry.get("sha256") == sha256 and (kind is None or entry.get("kind") == kind):
            return {"name": name, **entry}
    return None


def verify_artifact(name: str, path: str | Path | None = None, manifest: str | Path | None = None) -> dict[str, Any]:
    """Check that ``path`` (default: the entry's file) is the artifact ``name`` as shipped; returns its entry.

    :raises ArtifactError: the manifest has no entry ``name``, or the file's sha256 differs from it;
        the message names the file, the manifest and the command that re-ships it.
    """
    manifest_path = _manifest_path(manifest)
    entry = artifact_entry(name, manifest_path)
    path = Path(path) if path is not None else None
    if entry is None:
        raise ArtifactError(
            f"{path or name} is not listed in {manifest_path} (no entry {name!r}): shipped artifacts are "
            "recorded by the command that ships them (`dmloco ship-expert`, `dmloco pretrain --ship`, ...)"
        )
    path = path or manifest_path.parent / entry["file"]
    actual = file_sha256(path)
    if actual != entry["sha256"]:
        how = entry.get("ship_command") or entry["command"]
        raise ArtifactError(
            f"{path} does not match its checksum in {manifest_path} (entry {name!r}: sha256 {entry['sha256'][:12]}..., "
            f"the file has {actual[:12]}...): restore the shipped file (reinstall the package, or `git checkout` it), "
            f"or re-ship it with `{how}`, which records the new checksum"
        )
    return entry


def is_shipped_path(path: str | Path, manifest: str | Path | None = None) -> bool:
    """Whether ``path`` lies in the manifest's folder (``dmloco_algos/assets``): a shipped file, which needs an entry."""
    return Path(path).resolve().is_relative_to(_manifest_path(manifest).parent.resolve())


def verify_if_shipped(path: str | Path, manifest: str | Path | None = None) -> dict[str, Any] | None:
    """:func:`verify_artifact` for a file in the assets folder (its entry found by ``file``); None, nothing
    checked, for any other file (a user's own checkpoint is not the manifest's business).

    Loaders call it on every path they load, so a shipped file is always the one that was measured.
    """
    manifest_path = _manifest_path(manifest)
    if not is_shipped_path(path, manifest_path):
        return None
    relative = Path(path).resolve().relative_to(manifest_path.parent.resolve()).as_posix()
    for name, entry in read_manifest(manifest_path).items():
        if entry["file"] == relative:
            return {"name": name, **verify_artifact(name, path, manifest_path)}
    raise ArtifactError(
        f"{path} is in the package assets but not listed in {manifest_path}: shipped artifacts are recorded "
        "by the command that ships them (`dmloco ship-expert`, `dmloco pretrain --ship`, ...)"
    )


def require_policy_file(path: str | Path, make: str) -> Path:
    """``path``, checked against its manifest entry when it is a shipped file (:func:`verify_if_shipped`).

    :param make: the command that writes the file, named in the error when it is missing.
    :raises FileNotFoundError: no file at ``path``.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no policy at {path}; train and ship one with `{make}`")
    verify_if_shipped(path)  # a file in dmloco_algos/assets must match its manifest entry
    return path


def record_artifact(
    name: str,
    path: str | Path,
    kind: str,
    steps: int | None,
    wall_time_s: float | None,
    command: str,
    manifest: str | Path | None = None,
    **extra: Any,
) -> dict[str, Any]:
    """Add or replace the entry ``name`` for the file ``path`` (hashed now); returns the entry.

    :param name: the artifact's name (a registered policy name where it has one, e.g. ``expert-trot``).
    :param path: the shipped file; it must lie under the manifest's folder.
    :param kind: what the file is (``dmloco-gait-expert``, ``dmloco-diffusion-policy``, ...).
    :param steps: training steps that made it (None: not recorded).
    :param wall_time_s: training wall time in seconds, cumulative over resumes (None: not recorded).
    :param command: the command that made it.
    :param manifest: the manifest to update (default :data:`MANIFEST_PATH`); written atomically.
    :param extra: anything the loader or a reader needs (``residual_scale``, ``config``,
        ``evaluation``, ``ship_command``, ``history``, ...); JSON-serialisable.
    """
    manifest_path = _manifest_path(manifest)
    path = Path(path).resolve()
    if not is_shipped_path(path, manifest_path):
        raise ArtifactError(f"{path} is not under {manifest_path.parent}: ship the file there first")
    relative = path.relative_to(manifest_path.parent.resolve())
    entry = {
        "file": relative.as_posix(),
        "kind": kind,
        "sha256": file_sha256(path),
        "steps": None if steps is None else int(steps),
        "wall_time_s": None if wall_time_s is None else round(float(wall_time_s), 1),
        "command": command,
        **extra,
    }
    artifacts = read_manifest(manifest_path)
    artifacts[name] = entry
    atomic_write_json(manifest_path, {"format_version": MANIFEST_FORMAT_VERSION, "artifacts": artifacts})
    return entry


def update_artifact(name: str, manifest: str | Path | None = None, **fields: Any) -> dict[str, Any]:
    """Set fields of an existing entry (e.g. a new ``evaluation``), keeping its file and checksum."""
    manifest_path = _manifest_path(manifest)
    artifacts = read_manifest(manifest_path)
    if name not in artifacts:
        raise ArtifactError(f"no artifact {name!r} in {manifest_path}; record it first")
    protected = sorted(set(fields) & {"file", "sha256"})
    if protected:
        raise ArtifactError(f"update_artifact cannot change {protected}; record_artifact re-hashes the file")
    artifacts[name].update(fields)
    atomic_write_json(manifest_path, {"format_version": MANIFEST_FORMAT_VERSION, "artifacts": artifacts})
    return artifacts[name]
