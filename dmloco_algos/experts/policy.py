"""A trained gait expert as a batched policy, and its loaders (by name and by file)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dmloco_algos.common.manifest import verify_artifact, verify_if_shipped
from dmloco_algos.experts import shipping
from dmloco_algos.experts.checkpoint import identify_expert_file
from dmloco_algos.experts.config import ALL_GAITS
from dmloco_algos.experts.reference import ReferenceController
from dmloco_algos.experts.residual import compose_action
from dmloco_gym.gaits import gait_index


@dataclass
class ExpertPolicy:
    """A trained expert as a batched policy: reference controller + deterministic PPO residual.

    :param model: the SB3 PPO model of the residual.
    :param residual_scale: the residual's share of the action range it was trained with.
    :param reference: False for a policy trained without the reference controller: PPO's output,
        clipped to [-1, 1], is the action.
    """

    model: Any
    residual_scale: float = 0.5
    privileged_obs: bool = True
    history_length: int = 0
    reference: bool = True

    def __post_init__(self) -> None:
        self.controller = ReferenceController()

    def __call__(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """(N, 12) actions from a batch of privileged observations."""
        residual, _ = self.model.predict(observation, deterministic=True)
        if not self.reference:
            return np.clip(residual, -1.0, 1.0)
        return compose_action(self.controller(observation), residual, self.residual_scale)

    def reset(self, mask: np.ndarray | None = None) -> None:
        pass

    @classmethod
    def load(cls, path: str | Path, residual_scale: float | None = None) -> ExpertPolicy:
        """Load an expert checkpoint; its residual scale comes from the checkpoint itself (see
        :func:`~dmloco_algos.experts.checkpoint.identify_expert_file`) unless given.

        :raises ValueError: ``path`` is not a gait expert (a plain SB3 zip, say).
        """
        from stable_baselines3 import PPO

        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"no expert at {path}; train one with `dmloco train-expert`")
        verify_if_shipped(path)
        identity = identify_expert_file(path)
        if identity.method != "ppo":
            raise ValueError(
                f"{path} is a {identity.method} policy, not a gait expert; load it with dmloco_algos.registry.load_policy"
            )
        scale = identity.residual_scale if residual_scale is None else residual_scale
        return cls(PPO.load(path, device="cpu"), residual_scale=scale, reference=identity.reference)


def load_expert(gait: str) -> ExpertPolicy:
    """The shipped expert of ``gait`` (``dmloco evaluate --policy expert-<gait>``; ``gait="all"``: the
    gait-conditioned ``wtw``), checked against the manifest."""
    if gait != ALL_GAITS:
        gait_index(gait)
    path = shipping.expert_path(gait)
    if not path.exists():
        raise FileNotFoundError(
            f"no shipped {shipping.artifact_name(gait)!r} at {path}; train it with "
            f"`dmloco train-expert --gait {gait}`, then `dmloco ship-expert --gait {gait}`"
        )
    entry = verify_artifact(shipping.artifact_name(gait), path)
    return ExpertPolicy.load(path, residual_scale=entry["residual_scale"])


def load_expert_file(path: str | Path) -> ExpertPolicy:
    """A gait-expert checkpoint (a run's ``checkpoint.zip``, a shipped zip): the PPO residual on its
    reference controller, with the residual scale it was trained with. Any other zip is refused."""
    return ExpertPolicy.load(path)
