"""The DDIM denoising chain, step by step: every latent, and each step's Gaussian mean and std.

This is the seam between inference and DPPO. DDIM inference (eta = 0) and DPPO's rollouts
(eta = 1, noise floored) both run :func:`sample_chain`; DPPO's log-probabilities come from
:func:`chain_log_prob` on the same grid and the same step formula, so evaluation and
finetuning cannot drift apart.

Shapes: B batch, K denoising steps, Ta action horizon, Da action size. Latents live in the
normalized action space ([-1, 1] spans the data's range).

One DDIM step from x_k at training timestep t to t' = t - T/K (Song et al. 2021, eq. 12 and 16),
with epsilon-prediction and the clean-sample prediction clipped to +-1, is Gaussian:

    x0 = clip((x_k - sqrt(1 - a_t) eps) / sqrt(a_t))
    std = eta * sqrt((1 - a_t') / (1 - a_t) * (1 - a_t / a_t'))
    mean = sqrt(a_t') x0 + sqrt(1 - a_t' - std^2) eps
    x_{k-1} ~ N(mean, std^2)

with a_t the cumulative product of the schedule's alphas (a_t' = 1 past the last step). The
arithmetic follows ``diffusers.DDIMScheduler.step`` operation for operation, so eta = 0 gives
bit-identical samples.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch
from diffusers import DDIMScheduler

Denoiser = Callable[[int, torch.Tensor], torch.Tensor]
"""``denoiser(k, x_k) -> epsilon``: the noise prediction at grid index ``k`` (0 = the noisiest
step) for latents ``x_k`` (B, Ta, Da). The index lets DPPO pick a frozen or a finetuned network
per step; the conditioning is bound in the closure."""

LOG_PROB_CLAMP: tuple[float, float] = (-5.0, 2.0)
"""DPPO clamps each step's per-dimension log-probability to this range."""


@dataclass(frozen=True)
class DDIMGrid:
    """The timesteps of a DDIM sampler and their cumulative alphas, noisiest first.

    :param timesteps: (K,) training timesteps (DDIM-5 on 100: 80, 60, 40, 20, 0).
    :param alpha_prod: (K,) a_t at each step.
    :param alpha_prod_prev: (K,) a_t' of the step it goes to (1 past the end).
    :param clip_sample: the clean-sample prediction is clipped to +-this (``None``: no clip).
    """

    timesteps: torch.Tensor
    alpha_prod: torch.Tensor
    alpha_prod_prev: torch.Tensor
    clip_sample: float | None = 1.0

    @classmethod
    def from_scheduler(cls, scheduler: DDIMScheduler) -> DDIMGrid:
        """The grid of a diffusers ``DDIMScheduler`` whose timesteps are set (``set_timesteps(K)``)."""
        if scheduler.num_inference_steps is None:
            raise ValueError("the DDIM scheduler has no timesteps yet: call set_timesteps(K) first")
        config = scheduler.config
        if config.prediction_type != "epsilon" or config.thresholding:
            raise ValueError(
                f"the DDIM chain supports epsilon prediction without thresholding, got "
                f"prediction_type={config.prediction_type!r}, thresholding={config.thresholding}"
            )
        stride = config.num_train_timesteps // scheduler.num_inference_steps
        alpha_prod, alpha_prod_prev = [], []
        for t in scheduler.timesteps.tolist():
            alpha_prod.append(scheduler.alphas_cumprod[t])
            previous = t - stride
            alpha_prod_prev.append(
                scheduler.alphas_cumprod[previous] if previous >= 0 else torch.as_tensor(scheduler.final_alpha_cumprod)
            )
        return cls(
            timesteps=scheduler.timesteps.clone(),
            alpha_prod=torch.stack(alpha_prod),
            alpha_prod_prev=torch.stack(alpha_prod_prev),
            clip_sample=float(config.clip_sample_range) if config.clip_sample else None,
        )

    @property
    def num_steps(self) -> int:
        """K, the number of denoising steps."""
        return int(self.timesteps.numel())

    def coefficients(self, k: torch.Tensor | int, rows: int) -> tuple[torch.Tensor, torch.Tensor]:
        """a_t and a_t' of grid index ``k`` (an int or (B,)), shaped (B, 1, 1) for ``rows`` rows."""
        index = torch.as_tensor(k).reshape(-1).expand(rows)
        return self.alpha_prod[index].view(-1, 1, 1), self.alpha_prod_prev[index].view(-1, 1, 1)


def step_mean_std(
    grid: DDIMGrid, k: torch.Tensor | int, sample: torch.Tensor, epsilon: torch.Tensor, eta: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean (B, Ta, Da) and std (B, 1, 1) of the next latent given x_k = ``sample`` (B, Ta, Da).

    :param k: grid index of the step, an int or (B,) (rows may come from different steps).
    ``eta = 0`` gives std 0 and the deterministic DDIM update; the std is not floored here
    (see :func:`sample_chain` and :func:`chain_log_prob`).
    """
    a_t, a_prev = grid.coefficients(k, sample.shape[0])
    beta_t = 1 - a_t
    clean = (sample - beta_t ** (0.5) * epsilon) / a_t ** (0.5)
    if grid.clip_sample is not None:
        clean = clean.clamp(-grid.clip_sample, grid.clip_sample)
    variance = ((1 - a_prev) / beta_t) * (1 - a_t / a_prev)
    std = eta * variance ** (0.5)
    direction = (1 - a_prev - std**2) ** (0.5) * epsilon
    return a_prev ** (0.5) * clean + direction, std


@dataclass(frozen=True)
class DenoisingChain:
    """Every latent of one sampling run.

    :param latents: (B, K + 1, Ta, Da): x_K (the initial noise) first, the clean sample last.
    """

    latents: torch.Tensor

    @property
    def action(self) -> torch.Tensor:
        """The clean sample x_0, (B, Ta, Da), normalized."""
        return self.latents[:, -1]


def sample_chain(
    denoiser: Denoiser,
    noise: torch.Tensor,
    grid: DDIMGrid,
    eta: float = 0.0,
    min_std: float = 0.0,
    noise_clip: float | None = None,
    final_clip: float | None = None,
    generator: torch.Generator | None = None,
) -> DenoisingChain:
    """Run the K denoising steps from ``noise`` (B, Ta, Da), keeping every latent.

    :param denoiser: epsilon at grid index k (see :data:`Denoiser`).
    :param eta: DDIM noise level: 0 is deterministic (inference), 1 finetuning.
    :param min_std: floor of each step's std when noise is injected (DPPO's ``min_sampling_std``);
        with ``eta = 0`` and ``min_std = 0`` no noise is drawn at all.
    :param noise_clip: the standard-normal draws are clamped to +-this (DPPO: 3).
    :param final_clip: the last latent (the action) is clamped to +-this (DPPO: 1).
    :param generator: source of the injected noise.
    """
    latents = [noise]
    x = noise
    for k in range(grid.num_steps):
        mean, std = step_mean_std(grid, k, x, denoiser(k, x), eta)
        std = torch.clamp(std, min=min_std)
        if bool((std > 0.0).any()):
            draw = torch.randn(mean.shape, generator=generator, dtype=mean.dtype, device=mean.device)
            if noise_clip is not None:
                draw = draw.clamp(-noise_clip, noise_clip)
            x = mean + std * draw
        else:
            x = mean
        if final_clip is not None and k == grid.num_steps - 1:
            x = x.clamp(-final_clip, final_clip)
        latents.append(x)
    return DenoisingChain(torch.stack(latents, dim=1))


def gaussian_log_prob(x: torch.Tensor, mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    """Elementwise log N(x; mean, std^2)."""
    return -((x - mean) ** 2) / (2 * std**2) - torch.log(std) - 0.5 * math.log(2 * math.pi)


def chain_log_prob(
    grid: DDIMGrid,
    k: torch.Tensor | int,
    sample: torch.Tensor,
    next_sample: torch.Tensor,
    epsilon: torch.Tensor,
    eta: float,
    min_std: float,
    clamp: tuple[float, float] = LOG_PROB_CLAMP,
) -> torch.Tensor:
    """DPPO's log-probability of one denoising transition from x_k to the latent drawn from it, per row.

    :param k: grid index of the step, an int or (B,).
    :param sample: x_k (B, Ta, Da); ``next_sample``: the latent the rollout drew from it.
    :param epsilon: the network's noise prediction at (x_k, k).
    :param min_std: floor of the step's std (DPPO's ``min_logprob_std``, 0.1).
    :return: (B,): the log-density clamped to ``clamp`` per dimension, averaged over Ta x Da.
    """
    mean, std = step_mean_std(grid, k, sample, epsilon, eta)
    log_prob = gaussian_log_prob(next_sample, mean, torch.clamp(std, min=min_std))
    return log_prob.clamp(*clamp).mean(dim=(1, 2))
