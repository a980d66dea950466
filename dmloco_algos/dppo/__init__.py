"""DPPO: online PPO finetuning of the diffusion policy on gait transitions (DMLoco stage 2).

Modules: ``policy`` (``DiffusionActorCriticPolicy``: the trainable denoiser, an optional frozen
copy for early steps, the critic; sampling and log-probs through ``diffusion.sampling``),
``buffer`` (rollout storage, GAE over env steps, reward scaling, (env step, denoising step) pairs),
``dppo`` (``DPPO``, an SB3 ``OnPolicyAlgorithm``), ``stats`` (what an iteration logs), ``config``
(``FinetuneConfig``; no torch import), ``finetune`` (the run: env, checkpoints, resume, export,
shipping); ``cli.register`` adds ``dmloco finetune``.

Names are imported on first use, so that the ``dmloco`` CLI does not import torch to list them. The
run's function is ``dmloco_algos.dppo.finetune.finetune`` (it shares its module's name, so it is not
re-exported here).
"""

from dmloco_algos.common.lazy import lazy_exports

_EXPORTS: dict[str, str] = {
    "DPPO": "dppo",
    "clip_schedule": "dppo",
    "DenoisingNoise": "policy",
    "DiffusionActorCriticPolicy": "policy",
    "DenoisingRolloutBuffer": "buffer",
    "compute_gae": "buffer",
    "FinetuneConfig": "config",
    "export_policy": "finetune",
}

__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
