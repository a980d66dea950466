"""Gymnasium ids of the suite (registered on ``import dmloco_gym``)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from dmloco_gym.gaits import GAITS

EPISODE_STEPS: int = 500
"""10 s episodes at 50 Hz."""

ENV_IDS: dict[str, dict[str, Any]] = {
    **{f"DMLoco-{gait.capitalize()}-v0": {"task": "velocity", "gait": gait} for gait in GAITS},
    "DMLoco-MultiGait-v0": {"task": "multigait"},
    "DMLoco-Transition-v0": {"task": "transition"},
}
"""Registered id -> the env options it fixes."""


def register_envs() -> None:
    """Register every id of :data:`ENV_IDS` (idempotent)."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point="dmloco_gym.envs:AliengoEnv",
            vector_entry_point="dmloco_gym.envs:AliengoVectorEnv",
            max_episode_steps=EPISODE_STEPS,
            kwargs=dict(kwargs),
        )
