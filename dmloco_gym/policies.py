"""The batched-policy protocol that the evaluation harness and the live loop drive.

A policy here is anything that maps a batch of observations to a batch of actions:

* a callable ``policy(obs) -> actions`` with ``obs`` a dict of (N, ...) arrays and actions
  (N, 12) in [-1, 1]; optional attributes ``privileged_obs`` (bool: needs the ``privileged``
  key), ``history_length`` (int: wants the last H frames of ``state`` and ``goal``, 0 for
  single frames) and a method ``reset(mask)`` called when episodes restart;
* or a Stable-Baselines3 model (anything with ``predict``), used deterministically.

Named policies and checkpoint files are loaded by the algorithms layer
(``dmloco_algos.registry.load_policy``); this module knows none of them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np


class BatchPolicy(Protocol):
    """What the evaluation harness needs of a policy: a batched call, its observation needs, ``reset``."""

    privileged_obs: bool
    history_length: int

    def __call__(self, observation: dict[str, np.ndarray]) -> np.ndarray: ...

    def reset(self, mask: np.ndarray | None = None) -> None: ...


@dataclass
class SB3Policy:
    """Adapts an SB3 model to the batched-policy protocol (deterministic actions)."""

    model: Any
    privileged_obs: bool = False
    history_length: int = 0

    def __call__(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        action, _ = self.model.predict(observation, deterministic=True)
        return np.asarray(action)

    def reset(self, mask: np.ndarray | None = None) -> None:
        pass


def as_batch_policy(policy: Any) -> BatchPolicy:
    """Wrap an SB3 model, or a plain callable, so that it exposes the protocol's attributes."""
    if hasattr(policy, "predict") and hasattr(policy, "observation_space") and not callable(policy):
        keys = getattr(policy.observation_space, "spaces", {})
        history = int(keys["state"].shape[0]) if "state" in keys and len(keys["state"].shape) == 2 else 0
        return SB3Policy(policy, privileged_obs="privileged" in keys, history_length=history)
    if not callable(policy):
        raise TypeError(f"a policy must be callable or an SB3 model, got {type(policy).__name__}")
    if all(hasattr(policy, name) for name in ("privileged_obs", "history_length", "reset")):
        return policy
    return _CallablePolicy(policy, getattr(policy, "privileged_obs", False), getattr(policy, "history_length", 0))


@dataclass
class _CallablePolicy:
    fn: Callable[[dict[str, np.ndarray]], np.ndarray]
    privileged_obs: bool = False
    history_length: int = 0

    def __call__(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        return self.fn(observation)

    def reset(self, mask: np.ndarray | None = None) -> None:
        reset = getattr(self.fn, "reset", None)
        if reset is not None:
            reset(mask)
