"""Shipping a CASSI run (``dmloco ship-cassi``): map its skills to gaits, then copy it into the package."""

from __future__ import annotations

import json
import shutil
from dataclasses import fields
from pathlib import Path
from typing import Any

from dmloco_algos.cassi.config import UNFLAGGED_FIELDS, CassiConfig
from dmloco_algos.cassi.policy import CASSI_PATH_NAME, MAP_FILE, skill_gait_shares, skill_map
from dmloco_algos.common.assets import ASSETS_DIR
from dmloco_algos.common.config_cli import config_flags
from dmloco_algos.common.manifest import record_artifact
from dmloco_algos.experts.checkpoint import EXPERT_KIND
from dmloco_algos.experts.shipping import shippable_model
from dmloco_gym.io import atomic_write, atomic_write_text

ARTIFACT: str = "cassi"
"""The manifest and registry name of the shipped CASSI policy."""


def train_command(config: dict[str, Any]) -> str:
    """The ``dmloco train-cassi`` command line that trains ``config`` from scratch."""
    known = {f.name for f in fields(CassiConfig)}
    cassi = CassiConfig(**{key: value for key, value in config.items() if key in known})
    flags = config_flags(cassi, skip=UNFLAGGED_FIELDS)
    return " ".join(["dmloco train-cassi", *flags])


def map_run(run_dir: Path, episodes: int = 8, seed: int = 0) -> dict[str, Any]:
    """Map a run's committed policy's skills to gaits and write ``run_dir/skills.json``; returns the map."""
    from stable_baselines3 import PPO

    state = json.loads((Path(run_dir) / "state.json").read_text())
    model_path, _ = shippable_model(Path(run_dir), state)
    shares = skill_gait_shares(PPO.load(model_path, device="cpu"), state["config"]["skills"], episodes, seed)
    mapping = {**skill_map(shares), "episodes_per_skill": episodes, "seed": seed}
    atomic_write_text(Path(run_dir) / MAP_FILE, json.dumps(mapping, indent=2) + "\n")
    return mapping


def ship_cassi(run_dir: Path, episodes: int = 8, seed: int = 0, evaluation: dict[str, Any] | None = None) -> Path:
    """Map the skills of a ``dmloco train-cassi`` run, copy its model to the package assets and record it
    (with the map, so ``--policy cassi`` commands gaits by name) in the artifact manifest."""
    run_dir = Path(run_dir)
    state = json.loads((run_dir / "state.json").read_text())
    mapping = map_run(run_dir, episodes, seed)
    model, stats = shippable_model(run_dir, state)
    target = ASSETS_DIR / CASSI_PATH_NAME
    atomic_write(target, lambda tmp: shutil.copyfile(model, tmp))
    record_artifact(
        ARTIFACT,
        target,
        kind=EXPERT_KIND,
        steps=state["timesteps"],
        wall_time_s=state["wall_time_s"],
        command=train_command(state["config"]),
        ship_command=f"dmloco ship-cassi --run-dir {run_dir}",
        gait="all",
        residual_scale=state["config"]["residual_scale"],
        reference=False,
        method="cassi",
        config=state["config"],
        reward_stats=stats,
        skill_map=mapping,
        evaluation=evaluation,
    )
    return target
