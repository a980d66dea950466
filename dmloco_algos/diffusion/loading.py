"""The shipped diffusion policies as batched policies: ``dmloco-pretrained`` (DDIM-5) and ``diffuseloco`` (DDPM-100)."""

from __future__ import annotations

from pathlib import Path

from dmloco_algos.common.assets import ASSETS_DIR
from dmloco_algos.common.manifest import verify_if_shipped
from dmloco_algos.diffusion.batch_policy import DiffusionBatchPolicy
from dmloco_algos.diffusion.config import PRETRAINED_DATASET, SamplerConfig
from dmloco_algos.diffusion.policy import DiffusionPolicy

PRETRAINED_PATH: Path = ASSETS_DIR / "dmloco_pretrained.pt"
"""The shipped pretrained policy (fp16 EMA weights), written by ``dmloco pretrain --ship``."""


def _load_shipped(path: Path | None, sampler: SamplerConfig, deterministic: bool) -> DiffusionBatchPolicy:
    path = Path(path) if path is not None else PRETRAINED_PATH
    if not path.exists():
        raise FileNotFoundError(
            f"no pretrained diffusion policy at {path}; train and ship one with "
            f"`dmloco pretrain --dataset {PRETRAINED_DATASET} --run-dir runs/pretrain --ship {path}`"
        )
    verify_if_shipped(path)  # a file in dmloco_algos/assets must match its manifest entry
    return DiffusionBatchPolicy(DiffusionPolicy.load_checkpoint(path).set_sampler(sampler), deterministic=deterministic)


def load_pretrained(path: str | Path | None = None) -> DiffusionBatchPolicy:
    """DMLoco's pretrained policy (the shipped checkpoint), DDIM 5 steps, eta = 0, fixed noise."""
    return _load_shipped(path, SamplerConfig("ddim", 5, 0.0), deterministic=True)


def load_diffuseloco(path: str | Path | None = None) -> DiffusionBatchPolicy:
    """The DiffuseLoco baseline: the same offline recipe (data, network, noise schedule, the same
    pretrained checkpoint), sampled as DiffuseLoco does, with DDPM over all 100 steps and fresh
    noise every call (seeded, so runs repeat).

    We use the 1-D conditional UNet backbone here, not the original's causal transformer: the
    comparison isolates the sampler.
    """
    return _load_shipped(path, SamplerConfig("ddpm", 100, 0.0), deterministic=False)
