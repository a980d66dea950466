"""The DMLoco diffusion policy: network, normalizers, schedulers, policy, checkpoints, offline pretraining.

Modules: ``config`` (UnetConfig, SamplerConfig, PretrainConfig; no torch), ``network`` (the
conditional UNet), ``normalizer``, ``schedulers`` (diffusers DDPM / DDIM), ``policy``
(``DiffusionPolicy``, SB3's policy contract, and the named loaders), ``batch_policy`` (the
evaluation adapter with open-loop chunks), ``checkpoint`` (the versioned format), ``data``
(training windows), ``pretrain`` (the offline loop), ``experiments`` (helpers of the examples).

``load_pretrained`` (DDIM 5 steps, the DMLoco policy), ``load_diffuseloco`` (the DiffuseLoco
baseline: its causal-transformer denoiser, DDPM 10) and ``load_pretrained_ddpm100`` (DMLoco's
checkpoint sampled with DDPM 100, an ablation) are zero-argument loaders of
``dmloco_algos.registry``; ``cli.register`` adds ``dmloco pretrain``.

Names are imported on first use (torch and diffusers take seconds to import; the ``dmloco``
CLI and the policy registry should not pay for them until a diffusion policy is used). The
training loop is ``dmloco_algos.diffusion.pretrain.pretrain`` (the function shares its module's
name, so it is not re-exported here).
"""

from __future__ import annotations

from dmloco_algos.common.lazy import lazy_exports

_EXPORTS: dict[str, str] = {
    "FORMAT_VERSION": "checkpoint",
    "ObservationLayout": "checkpoint",
    "PRETRAINED_DATASET": "config",
    "PretrainConfig": "config",
    "SamplerConfig": "config",
    "UnetConfig": "config",
    "TransformerConfig": "config",
    "TransformerDenoiser": "transformer",
    "ConditionalUnet1D": "network",
    "count_parameters": "network",
    "AffineNormalizer": "normalizer",
    "PolicyNormalizer": "normalizer",
    "make_noise_scheduler": "schedulers",
    "DiffusionBatchPolicy": "batch_policy",
    "PRETRAINED_PATH": "loading",
    "DiffusionPolicy": "policy",
    "load_diffuseloco": "loading",
    "load_pretrained_ddpm100": "loading",
    "load_pretrained": "loading",
}

__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
