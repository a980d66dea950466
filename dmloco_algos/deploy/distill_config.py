"""The configuration of a distillation run (no torch import: the ``dmloco`` parser reads it)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

RESUMABLE_CHANGES: tuple[str, ...] = ("rounds", "num_threads")
"""Fields a resumed run may change (``rounds``: run on for more rounds); any other difference is refused."""


@dataclass(frozen=True)
class DistillConfig:
    """A DAgger distillation of a diffusion policy into a smaller one (defaults: the shipped ``dmloco-fast``).

    Round 0 rolls the teacher out; every later round rolls out the student on all robots but the
    first ``teacher_share`` of them, which the teacher keeps driving. Every visited history is
    labelled with the teacher's deterministic DDIM action there (its evaluation arithmetic), the
    labels of all rounds are kept, and the student trains on all of them with the ordinary
    denoising loss, so it stays a diffusion policy with the teacher's DDIM grid, noise schedule and
    normalizer.

    :param teacher: the policy to distil: a registered name (``dmloco``) or a ``.pt`` path.
    :param down_dims: the student UNet's channels per level (the teacher's: 64, 128, 256).
    :param obs_hidden_dims: the student's observation-MLP hidden layers.
    :param init_encoders: start the student's observation and step encoders from the teacher's
        (their sizes match when ``obs_hidden_dims`` does); the UNet itself always starts fresh.
    :param rounds: collection-and-training rounds.
    :param num_envs: robots simulated together.
    :param steps_per_round: env steps per robot per round (all robots restart at each round).
    :param episode_steps: the time limit of an episode, in env steps (500: 10 s).
    :param grad_steps: optimizer steps per round, on the labels of every round so far.
    :param batch_size: histories per optimizer step.
    :param learning_rate: AdamW step size.
    :param teacher_share: share of robots the teacher drives in rounds after the first.
    :param velocity_share: share of omnidirectional velocity-protocol episodes (the rest switch gait,
        as in ``dmloco finetune``'s task).
    :param randomize: domain randomization (on: the env's training ranges).
    :param seed: seeds the env resets (never an evaluation seed), the weights and the minibatches.
    :param num_threads: PyTorch threads.
    """

    teacher: str = "dmloco"
    down_dims: tuple[int, ...] = (128,)
    obs_hidden_dims: tuple[int, ...] = (512,)
    init_encoders: bool = False
    rounds: int = 24
    num_envs: int = 64
    steps_per_round: int = 500
    episode_steps: int = 500
    grad_steps: int = 1500
    batch_size: int = 256
    learning_rate: float = 3e-4
    teacher_share: float = 0.25
    velocity_share: float = 0.3
    randomize: bool = True
    seed: int = 0
    num_threads: int = 1

    def __post_init__(self) -> None:
        for name in ("rounds", "num_envs", "steps_per_round", "episode_steps", "grad_steps", "batch_size"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name}={getattr(self, name)} must be at least 1")
        for name in ("teacher_share", "velocity_share"):
            if not 0.0 <= float(getattr(self, name)) <= 1.0:
                raise ValueError(f"{name}={getattr(self, name)} must be in [0, 1]")
        if not self.learning_rate > 0:
            raise ValueError(f"learning_rate={self.learning_rate} must be positive")
        object.__setattr__(self, "down_dims", tuple(int(d) for d in self.down_dims))
        object.__setattr__(self, "obs_hidden_dims", tuple(int(d) for d in self.obs_hidden_dims))

    def to_dict(self) -> dict[str, Any]:
        """The config as plain JSON data (tuples as lists)."""
        return {key: list(value) if isinstance(value, tuple) else value for key, value in asdict(self).items()}
