"""BeT's loss: a focal loss on the demonstrated action's bin plus a scaled MSE on that bin's offset.

For logits z (K) and the target bin b, with p = softmax(z)::

    focal(z, b) = -(1 - p_b)^gamma log p_b          (gamma = 0: cross-entropy; BeT: 2)
    offset      = mean over Da of (offset_pred[b] - (a - centers[b]))^2
    loss        = mean focal + offset_loss_scale * mean offset

over the window positions that hold a demonstrated action (``mask``).
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F

__all__ = ["BetLoss", "bet_loss", "focal_loss"]


class BetLoss(NamedTuple):
    """The total loss and its two terms (the offset term before its scale)."""

    total: torch.Tensor
    focal: torch.Tensor
    offset: torch.Tensor


def _masked_mean(values: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    if mask is None:
        return values.mean()
    mask = mask.to(values.dtype)
    return (values * mask).sum() / mask.sum().clamp(min=1.0)


def focal_loss(
    logits: torch.Tensor, target: torch.Tensor, gamma: float = 2.0, mask: torch.Tensor | None = None
) -> torch.Tensor:
    """Mean of ``-(1 - p_t)^gamma log p_t`` over ``logits`` (..., K) and target bins ``target`` (...,)
    (over the positions where ``mask`` (...,) is true, when given)."""
    log_p = F.log_softmax(logits, dim=-1).gather(-1, target[..., None]).squeeze(-1)
    return _masked_mean(-((1.0 - log_p.exp()) ** gamma) * log_p, mask)


def bet_loss(
    logits: torch.Tensor,
    offsets: torch.Tensor,
    target_bins: torch.Tensor,
    target_offsets: torch.Tensor,
    mask: torch.Tensor | None = None,
    gamma: float = 2.0,
    offset_loss_scale: float = 100.0,
) -> BetLoss:
    """BeT's loss for ``logits`` (..., K), predicted ``offsets`` (..., K, Da), the demonstrated
    actions' bins ``target_bins`` (...,) and offsets from them ``target_offsets`` (..., Da)."""
    focal = focal_loss(logits, target_bins, gamma, mask)
    index = target_bins[..., None, None].expand(*target_bins.shape, 1, offsets.shape[-1])
    chosen = offsets.gather(-2, index).squeeze(-2)
    offset = _masked_mean(((chosen - target_offsets) ** 2).mean(-1), mask)
    return BetLoss(focal + offset_loss_scale * offset, focal, offset)
