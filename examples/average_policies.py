"""Average the weights of diffusion-policy checkpoints of one run (a "model soup").

    python examples/average_policies.py runs/dmloco_stage5_candidate.pt runs/s6ext_it50.pt --out runs/soup_30_50.pt

Checkpoints of the same finetuning run share a starting point, so the element-wise mean of their
denoiser weights is usually a working policy between them. The output keeps the first checkpoint's
layout, normalizer, scheduler and metadata, is written in float32, and loads wherever a ``.pt``
policy does (``dmloco evaluate --policy runs/soup_30_50.pt``). Checkpoints with different
architectures or observation layouts are refused.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import torch

from dmloco_algos.diffusion.policy import DiffusionPolicy


def average_policies(paths: Sequence[str | Path]) -> DiffusionPolicy:
    """The first checkpoint of ``paths`` with its denoiser weights replaced by the mean over all of them."""
    if len(paths) < 2:
        raise ValueError(f"average at least two checkpoints, got {len(paths)}")
    policies = [DiffusionPolicy.load_checkpoint(path) for path in paths]
    first = policies[0]
    for path, policy in zip(paths[1:], policies[1:]):
        if policy.layout != first.layout or policy.network.config.to_dict() != first.network.config.to_dict():
            raise ValueError(f"{path} has another observation layout or network than {paths[0]}; cannot average")
    states = [policy.network.state_dict() for policy in policies]
    mean = {key: torch.stack([state[key].float() for state in states]).mean(dim=0) for key in states[0]}
    first.network.load_state_dict(mean)
    return first


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", help="diffusion-policy .pt files of one run")
    parser.add_argument("--out", type=Path, required=True, help="where to write the averaged .pt policy")
    args = parser.parse_args(argv)
    policy = average_policies(args.checkpoints)
    print(f"wrote {policy.save_checkpoint(args.out, metadata={**policy.metadata, 'averaged': args.checkpoints})}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
