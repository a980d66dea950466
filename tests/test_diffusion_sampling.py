"""The DDIM chain of ``dmloco_algos.diffusion.sampling`` against diffusers and against the Gaussian density."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.stats import norm

from dmloco_algos.diffusion.policy import SamplerConfig, make_noise_scheduler, make_sampling_scheduler
from dmloco_algos.diffusion.sampling import DDIMGrid, chain_log_prob, sample_chain, step_mean_std


def _toy_denoiser():
    weight = torch.randn(12, 12, generator=torch.Generator().manual_seed(1)) * 0.3
    return lambda k, x: torch.tanh(x @ weight + 0.1 * k)


def _scheduler(eta: float = 0.0):
    return make_sampling_scheduler(make_noise_scheduler(100), SamplerConfig("ddim", 5, eta))


def test_grid_is_the_ddim5_timesteps():
    grid = DDIMGrid.from_scheduler(_scheduler())
    assert grid.timesteps.tolist() == [80, 60, 40, 20, 0]
    assert float(grid.alpha_prod_prev[-1]) == 1.0 and grid.clip_sample == 1.0


def test_eta0_chain_is_bit_identical_to_diffusers():
    scheduler, denoise = _scheduler(), _toy_denoiser()
    noise = torch.randn(8, 1, 12, generator=torch.Generator().manual_seed(0))
    sample = noise
    for k, t in enumerate(scheduler.timesteps):
        sample = scheduler.step(denoise(k, sample), t, sample, eta=0.0).prev_sample
    chain = sample_chain(denoise, noise, DDIMGrid.from_scheduler(scheduler))
    assert chain.latents.shape == (8, 6, 1, 12)
    assert torch.equal(chain.latents[:, 0], noise)
    assert torch.equal(chain.action, sample)


def test_eta1_step_mean_and_std_match_diffusers():
    scheduler, denoise = _scheduler(1.0), _toy_denoiser()
    grid = DDIMGrid.from_scheduler(scheduler)
    x = torch.randn(4, 1, 12, generator=torch.Generator().manual_seed(2))
    for k, t in enumerate(scheduler.timesteps):
        epsilon = denoise(k, x)
        without = scheduler.step(epsilon, t, x, eta=1.0, variance_noise=torch.zeros_like(x)).prev_sample
        with_one = scheduler.step(epsilon, t, x, eta=1.0, variance_noise=torch.ones_like(x)).prev_sample
        mean, std = step_mean_std(grid, k, x, epsilon, 1.0)
        assert torch.equal(mean, without)
        torch.testing.assert_close((with_one - without), std.expand_as(x))
    assert float(std.max()) == 0.0  # the last step is deterministic: DPPO floors it


def test_log_prob_equals_an_independent_gaussian_density():
    """Recompute every quantity in numpy float64 from the schedule's alphas and score with scipy."""
    scheduler = _scheduler(1.0)
    grid = DDIMGrid.from_scheduler(scheduler)
    alphas = scheduler.alphas_cumprod.double().numpy()
    rng = np.random.default_rng(3)
    x = rng.normal(size=(6, 1, 12))
    eps = rng.normal(size=(6, 1, 12))
    nxt = rng.normal(size=(6, 1, 12)) * 0.5
    k = np.array([0, 1, 2, 3, 4, 2])
    min_std = 0.1
    expected = []
    for row in range(6):
        t = int(grid.timesteps[k[row]])
        a_t, a_prev = alphas[t], (alphas[t - 20] if t >= 20 else 1.0)
        clean = np.clip((x[row] - np.sqrt(1 - a_t) * eps[row]) / np.sqrt(a_t), -1, 1)
        sigma = np.sqrt((1 - a_prev) / (1 - a_t) * (1 - a_t / a_prev))
        mean = np.sqrt(a_prev) * clean + np.sqrt(1 - a_prev - sigma**2) * eps[row]
        density = norm.logpdf(nxt[row], loc=mean, scale=max(sigma, min_std))
        expected.append(np.clip(density, -5, 2).mean())
    as_t = lambda a: torch.as_tensor(a, dtype=torch.float32)  # noqa: E731
    got = chain_log_prob(grid, torch.as_tensor(k), as_t(x), as_t(nxt), as_t(eps), eta=1.0, min_std=min_std)
    np.testing.assert_allclose(got.numpy(), expected, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("floor", [0.04, 0.2])
def test_sampling_floors_the_last_steps_std_and_clamps_the_action(floor):
    grid = DDIMGrid.from_scheduler(_scheduler(1.0))
    small = lambda k, x: 0.1 * x  # noqa: E731
    noise = torch.randn(4096, 1, 12, generator=torch.Generator().manual_seed(4))
    chain = sample_chain(small, noise, grid, 1.0, floor, 3.0, 1.0, torch.Generator().manual_seed(0))
    before = chain.latents[:, -2]
    mean, std = step_mean_std(grid, grid.num_steps - 1, before, small(4, before), 1.0)
    assert float(std.max()) == 0.0
    drawn = (chain.action - mean)[mean.abs() < 0.5]  # away from the action clamp
    assert float(drawn.std()) == pytest.approx(floor, rel=0.05)
    assert float(drawn.abs().max()) <= 3.0 * floor + 1e-6  # noise clamped to 3 sigma
    assert float(chain.action.abs().max()) <= 1.0
