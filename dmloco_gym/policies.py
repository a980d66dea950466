"""Named policies for ``dmloco evaluate`` / ``dmloco demo``, and the batched-policy protocol.

A policy here is anything that maps a batch of observations to a batch of actions:

* a callable ``policy(obs) -> actions`` with ``obs`` a dict of (N, ...) arrays and actions
  (N, 12) in [-1, 1]; optional attributes ``privileged_obs`` (bool: needs the ``privileged``
  key), ``history_length`` (int: wants the last H frames of ``state`` and ``goal``, 0 for
  single frames) and a method ``reset(mask)`` called when episodes restart;
* or a Stable-Baselines3 model (anything with ``predict``), used deterministically.

Names map to ``"module:function"`` loaders so that later packages (experts, the diffusion
policy) add theirs without this module importing them.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np


class BatchPolicy(Protocol):
    privileged_obs: bool
    history_length: int

    def __call__(self, observation: dict[str, np.ndarray]) -> np.ndarray: ...

    def reset(self, mask: np.ndarray | None = None) -> None: ...


POLICY_REGISTRY: dict[str, str | Callable[[], Any]] = {
    "reference": "dmloco_gym.reference:reference_controller",
}
"""Policy name -> ``"module:function"`` (or a function) returning a policy."""


def register_policy(name: str, entry_point: str | Callable[[], Any]) -> None:
    """Make ``name`` loadable by :func:`load_policy`: ``"module:function"`` or a zero-argument function."""
    POLICY_REGISTRY[name] = entry_point


def _known_names() -> list[str]:
    try:  # the algorithms package registers its named policies on import
        importlib.import_module("dmloco_algos")
    except ImportError:
        pass
    return sorted(POLICY_REGISTRY)


FILE_LOADERS: dict[str, str] = {
    ".zip": "dmloco_gym.policies:load_sb3_file",
    ".pt": "dmloco_algos.diffusion.policy:load_pretrained",
}
"""File suffix -> ``"module:function"`` taking the path: SB3 models, diffusion-policy checkpoints
(a shipped policy or a pretraining run's ``checkpoint.pt``, sampled with deterministic DDIM-5)."""


def _resolve(entry: str | Callable[..., Any]) -> Callable[..., Any]:
    if isinstance(entry, str):
        module, function = entry.split(":")
        return getattr(importlib.import_module(module), function)
    return entry


def load_policy(name_or_path: str) -> BatchPolicy:
    """A policy by registered name (see :data:`POLICY_REGISTRY`) or from a file (see :data:`FILE_LOADERS`)."""
    names = _known_names()
    if name_or_path in POLICY_REGISTRY:
        return as_batch_policy(_resolve(POLICY_REGISTRY[name_or_path])())
    path = Path(name_or_path)
    if path.suffix in FILE_LOADERS and path.exists():
        return as_batch_policy(_resolve(FILE_LOADERS[path.suffix])(path))
    raise ValueError(
        f"unknown policy {name_or_path!r}: not one of {names} and not an existing {'/'.join(FILE_LOADERS)} file"
    )


def load_sb3_file(path: str | Path) -> Any:
    """A PPO model saved by Stable-Baselines3, on the CPU."""
    from stable_baselines3 import PPO

    return PPO.load(path, device="cpu")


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
