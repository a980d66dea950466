"""Gymnasium ids of the suite (registered on ``import dmloco_gym``)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from dmloco_gym.gaits import GAITS

EPISODE_STEPS: int = 500
"""10 s episodes at 50 Hz."""

TASK_NAMES: dict[str, str] = {"multigait": "MultiGait", "transition": "Transition"}
"""Env tasks that are not one gait -> the capitalised name in their id."""


def env_id(name: str) -> str:
    """The registered id of a gait's velocity task or of a named task: ``env_id("trot") == "DMLoco-Trot-v0"``."""
    if name in GAITS:
        return f"DMLoco-{name.capitalize()}-v0"
    if name in TASK_NAMES:
        return f"DMLoco-{TASK_NAMES[name]}-v0"
    raise ValueError(f"unknown gait or task {name!r}: expected one of {[*GAITS, *TASK_NAMES]}")


ENV_IDS: dict[str, dict[str, Any]] = {
    **{env_id(gait): {"task": "velocity", "gait": gait} for gait in GAITS},
    env_id("multigait"): {"task": "multigait"},
    env_id("transition"): {"task": "transition"},
}
"""Registered id -> the env options it fixes."""


def register_envs() -> None:
    """Register every id of :data:`ENV_IDS` (idempotent)."""
    for registered_id, kwargs in ENV_IDS.items():
        if registered_id in gym.registry:
            continue
        gym.register(
            id=registered_id,
            entry_point="dmloco_gym.envs:AliengoEnv",
            vector_entry_point="dmloco_gym.envs:AliengoVectorEnv",
            max_episode_steps=EPISODE_STEPS,
            kwargs=dict(kwargs),
        )
