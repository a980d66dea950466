"""What a DPPO iteration reports: update diagnostics (``train/``) and episode outcomes (``rollout/``)."""

from __future__ import annotations

from typing import Any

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


class EpisodeTally:
    """Success of the rollout's episodes: no fall; and, for episodes whose gait changed, no fall after the change."""

    def __init__(self, num_envs: int) -> None:
        self.gait = np.zeros(num_envs, dtype=np.int64)
        self.switched = np.zeros(num_envs, dtype=bool)
        self.returns = np.zeros(num_envs)
        self.ended: list[tuple[bool, bool, float]] = []

    @staticmethod
    def _gait(obs: dict[str, np.ndarray]) -> np.ndarray:
        return split_goal(obs["goal"][:, -1])[1]

    def start(self, obs: dict[str, np.ndarray]) -> None:
        self.gait = self._gait(obs)
        self.switched[:] = False
        self.returns[:] = 0.0

    def step(self, obs: dict[str, np.ndarray], reward: np.ndarray, fell: np.ndarray, done: np.ndarray) -> None:
        gait = self._gait(obs)
        self.returns += reward
        self.switched |= (gait != self.gait) & ~done
        for i in np.flatnonzero(done):
            self.ended.append((bool(fell[i]), bool(self.switched[i]), float(self.returns[i])))
        self.switched[done] = False
        self.returns[done] = 0.0
        self.gait = gait

    def summary(self) -> dict[str, float]:
        if not self.ended:
            return {}
        fell, switched, returns = (np.array(column) for column in zip(*self.ended))
        out = {"success": float(1 - fell.mean()), "episodes": float(len(fell)), "return": float(returns.mean())}
        if switched.any():
            out["transition_success"] = float(1 - fell[switched].mean())
        return out
