"""BeT's model: a causal GPT over the window of observation-and-goal frames, with a bin and an offset head.

Shapes: B batch, W window (history length), Do frame size (49), E token size, K bins, Da action size.

::

    obs (B, W, Do) --Linear--> tokens (B, W, E) + learned positions, dropout
      -> n_layers x pre-LN GPT block: causal self-attention (frame t sees frames <= t), GELU MLP 4E
      -> LayerNorm -> Linear(E, K + K Da): logits (B, W, K), offsets (B, W, K, Da)

Every position predicts the action taken at its frame, from the frames up to it; the policy
acts on the last position.
"""

from __future__ import annotations

import torch
from torch import nn

from dmloco_algos.bet.config import BetConfig

__all__ = ["BetGPT"]


class BetGPT(nn.Module):
    """Per-frame bin logits and per-bin offsets from a causal transformer.

    :param obs_dim: Do, size of one observation frame (state + goal).
    :param history_length: W, the window.
    :param action_dim: Da.
    :param config: sizes (:class:`BetConfig`).
    """

    def __init__(self, obs_dim: int, history_length: int, action_dim: int, config: BetConfig | None = None) -> None:
        super().__init__()
        config = config or BetConfig()
        self.config = config
        self.obs_dim, self.history_length, self.action_dim = obs_dim, history_length, action_dim
        e = config.embed_dim
        self.frame_in = nn.Linear(obs_dim, e)
        self.position = nn.Parameter(torch.zeros(1, history_length, e))
        self.dropout = nn.Dropout(config.dropout)
        block = nn.TransformerEncoderLayer(
            e, config.n_heads, 4 * e, config.dropout, activation="gelu", batch_first=True, norm_first=True
        )
        self.blocks = nn.TransformerEncoder(block, config.n_layers, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(e)
        self.head = nn.Linear(e, config.n_bins * (1 + action_dim))
        nn.init.normal_(self.position, std=0.02)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Normalized ``obs`` (B, W', Do), W' <= W -> logits (B, W', K), offsets (B, W', K, Da)."""
        if obs.ndim != 3 or obs.shape[1] > self.history_length or obs.shape[2] != self.obs_dim:
            raise ValueError(
                f"observation of shape {tuple(obs.shape)}; the GPT reads (B, <= {self.history_length}, {self.obs_dim})"
            )
        length = obs.shape[1]
        x = self.dropout(self.frame_in(obs) + self.position[:, :length])
        causal = nn.Transformer.generate_square_subsequent_mask(length, device=obs.device, dtype=x.dtype)
        x = self.norm(self.blocks(x, mask=causal, is_causal=True))
        out = self.head(x)
        k = self.config.n_bins
        return out[..., :k], out[..., k:].reshape(*out.shape[:-1], k, self.action_dim)
