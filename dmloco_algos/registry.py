"""Named policies and checkpoint files for ``dmloco evaluate``, ``demo``, ``run`` and ``collect``.

:func:`load_policy` takes a registered name (:data:`POLICY_REGISTRY`) or a checkpoint path
(:data:`FILE_LOADERS`, by suffix) and returns a :class:`~dmloco_gym.policies.BatchPolicy`.
Entries are ``"module:function"`` strings, resolved on first use, so that listing names does
not import torch or diffusers.
"""

from __future__ import annotations

import importlib
import pickle
import zipfile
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
    "dmloco-fast": "dmloco_algos.diffusion.loading:load_fast",
    "dmloco-pretrained-ddpm100": "dmloco_algos.diffusion.loading:load_pretrained_ddpm100",
    "diffuseloco": "dmloco_algos.diffusion.loading:load_diffuseloco",
    "bet": "dmloco_algos.bet.policy:load_bet",
    "wtw": "dmloco_algos.experts.policy:load_expert:all",
    "cassi": "dmloco_algos.cassi.policy:load_cassi",
    "dmloco-lang": "dmloco_algos.language.policy:load_dmloco_lang",
}
"""Policy name -> ``"module:function"`` (``"module:function:argument"`` passes one string), or a
zero-argument function, returning a policy."""

FILE_LOADERS: dict[str, str] = {
    ".zip": "dmloco_algos.registry:load_zip_file",
    ".pt": "dmloco_algos.registry:load_checkpoint_file",
}
"""File suffix -> ``"module:function"`` taking the path: gait-expert checkpoints (SB3 zips that
say they are DMLoco experts; any other zip is refused) and ``.pt`` checkpoints, loaded by what
they hold (:func:`load_checkpoint_file`)."""

CHECKPOINT_LOADERS: dict[str, str] = {
    "dmloco-bet-policy": "dmloco_algos.bet.policy:load_bet",
    "dmloco-bet-run": "dmloco_algos.bet.policy:load_bet",
    "transformer": "dmloco_algos.diffusion.loading:load_diffuseloco",
    "diffusion": "dmloco_algos.diffusion.loading:load_pretrained",
}
"""What a ``.pt`` checkpoint holds -> its loader: BeT (bins drawn from the softmax), a DiffuseLoco
causal-transformer diffusion policy (DDPM-10, fresh noise) or a UNet diffusion policy (a shipped
policy or a pretraining run's ``checkpoint.pt``, deterministic DDIM-5)."""


def checkpoint_contents(path: Path) -> str:
    """The :data:`CHECKPOINT_LOADERS` key of a ``.pt`` file (``"diffusion"`` when it cannot tell:
    that loader then explains what is wrong with the file)."""
    import torch

    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception:  # noqa: BLE001 - any unreadable file goes to the diffusion loader's messages
        return "diffusion"
    if not isinstance(payload, dict):
        return "diffusion"
    if payload.get("kind") in CHECKPOINT_LOADERS:
        return payload["kind"]
    policy = payload.get("policy", payload)
    network = policy.get("network") if isinstance(policy, dict) else None
    return "transformer" if isinstance(network, dict) and network.get("kind") == "transformer" else "diffusion"


ZIP_LOADERS: dict[str, str] = {
    "ppo": "dmloco_algos.experts.policy:load_expert_file",
    "cassi": "dmloco_algos.cassi.policy:load_cassi_file",
}
"""What trained an expert-kind ``.zip`` (its marker's ``method``) -> its loader: a gait expert or WTW
(PPO, on the reference controller or not), or CASSI (PPO with latent skills, commanded through its skill map)."""


def load_zip_file(path: str | Path) -> Any:
    """The policy in a ``.zip`` checkpoint, by what trained it (:data:`ZIP_LOADERS`); any other zip is refused."""
    from dmloco_algos.experts.checkpoint import identify_expert_file

    return _resolve(ZIP_LOADERS[identify_expert_file(path).method])(path)


def load_checkpoint_file(path: str | Path) -> Any:
    """The policy in a ``.pt`` checkpoint, by its contents (:data:`CHECKPOINT_LOADERS`)."""
    return _resolve(CHECKPOINT_LOADERS[checkpoint_contents(Path(path))])(path)


DIRECTORY_LOADER: str = "dmloco_algos.deploy.runtime:load_exported"
"""Loader of a folder holding an ``artifact.json`` (``dmloco export``'s output): the exported policy, checked."""


def register_policy(name: str, entry_point: PolicyEntry) -> None:
    """Make ``name`` loadable by :func:`load_policy`: ``"module:function"`` or a zero-argument function."""
    POLICY_REGISTRY[name] = entry_point


def _resolve(entry: PolicyEntry) -> Callable[..., Any]:
    if not isinstance(entry, str):
        return entry
    module, function, *argument = entry.split(":")
    loader = getattr(importlib.import_module(module), function)
    return partial(loader, *argument) if argument else loader


DAMAGED_FILE_ERRORS: tuple[type[Exception], ...] = (EOFError, RuntimeError, zipfile.BadZipFile, pickle.UnpicklingError)
"""What a loader raises on a truncated or damaged file (torch's zip reader, SB3's unpickling)."""


def _load_file(path: Path) -> Any:
    """The policy in ``path`` from its suffix's loader; a directory or a damaged file is refused naming ``path``."""
    if not path.is_file():
        raise ValueError(f"{path} is a directory, not a {path.suffix} policy file")
    try:
        return _resolve(FILE_LOADERS[path.suffix])(path)
    except DAMAGED_FILE_ERRORS as error:
        reason = str(error).split(". ")[0] or type(error).__name__
        raise ValueError(
            f"{path} ({path.stat().st_size} bytes) is not a readable {path.suffix} policy ({reason}): "
            "it is truncated or damaged; copy it again, or write it again with the command that made it"
        ) from error


def load_policy(name_or_path: str) -> BatchPolicy:
    """A policy by registered name (see :data:`POLICY_REGISTRY`) or from a file (see :data:`FILE_LOADERS`)."""
    if name_or_path in POLICY_REGISTRY:
        return as_batch_policy(_resolve(POLICY_REGISTRY[name_or_path])())
    path = Path(name_or_path)
    if path.suffix in FILE_LOADERS and path.exists():
        return as_batch_policy(_load_file(path))
    if (path / "artifact.json").is_file():  # a folder written by `dmloco export`
        return as_batch_policy(_resolve(DIRECTORY_LOADER)(path))
    raise ValueError(
        f"unknown policy {name_or_path!r}: not one of {sorted(POLICY_REGISTRY)} "
        f"and not an existing {'/'.join(FILE_LOADERS)} file"
    )
