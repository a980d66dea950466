"""Gait experts: the clock-driven reference controller and the PPO residual trained on top of it.

Modules: ``reference`` (the reference controller, a policy on its own), ``config``
(``ExpertConfig``, one PPO run's hyperparameters; no env or SB3 import), ``residual`` (reference
+ scaled residual, and the training env wrapper), ``training`` (``train_expert``: checkpointed,
resumable), ``checkpoint`` (what makes a ``.zip`` an expert: its ``dmloco.json`` marker),
``policy`` (``ExpertPolicy`` and its loaders), ``shipping`` (``dmloco ship-expert``, resuming
from a shipped expert); ``cli.register`` adds ``dmloco train-expert`` and ``ship-expert``.

Names are imported on first use, so that the ``dmloco`` CLI can read ``ExpertConfig`` without
importing the simulator.
"""

from dmloco_algos.common.lazy import lazy_exports

_EXPORTS: dict[str, str] = {
    "ExpertConfig": "config",
    "ExpertPolicy": "policy",
    "load_expert": "policy",
    "load_expert_file": "policy",
    "ReferenceController": "reference",
    "reference_controller": "reference",
    "ship_expert": "shipping",
    "train_expert": "training",
}

__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
