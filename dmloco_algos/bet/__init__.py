"""Behavior Transformers (BeT, Shafiullah et al. 2022): an offline baseline of DMLoco's Table 1.

Modules: ``config`` (BetConfig, BetTrainConfig; no torch), ``binning`` (k-means action bins),
``network`` (the causal GPT), ``loss`` (focal loss plus the scaled offset MSE), ``data``
(windows with one action target per frame), ``policy`` (``BetPolicy``, SB3's policy contract,
versioned checkpoints), ``train`` (the offline loop, resumable), ``cli`` (``dmloco pretrain-bet``).

Names are imported on first use (torch takes seconds to import).
"""

from __future__ import annotations

from dmloco_algos.common.lazy import lazy_exports

_EXPORTS: dict[str, str] = {
    "BetConfig": "config",
    "BetTrainConfig": "config",
    "ActionBins": "binning",
    "kmeans": "binning",
    "BetGPT": "network",
    "BetLoss": "loss",
    "bet_loss": "loss",
    "focal_loss": "loss",
    "BetWindows": "data",
    "BetPolicy": "policy",
    "load_bet": "policy",
}

__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
