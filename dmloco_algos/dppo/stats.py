"""What a DPPO iteration reports: update diagnostics (``train/``) and episode outcomes (``rollout/``)."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch

from dmloco_gym.gaits import split_goal


class UpdateStats:
    """Diagnostics of one update, logged under ``train/``."""

    def __init__(self, steps: int) -> None:
        self.policy_losses: list[float] = []
        self.value_losses: list[float] = []
        self.kls: list[float] = []
        self.clipped: list[float] = []
        self.ratio_dev = [[] for _ in range(steps)]
        self.early_stop = False
        self.pairs = 0

    def add_actor(self, loss: float, kl: float, ratio: torch.Tensor, step: torch.Tensor, clip: torch.Tensor) -> None:
        self.policy_losses.append(loss)
        self.kls.append(kl)
        self.pairs += int(ratio.numel())
        self.clipped.append(float(((ratio - 1).abs() > clip).float().mean()))
        for i, devs in enumerate(self.ratio_dev):
            chosen = ratio[step == i]
            if chosen.numel():
                devs.append(float((chosen - 1).abs().max()))

    def record(self, logger: Any, explained: float) -> None:
        mean = lambda xs: float(np.mean(xs)) if xs else float("nan")  # noqa: E731
        logger.record("train/policy_loss", mean(self.policy_losses))
        logger.record("train/value_loss", mean(self.value_losses))
        logger.record("train/approx_kl", mean(self.kls))
        logger.record("train/clip_fraction", mean(self.clipped))
        logger.record("train/explained_variance", float(explained))
        logger.record("train/early_stop", float(self.early_stop))
        for i, devs in enumerate(self.ratio_dev):
            logger.record(f"train/ratio_max_dev_step{i}", max(devs) if devs else float("nan"))


class EndedEpisode(NamedTuple):
    """One ended rollout episode: its first goal, the gait it was first switched to, and whether it fell."""

    first: int
    """The first gait (index into ``GAITS``)."""
    second: int
    """The gait of the first switch; -1 when the gait never changed."""
    speed: float
    """The first command's forward speed ``vx``, m/s."""
    lateral: float
    """The first command's lateral speed ``vy``, m/s."""
    turn: float
    """The first command's yaw rate ``wz``, rad/s."""
    fell: bool


class EpisodeTally:
    """Success of the rollout's episodes: no fall; and, for episodes whose gait changed, no fall after the change.

    :attr:`transitions` lists every ended episode as an :class:`EndedEpisode` (what
    :class:`~dmloco_algos.dppo.curriculum.FailureCurriculum` counts).
    """

    def __init__(self, num_envs: int) -> None:
        self.gait = np.zeros(num_envs, dtype=np.int64)
        self.first = np.zeros(num_envs, dtype=np.int64)
        self.second = np.full(num_envs, -1, dtype=np.int64)
        self.command = np.zeros((num_envs, 3))
        self.switched = np.zeros(num_envs, dtype=bool)
        self.returns = np.zeros(num_envs)
        self.ended: list[tuple[bool, bool, float]] = []
        self.transitions: list[EndedEpisode] = []

    @staticmethod
    def _goal(obs: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        return split_goal(obs["goal"][:, -1])

    def _begin(self, obs: dict[str, np.ndarray], rows: np.ndarray | slice) -> None:
        command, gait = self._goal(obs)
        self.first[rows], self.command[rows] = gait[rows], command[rows]
        self.second[rows] = -1
        self.switched[rows] = False
        self.returns[rows] = 0.0

    def start(self, obs: dict[str, np.ndarray]) -> None:
        self.gait = self._goal(obs)[1]
        self._begin(obs, slice(None))

    def step(self, obs: dict[str, np.ndarray], reward: np.ndarray, fell: np.ndarray, done: np.ndarray) -> None:
        gait = self._goal(obs)[1]
        self.returns += reward
        changed = (gait != self.gait) & ~done
        self.second[changed & ~self.switched] = gait[changed & ~self.switched]
        self.switched |= changed
        for i in np.flatnonzero(done):
            self.ended.append((bool(fell[i]), bool(self.switched[i]), float(self.returns[i])))
            vx, vy, wz = (float(v) for v in self.command[i])
            self.transitions.append(EndedEpisode(int(self.first[i]), int(self.second[i]), vx, vy, wz, bool(fell[i])))
        self._begin(obs, done)
        self.gait = gait

    def summary(self) -> dict[str, float]:
        if not self.ended:
            return {}
        fell, switched, returns = (np.array(column) for column in zip(*self.ended))
        out = {"success": float(1 - fell.mean()), "episodes": float(len(fell)), "return": float(returns.mean())}
        if switched.any():
            out["transition_success"] = float(1 - fell[switched].mean())
        return out
