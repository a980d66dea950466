"""The noise-predictor factory: the network a config names (``network.kind``).

* :class:`~dmloco_algos.diffusion.config.UnetConfig` (kind ``"unet"``, the default):
  :class:`~dmloco_algos.diffusion.network.ConditionalUnet1D`, DMLoco's;
* :class:`~dmloco_algos.diffusion.config.TransformerConfig` (kind ``"transformer"``):
  :class:`~dmloco_algos.diffusion.transformer.TransformerDenoiser`, DiffuseLoco's.
"""

from __future__ import annotations

from dmloco_algos.diffusion.config import NetworkConfig, TransformerConfig
from dmloco_algos.diffusion.network import ConditionalUnet1D
from dmloco_algos.diffusion.transformer import TransformerDenoiser

__all__ = ["build_network"]


def build_network(
    action_dim: int, obs_dim: int, history_length: int, config: NetworkConfig | None = None
) -> ConditionalUnet1D | TransformerDenoiser:
    """The noise predictor ``config`` describes (a UNet for None)."""
    if isinstance(config, TransformerConfig):
        return TransformerDenoiser(action_dim, obs_dim, history_length, config)
    return ConditionalUnet1D(action_dim, obs_dim, history_length, config)
