"""DiffuseLoco's noise predictor: a causal transformer over the action chunk, cross-attending to the history.

A network option of :class:`~dmloco_algos.diffusion.policy.DiffusionPolicy` (``network.kind =
"transformer"``, :class:`~dmloco_algos.diffusion.config.TransformerConfig`), in the style of
Diffusion Policy's ``TransformerForDiffusion``, which DiffuseLoco (Huang et al. 2024) uses with
6 layers. Shapes: B batch, To history length, Do frame size (49), Ta action horizon, Da action
size (12), E token size, K denoising steps of one sampling chain.

::

    obs (B, To, Do) --Linear--> obs tokens (B, To, E)                     (encode_obs, once per action)
    k --sinusoidal (E)--> step token (1, E)
    memory = cond MLP (or encoder) of [step token, obs tokens] + learned positions (B, 1 + To, E)
    noisy actions (B, Ta, Da) --Linear--> + learned positions (B, Ta, E)
      -> n_layers x pre-LN decoder layer: causal self-attention over the action tokens
         (token t sees tokens <= t), cross-attention to every memory token, GELU MLP
      -> LayerNorm -> Linear -> epsilon (B, Ta, Da)

It has the interface the policy's sampling loop and DPPO use for the UNet: :meth:`encode_obs`,
:meth:`conditioning` (the conditioning of every step of a chain at once; here the memory
tokens), :meth:`denoise_conditioned`, :meth:`denoise` and ``forward(sample, timestep, obs)``.
"""

from __future__ import annotations

import torch
from torch import nn

from dmloco_algos.diffusion.config import TransformerConfig
from dmloco_algos.diffusion.network import SinusoidalStepEmbedding

__all__ = ["MAX_ACTION_HORIZON", "TransformerDenoiser"]

MAX_ACTION_HORIZON: int = 32
"""Longest action chunk the learned action positions cover."""


class TransformerDenoiser(nn.Module):
    """Predicts the noise epsilon in a noisy action chunk with a causal transformer decoder.

    :param action_dim: Da, size of one action (12).
    :param obs_dim: Do, size of one observation frame (49).
    :param history_length: To, frames of history (the memory has 1 + To tokens).
    :param config: layer sizes (:class:`TransformerConfig`; 6 layers, E = 64 when None).
    """

    def __init__(
        self, action_dim: int, obs_dim: int, history_length: int, config: TransformerConfig | None = None
    ) -> None:
        super().__init__()
        config = config or TransformerConfig()
        self.config = config
        self.action_dim, self.obs_dim, self.history_length = action_dim, obs_dim, history_length
        e = config.embed_dim
        self.obs_in = nn.Linear(obs_dim, e)
        self.step_embedding = SinusoidalStepEmbedding(e)
        self.cond_position = nn.Parameter(torch.zeros(1, 1 + history_length, e))
        self.cond_encoder = _cond_encoder(config)
        self.action_in = nn.Linear(action_dim, e)
        self.action_position = nn.Parameter(torch.zeros(1, MAX_ACTION_HORIZON, e))
        self.dropout = nn.Dropout(config.embed_dropout)
        layer = nn.TransformerDecoderLayer(
            e, config.n_heads, 4 * e, config.attn_dropout, activation="gelu", batch_first=True, norm_first=True
        )
        self.decoder = nn.TransformerDecoder(layer, config.n_layers)
        self.head = nn.Sequential(nn.LayerNorm(e), nn.Linear(e, action_dim))
        nn.init.normal_(self.cond_position, std=0.02)
        nn.init.normal_(self.action_position, std=0.02)

    def encode_obs(self, obs: torch.Tensor) -> torch.Tensor:
        """Normalized history ``obs`` (B, To, Do) -> obs tokens (B, To, E); reused across denoising steps."""
        if obs.shape[1:] != (self.history_length, self.obs_dim):
            raise ValueError(
                f"observation of shape {tuple(obs.shape)}; the network reads (B, {self.history_length}, {self.obs_dim})"
            )
        return self.obs_in(obs)

    def memory(self, step_tokens: torch.Tensor, obs_tokens: torch.Tensor) -> torch.Tensor:
        """The tokens cross-attended to: ``step_tokens`` (N, E) and ``obs_tokens`` (N, To, E) -> (N, 1 + To, E)."""
        tokens = torch.cat([step_tokens[:, None], obs_tokens], dim=1) + self.cond_position
        return self.cond_encoder(self.dropout(tokens))

    def conditioning(self, timesteps: torch.Tensor, obs_embedding: torch.Tensor) -> torch.Tensor:
        """The memory (K, B, 1 + To, E) of every one of K ``timesteps`` (K,) for the obs tokens (B, To, E)."""
        steps, batch = timesteps.reshape(-1).shape[0], obs_embedding.shape[0]
        step_tokens = self.step_embedding(timesteps.reshape(-1)).to(obs_embedding.dtype)
        step_tokens = step_tokens[:, None].expand(steps, batch, -1).reshape(steps * batch, -1)
        obs_tokens = obs_embedding[None].expand(steps, -1, -1, -1).reshape(steps * batch, *obs_embedding.shape[1:])
        return self.memory(step_tokens, obs_tokens).reshape(steps, batch, 1 + self.history_length, -1)

    def denoise_conditioned(self, sample: torch.Tensor, memory: torch.Tensor) -> torch.Tensor:
        """epsilon (B, Ta, Da) for the noisy ``sample`` (B, Ta, Da) given one step's ``memory`` (B, 1 + To, E)."""
        horizon = sample.shape[1]
        if horizon > MAX_ACTION_HORIZON:
            raise ValueError(f"action horizon {horizon} exceeds the transformer's {MAX_ACTION_HORIZON} positions")
        x = self.dropout(self.action_in(sample) + self.action_position[:, :horizon])
        causal = nn.Transformer.generate_square_subsequent_mask(horizon, device=sample.device, dtype=x.dtype)
        return self.head(self.decoder(x, memory, tgt_mask=causal, tgt_is_causal=True))

    def denoise(self, sample: torch.Tensor, timestep: torch.Tensor | int, obs_embedding: torch.Tensor) -> torch.Tensor:
        """epsilon (B, Ta, Da) for ``sample`` (B, Ta, Da) at step ``timestep`` (B,) or scalar, obs tokens (B, To, E)."""
        steps = torch.as_tensor(timestep, device=sample.device).reshape(-1).expand(sample.shape[0])
        step_tokens = self.step_embedding(steps).to(obs_embedding.dtype)
        return self.denoise_conditioned(sample, self.memory(step_tokens, obs_embedding))

    def forward(self, sample: torch.Tensor, timestep: torch.Tensor | int, obs: torch.Tensor) -> torch.Tensor:
        """epsilon (B, Ta, Da) for ``sample`` (B, Ta, Da), ``timestep`` (B,) and normalized ``obs`` (B, To, Do)."""
        return self.denoise(sample, timestep, self.encode_obs(obs))


def _cond_encoder(config: TransformerConfig) -> nn.Module:
    """Per-token MLP (``n_cond_layers = 0``) or a pre-LN transformer encoder over the memory tokens."""
    e = config.embed_dim
    if config.n_cond_layers == 0:
        return nn.Sequential(nn.Linear(e, 4 * e), nn.Mish(), nn.Linear(4 * e, e))
    layer = nn.TransformerEncoderLayer(
        e, config.n_heads, 4 * e, config.attn_dropout, activation="gelu", batch_first=True, norm_first=True
    )
    return nn.TransformerEncoder(layer, config.n_cond_layers, enable_nested_tensor=False)
