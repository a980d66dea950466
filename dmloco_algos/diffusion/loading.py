"""The shipped diffusion policies as batched policies: ``dmloco-pretrained`` (DDIM-5), ``dmloco`` (finetuned),
``diffuseloco`` (the causal-transformer baseline, DDPM-10) and ``dmloco-pretrained-ddpm100`` (the sampling ablation)."""

from __future__ import annotations

from pathlib import Path

from dmloco_algos.common.assets import ASSETS_DIR
from dmloco_algos.common.manifest import require_policy_file
from dmloco_algos.diffusion.batch_policy import DiffusionBatchPolicy
from dmloco_algos.diffusion.checkpoint import check_layout
from dmloco_algos.diffusion.config import BASELINE_DATASETS, PRETRAINED_DATASET, SamplerConfig
from dmloco_algos.diffusion.policy import DiffusionPolicy

PRETRAINED_PATH: Path = ASSETS_DIR / "dmloco_pretrained.pt"
"""The shipped pretrained policy (fp16 EMA weights), written by ``dmloco pretrain --ship``."""
FINETUNED_PATH: Path = ASSETS_DIR / "dmloco_finetuned.pt"
"""The shipped DPPO-finetuned policy (fp16), written by ``dmloco finetune --ship``: the named policy ``dmloco``."""
FAST_PATH: Path = ASSETS_DIR / "dmloco_fast.pt"
"""The shipped student distilled from ``dmloco`` (fp16), written by ``dmloco distill --ship``: ``dmloco-fast``."""


def _load_shipped(
    path: Path | None, sampler: SamplerConfig, deterministic: bool, default: Path, make: str
) -> DiffusionBatchPolicy:
    path = require_policy_file(Path(path) if path is not None else default, make.format(path=path or default))
    policy = DiffusionPolicy.load_checkpoint(path)
    check_layout(policy.layout, env_frame_layout(), subject=f"{path} was trained for", source="the DMLoco envs give")
    return DiffusionBatchPolicy(policy.set_sampler(sampler), deterministic=deterministic)


PRETRAIN_COMMAND: str = f"dmloco pretrain --dataset {PRETRAINED_DATASET} --run-dir runs/pretrain --ship {{path}}"
"""How a UNet policy file is made (``{path}``: where it ships)."""
FINETUNE_COMMAND: str = "dmloco finetune --ship {path}"
"""How the finetuned policy file is made."""
DISTILL_COMMAND: str = "dmloco distill --teacher dmloco --run-dir runs/distill --ship {path}"
"""How the distilled policy file is made."""
DIFFUSELOCO_COMMAND: str = (
    "dmloco pretrain --model transformer --action-horizon 8 --action-steps 4 --batch-size 256 "
    f"--dataset {BASELINE_DATASETS} --steps 10000 --run-dir runs/diffuseloco --ship {{path}}"
)
"""How the DiffuseLoco policy file is made."""


def env_frame_layout() -> dict[str, int]:
    """The sizes every DMLoco env fixes: ``state_dim``, ``goal_dim`` (one observation frame) and ``action_dim``.

    (The history length is the policy's own: ``dmloco evaluate``, ``demo`` and ``run`` wrap the env in
    ``FrameHistory(env, policy.history_length)``, and Ta is played open-loop.)
    """
    from dmloco_gym.envs.spaces import action_space, observation_space

    frame = observation_space()
    return {
        "state_dim": frame["state"].shape[0],
        "goal_dim": frame["goal"].shape[0],
        "action_dim": action_space().shape[0],
    }


def load_pretrained(path: str | Path | None = None) -> DiffusionBatchPolicy:
    """DMLoco's pretrained policy (the shipped checkpoint), DDIM 5 steps, eta = 0, fixed noise."""
    return _load_shipped(path, SamplerConfig("ddim", 5, 0.0), True, PRETRAINED_PATH, PRETRAIN_COMMAND)


def load_pretrained_ddpm100(path: str | Path | None = None) -> DiffusionBatchPolicy:
    """A sampling ablation (``dmloco-pretrained-ddpm100``): DMLoco's pretrained UNet checkpoint sampled
    with DDPM over all 100 training steps and fresh noise every call (seeded, so runs repeat).

    It isolates the sampler; the DiffuseLoco baseline with its own denoiser is :func:`load_diffuseloco`.
    """
    return _load_shipped(path, SamplerConfig("ddpm", 100, 0.0), False, PRETRAINED_PATH, PRETRAIN_COMMAND)


DIFFUSELOCO_PATH: Path = ASSETS_DIR / "diffuseloco.pt"
"""Where the trained DiffuseLoco (causal-transformer) policy ships (``dmloco pretrain --model transformer --ship``)."""
DIFFUSELOCO_SAMPLER: SamplerConfig = SamplerConfig("ddpm", 10, 0.0)
"""DiffuseLoco's sampling: DDPM over 10 of the training schedule's steps, fresh (seeded) noise."""


def load_diffuseloco(path: str | Path | None = None) -> DiffusionBatchPolicy:
    """DiffuseLoco (``diffuseloco``) with its own denoiser: a causal-transformer checkpoint (``network.kind = "transformer"``),
    sampled with DDPM-10 and fresh noise, its chunks played for the ``action_steps`` it was trained
    with (receding horizon). ``dmloco evaluate --policy PATH.pt`` uses this for a transformer checkpoint."""
    return _load_shipped(path, DIFFUSELOCO_SAMPLER, False, DIFFUSELOCO_PATH, DIFFUSELOCO_COMMAND)


def load_finetuned(path: str | Path | None = None) -> DiffusionBatchPolicy:
    """DMLoco's DPPO-finetuned policy (``dmloco``), DDIM 5 steps, eta = 0, fixed noise: the grid and network it was finetuned with."""
    return _load_shipped(path, SamplerConfig("ddim", 5, 0.0), True, FINETUNED_PATH, FINETUNE_COMMAND)


def load_fast(path: str | Path | None = None) -> DiffusionBatchPolicy:
    """``dmloco`` distilled into a one-level UNet (``dmloco-fast``), DDIM 5 steps, eta = 0, fixed noise."""
    return _load_shipped(path, SamplerConfig("ddim", 5, 0.0), True, FAST_PATH, DISTILL_COMMAND)
