"""k-means action bins: exact on a toy set, reconstruction exact, seeded, and refusals."""

import pytest
import torch

from dmloco_algos.bet import ActionBins, kmeans


def _toy_actions(bins: int = 5, copies: int = 40) -> tuple[torch.Tensor, torch.Tensor]:
    points = torch.tensor([[i * 1.0, -i * 0.5, (i % 2) * 2.0] for i in range(bins)])
    return points, points.repeat(copies, 1)[torch.randperm(bins * copies, generator=torch.Generator().manual_seed(0))]


def test_kmeans_recovers_the_distinct_points_of_a_toy_set_exactly():
    points, actions = _toy_actions()
    centers = kmeans(actions, n_bins=5, seed=3)
    found = sorted(map(tuple, centers.tolist()))
    assert found == sorted(map(tuple, points.tolist()))


def test_offsets_reconstruct_every_action_exactly():
    points, actions = _toy_actions()
    bins = ActionBins.fit(actions, 5, seed=1)
    index = bins.assign(actions)
    assert torch.equal(bins.centers[index], actions)  # every toy action sits on its bin
    assert torch.equal(bins.offsets(actions, index), torch.zeros_like(actions))
    # dyadic jitter (multiples of 1/256): every sum and difference is exact in float32
    jitter = torch.randint(-3, 4, actions.shape, generator=torch.Generator().manual_seed(2)) / 256.0
    jittered = actions + jitter
    index = bins.assign(jittered)
    assert torch.equal(index, bins.assign(actions))  # the jitter stays within each bin
    assert torch.equal(bins.offsets(jittered, index), jitter)
    assert torch.equal(bins.reconstruct(index, bins.offsets(jittered, index)), jittered)


def test_kmeans_is_seeded_and_refuses_more_bins_than_distinct_actions():
    actions = torch.randn(300, 4, generator=torch.Generator().manual_seed(0))
    assert torch.equal(kmeans(actions, 8, seed=5), kmeans(actions, 8, seed=5))
    _, toy = _toy_actions(bins=3)
    with pytest.raises(ValueError, match="n_bins=4 exceeds the 3 distinct actions"):
        kmeans(toy, 4)
