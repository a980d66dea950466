"""Tiny diffusion policies, histories and pretraining configs shared by the ``test_diffusion_*`` files.

Tiny networks and budgets throughout (each file runs in well under a minute on a busy CPU).
"""

import numpy as np
import torch

from dmloco_algos.diffusion import DiffusionPolicy, ObservationLayout, PretrainConfig
from dmloco_algos.diffusion.experiments import SMOKE_UNET as TINY
from dmloco_algos.diffusion.experiments import smoke_config

SAMPLE = "dmloco/aliengo-sample-v0"

__all__ = ["SAMPLE", "TINY", "as_version_1", "random_history", "tensors", "tiny_policy", "tiny_pretrain_config"]


def tiny_policy(history_length: int = 4, action_horizon: int = 1, seed: int = 0) -> DiffusionPolicy:
    torch.manual_seed(seed)
    layout = ObservationLayout(history_length=history_length, action_horizon=action_horizon)
    return DiffusionPolicy.build(layout, TINY).eval()


def random_history(batch: int, history_length: int = 4, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "state": rng.normal(size=(batch, history_length, 42)).astype(np.float32),
        "goal": rng.normal(size=(batch, history_length, 7)).astype(np.float32),
    }


def tensors(history: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
    return {key: torch.as_tensor(value) for key, value in history.items()}


def tiny_pretrain_config(**overrides) -> PretrainConfig:
    """The examples' smoke config (sample dataset, tiny network) with a shorter history and budget."""
    values = dict(
        history_length=4, steps=12, batch_size=32, warmup_steps=2, val_every=4, checkpoint_every=4, log_every=2
    )
    return smoke_config(**{**values, **overrides})


def as_version_1(payload: dict) -> dict:
    """A payload as version 1 wrote it (the history length named ``state_horizon``)."""
    old = dict(payload, format_version=1)
    for key in ("layout", "config"):
        if key in old:
            old[key] = {("state_horizon" if k == "history_length" else k): v for k, v in old[key].items()}
    if "policy" in old:
        old["policy"] = as_version_1(old["policy"])
    return old
