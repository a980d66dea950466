"""Hyperparameters of a gait expert's PPO run (no torch or SB3 import: the ``dmloco`` CLI reads them)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from dmloco_gym.gaits import gait_index

DEFAULT_RUNS: Path = Path("runs/experts")
"""Where ``dmloco train-expert`` and ``ship-expert`` put and find a gait's run by default (``runs/experts/<gait>``)."""

ALL_GAITS: str = "all"
"""``gait`` of the Walk-These-Ways-style policy: one PPO policy for all four gaits, commanded by the goal's
gait and trained on in-episode gait switches (shipped as the named policy ``wtw``)."""


@dataclass
class ExpertConfig:
    """Hyperparameters of one gait expert's PPO run (CleanRL-style: one field, one meaning).

    :param gait: trot, bound, pace or pronk; or ``"all"`` (:data:`ALL_GAITS`): one gait-conditioned
        policy (WTW) on the multi-gait task with in-episode switches.
    :param timesteps: total environment steps to train for.
    :param num_envs: robots simulated together.
    :param n_steps: rollout length per robot per PPO update (batch = num_envs * n_steps).
    :param batch_size: PPO minibatch size.
    :param n_epochs: PPO epochs per update.
    :param learning_rate: Adam step size.
    :param gamma: discount.
    :param gae_lambda: GAE lambda.
    :param clip_range: PPO ratio clip.
    :param ent_coef: entropy bonus.
    :param residual_scale: residual's share of the action range.
    :param log_std_init: initial log std of the Gaussian residual.
    :param net_arch: hidden sizes of the actor and the critic.
    :param checkpoint_every: environment steps between atomic checkpoints.
    :param seed: seeds PPO and the envs.
    :param reward_scales: overrides of the gait reward's scales (see ``dmloco_gym.rewards``).
    :param reference: add the PPO output, as a residual, to the reference controller's joint targets
        (``False``: PPO's action is the joint target itself, as in the original WTW).
    :param switch_share: with ``gait="all"``, the share of episodes that walk forward and switch gait
        once or twice (``dmloco_gym.tasks.TransitionMixTask``); the others are velocity-protocol
        episodes of one random gait.
    """

    gait: str = "trot"
    timesteps: int = 20_000_000
    num_envs: int = 64
    n_steps: int = 48
    batch_size: int = 3072
    n_epochs: int = 5
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    residual_scale: float = 0.5
    log_std_init: float = -1.0
    net_arch: list[int] = field(default_factory=lambda: [256, 128])
    checkpoint_every: int = 500_000
    seed: int = 0
    reward_scales: dict[str, float] = field(default_factory=dict)
    reference: bool = True
    switch_share: float = 0.5

    method: ClassVar[str] = "ppo"
    """What trains the policy, recorded in its checkpoint's marker (``"cassi"`` for :class:`CassiConfig`)."""

    def __post_init__(self) -> None:
        if self.gait != ALL_GAITS:
            gait_index(self.gait)
        if not isinstance(self.reference, bool):
            raise ValueError(f"reference={self.reference!r} must be True or False")
        _check_range("switch_share", self.switch_share, 0.0, 1.0)
        for name in ("timesteps", "num_envs", "n_steps", "n_epochs", "checkpoint_every"):
            _check_int(name, getattr(self, name), low=1)
        _check_int("batch_size", self.batch_size, low=2)  # SB3's PPO normalizes advantages per minibatch
        _check_int("seed", self.seed, low=0)
        _check_range("learning_rate", self.learning_rate, 0.0, math.inf, low_open=True)
        _check_range("gamma", self.gamma, 0.0, 1.0, low_open=True)
        _check_range("gae_lambda", self.gae_lambda, 0.0, 1.0)
        _check_range("clip_range", self.clip_range, 0.0, math.inf, low_open=True)
        _check_range("ent_coef", self.ent_coef, 0.0, math.inf)
        _check_range("residual_scale", self.residual_scale, 0.0, 1.0, low_open=True)
        _check_range("log_std_init", self.log_std_init, -math.inf, math.inf)
        if not self.net_arch or any(isinstance(h, bool) or not isinstance(h, int) or h < 1 for h in self.net_arch):
            raise ValueError(f"net_arch={self.net_arch!r} must be a non-empty list of layer sizes >= 1")

    def wrap_training_env(self, venv: Any) -> Any:
        """The SB3 env PPO trains in, from the env stack ``venv`` (the reward-normalizing and monitoring
        layers go on top). An expert trains in it as it is; a subclass adds its layer (CASSI)."""
        return venv


def _check_int(name: str, value: Any, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"{name}={value!r} must be an integer >= {low}")


def _check_range(name: str, value: Any, low: float, high: float, low_open: bool = False) -> None:
    """Refuse a ``value`` that is not a finite number in [low, high] ((low, high] with ``low_open``)."""
    number = float(value)
    if not math.isfinite(number) or number > high or number < low or (low_open and number == low):
        bounds = f"{'(' if low_open else '['}{low}, {high}]".replace("inf]", "inf)")
        raise ValueError(f"{name}={value!r} must be a finite number in {bounds}")
