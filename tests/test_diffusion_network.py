"""The noise-prediction network: shapes at every action horizon, size, the trimmed convolution, config checks."""

import pytest
import torch
import torch.nn.functional as F
from diffusion_helpers import TINY

from dmloco_algos.diffusion import ConditionalUnet1D, UnetConfig, count_parameters
from dmloco_algos.diffusion.network import SameConv1d


@pytest.mark.parametrize("config", [TINY, UnetConfig()], ids=["tiny", "full"])
@pytest.mark.parametrize("action_horizon", [1, 2, 3, 4, 16])
def test_unet_predicts_noise_of_the_action_shape(config, action_horizon):
    network = ConditionalUnet1D(12, 49, 30, config)
    sample = torch.randn(3, action_horizon, 12)
    out = network(sample, torch.tensor([0, 50, 99]), torch.randn(3, 30, 49))
    assert out.shape == (3, action_horizon, 12)
    assert torch.isfinite(out).all()
    out.square().mean().backward()  # gradients reach the encoder at every horizon
    assert network.obs_encoder.mlp[0].weight.grad.abs().sum() > 0


def test_full_size_network_is_the_authors_size():
    parameters = count_parameters(ConditionalUnet1D(12, 49, 30))
    assert 4.5e6 < parameters < 6e6, parameters


@pytest.mark.parametrize("length", range(1, 7))
def test_trimmed_convolution_equals_the_plain_one(length):
    conv = SameConv1d(8, 16, 5)
    x = torch.randn(2, 8, length)
    expected = F.conv1d(x, conv.weight, conv.bias, padding=2)
    with torch.no_grad():  # cached trimmed weights
        torch.testing.assert_close(conv(x), expected)
        conv.weight.add_(1.0)  # the cache follows the weights
        torch.testing.assert_close(conv(x), F.conv1d(x, conv.weight, conv.bias, padding=2))
    torch.testing.assert_close(conv(x), F.conv1d(x, conv.weight, conv.bias, padding=2))  # autograd path


def test_unet_config_rejects_bad_group_count():
    with pytest.raises(ValueError, match="n_groups=8 must divide"):
        UnetConfig(down_dims=(12, 24))
