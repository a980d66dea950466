"""Gait experts: a PPO residual on top of the clock-driven reference controller (PMTG).

Plain PPO needs tens of millions of samples per gait on a GPU; this machine has 2 CPU cores. The
reference controller (:mod:`dmloco_algos.experts.reference`) already produces each gait's foot-contact
rhythm from the gait clock; PPO learns a bounded residual on its joint targets that keeps the
robot upright and tracks the command. An expert observes the privileged signals (gait clock,
base velocity, contacts); the diffusion policy trained on its data later does not.

    action = clip(reference(obs) + residual_scale * ppo(obs), -1, 1)

This module holds that composition, for training (:class:`ResidualActionWrapper`) and for the
trained policy (:class:`~dmloco_algos.experts.policy.ExpertPolicy`).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import VectorWrapper

from dmloco_algos.experts.reference import ReferenceController


def compose_action(reference: np.ndarray, residual: np.ndarray, scale: float) -> np.ndarray:
    """The env action: reference plus scaled residual, clipped to [-1, 1].

    :param reference: (N, 12) reference-controller actions.
    :param residual: (N, 12) PPO outputs, clipped to [-1, 1] first.
    :param scale: the residual's share of the action range (``ExpertConfig.residual_scale``).
    """
    return np.clip(reference + scale * np.clip(residual, -1.0, 1.0), -1.0, 1.0)


class ResidualActionWrapper(VectorWrapper):
    """Vector env whose actions are residuals added to the reference controller's.

    :param env: a vector env with ``privileged_obs=True``.
    :param residual_scale: how much of the action range the residual may move.
    """

    def __init__(self, env: gym.vector.VectorEnv, residual_scale: float = 0.5) -> None:
        super().__init__(env)
        if "privileged" not in env.single_observation_space.spaces:
            raise ValueError("the residual expert needs an env made with privileged_obs=True")
        self.residual_scale = residual_scale
        self.controller = ReferenceController()
        self._observation: dict[str, np.ndarray] | None = None

    def reset(self, **kwargs: Any):
        observation, info = self.env.reset(**kwargs)
        self._observation = observation
        return observation, info

    def step(self, actions: np.ndarray):
        combined = compose_action(self.controller(self._observation), actions, self.residual_scale)
        observation, reward, terminated, truncated, info = self.env.step(combined)
        self._observation = observation
        return observation, reward, terminated, truncated, info
