"""Hyperparameters of a CASSI run (no torch or SB3 import: the ``dmloco`` CLI reads them)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

from dmloco_algos.experts.config import ALL_GAITS, ExpertConfig, _check_int, _check_range

GAIT_LABEL_TERMS: tuple[str, ...] = (
    "contact_schedule_force",
    "contact_schedule_vel",
    "raibert_placement",
    "swing_height",
)
"""Terms of the gait-shaped reward that read the env's gait clock: CASSI is given no gait, so they are off."""


UNFLAGGED_FIELDS: tuple[str, ...] = (
    "gait",
    "net_arch",
    "reward_scales",
    "disc_hidden",
    "reference",
    "switch_share",
    "residual_scale",
)
"""CassiConfig fields without a ``dmloco train-cassi`` flag (fixed by CASSI, unused by it, or lists)."""


def _unlabelled_reward() -> dict[str, float]:
    return {term: 0.0 for term in GAIT_LABEL_TERMS}


@dataclass
class CassiConfig(ExpertConfig):
    """A CASSI run (Li et al. 2023): PPO on the multi-gait task, rewarded for tracking the velocity
    command, for moving like the (unlabelled) expert dataset and for making its latent skill recoverable.

    Inherits the PPO fields of :class:`~dmloco_algos.experts.config.ExpertConfig`; ``gait`` is
    ``"all"``, ``reference`` is False (the reference controller needs a gait label, which CASSI does
    not get) and ``reward_scales`` switch off the gait-clock terms (:data:`GAIT_LABEL_TERMS`).

    :param dataset: the Minari dataset whose state transitions the style discriminator imitates (gait labels unused).
    :param skills: K, the one-hot latent skills, one drawn per episode.
    :param horizon: frames of motion the discriminators see.
    :param style_weight: weight of the style reward (in [0, 1]) beside the task reward.
    :param skill_weight: weight of the skill reward (the ensemble's mean probability of the episode's skill).
    :param disagreement_weight: weight of the ensemble-disagreement bonus (the std of the members' probabilities).
    :param ensemble: members of the skill discriminator.
    :param disc_hidden: hidden sizes of every discriminator.
    :param disc_learning_rate: Adam step size of the discriminators.
    :param disc_epochs: passes over a rollout's motion windows per discriminator update.
    :param disc_batch_size: windows per discriminator minibatch (policy and expert each).
    :param gradient_penalty: weight of the style discriminator's gradient penalty on expert windows.
    """

    gait: str = ALL_GAITS
    reference: bool = False
    switch_share: float = 0.0
    reward_scales: dict[str, float] = field(default_factory=_unlabelled_reward)
    dataset: str = "dmloco/aliengo-multigait-expert-v0"
    skills: int = 4
    horizon: int = 8
    style_weight: float = 0.5
    skill_weight: float = 0.3
    disagreement_weight: float = 0.1
    ensemble: int = 3
    disc_hidden: list[int] = field(default_factory=lambda: [256, 128])
    disc_learning_rate: float = 1e-4
    disc_epochs: int = 2
    disc_batch_size: int = 512
    gradient_penalty: float = 5.0

    method: ClassVar[str] = "cassi"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.gait != ALL_GAITS:
            raise ValueError(f"gait={self.gait!r}: CASSI learns every gait in one policy (gait must be {ALL_GAITS!r})")
        if self.reference:
            raise ValueError("reference=True: the reference controller needs a gait label, which CASSI does not get")
        for name in ("skills", "horizon", "ensemble", "disc_epochs"):
            _check_int(name, getattr(self, name), low=1)
        _check_int("disc_batch_size", self.disc_batch_size, low=2)
        _check_int("skills", self.skills, low=2)
        for name in ("style_weight", "skill_weight", "disagreement_weight"):
            _check_range(name, getattr(self, name), 0.0, 1.0)
        _check_range("disc_learning_rate", self.disc_learning_rate, 0.0, 1.0, low_open=True)
        _check_range("gradient_penalty", self.gradient_penalty, 0.0, float("inf"))
        if not self.disc_hidden or any(
            isinstance(h, bool) or not isinstance(h, int) or h < 1 for h in self.disc_hidden
        ):
            raise ValueError(f"disc_hidden={self.disc_hidden!r} must be a non-empty list of layer sizes >= 1")

    def wrap_training_env(self, venv: Any) -> Any:
        """The CASSI layer over the SB3 env: latent skills, discriminators and their rewards."""
        from dmloco_algos.cassi.wrapper import CassiVecEnv

        return CassiVecEnv(venv, self)
