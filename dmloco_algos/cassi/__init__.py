"""CASSI (Li et al. 2023): versatile skills from adversarial imitation of unlabelled mixed gaits.

Modules: ``config`` (CassiConfig, no torch), ``discriminators`` (the AMP style discriminator and
the skill ensemble), ``motions`` (motion windows from the env and the dataset), ``wrapper`` (the
training env's CASSI layer), ``policy`` (the skill-to-gait map and the gait-commanded policy),
``shipping`` and ``cli`` (``dmloco train-cassi``, ``dmloco ship-cassi``). Training reuses the gait
experts' PPO run (:func:`dmloco_algos.experts.training.train_expert`): checkpoints, exact resume,
TensorBoard.
"""

from __future__ import annotations

from dmloco_algos.common.lazy import lazy_exports

_EXPORTS: dict[str, str] = {
    "CassiConfig": "config",
    "CassiPolicy": "policy",
    "CassiVecEnv": "wrapper",
    "SkillEnsemble": "discriminators",
    "StyleDiscriminator": "discriminators",
    "load_cassi": "policy",
    "load_cassi_file": "policy",
}

__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
