"""Hyperparameters of a gait expert's PPO run (no torch or SB3 import: the ``dmloco`` CLI reads them)."""

from __future__ import annotations

from dataclasses import dataclass, field

from dmloco_gym.gaits import gait_index


@dataclass
class ExpertConfig:
    """Hyperparameters of one gait expert's PPO run (CleanRL-style: one field, one meaning).

    :param gait: trot, bound, pace or pronk.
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

    def __post_init__(self) -> None:
        gait_index(self.gait)
        if self.timesteps < 1:
            raise ValueError(f"timesteps={self.timesteps} must be positive")
