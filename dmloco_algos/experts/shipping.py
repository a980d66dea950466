"""Shipping gait experts into the package (``dmloco ship-expert``), and the shipped expert a ``--resume`` starts from."""

from __future__ import annotations

import json
import pickle
import shutil
from dataclasses import fields
from pathlib import Path
from typing import Any

from dmloco_algos.common.assets import ASSETS_DIR
from dmloco_algos.common.config_cli import config_flags
from dmloco_algos.common.manifest import artifact_entry, record_artifact, verify_artifact
from dmloco_algos.experts.checkpoint import EXPERT_KIND, identify_expert_file
from dmloco_algos.experts.config import ALL_GAITS, DEFAULT_RUNS, ExpertConfig
from dmloco_gym.io import atomic_write

ASSETS: Path = ASSETS_DIR / "experts"
"""Where the shipped experts live (their entries are in the artifact manifest)."""


def artifact_name(gait: str) -> str:
    """The manifest (and registry) name of a gait's expert: ``expert-<gait>``; ``wtw`` for ``gait="all"``."""
    return "wtw" if gait == ALL_GAITS else f"expert-{gait}"


def expert_path(gait: str) -> Path:
    """Where the shipped expert of ``gait`` lives (``wtw.zip`` for ``gait="all"``)."""
    return ASSETS / ("wtw.zip" if gait == ALL_GAITS else f"{gait}.zip")


def train_command(config: dict[str, Any]) -> str:
    """The ``dmloco train-expert`` command line that trains ``config`` from scratch."""
    known = {f.name for f in fields(ExpertConfig)}
    expert = ExpertConfig(**{key: value for key, value in config.items() if key in known})
    flags = config_flags(expert, skip=("gait", "net_arch", "reward_scales"))
    scales = [f"--reward-scale {term}={scale}" for term, scale in expert.reward_scales.items()]
    return " ".join(["dmloco train-expert --gait", expert.gait, *flags, *scales])


def ship_command(gait: str, run_dir: Path) -> str:
    """The ``dmloco ship-expert`` command line that ships ``run_dir`` (``--run-dir`` only when it is not the default)."""
    default = Path(run_dir) == DEFAULT_RUNS / gait
    return f"dmloco ship-expert --gait {gait}" + ("" if default else f" --run-dir {run_dir}")


def ship_expert(gait: str, run_dir: Path, evaluation: dict[str, Any] | None = None) -> Path:
    """Copy a run's committed model into the package assets and record it in the artifact manifest.

    :param gait: the gait the run trained (its checkpoint must say so).
    :param run_dir: a ``dmloco train-expert`` run directory (``state.json`` and the checkpoint it
        names; a run of the older layout: ``checkpoint.zip`` and ``vecnormalize.json``).
    :param evaluation: the evaluation to record; None keeps the entry's previous one.
    """
    run_dir = Path(run_dir)
    state = json.loads((run_dir / "state.json").read_text())
    model, reward_stats = shippable_model(run_dir, state)
    identity = identify_expert_file(model)
    if identity.gait != gait:
        raise ValueError(f"{model} is a {identity.gait} expert ({identity.source}), not {gait}")
    target = expert_path(gait)
    atomic_write(target, lambda tmp: shutil.copyfile(model, tmp))
    previous = artifact_entry(artifact_name(gait)) or {}
    extra = {"started_from": state["started_from"]} if "started_from" in state else {}
    record_artifact(
        artifact_name(gait),
        target,
        kind=EXPERT_KIND,
        steps=state["timesteps"],
        wall_time_s=state["wall_time_s"],
        command=train_command(state["config"]),
        ship_command=ship_command(gait, run_dir),
        gait=gait,
        residual_scale=state["config"]["residual_scale"],
        reference=state["config"].get("reference", True),
        config=state["config"],
        reward_stats=reward_stats,
        evaluation=evaluation or previous.get("evaluation"),
        **extra,
    )
    return target


def shippable_model(run_dir: Path, state: dict[str, Any]) -> tuple[Path, dict[str, float]]:
    """The model file of a run's committed checkpoint and its reward statistics (mean, var, count)."""
    if "checkpoint" not in state:  # the layout before exact resume
        return run_dir / "checkpoint.zip", json.loads((run_dir / "vecnormalize.json").read_text())
    checkpoint = run_dir / state["checkpoint"]
    return checkpoint / "model.zip", reward_stats(checkpoint / "vecnormalize.pkl")


def reward_stats(path: str | Path) -> dict[str, float]:
    """Mean, variance and count of the return statistics in a ``VecNormalize.save`` file (as the
    manifest records them).

    ``VecNormalize.load`` is ``pickle.load`` plus attaching an env; reading the statistics needs no env.
    """
    with open(path, "rb") as handle:
        stats = pickle.load(handle).ret_rms
    return {"mean": float(stats.mean), "var": float(stats.var), "count": float(stats.count)}


def shipped_start(gait: str) -> tuple[Path, dict[str, Any]] | None:
    """The shipped expert of ``gait`` (checked against its manifest sha256) and its manifest entry,
    from which ``--resume`` continues on a machine that lacks the original run; None when nothing
    is shipped."""
    entry = artifact_entry(artifact_name(gait))
    source = expert_path(gait)
    if not entry or not source.exists():
        return None
    verify_artifact(artifact_name(gait), source)
    return source, entry
