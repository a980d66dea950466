"""Normalizers: round trips, zero-variance dimensions, statistics as buffers."""

import numpy as np
import pytest
import torch

from dmloco_algos.diffusion import PolicyNormalizer
from dmloco_algos.diffusion.normalizer import AffineNormalizer


def test_normalizers_round_trip_and_survive_zero_variance():
    rng = np.random.default_rng(0)
    state = torch.as_tensor(rng.normal(3.0, 2.0, size=(500, 42)), dtype=torch.float32)
    state[:, 5] = 0.7  # a joint that never moves
    goal = torch.zeros(500, 7)
    goal[:, 3] = 1.0  # single-gait data: constant one-hot columns
    action = torch.as_tensor(rng.uniform(-0.4, 0.9, size=(500, 12)), dtype=torch.float32)
    action[:, 0] = 0.2
    normalizer = PolicyNormalizer(42, 7, 12).fit(state, goal, action)

    for module, data in ((normalizer.state, state), (normalizer.goal, goal), (normalizer.action, action)):
        y = module.normalize(data)
        assert torch.isfinite(y).all()
        torch.testing.assert_close(module.unnormalize(y), data, atol=1e-5, rtol=1e-5)
    assert normalizer.state.spread[5] == 1.0 and normalizer.goal.spread[3] == 1.0
    torch.testing.assert_close(normalizer.state.normalize(state)[:, 6].std(unbiased=False), torch.tensor(1.0))
    scaled = normalizer.action.normalize(action)
    torch.testing.assert_close(scaled[:, 1:].min(0).values, -torch.ones(11))
    torch.testing.assert_close(scaled[:, 1:].max(0).values, torch.ones(11))
    # a zero-filled history frame stays finite
    assert torch.isfinite(normalizer.normalize_obs(torch.zeros(1, 3, 42), torch.zeros(1, 3, 7))).all()
    # statistics are buffers: they travel in the state dict
    copy = PolicyNormalizer(42, 7, 12)
    copy.load_state_dict(normalizer.state_dict())
    torch.testing.assert_close(copy.action.center, normalizer.action.center)
    with pytest.raises(ValueError, match=r"need data of shape \(N, 12\)"):
        AffineNormalizer(12).fit_range(torch.zeros(5, 3))
