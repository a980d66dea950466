"""The exported computation: raw observation history in, the action to execute out, one graph.

:class:`DeterministicChain` is what every backend exports (Diffusion Policy's shape letters: B
batch, To history, Ds / Dg state / goal frame size, Ta action horizon, Da action size)::

    state (B, To, Ds), goal (B, To, Dg)          raw, as the env gives them
      -> normalize, concatenate -> obs encoder (once per action)
      -> FiLM conditioning of all K steps at once (the step part is a constant of the grid)
      -> x_K = the policy's fixed seeded noise (1, Ta, Da), shared by every row
      -> K unrolled DDIM steps, eta = 0: epsilon = UNet(x_k, FiLM_k); x_{k-1} = DDIM(x_k, epsilon)
      -> unnormalize, clip to the action space   -> action (B, Ta, Da)

It is the eager policy's own network and DDIM step (:meth:`ConditionalUnet1D.conditioning`,
:meth:`ConditionalUnet1D.denoise_conditioned`, :func:`~dmloco_algos.diffusion.sampling.step_mean_std`),
not a re-implementation; the eager policy computes FiLM in every step (DPPO's arithmetic), this
graph once per action, so deterministic ``DiffusionPolicy.predict_action`` and this module agree
to float rounding (~1e-7). Tracing it with the weights frozen bakes the grid's timesteps, the scheduler
constants, the step half of the FiLM layer and the initial noise into the graph as constants.

The networks per denoising step are the policy's: a :class:`DiffusionPolicy` holds one network
for every step (DPPO's export refuses a run with some steps left frozen), so an artifact of a
DPPO-finetuned policy runs the networks its evaluation runs.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from dmloco_algos.diffusion.network import ConditionalResidualBlock1D, ConditionalUnet1D, Conv1dBlock, SameConv1d
from dmloco_algos.diffusion.policy import DiffusionPolicy
from dmloco_algos.diffusion.sampling import DDIMGrid, step_mean_std

__all__ = ["DeterministicChain", "FlatChain", "ddim_grid_of", "export_graph", "fixed_noise"]


def ddim_grid_of(policy: DiffusionPolicy) -> DDIMGrid:
    """The policy's DDIM grid; an error naming the sampler when it does not sample with deterministic DDIM."""
    sampler = policy.sampler
    if sampler.sampler != "ddim" or sampler.eta != 0.0:
        raise ValueError(
            f"only deterministic DDIM (eta = 0) exports to one graph; the policy samples with {sampler.sampler} "
            f"eta={sampler.eta}: call policy.set_sampler('ddim', {sampler.num_inference_steps}, eta=0.0) first"
        )
    return DDIMGrid.from_scheduler(policy.sampling_scheduler)


def fixed_noise(policy: DiffusionPolicy) -> torch.Tensor:
    """x_K (1, Ta, Da): the draw deterministic ``predict_action`` starts every row from (seeded ``noise_seed``)."""
    generator = torch.Generator(device="cpu").manual_seed(policy.sampler.noise_seed)
    return policy.initial_noise(1, generator, shared=True).detach().cpu().clone()


class DeterministicChain(nn.Module):
    """Deterministic DDIM sampling of ``policy`` as one module: raw (state, goal) histories -> actions.

    :param policy: a diffusion policy sampling with DDIM, eta = 0 (its weights are shared, not copied).
    """

    def __init__(self, policy: DiffusionPolicy) -> None:
        super().__init__()
        self.grid = ddim_grid_of(policy)
        self.network = policy.network
        self.normalizer = policy.normalizer
        self.register_buffer("timesteps", self.grid.timesteps.clone())
        self.register_buffer("noise", fixed_noise(policy))
        self.register_buffer("low", torch.as_tensor(policy.action_space.low, dtype=torch.float32))
        self.register_buffer("high", torch.as_tensor(policy.action_space.high, dtype=torch.float32))

    def forward(self, state: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """``state`` (B, To, Ds), ``goal`` (B, To, Dg) raw -> action (B, Ta, Da), clipped to the action space."""
        embedding = self.network.encode_obs(self.normalizer.normalize_obs(state, goal))
        films = self.network.conditioning(self.timesteps, embedding)
        x = self.noise.expand(state.shape[0], -1, -1)
        for k in range(self.grid.num_steps):
            epsilon = self.network.denoise_conditioned(x, films[k])
            x, _ = step_mean_std(self.grid, k, x, epsilon, eta=0.0)
        return torch.clamp(self.normalizer.action.unnormalize(x), self.low, self.high)


class FlatChain(nn.Module):
    """:class:`DeterministicChain` for Ta = 1 written as matrix products on (B, C) rows: the graph ONNX Runtime runs fastest.

    At Ta = 1 the UNet runs on length-1 sequences: every convolution is its centre tap (a matrix
    product), no resampling happens, and GroupNorm normalizes groups of channels. This module
    computes exactly that with the fewest graph nodes, because at batch 1 ONNX Runtime's time goes
    to dispatching nodes (about 1 us each) more than to arithmetic:

    * (B, C) rows throughout, no (B, C, 1) reshapes around every product;
    * the observation normalizer folded into the encoder's first matrix (one product for both);
    * GroupNorm as LayerNormalization on (B, G, C / G) plus the per-channel affine;
    * every DDIM step's scheduler constants as Python floats; the last step's unnormalization
      and clip fused into it.

    It reads the same weights as the policy and is checked against it like every export (the
    max |delta action| is ~1e-6: float reassociation only).
    """

    def __init__(self, policy: DiffusionPolicy) -> None:
        super().__init__()
        chain = DeterministicChain(policy)
        network, layout = policy.network, policy.layout
        if not _is_flat(policy):
            raise ValueError(
                f"FlatChain needs the 1-D UNet at Ta = 1 without padding (got {type(network).__name__}, "
                f"Ta={layout.action_horizon}): use DeterministicChain"
            )
        self.network = network
        self.grid = chain.grid
        self.register_buffer("noise", chain.noise[:, 0].clone())
        with torch.no_grad():
            self.register_buffer("step_film", _step_film(network, chain.timesteps))
            weight, bias = _folded_input_layer(policy)
        self.frame_size = int(weight.shape[1])  # To * Do
        self.coefficients = [(float(a), float(b)) for a, b in zip(self.grid.alpha_prod, self.grid.alpha_prod_prev)]
        self.film_halves = [size // 2 for size in network._film_sizes for _ in range(2)]  # [scale, bias] per block
        self.register_buffer("input_weight", weight)
        self.register_buffer("input_bias", bias)
        self.register_buffer("action_spread", policy.normalizer.action.spread.detach().clone())
        self.register_buffer("action_center", policy.normalizer.action.center.detach().clone())
        self.register_buffer("low", chain.low)
        self.register_buffer("high", chain.high)

    def forward(self, state: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """``state`` (B, To, Ds), ``goal`` (B, To, Dg) raw -> action (B, 1, Da), clipped to the action space."""
        network = self.network
        frames = torch.cat([state, goal], dim=-1).reshape(-1, self.frame_size)
        hidden = F.linear(frames, self.input_weight, self.input_bias)
        for layer in list(network.obs_encoder.mlp)[1:]:
            hidden = layer(hidden)
        obs_film = F.linear(F.mish(hidden), network.film[1].weight[:, network.config.step_embed_dim :])
        x = self.noise.expand(state.shape[0], -1)
        steps = self.grid.num_steps
        for k in range(steps):
            films = (obs_film + self.step_film[k]).split(self.film_halves, dim=-1)  # one Split node per step
            epsilon = _flat_unet(network, x, iter(zip(films[0::2], films[1::2])))
            a_t, a_prev = self.coefficients[k]
            clean = (x - (1 - a_t) ** 0.5 * epsilon) * (1 / a_t**0.5)
            if self.grid.clip_sample is not None:
                clean = torch.clamp(clean, -self.grid.clip_sample, self.grid.clip_sample)
            x = clean if a_prev == 1.0 else a_prev**0.5 * clean + (1 - a_prev) ** 0.5 * epsilon
        action = x * self.action_spread + self.action_center
        return torch.clamp(action, self.low, self.high).unsqueeze(1)


def _step_film(network: nn.Module, timesteps: torch.Tensor) -> torch.Tensor:
    """The step half of every FiLM layer plus its bias, (K, F): a constant of the grid."""
    linear = network.film[1]
    step_dim = network.config.step_embed_dim
    return F.linear(F.mish(network.step_encoder(timesteps)), linear.weight[:, :step_dim], linear.bias)


def _folded_input_layer(policy: DiffusionPolicy) -> tuple[torch.Tensor, torch.Tensor]:
    """The encoder's first Linear with the observation normalizer folded in: W' = W / spread, b' = b - W' center."""
    normalizer, first = policy.normalizer, policy.network.obs_encoder.mlp[0]
    history = policy.layout.history_length
    center = torch.cat([normalizer.state.center, normalizer.goal.center]).repeat(history)
    spread = torch.cat([normalizer.state.spread, normalizer.goal.spread]).repeat(history)
    weight = first.weight / spread
    return weight.clone(), (first.bias - weight @ center).clone()


def _flat_conv(conv: SameConv1d, x: torch.Tensor) -> torch.Tensor:
    centre = conv.weight[..., conv.padding[0]]
    return F.linear(x, centre, conv.bias)


def _flat_block(block: Conv1dBlock, x: torch.Tensor) -> torch.Tensor:
    """Conv (centre tap) -> GroupNorm -> Mish on (B, C) rows."""
    h = _flat_conv(block.conv, x)
    norm = block.norm
    groups = norm.num_groups
    size = norm.num_channels // groups  # Python ints: constant reshapes in the graph
    h = F.layer_norm(h.reshape(-1, groups, size), (size,), eps=norm.eps).reshape(-1, groups * size)
    return F.mish(h * norm.weight + norm.bias)


def _flat_residual(
    block: ConditionalResidualBlock1D, x: torch.Tensor, film: tuple[torch.Tensor, torch.Tensor]
) -> torch.Tensor:
    scale, bias = film
    h = _flat_block(block.second, torch.addcmul(bias, scale, _flat_block(block.first, x)))
    return h + (x if isinstance(block.residual, nn.Identity) else _flat_conv(block.residual, x))


def _flat_unet(network: nn.Module, x: torch.Tensor, films) -> torch.Tensor:
    """epsilon (B, Da) for ``x`` (B, Da): the UNet of :meth:`ConditionalUnet1D.denoise_conditioned` at length 1."""
    skips = []
    for first, second, _ in network.down:
        x = _flat_residual(second, _flat_residual(first, x, next(films)), next(films))
        skips.append(x)
    for block in network.mid:
        x = _flat_residual(block, x, next(films))
    for first, second, _ in network.up:
        x = torch.cat([x, skips.pop()], dim=1)
        x = _flat_residual(second, _flat_residual(first, x, next(films)), next(films))
    head, out = network.head
    return _flat_conv(out, _flat_block(head, x))


def export_graph(policy: DiffusionPolicy) -> nn.Module:
    """The graph to export: :class:`FlatChain` where it applies (the 1-D UNet at Ta = 1), :class:`DeterministicChain`
    otherwise (any denoiser with ``encode_obs`` / ``conditioning`` / ``denoise_conditioned``, e.g. the transformer)."""
    if _is_flat(policy):
        return FlatChain(policy).eval()
    return DeterministicChain(policy).eval()


def _is_flat(policy: DiffusionPolicy) -> bool:
    network = policy.network
    return (
        isinstance(network, ConditionalUnet1D) and policy.layout.action_horizon == 1 and network.config.min_length == 1
    )
