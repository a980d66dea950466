"""Normalizers: affine maps whose statistics are buffers, saved with the policy's checkpoint.

The policy normalizes on the way in (observations, the demonstrated actions) and unnormalizes on
the way out (sampled actions); the network only ever sees normalized tensors.

* observations (``state``, ``goal``): per dimension to zero mean and unit standard deviation;
* actions: per dimension from the data's [min, max] to [-1, 1], the range the diffusion
  scheduler clips its clean-sample prediction to.

A dimension whose spread is below ``min_spread`` (a one-hot column of a single-gait dataset, a
joint that never moves) keeps a spread of 1: it is only centred, never divided by ~0.
Statistics are fitted on real frames; the zero frames that fill a history after a reset are not
data and are normalized like any other input, at training and at run time alike.
"""

from __future__ import annotations

import torch
from torch import nn

MIN_SPREAD: float = 1e-4
"""Spreads below this are treated as zero variance (replaced by 1)."""


class AffineNormalizer(nn.Module):
    """``y = (x - center) / spread`` per last-axis dimension; ``center`` and ``spread`` are buffers.

    :param dim: D, size of the last axis of the tensors it maps.
    """

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.register_buffer("center", torch.zeros(dim))
        self.register_buffer("spread", torch.ones(dim))

    @property
    def dim(self) -> int:
        return int(self.center.numel())

    @torch.no_grad()
    def set_statistics(self, center: torch.Tensor, spread: torch.Tensor, min_spread: float = MIN_SPREAD) -> None:
        """Store ``center`` and ``spread`` (D,); spreads below ``min_spread`` become 1."""
        if center.shape != (self.dim,) or spread.shape != (self.dim,):
            raise ValueError(
                f"statistics of shape {tuple(center.shape)} / {tuple(spread.shape)} for a normalizer of dim {self.dim}"
            )
        spread = torch.where(spread < min_spread, torch.ones_like(spread), spread)
        self.center.copy_(center)
        self.spread.copy_(spread)

    def fit_gaussian(self, data: torch.Tensor, min_spread: float = MIN_SPREAD) -> AffineNormalizer:
        """Zero mean, unit standard deviation over the samples of ``data`` (N, D)."""
        data = _as_rows(data, self.dim)
        self.set_statistics(data.mean(0), data.std(0, unbiased=False), min_spread)
        return self

    def fit_range(self, data: torch.Tensor, min_spread: float = MIN_SPREAD) -> AffineNormalizer:
        """The per-dimension [min, max] of ``data`` (N, D) mapped to [-1, 1]."""
        data = _as_rows(data, self.dim)
        low, high = data.min(0).values, data.max(0).values
        self.set_statistics((high + low) / 2, (high - low) / 2, min_spread)
        return self

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        """``x`` (..., D) -> normalized (..., D)."""
        return (x - self.center) / self.spread

    def unnormalize(self, y: torch.Tensor) -> torch.Tensor:
        """Inverse of :meth:`normalize`."""
        return y * self.spread + self.center


class PolicyNormalizer(nn.Module):
    """The three normalizers of a diffusion policy: ``state`` and ``goal`` (Gaussian), ``action`` (range).

    :param state_dim: Ds, size of a state frame (42).
    :param goal_dim: Dg, size of a goal frame (7).
    :param action_dim: Da, size of an action (12).
    """

    def __init__(self, state_dim: int, goal_dim: int, action_dim: int) -> None:
        super().__init__()
        self.state = AffineNormalizer(state_dim)
        self.goal = AffineNormalizer(goal_dim)
        self.action = AffineNormalizer(action_dim)

    def fit(self, state: torch.Tensor, goal: torch.Tensor, action: torch.Tensor) -> PolicyNormalizer:
        """Fit on real frames ``state`` (N, Ds), ``goal`` (N, Dg) and actions ``action`` (M, Da)."""
        self.state.fit_gaussian(state)
        self.goal.fit_gaussian(goal)
        self.action.fit_range(action)
        return self

    def normalize_obs(self, state: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """``state`` (B, To, Ds) and ``goal`` (B, To, Dg) -> normalized, concatenated (B, To, Ds + Dg)."""
        return torch.cat([self.state.normalize(state), self.goal.normalize(goal)], dim=-1)


def _as_rows(data: torch.Tensor, dim: int) -> torch.Tensor:
    data = torch.as_tensor(data, dtype=torch.float32)
    if data.ndim < 1 or data.shape[-1] != dim or data.numel() == 0:
        raise ValueError(f"need data of shape (N, {dim}) to fit, got {tuple(data.shape)}")
    return data.reshape(-1, dim)
