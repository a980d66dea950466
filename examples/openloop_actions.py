"""How closely a diffusion policy reproduces the dataset's actions open-loop, per step of its chunk.

    python examples/openloop_actions.py --policy dmloco_algos/assets/diffuseloco.pt

Draws ``--windows`` training windows (seeded) of ``--dataset``, samples the policy's chunk for each with
its samplers (DDPM-10, DDPM-100, DDIM-10; fresh seeded noise) and prints the action MSE per chunk step
(env units) beside the actions' variance. Also checks that the network's ``forward`` and the sampling
path's ``denoise`` agree, and prints the denoising loss on those windows.
"""

from __future__ import annotations

import argparse

import torch

from dmloco_algos.diffusion.config import SamplerConfig
from dmloco_algos.diffusion.data import HistoryWindows, load_episodes
from dmloco_algos.diffusion.policy import DiffusionPolicy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--policy", default="dmloco_algos/assets/diffuseloco.pt", help="a diffusion .pt checkpoint")
    parser.add_argument("--dataset", default="dmloco/aliengo-multigait-expert-v0", help="Minari dataset id")
    parser.add_argument("--episodes", type=int, default=20, help="episodes the windows come from")
    parser.add_argument("--windows", type=int, default=64, help="windows drawn")
    args = parser.parse_args()
    torch.set_num_threads(1)
    policy = DiffusionPolicy.load_checkpoint(args.policy).eval()
    layout = policy.layout
    windows = HistoryWindows(load_episodes(args.dataset)[: args.episodes], layout.history_length, layout.action_horizon)
    generator = torch.Generator().manual_seed(0)
    batch = windows.sample(args.windows, generator)
    with torch.no_grad():
        obs = policy.normalizer.normalize_obs(batch["state"], batch["goal"])
        action = policy.normalizer.action.normalize(batch["action"])
        noise = torch.randn(action.shape, generator=generator)
        steps = torch.randint(policy.noise_scheduler.config.num_train_timesteps, (len(action),), generator=generator)
        noisy = policy.noise_scheduler.add_noise(action, noise, steps)
        predicted = policy.network(noisy, steps, obs)
        embedding = policy.network.encode_obs(obs)
        chained = torch.cat(
            [policy.network.denoise(noisy[i : i + 1], steps[i], embedding[i : i + 1]) for i in range(len(action))]
        )
        print(f"forward vs denoise, max difference: {(predicted - chained).abs().max().item():.2e}")
        print(f"denoising loss (epsilon MSE): {torch.nn.functional.mse_loss(predicted, noise).item():.4f}")
        for sampler in (
            SamplerConfig("ddpm", 10, 0.0),
            SamplerConfig("ddpm", 100, 0.0),
            SamplerConfig("ddim", 10, 0.0),
        ):
            policy.set_sampler(sampler)
            chunk = policy.predict_action(batch, False, torch.Generator().manual_seed(1))["action"]
            error = ((chunk - batch["action"]) ** 2).mean(dim=(0, 2))
            print(
                f"{sampler.sampler}-{sampler.num_inference_steps}: action MSE per chunk step {error.numpy().round(4).tolist()}"
            )
        print(f"action variance: {batch['action'].var(0).mean().item():.4f}")


if __name__ == "__main__":
    main()
