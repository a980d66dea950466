"""BeT's loss: the focal loss equals its formula; the offset term reads the target bin's offset."""

import math

import torch
import torch.nn.functional as F

from dmloco_algos.bet import bet_loss, focal_loss


def test_focal_loss_equals_its_formula():
    logits = torch.tensor([[2.0, 0.5, -1.0], [0.1, 0.2, 0.3]])
    target = torch.tensor([0, 2])
    expected = 0.0
    for row, t in zip(logits.tolist(), target.tolist()):
        p = math.exp(row[t]) / sum(math.exp(z) for z in row)
        expected += -((1 - p) ** 2.0) * math.log(p)
    assert math.isclose(float(focal_loss(logits, target, gamma=2.0)), expected / 2, rel_tol=1e-6)
    assert torch.allclose(focal_loss(logits, target, gamma=0.0), F.cross_entropy(logits, target))


def test_focal_loss_mask_averages_over_the_valid_positions_only():
    logits = torch.randn(2, 3, 4, generator=torch.Generator().manual_seed(0))
    target = torch.tensor([[0, 1, 2], [3, 0, 1]])
    mask = torch.tensor([[False, True, True], [True, True, True]])
    assert torch.allclose(focal_loss(logits, target, 2.0, mask), focal_loss(logits[mask], target[mask], 2.0))


def test_offset_term_is_the_mse_of_the_target_bins_offset():
    logits = torch.zeros(2, 3)
    offsets = torch.arange(2 * 3 * 2, dtype=torch.float32).reshape(2, 3, 2)
    target_bins = torch.tensor([1, 2])
    target_offsets = torch.tensor([[2.0, 3.0], [10.0, 10.0]])  # row 0 matches bin 1 exactly; row 1: 10, 11 vs 10
    loss = bet_loss(logits, offsets, target_bins, target_offsets, gamma=2.0, offset_loss_scale=10.0)
    assert math.isclose(float(loss.offset), (0.0 + (0.0 + 1.0) / 2) / 2)
    assert math.isclose(float(loss.total), float(loss.focal) + 10.0 * float(loss.offset), rel_tol=1e-6)
