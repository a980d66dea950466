"""The shipped diffusion policies as batched policies: ``dmloco-pretrained`` (DDIM-5) and ``diffuseloco`` (DDPM-100)."""

from __future__ import annotations

from pathlib import Path

from dmloco_algos.common.assets import ASSETS_DIR
from dmloco_algos.common.manifest import verify_if_shipped
from dmloco_algos.diffusion.batch_policy import DiffusionBatchPolicy
from dmloco_algos.diffusion.checkpoint import check_layout
from dmloco_algos.diffusion.config import PRETRAINED_DATASET, SamplerConfig
from dmloco_algos.diffusion.policy import DiffusionPolicy

PRETRAINED_PATH: Path = ASSETS_DIR / "dmloco_pretrained.pt"
"""The shipped pretrained policy (fp16 EMA weights), written by ``dmloco pretrain --ship``."""
FINETUNED_PATH: Path = ASSETS_DIR / "dmloco_finetuned.pt"
"""The shipped DPPO-finetuned policy (fp16), written by ``dmloco finetune --ship``: the named policy ``dmloco``."""


def _load_shipped(
    path: Path | None, sampler: SamplerConfig, deterministic: bool, default: Path | None = None
) -> DiffusionBatchPolicy:
    path = Path(path) if path is not None else (default or PRETRAINED_PATH)
    if not path.exists():
        make = (
            f"dmloco finetune --ship {path}"
            if path.name == FINETUNED_PATH.name
            else f"dmloco pretrain --dataset {PRETRAINED_DATASET} --run-dir runs/pretrain --ship {path}"
        )
        raise FileNotFoundError(f"no diffusion policy at {path}; train and ship one with `{make}`")
    verify_if_shipped(path)  # a file in dmloco_algos/assets must match its manifest entry
    policy = DiffusionPolicy.load_checkpoint(path)
    check_layout(policy.layout, env_frame_layout(), subject=f"{path} was trained for", source="the DMLoco envs give")
    return DiffusionBatchPolicy(policy.set_sampler(sampler), deterministic=deterministic)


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
    return _load_shipped(path, SamplerConfig("ddim", 5, 0.0), deterministic=True)


def load_diffuseloco(path: str | Path | None = None) -> DiffusionBatchPolicy:
    """The DiffuseLoco baseline: the same offline recipe (data, network, noise schedule, the same
    pretrained checkpoint), sampled as DiffuseLoco does, with DDPM over all 100 steps and fresh
    noise every call (seeded, so runs repeat).

    We use the 1-D conditional UNet backbone here, not the original's causal transformer: the
    comparison isolates the sampler.
    """
    return _load_shipped(path, SamplerConfig("ddpm", 100, 0.0), deterministic=False)


DIFFUSELOCO_PATH: Path = ASSETS_DIR / "diffuseloco.pt"
"""Where the trained DiffuseLoco (causal-transformer) policy ships (``dmloco pretrain --model transformer --ship``)."""
DIFFUSELOCO_SAMPLER: SamplerConfig = SamplerConfig("ddpm", 10, 0.0)
"""DiffuseLoco's sampling: DDPM over 10 of the training schedule's steps, fresh (seeded) noise."""


def load_transformer_diffuseloco(path: str | Path | None = None) -> DiffusionBatchPolicy:
    """DiffuseLoco with its own denoiser: a causal-transformer checkpoint (``network.kind = "transformer"``),
    sampled with DDPM-10 and fresh noise, its chunks played for the ``action_steps`` it was trained
    with (receding horizon). ``dmloco evaluate --policy PATH.pt`` uses this for a transformer checkpoint."""
    return _load_shipped(path, DIFFUSELOCO_SAMPLER, deterministic=False, default=DIFFUSELOCO_PATH)


def load_finetuned(path: str | Path | None = None) -> DiffusionBatchPolicy:
    """DMLoco's DPPO-finetuned policy (``dmloco``), DDIM 5 steps, eta = 0, fixed noise: the grid and network it was finetuned with."""
    return _load_shipped(path, SamplerConfig("ddim", 5, 0.0), deterministic=True, default=FINETUNED_PATH)
