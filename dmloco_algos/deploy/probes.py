"""Observation histories recorded in a real rollout, for the parity checks of an exported policy.

The eager policy walks ``DMLoco-MultiGait-v0`` (history-wrapped, randomization on) and every
history it sees is kept, starting right after a reset (the history zero-filled but for the first
frame) and again after a forced reset two thirds in, so both the zero-filled start and steady walking
are covered. The eager policy's deterministic actions on them are the reference every backend
must reproduce.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch

from dmloco_algos.diffusion.batch_policy import DiffusionBatchPolicy
from dmloco_algos.diffusion.policy import DiffusionPolicy

__all__ = ["PROBE_ENV", "eager_actions", "record_histories"]

PROBE_ENV = "DMLoco-MultiGait-v0"
"""The env the probe histories are recorded in."""


def record_histories(policy: DiffusionPolicy, steps: int = 96, seed: int = 0) -> dict[str, np.ndarray]:
    """Histories the eager ``policy`` sees while walking for ``steps`` control steps.

    :return: ``state`` (P, To, Ds), ``goal`` (P, To, Dg) float32 and ``reset`` (P,) bool: the
        history still holds zero-filled frames (fewer than To steps since a reset).
    """
    import dmloco_gym  # noqa: F401  (registers the envs)
    from dmloco_gym.wrappers import FrameHistory

    if steps < 2:
        raise ValueError(f"steps={steps}: record at least 2 histories (one after each reset)")
    history = policy.layout.history_length
    env = FrameHistory(gym.make(PROBE_ENV), history)
    actor = DiffusionBatchPolicy(policy)
    rows: dict[str, list[np.ndarray]] = {"state": [], "goal": []}
    since_reset: list[int] = []
    observation, _ = env.reset(seed=seed)
    age = 0
    for step in range(steps):
        if step == 2 * steps // 3:  # a forced reset: a second zero-filled start in mid-run
            observation, _ = env.reset()
            actor.reset(None)
            age = 0
        for key in rows:
            rows[key].append(np.asarray(observation[key], dtype=np.float32))
        since_reset.append(age)
        action = actor({key: value[None] for key, value in observation.items()})[0]
        observation, _, terminated, truncated, _ = env.step(action)
        age += 1
        if terminated or truncated:
            observation, _ = env.reset()
            actor.reset(None)
            age = 0
    env.close()
    return {
        "state": np.stack(rows["state"]),
        "goal": np.stack(rows["goal"]),
        "reset": np.asarray(since_reset) < history - 1,
    }


def eager_actions(policy: DiffusionPolicy, state: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """The eager policy's deterministic, clipped action chunks (P, Ta, Da) for the histories."""
    with torch.inference_mode():
        obs = {"state": torch.as_tensor(state), "goal": torch.as_tensor(goal)}
        return policy.predict_action(obs, deterministic=True)["action"].cpu().numpy()
