"""Named policies and checkpoint files for ``dmloco evaluate``, ``demo``, ``run`` and ``collect``.

:func:`load_policy` takes a registered name (:data:`POLICY_REGISTRY`) or a checkpoint path
(:data:`FILE_LOADERS`, by suffix) and returns a :class:`~dmloco_gym.policies.BatchPolicy`.
Entries are ``"module:function"`` strings, resolved on first use, so that listing names does
not import torch or diffusers.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

from dmloco_gym.gaits import GAITS
from dmloco_gym.policies import BatchPolicy, as_batch_policy

PolicyEntry = str | Callable[[], Any]

POLICY_REGISTRY: dict[str, PolicyEntry] = {
    "reference": "dmloco_algos.experts.reference:reference_controller",
    **{f"expert-{gait}": f"dmloco_algos.experts.policy:load_expert:{gait}" for gait in GAITS},
    "dmloco": "dmloco_algos.diffusion.loading:load_finetuned",
    "dmloco-pretrained": "dmloco_algos.diffusion.loading:load_pretrained",
    "diffuseloco": "dmloco_algos.diffusion.loading:load_diffuseloco",
    "dmloco-lang": "dmloco_algos.language.policy:load_dmloco_lang",
}
"""Policy name -> ``"module:function"`` (``"module:function:argument"`` passes one string), or a
zero-argument function, returning a policy."""

FILE_LOADERS: dict[str, str] = {
    ".zip": "dmloco_algos.experts.policy:load_expert_file",
    ".pt": "dmloco_algos.diffusion.loading:load_pretrained",
}
"""File suffix -> ``"module:function"`` taking the path: gait-expert checkpoints (SB3 zips that
say they are DMLoco experts; any other zip is refused) and diffusion-policy checkpoints (a
shipped policy or a pretraining run's ``checkpoint.pt``, sampled with deterministic DDIM-5)."""


def register_policy(name: str, entry_point: PolicyEntry) -> None:
    """Make ``name`` loadable by :func:`load_policy`: ``"module:function"`` or a zero-argument function."""
    POLICY_REGISTRY[name] = entry_point


def _resolve(entry: PolicyEntry) -> Callable[..., Any]:
    if not isinstance(entry, str):
        return entry
    module, function, *argument = entry.split(":")
    loader = getattr(importlib.import_module(module), function)
    return partial(loader, *argument) if argument else loader


def load_policy(name_or_path: str) -> BatchPolicy:
    """A policy by registered name (see :data:`POLICY_REGISTRY`) or from a file (see :data:`FILE_LOADERS`)."""
    if name_or_path in POLICY_REGISTRY:
        return as_batch_policy(_resolve(POLICY_REGISTRY[name_or_path])())
    path = Path(name_or_path)
    if path.suffix in FILE_LOADERS and path.exists():
        return as_batch_policy(_resolve(FILE_LOADERS[path.suffix])(path))
    raise ValueError(
        f"unknown policy {name_or_path!r}: not one of {sorted(POLICY_REGISTRY)} "
        f"and not an existing {'/'.join(FILE_LOADERS)} file"
    )
