"""What makes an SB3 ``.zip`` a gait expert: a ``dmloco.json`` member, the manifest, or its run's ``state.json``.

An expert checkpoint is an SB3 PPO zip (``PPO.load`` reads it as usual and ignores the extra
member) that says what it is::

    dmloco.json   {"kind": "dmloco-gait-expert", "format_version": 1, "gait": "trot", "residual_scale": 0.5,
                   "reference": true}

(``gait`` is ``"all"`` for the gait-conditioned WTW policy and for CASSI, whose ``method`` is
``"cassi"``; ``reference`` and ``method`` are absent from files written before them, and then
true and ``"ppo"``.)

:func:`save_expert_checkpoint` writes it at every checkpoint. Files older than the marker are
recognised two other ways: a shipped expert (or a copy of one) by its sha256 in the artifact
manifest, a training run's ``checkpoint.zip`` by the ``state.json`` that ``dmloco train-expert``
writes next to it. Any other zip (a plain SB3 model, say) is refused: run as an expert it would
act without its reference controller, silently wrong.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dmloco_algos.common.manifest import file_sha256, find_by_sha256
from dmloco_algos.experts.config import ExpertConfig
from dmloco_gym.io import atomic_write

EXPERT_KIND: str = "dmloco-gait-expert"
"""``kind`` of an expert, in its ``dmloco.json`` member and its manifest entry."""
MARKER_NAME: str = "dmloco.json"
"""The zip member that makes an SB3 checkpoint self-describing."""
MARKER_FORMAT_VERSION: int = 1
"""Version of the marker's layout; a marker of another version is refused."""


@dataclass(frozen=True)
class ExpertIdentity:
    """What an expert checkpoint is, and how that was established.

    :param gait: the gait the residual was trained for.
    :param residual_scale: the residual's share of the action range it was trained with.
    :param source: ``"dmloco.json"``, ``"manifest entry 'expert-trot'"`` or the ``state.json`` path.
    :param reference: whether the PPO output is a residual on the reference controller.
    :param method: ``"ppo"`` (a gait expert, WTW) or ``"cassi"`` (a skill-conditioned CASSI policy).
    """

    gait: str
    residual_scale: float
    source: str
    reference: bool = True
    method: str = "ppo"


def marker(config: ExpertConfig) -> dict[str, Any]:
    """The ``dmloco.json`` content of an expert trained with ``config``."""
    return {
        "kind": EXPERT_KIND,
        "format_version": MARKER_FORMAT_VERSION,
        "gait": config.gait,
        "residual_scale": float(config.residual_scale),
        "reference": bool(config.reference),
        "method": config.method,
    }


def save_expert_checkpoint(model: Any, path: str | Path, config: ExpertConfig) -> Path:
    """Save an SB3 model to ``path`` atomically, with its ``dmloco.json`` marker."""

    def write(tmp: str) -> None:
        model.save(tmp)
        with zipfile.ZipFile(tmp, "a") as archive:
            archive.writestr(MARKER_NAME, json.dumps(marker(config), indent=2))

    return atomic_write(path, write)


def read_marker(path: str | Path) -> dict[str, Any] | None:
    """The ``dmloco.json`` member of a zip, or None when it has none.

    :raises ValueError: ``path`` is not a zip file, or its marker has another kind or version.
    """
    try:
        with zipfile.ZipFile(path) as archive:
            if MARKER_NAME not in archive.namelist():
                return None
            data = json.loads(archive.read(MARKER_NAME))
    except zipfile.BadZipFile:
        raise ValueError(f"{path} is not a zip file (an SB3 checkpoint was expected)") from None
    if data.get("kind") != EXPERT_KIND or data.get("format_version") != MARKER_FORMAT_VERSION:
        raise ValueError(
            f"{path}: {MARKER_NAME} says kind={data.get('kind')!r}, format_version={data.get('format_version')!r}; "
            f"this code reads kind={EXPERT_KIND!r}, format_version={MARKER_FORMAT_VERSION}"
        )
    return data


def _from_run_state(path: Path) -> ExpertIdentity | None:
    state_path = path.parent / "state.json"
    if path.name != "checkpoint.zip" or not state_path.exists():
        return None
    config = json.loads(state_path.read_text()).get("config", {})
    if "gait" not in config or "residual_scale" not in config:
        return None
    reference, method = bool(config.get("reference", True)), "cassi" if "skills" in config else "ppo"
    return ExpertIdentity(config["gait"], float(config["residual_scale"]), str(state_path), reference, method)


def identify_expert_file(path: str | Path) -> ExpertIdentity:
    """Gait and residual scale of the expert checkpoint ``path``.

    Tried in order: the zip's ``dmloco.json``; the manifest entry with the file's sha256 (a shipped
    expert or a copy); ``state.json`` of the ``dmloco train-expert`` run next to a ``checkpoint.zip``.

    :raises ValueError: none of them says the file is a gait expert.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no expert at {path}; train one with `dmloco train-expert`")
    data = read_marker(path)
    if data is not None:
        reference, method = bool(data.get("reference", True)), data.get("method", "ppo")
        return ExpertIdentity(data["gait"], float(data["residual_scale"]), MARKER_NAME, reference, method)
    entry = find_by_sha256(file_sha256(path), kind=EXPERT_KIND)
    if entry is not None:
        source = f"manifest entry {entry['name']!r}"
        reference, method = bool(entry.get("reference", True)), entry.get("method", "ppo")
        return ExpertIdentity(entry["gait"], float(entry["residual_scale"]), source, reference, method)
    identity = _from_run_state(path)
    if identity is not None:
        return identity
    raise ValueError(
        f"{path} is not a DMLoco gait expert: it has no {MARKER_NAME} member (kind {EXPERT_KIND!r}), its sha256 "
        "is in no manifest entry, and no `dmloco train-expert` state.json is next to it. A .zip policy must be a "
        "gait expert (`dmloco train-expert`); for another SB3 model, load it yourself and pass "
        "`lambda obs: model.predict(obs, deterministic=True)[0]` to dmloco_gym.evaluation"
    )
