"""Actions per second of the diffusion policy: deterministic DDIM-5 ``predict`` on one observation.

    python examples/bench_policy.py [--checkpoint PATH] [--calls 100] [--repeats 5]

Eager PyTorch, float32, one CPU thread (``torch.set_num_threads(1)``), the full-size network
(~5 M parameters, history length 30, action horizon 1), one (30, 42) + (30, 7) history per call
through SB3's ``policy.predict(obs, deterministic=True)``, so the figure includes the observation
conversion, the encoder and five UNet evaluations. Without a checkpoint a freshly initialised
network of the same size is timed (the weights do not change the work). The issue's target is
at least 100 actions/s (the control rate is 50 Hz).
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import torch

from dmloco_algos.diffusion import PRETRAINED_PATH, DiffusionPolicy, ObservationLayout, SamplerConfig, count_parameters
from dmloco_algos.diffusion.experiments import machine, parse_args, time_per_action

TARGET_ACTIONS_PER_S = 100.0


@dataclass
class Args:
    checkpoint: str = str(PRETRAINED_PATH)
    """policy to time; when the file does not exist, a fresh full-size network"""
    calls: int = 100
    """predict calls per timing window"""
    repeats: int = 5
    """timing windows; the fastest window's median call is reported (the machine's speed varies)"""
    sampler: str = "ddim"
    """ddim or ddpm"""
    steps: int = 5
    """denoising steps"""
    json: str = "examples/results/bench_policy.json"
    """where to write the figures"""


def main() -> None:
    args = parse_args(Args, __doc__)
    torch.set_num_threads(1)
    path = Path(args.checkpoint)
    policy = (
        DiffusionPolicy.load_checkpoint(path) if path.exists() else DiffusionPolicy.build(ObservationLayout()).eval()
    )
    policy.set_sampler(SamplerConfig(args.sampler, args.steps, 0.0))
    timing = time_per_action(policy, args.calls, args.repeats)
    result = {
        "actions_per_s": round(1.0 / timing["best_s"], 1),
        "actions_per_s_median": round(1.0 / timing["median_s"], 1),
        "ms_per_action": round(1000 * timing["best_s"], 2),
        "ms_per_action_median": round(1000 * timing["median_s"], 2),
        "target_actions_per_s": TARGET_ACTIONS_PER_S,
        "meets_target": 1.0 / timing["best_s"] >= TARGET_ACTIONS_PER_S,
        "sampler": f"{args.sampler.upper()}-{args.steps}",
        "parameters": count_parameters(policy.network),
        "weights": str(path) if path.exists() else "fresh full-size network",
        "torch_threads": timing["torch_threads"],
        "machine": machine(),
        "load_average_1min": round(os.getloadavg()[0], 2),  # other processes on the machine while timing
        "args": asdict(args),
    }
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
