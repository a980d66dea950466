"""The diffusion policy's checkpoint format: versioned, self-describing, written atomically.

A policy checkpoint (``kind = "dmloco-diffusion-policy"``) is a ``torch.save`` dict that loads
with ``torch.load(weights_only=True)`` (tensors, numbers, strings, lists and dicts only)::

    format_version  int, FORMAT_VERSION
    kind            "dmloco-diffusion-policy"
    layout          {state_dim, goal_dim, history_length, action_horizon, action_dim}
    network         UnetConfig as a dict
    scheduler       the training DDPMScheduler's config (num_train_timesteps, beta_schedule, ...)
    sampler         {sampler: "ddim" | "ddpm", num_inference_steps, eta, noise_seed}: the default sampling
    normalizer      PolicyNormalizer buffers (float32)
    weights         network weights (the EMA weights for a trained policy; float16 when shipped)
    weights_dtype   "float32" | "float16"
    metadata        free-form (training steps, dataset id, losses, ...)

A pretraining run's checkpoint (``kind = "dmloco-pretrain-run"``) holds a policy checkpoint
under ``policy`` plus everything needed to resume (see :mod:`dmloco_algos.diffusion.pretrain`).
:func:`read_policy_payload` accepts either.

Versions: 2 names the history length ``history_length``; 1 (the shipped pretrained policy)
named it ``state_horizon``. A version-1 file is upgraded in memory on reading
(:func:`upgrade_payload`); any other version is refused.

This is the project's own format (atomic, ``weights_only``-safe, layout-checked):
``DiffusionPolicy.save_checkpoint`` / ``load_checkpoint`` read and write it.
``DiffusionPolicy.save`` / ``load`` are Stable-Baselines3's ``{"state_dict", "data"}`` files.
"""

from __future__ import annotations

import pickle
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import torch
from gymnasium import spaces

from dmloco_gym.io import atomic_write

FORMAT_VERSION: int = 2
"""Version of the layout above; a checkpoint of another version is refused, never guessed at
(version 1 is upgraded, see :func:`upgrade_payload`)."""
UPGRADABLE_VERSIONS: tuple[int, ...] = (1,)
"""Older versions this code reads by upgrading them."""
POLICY_KIND: str = "dmloco-diffusion-policy"
RUN_KIND: str = "dmloco-pretrain-run"


@dataclass(frozen=True)
class ObservationLayout:
    """What a checkpoint was trained on: the sizes a policy reads and writes.

    :param state_dim: Ds, size of a ``state`` frame (42).
    :param goal_dim: Dg, size of a ``goal`` frame (7).
    :param history_length: To, frames of history (30).
    :param action_horizon: Ta, actions predicted per sample (1; up to 16 in the ablation).
    :param action_dim: Da, size of an action (12).
    """

    state_dim: int = 42
    goal_dim: int = 7
    history_length: int = 30
    action_horizon: int = 1
    action_dim: int = 12

    def __post_init__(self) -> None:
        for f in fields(self):
            if int(getattr(self, f.name)) < 1:
                raise ValueError(f"{f.name}={getattr(self, f.name)} must be at least 1")

    @property
    def obs_dim(self) -> int:
        """Do = Ds + Dg, size of one observation frame."""
        return self.state_dim + self.goal_dim

    def to_dict(self) -> dict[str, int]:
        return {key: int(value) for key, value in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ObservationLayout:
        return cls(**{f.name: int(data[f.name]) for f in fields(cls)})

    def observation_space(self) -> spaces.Dict:
        """The history observation space (``FrameHistory(env, history_length)``) the policy reads."""
        return spaces.Dict(
            {
                "state": spaces.Box(-float("inf"), float("inf"), (self.history_length, self.state_dim), "float32"),
                "goal": spaces.Box(-float("inf"), float("inf"), (self.history_length, self.goal_dim), "float32"),
            }
        )

    def action_space(self) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, (self.action_dim,), "float32")


def layout_of_spaces(observation_space: spaces.Dict, action_space: spaces.Box) -> dict[str, int]:
    """The layout fields that an env's (history) observation and action spaces fix (all but Ta)."""
    for key in ("state", "goal"):
        if key not in observation_space.spaces or len(observation_space[key].shape) != 2:
            raise ValueError(
                f"the diffusion policy reads a history observation; {key!r} has space "
                f"{observation_space.spaces.get(key)}: wrap the env in FrameHistory / VectorFrameHistory"
            )
    state, goal = observation_space["state"].shape, observation_space["goal"].shape
    if state[0] != goal[0]:
        raise ValueError(f"state history {state[0]} and goal history {goal[0]} differ")
    return {"state_dim": state[1], "goal_dim": goal[1], "history_length": state[0], "action_dim": action_space.shape[0]}


RETRAIN_FLAGS: dict[str, str] = {"history_length": "--state-horizon", "action_horizon": "--action-horizon"}
"""The ``dmloco pretrain`` flag that sets each layout field a new training run can change."""


def check_layout(
    layout: ObservationLayout, expected: dict[str, int], subject: str = "checkpoint", source: str = "the env gives"
) -> None:
    """Refuse a layout that differs from ``expected`` (a subset of the fields), naming the first field that differs.

    The message reads ``checkpoint history_length=10 but the env gives 30; ...``.
    """
    for name, value in expected.items():
        have, want = getattr(layout, name), int(value)
        if want != have:
            flag = RETRAIN_FLAGS.get(name)
            retrain = f"; train one for it with `dmloco pretrain {flag} {want}`" if flag else ""
            raise ValueError(f"{subject} {name}={have} but {source} {want}{retrain}")


def atomic_torch_save(payload: dict[str, Any], path: str | Path) -> Path:
    """``torch.save`` through a temporary file and ``os.replace``: never a half-written file."""
    return atomic_write(path, lambda tmp: torch.save(payload, tmp))


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """Load a checkpoint of this format (any kind), checking its version (version 1 is upgraded)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no diffusion-policy checkpoint at {path}")
    if not path.is_file():
        raise ValueError(f"{path} is a directory, not a diffusion-policy checkpoint file")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as error:
        if "Unsupported global" not in str(error):  # not a pickle of objects: random or damaged bytes
            raise _unreadable(path, "not a pickle torch.load reads") from error
        raise ValueError(
            f"{path} is not a DMLoco diffusion checkpoint (it holds objects weights_only refuses); "
            f"a Stable-Baselines3 policy file from DiffusionPolicy.save loads with DiffusionPolicy.load"
        ) from error
    except EOFError as error:
        raise _unreadable(path, "it ends before its data") from error
    except RuntimeError as error:  # torch's zip reader: truncated, or not a torch.save zip
        raise _unreadable(path, str(error).split(". ")[0]) from error
    if not isinstance(payload, dict) or "format_version" not in payload:
        raise ValueError(f"{path} is not a DMLoco diffusion checkpoint (no format_version)")
    version = payload["format_version"]
    if version != FORMAT_VERSION and version not in UPGRADABLE_VERSIONS:
        raise ValueError(
            f"checkpoint format_version={version} but this code reads {FORMAT_VERSION} "
            f"(and upgrades {UPGRADABLE_VERSIONS}): {path} was written by another version of dmloco_algos.diffusion"
        )
    return upgrade_payload(payload)


def _unreadable(path: Path, reason: str) -> ValueError:
    return ValueError(
        f"{path} ({path.stat().st_size} bytes) is not a readable diffusion-policy checkpoint ({reason}): "
        "it is empty, truncated or damaged: copy it again, or write it again with the command that made it"
    )


def upgrade_payload(payload: dict[str, Any]) -> dict[str, Any]:
    """A payload of any readable version in this version's terms (a new dict; the input is not changed).

    1 -> 2: ``state_horizon`` became ``history_length`` in ``layout`` and in a run's ``config``
    (and in the policy payload a run checkpoint nests).
    """
    if payload["format_version"] == FORMAT_VERSION:
        return payload
    upgraded = dict(payload, format_version=FORMAT_VERSION)
    for key in ("layout", "config"):
        if key in upgraded:
            upgraded[key] = _renamed(upgraded[key], "state_horizon", "history_length")
    if "policy" in upgraded:
        upgraded["policy"] = upgrade_payload(upgraded["policy"])
    return upgraded


def _renamed(data: dict[str, Any], old: str, new: str) -> dict[str, Any]:
    return {(new if key == old else key): value for key, value in data.items()}


def read_policy_payload(path: str | Path) -> dict[str, Any]:
    """The policy part of a policy or pretraining-run checkpoint."""
    payload = read_checkpoint(path)
    if payload.get("kind") == RUN_KIND:
        payload = payload["policy"]
    if payload.get("kind") != POLICY_KIND:
        raise ValueError(f"{path} holds kind={payload.get('kind')!r}, not a diffusion policy")
    return payload
