"""k-means action bins: BeT's discrete part of an action; the continuous part is the offset from its bin.

An action a (normalized, Da) is written as ``a = centers[b] + offset`` with b its nearest bin
centre (squared Euclidean distance). The centres are fit on the training actions by k-means
(k-means++ seeding, then Lloyd iterations), from a ``torch.Generator`` seed, so a run's bins
repeat exactly.
"""

from __future__ import annotations

import torch
from torch import nn

__all__ = ["ActionBins", "kmeans"]


def kmeans(data: torch.Tensor, n_bins: int, iterations: int = 50, seed: int = 0) -> torch.Tensor:
    """Cluster centres (K, D) of ``data`` (N, D) by k-means++ seeding and ``iterations`` Lloyd steps.

    A cluster that loses all its points keeps its previous centre. Refuses fewer distinct
    points than bins (a bin would be a duplicate).
    """
    data = torch.as_tensor(data, dtype=torch.float32)
    if data.ndim != 2 or len(data) == 0:
        raise ValueError(f"k-means needs data of shape (N, D), got {tuple(data.shape)}")
    distinct = len(torch.unique(data, dim=0))
    if distinct < n_bins:
        raise ValueError(f"n_bins={n_bins} exceeds the {distinct} distinct actions to fit them on")
    generator = torch.Generator().manual_seed(seed)
    centers = _kmeans_plus_plus(data, n_bins, generator)
    for _ in range(iterations):
        assignment = torch.cdist(data, centers).argmin(dim=1)
        sums = torch.zeros_like(centers).index_add_(0, assignment, data)
        counts = torch.bincount(assignment, minlength=n_bins).to(data.dtype)
        updated = torch.where(counts[:, None] > 0, sums / counts.clamp(min=1)[:, None], centers)
        if torch.equal(updated, centers):
            break
        centers = updated
    return centers


def _kmeans_plus_plus(data: torch.Tensor, n_bins: int, generator: torch.Generator) -> torch.Tensor:
    """k-means++: the first centre uniform, each next one drawn with probability proportional to D(x)^2."""
    chosen = [int(torch.randint(len(data), (1,), generator=generator))]
    nearest = ((data - data[chosen[0]]) ** 2).sum(dim=1)
    for _ in range(1, n_bins):
        index = int(torch.multinomial(nearest, 1, generator=generator))
        chosen.append(index)
        nearest = torch.minimum(nearest, ((data - data[index]) ** 2).sum(dim=1))
    return data[chosen].clone()


class ActionBins(nn.Module):
    """The K bin centres (a buffer, saved with the policy) and the bin / offset split of actions.

    :param centers: (K, Da) bin centres, in normalized action units.
    """

    def __init__(self, centers: torch.Tensor) -> None:
        super().__init__()
        centers = torch.as_tensor(centers, dtype=torch.float32)
        if centers.ndim != 2:
            raise ValueError(f"bin centres must be (K, Da), got {tuple(centers.shape)}")
        self.register_buffer("centers", centers.clone())

    @classmethod
    def fit(cls, actions: torch.Tensor, n_bins: int, iterations: int = 50, seed: int = 0) -> ActionBins:
        """Bins from k-means on ``actions`` (N, Da)."""
        return cls(kmeans(actions, n_bins, iterations, seed))

    @property
    def n_bins(self) -> int:
        return int(self.centers.shape[0])

    def assign(self, actions: torch.Tensor) -> torch.Tensor:
        """The nearest bin (...,) of each action (..., Da)."""
        flat = actions.reshape(-1, actions.shape[-1])
        return torch.cdist(flat, self.centers).argmin(dim=1).reshape(actions.shape[:-1])

    def offsets(self, actions: torch.Tensor, bins: torch.Tensor) -> torch.Tensor:
        """``actions - centers[bins]`` (..., Da)."""
        return actions - self.centers[bins]

    def reconstruct(self, bins: torch.Tensor, offsets: torch.Tensor) -> torch.Tensor:
        """``centers[bins] + offsets`` (..., Da): the action a bin and its offset stand for."""
        return self.centers[bins] + offsets
