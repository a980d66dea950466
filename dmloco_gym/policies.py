"""The batched-policy protocol that the evaluation harness and the live loop drive.

A policy here is anything that maps a batch of observations to a batch of actions:

* a callable ``policy(obs) -> actions`` with ``obs`` a dict of (N, ...) arrays and actions
  (N, 12) in [-1, 1]; optional attributes ``privileged_obs`` (bool: needs the ``privileged``
  key), ``history_length`` (int: wants the last H frames of ``state`` and ``goal``, 0 for
  single frames) and a method ``reset(mask)`` called when episodes restart;
* or a Stable-Baselines3 model (anything with ``predict``), used deterministically.

Named policies and checkpoint files are loaded by the layer above (the policy registry of the
``dmloco`` command); this module knows none of them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, Union

import numpy as np

Observation = dict[str, np.ndarray]
"""A batch of observations: each key's (N, ...) array."""


class BatchPolicy(Protocol):
    """What the evaluation harness needs of a policy: a batched call, its observation needs, ``reset``."""

    privileged_obs: bool
    history_length: int

    def __call__(self, observation: Observation) -> np.ndarray: ...

    def reset(self, mask: np.ndarray | None = None) -> None: ...


class SB3Model(Protocol):
    """What the adapter needs of a Stable-Baselines3 model: ``predict`` and its observation space."""

    observation_space: Any

    def predict(self, observation: Observation, deterministic: bool = False) -> tuple[np.ndarray, Any]: ...


PolicyLike = Union[BatchPolicy, SB3Model, Callable[[Observation], np.ndarray]]
"""What the harness accepts as a policy; :func:`as_batch_policy` turns it into a :class:`BatchPolicy`."""


@dataclass
class SB3Policy:
    """Adapts an SB3 model to the batched-policy protocol (deterministic actions)."""

    model: SB3Model
    privileged_obs: bool = False
    history_length: int = 0

    def __call__(self, observation: Observation) -> np.ndarray:
        action, _ = self.model.predict(observation, deterministic=True)
        return np.asarray(action)

    def reset(self, mask: np.ndarray | None = None) -> None:
        pass


def as_batch_policy(policy: PolicyLike) -> BatchPolicy:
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
    fn: Callable[[Observation], np.ndarray]
    privileged_obs: bool = False
    history_length: int = 0

    def __call__(self, observation: Observation) -> np.ndarray:
        return self.fn(observation)

    def reset(self, mask: np.ndarray | None = None) -> None:
        reset = getattr(self.fn, "reset", None)
        if reset is not None:
            reset(mask)
