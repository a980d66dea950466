"""The exported-policy artifact: a folder with the model files, recorded probes and ``artifact.json``.

::

    DIR/
      artifact.json   what the policy reads and writes, how it samples, what each file's sha256 is
      policy.onnx     the backend's model file(s) (policy.pt2 for inductor, policy.plan for tensorrt,
                      policy.pt for eager)
      probes.npz      observation histories recorded in a real rollout (a reset included: zero-filled
                      history) with the eager policy's actions on them

``artifact.json`` (:class:`ArtifactSpec`) is self-contained: a runtime in another language needs
nothing else to feed the model and read its output (observation layout; normalizer statistics;
DDIM grid, eta = 0 and the fixed initial noise, all already baked into the graph; the action
space and the env's joint-target mapping ``target = default_pose + scale * action``). Its own
digest (``spec_sha256``, over the canonical JSON of every other field) and each file's sha256 are
checked on load, so an edited or corrupt artifact is refused before anything runs; the runtime
then replays the probes (:mod:`dmloco_algos.deploy.runtime`), so an artifact whose model
disagrees with the policy it was exported from is refused too.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "ARTIFACT_FILE",
    "ARTIFACT_FORMAT",
    "ARTIFACT_VERSION",
    "PROBES_FILE",
    "ArtifactError",
    "ArtifactSpec",
    "is_artifact_dir",
    "read_probes",
    "read_spec",
    "sha256_of",
    "write_probes",
    "write_spec",
]

ARTIFACT_FILE = "artifact.json"
"""The spec's file name inside an artifact folder."""
PROBES_FILE = "probes.npz"
"""The recorded probe histories and the eager actions on them."""
ARTIFACT_FORMAT = "dmloco-deploy-artifact"
ARTIFACT_VERSION = 1
"""Bumped whenever the spec's fields or the graph's inputs and outputs change meaning."""


class ArtifactError(ValueError):
    """An artifact that must not run: corrupt, edited, of another format, or disagreeing with its policy."""


@dataclass(frozen=True)
class ArtifactSpec:
    """The content of ``artifact.json``.

    :param backend: ``onnx``, ``inductor``, ``tensorrt`` or ``eager``.
    :param files: role -> file name in the folder (``model``, ``probes``, backend extras).
    :param layout: ``ObservationLayout.to_dict()``: state / goal frame sizes, history length, Ta, Da.
    :param inputs: input name -> shape (``None`` for the batch axis): raw ``state`` (B, To, Ds), ``goal`` (B, To, Dg).
    :param outputs: output name -> shape: ``action`` (B, Ta, Da), clipped to the action space.
    :param normalizer: ``{"state" | "goal" | "action": {"center": [...], "spread": [...]}}``
        (baked into the graph: ``(x - center) / spread`` in, ``y * spread + center`` out).
    :param sampler: ``{"sampler": "ddim", "num_inference_steps": K, "eta": 0.0, "noise_seed": s, "action_steps": n}``
        (``action_steps``: actions played per sampled chunk, None: the whole chunk).
    :param ddim_grid: timesteps, cumulative alphas a_t and a_t' per step, the clean-sample clip.
    :param initial_noise: x_K (Ta, Da), the seeded draw every row starts from.
    :param action: the action space bounds and the env's joint-target mapping (radians).
    :param source: the exported policy: its name or path and its checkpoint's sha256.
    :param parity: max |action - eager action| over the probes at export, and the tolerance.
    :param export: versions, precision, threads, the command that made it.
    :param sha256: file name -> hex sha256.
    :param format: :data:`ARTIFACT_FORMAT`; ``format_version``: :data:`ARTIFACT_VERSION`.
    """

    backend: str
    files: dict[str, str]
    layout: dict[str, int]
    inputs: dict[str, list[int | None]]
    outputs: dict[str, list[int | None]]
    normalizer: dict[str, dict[str, list[float]]]
    sampler: dict[str, Any]
    ddim_grid: dict[str, Any]
    initial_noise: list[list[float]]
    action: dict[str, Any]
    source: dict[str, Any]
    parity: dict[str, Any]
    export: dict[str, Any]
    sha256: dict[str, str] = field(default_factory=dict)
    format: str = ARTIFACT_FORMAT
    format_version: int = ARTIFACT_VERSION

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON data, with ``spec_sha256`` (the digest of every other field) added."""
        data = asdict(self)
        data["spec_sha256"] = _digest(data)
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = ARTIFACT_FILE) -> ArtifactSpec:
        """Rebuild and verify: the format, its version and ``spec_sha256`` must match, or :class:`ArtifactError`."""
        if data.get("format") != ARTIFACT_FORMAT:
            raise ArtifactError(f"{where} is not a {ARTIFACT_FORMAT} (format={data.get('format')!r})")
        if data.get("format_version") != ARTIFACT_VERSION:
            raise ArtifactError(
                f"{where} has format_version={data.get('format_version')}; this dmloco reads version "
                f"{ARTIFACT_VERSION}: re-export it with `dmloco export`"
            )
        body = {key: value for key, value in data.items() if key != "spec_sha256"}
        if data.get("spec_sha256") != _digest(body):
            raise ArtifactError(
                f"{where} was edited after export (its spec_sha256 {data.get('spec_sha256')!r} does not match its "
                f"content {_digest(body)!r}): re-export it with `{data.get('export', {}).get('command', 'dmloco export')}`"
            )
        try:
            return cls(**body)
        except TypeError as error:
            raise ArtifactError(f"{where} has unexpected fields: {error}") from error


def _digest(data: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def sha256_of(path: str | Path) -> str:
    """Hex sha256 of a file's bytes (read every time: a corrupt file must not hide behind a cache)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def is_artifact_dir(path: str | Path) -> bool:
    """Whether ``path`` is a folder holding an ``artifact.json``."""
    return (Path(path) / ARTIFACT_FILE).is_file()


def write_spec(directory: Path, spec: ArtifactSpec) -> Path:
    """Write ``artifact.json`` into ``directory``."""
    path = directory / ARTIFACT_FILE
    path.write_text(json.dumps(spec.to_dict(), indent=2) + "\n")
    return path


def read_spec(directory: str | Path) -> ArtifactSpec:
    """Read and verify ``artifact.json`` and every file's sha256; :class:`ArtifactError` names what is wrong."""
    directory = Path(directory)
    path = directory / ARTIFACT_FILE
    if not path.is_file():
        raise ArtifactError(
            f"{directory} is not an exported policy: no {ARTIFACT_FILE} (make one with `dmloco export`)"
        )
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise ArtifactError(f"{path} is not valid JSON ({error}): the artifact is corrupt") from error
    spec = ArtifactSpec.from_dict(data, str(path))
    for name, expected in spec.sha256.items():
        file = directory / name
        if not file.is_file():
            raise ArtifactError(f"{directory} lacks {name}, which {ARTIFACT_FILE} lists")
        actual = sha256_of(file)
        if actual != expected:
            raise ArtifactError(
                f"{file} is corrupt or was replaced: its sha256 is {actual}, {ARTIFACT_FILE} says {expected}; "
                f"re-export with `{spec.export.get('command', 'dmloco export')}`"
            )
    missing = set(spec.files.values()) - set(spec.sha256)
    if missing:
        raise ArtifactError(f"{path} lists files without a sha256: {sorted(missing)}")
    return spec


def write_probes(directory: Path, probes: dict[str, np.ndarray]) -> Path:
    """Write the probe arrays (``state``, ``goal``, ``action``, ``reset``) as ``probes.npz``."""
    path = directory / PROBES_FILE
    with open(path, "wb") as handle:  # a handle: np.savez would append .npz to a str path
        np.savez(handle, **probes)
    return path


def read_probes(directory: str | Path) -> dict[str, np.ndarray]:
    """The probe arrays of an artifact folder."""
    with np.load(Path(directory) / PROBES_FILE) as data:
        return {key: data[key] for key in data.files}
