"""Shipping gait experts into the package (``dmloco ship-expert``) and resuming from a shipped one."""

from __future__ import annotations

import json
import shutil
from dataclasses import fields
from pathlib import Path
from typing import Any

from dmloco_algos.common.assets import ASSETS_DIR
from dmloco_algos.common.config_cli import config_flags
from dmloco_algos.common.manifest import artifact_entry, record_artifact, verify_artifact
from dmloco_algos.experts.checkpoint import EXPERT_KIND, identify_expert_file
from dmloco_algos.experts.config import ExpertConfig
from dmloco_gym.io import atomic_write, atomic_write_json

ASSETS: Path = ASSETS_DIR / "experts"
"""Where the shipped experts live (their entries are in the artifact manifest)."""


def artifact_name(gait: str) -> str:
    """The manifest (and registry) name of a gait's expert: ``expert-<gait>``."""
    return f"expert-{gait}"


def expert_path(gait: str) -> Path:
    """Where the shipped expert of ``gait`` lives."""
    return ASSETS / f"{gait}.zip"


def train_command(config: dict[str, Any]) -> str:
    """The ``dmloco train-expert`` command line that trains ``config`` from scratch."""
    known = {f.name for f in fields(ExpertConfig)}
    expert = ExpertConfig(**{key: value for key, value in config.items() if key in known})
    flags = config_flags(expert, skip=("gait", "net_arch", "reward_scales"))
    scales = [f"--reward-scale {term}={scale}" for term, scale in expert.reward_scales.items()]
    return " ".join(["dmloco train-expert --gait", expert.gait, *flags, *scales])


def ship_expert(gait: str, run_dir: Path, evaluation: dict[str, Any] | None = None) -> Path:
    """Copy a run's checkpoint into the package assets and record it in the artifact manifest.

    :param gait: the gait the run trained (its checkpoint must say so).
    :param run_dir: a ``dmloco train-expert`` run directory (``checkpoint.zip``, ``state.json``,
        ``vecnormalize.json``).
    :param evaluation: the evaluation to record; None keeps the entry's previous one.
    """
    run_dir = Path(run_dir)
    state = json.loads((run_dir / "state.json").read_text())
    identity = identify_expert_file(run_dir / "checkpoint.zip")
    if identity.gait != gait:
        raise ValueError(f"{run_dir / 'checkpoint.zip'} is a {identity.gait} expert ({identity.source}), not {gait}")
    target = expert_path(gait)
    atomic_write(target, lambda tmp: shutil.copyfile(run_dir / "checkpoint.zip", tmp))
    previous = artifact_entry(artifact_name(gait)) or {}
    record_artifact(
        artifact_name(gait),
        target,
        kind=EXPERT_KIND,
        steps=state["timesteps"],
        wall_time_s=state["wall_time_s"],
        command=train_command(state["config"]),
        ship_command=f"dmloco ship-expert --gait {gait}",
        gait=gait,
        residual_scale=state["config"]["residual_scale"],
        config=state["config"],
        reward_stats=json.loads((run_dir / "vecnormalize.json").read_text()),
        evaluation=evaluation or previous.get("evaluation"),
    )
    return target


def restore_shipped(gait: str, run_dir: Path) -> bool:
    """Lay out a run directory from the shipped expert, so that ``--resume`` continues its training
    on a machine that lacks the original run (returns False when nothing is shipped)."""
    entry = artifact_entry(artifact_name(gait))
    source = expert_path(gait)
    if not entry or not source.exists():
        return False
    verify_artifact(artifact_name(gait), source)
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "checkpoint.zip").write_bytes(source.read_bytes())
    atomic_write_json(run_dir / "vecnormalize.json", entry["reward_stats"])
    atomic_write_json(
        run_dir / "state.json",
        {"config": entry["config"], "timesteps": entry["steps"], "wall_time_s": entry["wall_time_s"]},
    )
    print(f"resuming {gait} from the shipped expert ({entry['steps']} steps)")
    return True
