"""The noise-prediction network: a 1-D conditional UNet over the action sequence.

Shapes (letters used throughout the diffusion package): B batch, To history length (frames of
history), Do = Ds + Dg frame size (42 + 7), Ta action horizon, Da action size (12), C channels,
L sequence length inside the UNet.

::

    obs (B, To, Do) --flatten--> (B, To*Do) --MLP (Mish)--> obs embedding (B, 128)
    k (B,) --sinusoidal (16)--> MLP 16-64-16 (Mish) --> step embedding (B, 16)
    cond = [step embedding, obs embedding] (B, 144)

    noisy actions (B, Ta, Da) -> (B, Da, L = Ta)
      down: per level c in (64, 128, 256): ResBlock(c_in, c), ResBlock(c, c), stride-2 conv
            (not after the last level; only on an even length, see below)
      mid:  ResBlock(256, 256) x 2
      up:   per level c in (128, 64): ResBlock(2 c_in, c) on [x, skip], ResBlock(c, c),
            transposed stride-2 conv (where the matching level halved); the skips of the
            two deepest levels are used, the first level's is not (as in Diffusion Policy)
      out:  Conv1dBlock(64, 64), 1x1 conv to Da  -> epsilon (B, Ta, Da)

    ResBlock(x, cond) = conv-GroupNorm(8)-Mish, FiLM (scale * h + bias from Linear(Mish(cond))),
                        conv-GroupNorm(8)-Mish, plus a 1x1-conv (or identity) residual.
                        (The 12 blocks' FiLM Linears are stored stacked as one Linear.)

Short action sequences (Ta = 1, the paper's setting): plain stride-2 resampling breaks there
(a stride-2 conv keeps length 1, the transposed conv then doubles it to 2, and the skip
connection no longer matches). A level therefore halves the sequence only when its length is
even, and the matching upsampling runs only where a halving happened; a stride-2 conv maps an
even n to n / 2 and the transposed conv maps n back to 2 n, so every skip connection matches
at any Ta. At Ta = 1 no resampling happens at all: the UNet runs on a length-1 sequence, where
each kernel-5 convolution reduces to its centre tap (computed as a matrix product, see
:class:`SameConv1d`) and the resampling convs are idle. Ta = 4, 8, 16 are halved twice, as in
Diffusion Policy. Zero-padding Ta = 1 to length 4 instead (``UnetConfig(min_length=4)``) was
measured 35 % slower per denoising step on one CPU thread, and it fitted a toy dataset more
slowly (loss 0.42 vs 0.30 after 200 steps). GroupNorm at length 1 normalizes over the channels
of a group only: keep at least 8 channels per group (the default 64 / 8).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from dmloco_algos.diffusion.config import UnetConfig

__all__ = ["ConditionalUnet1D", "SameConv1d", "UnetConfig", "count_parameters"]


class SinusoidalStepEmbedding(nn.Module):
    """Diffusion step k (B,) -> [sin(k w_i), cos(k w_i)] (B, dim), frequencies w_i from 1 to 1e-4."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        half = dim // 2
        exponent = torch.arange(half, dtype=torch.float32) / max(half - 1, 1)
        self.register_buffer("frequencies", torch.exp(-math.log(10_000.0) * exponent), persistent=False)

    def forward(self, step: torch.Tensor) -> torch.Tensor:
        angles = step.float()[:, None] * self.frequencies[None]
        return torch.cat([angles.sin(), angles.cos()], dim=-1)


class SameConv1d(nn.Conv1d):
    """A same-length Conv1d (odd kernel, zero padding ``kernel_size // 2``) that is fast on short sequences.

    On a sequence of length L <= kernel_size // 2, the outer taps of the kernel only ever meet
    the zero padding; they are dropped (the result is identical): at L = 1 a kernel-5 convolution
    reads one fifth of its weights, and is computed as a matrix product. The trimmed weights are
    cached when no gradient is needed and rebuilt whenever the weights change (in-place updates
    bump their version counter; ``.to()`` and friends clear the cache).
    """

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int) -> None:
        super().__init__(in_channels, out_channels, kernel_size, padding=kernel_size // 2)
        self._trimmed: dict[int, tuple[tuple[int, int], torch.Tensor]] = {}

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        length, reach = x.shape[-1], self.padding[0]
        if length == 1:  # only the centre tap meets data: a plain matrix product
            return F.linear(x.flatten(1), self._trimmed_weight(1).squeeze(-1), self.bias).unsqueeze(-1)
        if length > reach:
            return super().forward(x)
        return F.conv1d(x, self._trimmed_weight(length), self.bias, padding=length - 1)

    def _apply(self, fn, *args, **kwargs):  # .to(), .half(), .cuda(): new weight tensors
        self._trimmed = {}
        return super()._apply(fn, *args, **kwargs)

    def _trimmed_weight(self, length: int) -> torch.Tensor:
        """The 2 L - 1 central taps (C_out, C_in, 2 L - 1)."""
        reach = self.padding[0]
        if (torch.is_grad_enabled() and self.weight.requires_grad) or _tracing():
            # training: autograd through the slice; export and compilers: no cache keyed on data pointers
            return self.weight[..., reach - length + 1 : reach + length]
        key = (self.weight._version, self.weight.data_ptr())
        cached = self._trimmed.get(length)
        if cached is None or cached[0] != key:
            cached = (key, self.weight[..., reach - length + 1 : reach + length].contiguous())
            self._trimmed[length] = cached
        return cached[1]


def _tracing() -> bool:
    """Whether torch.export, torch.compile or the TorchScript tracer (ONNX export) is capturing a graph."""
    return torch.compiler.is_compiling() or torch.jit.is_tracing()


class Conv1dBlock(nn.Module):
    """Conv1d (same length) -> GroupNorm -> Mish on (B, C_in, L) -> (B, C_out, L)."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int, n_groups: int) -> None:
        super().__init__()
        self.conv = SameConv1d(in_channels, out_channels, kernel_size)
        self.norm = nn.GroupNorm(n_groups, out_channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        norm = self.norm  # functional calls: this block runs 25 times per denoising step
        return F.mish(F.group_norm(self.conv(x), norm.num_groups, norm.weight, norm.bias, norm.eps))


class ConditionalResidualBlock1D(nn.Module):
    """Two conv blocks with FiLM between them, plus a residual.

    ``x`` (B, C_in, L) and ``film`` (B, 2 C_out) = [scale, bias] -> (B, C_out, L). The FiLM
    parameters come from the UNet's shared conditioning layer (:attr:`ConditionalUnet1D.film`).
    """

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int, n_groups: int) -> None:
        super().__init__()
        self.out_channels = out_channels
        self.first = Conv1dBlock(in_channels, out_channels, kernel_size, n_groups)
        self.second = Conv1dBlock(out_channels, out_channels, kernel_size, n_groups)
        self.residual = SameConv1d(in_channels, out_channels, 1) if in_channels != out_channels else nn.Identity()

    def forward(self, x: torch.Tensor, film: torch.Tensor) -> torch.Tensor:
        scale, bias = film.unsqueeze(-1).chunk(2, dim=1)
        h = self.second(torch.addcmul(bias, scale, self.first(x)))
        return h + self.residual(x)


class ObservationEncoder(nn.Module):
    """MLP on the flattened history: ``obs`` (B, To, Do) -> (B, out_dim)."""

    def __init__(self, obs_dim: int, history_length: int, hidden_dims: Sequence[int], out_dim: int) -> None:
        super().__init__()
        sizes = [obs_dim * history_length, *hidden_dims]
        layers: list[nn.Module] = []
        for size_in, size_out in zip(sizes[:-1], sizes[1:]):
            layers += [nn.Linear(size_in, size_out), nn.Mish()]
        layers.append(nn.Linear(sizes[-1], out_dim))
        self.mlp = nn.Sequential(*layers)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.mlp(obs.flatten(1))


class ConditionalUnet1D(nn.Module):
    """Predicts the noise epsilon in a noisy action sequence, given the step k and the observation history.

    :param action_dim: Da, size of one action (12).
    :param obs_dim: Do, size of one observation frame (state 42 + goal 7 = 49).
    :param history_length: To, frames of history the observation encoder reads (30).
    :param config: layer sizes (:class:`UnetConfig`).
    """

    def __init__(self, action_dim: int, obs_dim: int, history_length: int, config: UnetConfig | None = None) -> None:
        super().__init__()
        config = config or UnetConfig()
        self.config = config
        self.action_dim, self.obs_dim, self.history_length = action_dim, obs_dim, history_length
        k, groups = config.kernel_size, config.n_groups
        cond_dim = config.step_embed_dim + config.obs_embed_dim

        def block(c_in: int, c_out: int) -> ConditionalResidualBlock1D:
            return ConditionalResidualBlock1D(c_in, c_out, k, groups)

        e = config.step_embed_dim
        self.step_encoder = nn.Sequential(
            SinusoidalStepEmbedding(e), nn.Linear(e, 4 * e), nn.Mish(), nn.Linear(4 * e, e)
        )
        self.obs_encoder = ObservationEncoder(obs_dim, history_length, config.obs_hidden_dims, config.obs_embed_dim)

        dims = (action_dim, *config.down_dims)
        levels = list(zip(dims[:-1], dims[1:]))
        self.down = nn.ModuleList(
            nn.ModuleList(
                [
                    block(c_in, c_out),
                    block(c_out, c_out),
                    nn.Conv1d(c_out, c_out, 3, stride=2, padding=1) if i < len(levels) - 1 else nn.Identity(),
                ]
            )
            for i, (c_in, c_out) in enumerate(levels)
        )
        top = config.down_dims[-1]
        self.mid = nn.ModuleList([block(top, top), block(top, top)])
        self.up = nn.ModuleList(
            nn.ModuleList(
                [
                    block(2 * c_out, c_in),
                    block(c_in, c_in),
                    nn.ConvTranspose1d(c_in, c_in, 4, stride=2, padding=1),
                ]
            )
            for c_in, c_out in reversed(levels[1:])
        )
        first = config.down_dims[0]
        self.head = nn.Sequential(Conv1dBlock(first, first, k, groups), SameConv1d(first, action_dim, 1))
        # FiLM of every residual block from one Linear(Mish(cond)): the same function as one
        # Linear per block (their rows stacked), one matrix product per denoising step instead of 12
        self._film_sizes = [2 * b.out_channels for b in self._blocks()]
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, sum(self._film_sizes)))

    def _blocks(self) -> list[ConditionalResidualBlock1D]:
        """The residual blocks in the order :meth:`denoise` runs them."""
        return [
            m for level in (*self.down, self.mid, *self.up) for m in level if isinstance(m, ConditionalResidualBlock1D)
        ]

    def encode_obs(self, obs: torch.Tensor) -> torch.Tensor:
        """Normalized history ``obs`` (B, To, Do) -> embedding (B, obs_embed_dim); reused across denoising steps."""
        if obs.shape[1:] != (self.history_length, self.obs_dim):
            raise ValueError(
                f"observation of shape {tuple(obs.shape)}; the network reads (B, {self.history_length}, {self.obs_dim})"
            )
        return self.obs_encoder(obs)

    def denoise(self, sample: torch.Tensor, timestep: torch.Tensor | int, obs_embedding: torch.Tensor) -> torch.Tensor:
        """epsilon (B, Ta, Da) for the noisy ``sample`` (B, Ta, Da) at step ``timestep`` (B,) or scalar."""
        steps = torch.as_tensor(timestep, device=sample.device).reshape(-1).expand(sample.shape[0])
        cond = torch.cat([self.step_encoder(steps), obs_embedding], dim=-1)
        return self.denoise_conditioned(sample, self.film(cond))

    def conditioning(self, timesteps: torch.Tensor, obs_embedding: torch.Tensor) -> torch.Tensor:
        """The FiLM parameters (K, B, F) of every residual block for K ``timesteps`` (K,) at once.

        What :meth:`denoise` computes per call, precomputed once per action for a whole sampling
        chain: the FiLM layer is ``Linear(Mish([step embedding, obs embedding]))`` and Mish acts
        per element, so it splits into a step part (K, F), the same for every observation, and an
        observation part (B, F), the same for every step; one matrix product each instead of K
        over the concatenation. (The result equals :meth:`denoise`'s up to float rounding, ~1e-7.)
        """
        linear = self.film[1]
        step_dim = self.config.step_embed_dim
        step_part = F.linear(F.mish(self.step_encoder(timesteps.reshape(-1))), linear.weight[:, :step_dim], linear.bias)
        obs_part = F.linear(F.mish(obs_embedding), linear.weight[:, step_dim:])
        return step_part[:, None] + obs_part[None]

    def denoise_conditioned(self, sample: torch.Tensor, film: torch.Tensor) -> torch.Tensor:
        """epsilon (B, Ta, Da) for the noisy ``sample`` (B, Ta, Da) given one step's FiLM parameters
        ``film`` (B, F) (a row of :meth:`conditioning`)."""
        horizon = sample.shape[1]
        films = iter(film.split(self._film_sizes, dim=-1))
        x = F.pad(sample.transpose(1, 2), (0, max(0, self.config.min_length - horizon)))
        skips, halved = [], []
        for level, (first, second, downsample) in enumerate(self.down):
            x = second(first(x, next(films)), next(films))
            skips.append(x)
            if level < len(self.down) - 1:  # the last level has no downsampling
                halved.append(x.shape[-1] % 2 == 0)
                x = downsample(x) if halved[-1] else x
        for res in self.mid:
            x = res(x, next(films))
        for first, second, upsample in self.up:
            x = torch.cat([x, skips.pop()], dim=1)
            x = second(first(x, next(films)), next(films))
            x = upsample(x) if halved.pop() else x
        return self.head(x)[..., :horizon].transpose(1, 2)

    def forward(self, sample: torch.Tensor, timestep: torch.Tensor | int, obs: torch.Tensor) -> torch.Tensor:
        """epsilon (B, Ta, Da) for ``sample`` (B, Ta, Da), ``timestep`` (B,) and normalized ``obs`` (B, To, Do)."""
        return self.denoise(sample, timestep, self.encode_obs(obs))


def count_parameters(module: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)
