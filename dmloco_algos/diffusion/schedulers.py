"""The diffusers schedulers of the diffusion policy: the training one and the sampling one built on its betas.

* training: ``DDPMScheduler``, 100 steps, ``squaredcos_cap_v2``, epsilon prediction, clean sample
  clipped to [-1, 1] (the normalized action range);
* sampling: DDIM or DDPM from the same config, its timesteps set for a :class:`SamplerConfig`
  (DDIM 5: timesteps 80, 60, 40, 20, 0).

A policy stores the training scheduler's public config (:func:`scheduler_config`), a plain dict
that a checkpoint and ``DiffusionPolicy(noise_scheduler_config=...)`` rebuild it from.
"""

from __future__ import annotations

from typing import Any

from diffusers import DDIMScheduler, DDPMScheduler

from dmloco_algos.diffusion.config import SamplerConfig

__all__ = ["make_noise_scheduler", "make_sampling_scheduler", "scheduler_config"]


def make_noise_scheduler(num_train_timesteps: int = 100, beta_schedule: str = "squaredcos_cap_v2") -> DDPMScheduler:
    """The training scheduler: epsilon prediction, clean sample clipped to [-1, 1] (the action range)."""
    return DDPMScheduler(
        num_train_timesteps=num_train_timesteps,
        beta_schedule=beta_schedule,
        prediction_type="epsilon",
        clip_sample=True,
    )


def scheduler_config(scheduler: DDPMScheduler) -> dict[str, Any]:
    """A scheduler's public config (what a checkpoint stores to rebuild it)."""
    return {key: value for key, value in dict(scheduler.config).items() if not key.startswith("_")}


def make_sampling_scheduler(noise_scheduler: DDPMScheduler, sampler: SamplerConfig) -> DDIMScheduler | DDPMScheduler:
    """A DDIM or DDPM scheduler on the training betas, with its timesteps set for ``sampler``."""
    cls = DDIMScheduler if sampler.sampler == "ddim" else DDPMScheduler
    scheduler = cls.from_config(scheduler_config(noise_scheduler))
    total = noise_scheduler.config.num_train_timesteps
    if sampler.num_inference_steps > total:
        raise ValueError(f"num_inference_steps={sampler.num_inference_steps} exceeds the {total} training timesteps")
    scheduler.set_timesteps(sampler.num_inference_steps)
    return scheduler
