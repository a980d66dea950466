"""DMLoco-lang: a goal-conditioned policy driven by English instructions.

The policy itself never sees text. :class:`LanguagePolicy` pairs a batched, goal-conditioned
policy (the pretrained diffusion policy by default) with the :class:`LanguageGoalEncoder` that
turns an instruction into the goal ``[vx, vy, wz, one-hot gait]`` the policy is conditioned on.
Whoever runs it (``dmloco evaluate --task language``, ``dmloco run``, a user's script with
:class:`~dmloco_gym.wrappers.LanguageGoalWrapper`) finds the encoder as ``policy.encoder``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dmloco_algos.language.encoder import LanguageGoalEncoder
from dmloco_gym.policies import BatchPolicy


@dataclass
class LanguagePolicy:
    """A batched policy plus the encoder that makes its goals from text.

    :param policy: a goal-conditioned policy of the :mod:`dmloco_gym.policies` protocol.
    :param encoder: instruction -> goal.
    """

    policy: BatchPolicy
    encoder: LanguageGoalEncoder

    @property
    def privileged_obs(self) -> bool:
        return self.policy.privileged_obs

    @property
    def history_length(self) -> int:
        return self.policy.history_length

    def __call__(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """Actions for a batch of observations whose ``goal`` already holds the encoded instruction."""
        return self.policy(observation)

    def reset(self, mask: np.ndarray | None = None) -> None:
        self.policy.reset(mask)


def load_dmloco_lang() -> LanguagePolicy:
    """The shipped DMLoco-lang: the DPPO-finetuned diffusion policy ``dmloco`` (DDIM-5) and the shipped encoder."""
    from dmloco_algos.diffusion.loading import load_finetuned

    return LanguagePolicy(load_finetuned(), LanguageGoalEncoder.pretrained())
