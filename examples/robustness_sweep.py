"""Robustness outside the training ranges: velocity-protocol success under perturbations the
domain randomization never draws (heavier payload, lower friction, weaker motors, actuation lag,
sensor noise), for several policies side by side.

    python examples/robustness_sweep.py                                   # dmloco-pretrained and dmloco
    python examples/robustness_sweep.py --policies dmloco-pretrained --episodes 10

Each level fixes one quantity (the others keep their training ranges) and runs the velocity
protocol (``--episodes`` per gait, seed ``--seed``). Writes ``examples/results/robustness.json``
and ``robustness.md``; a policy's cached level is reused unless ``--fresh``.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import torch

import dmloco_gym  # noqa: F401
from dmloco_algos.registry import load_policy
from dmloco_gym.evaluation import evaluate_velocity
from dmloco_gym.io import atomic_write_json, atomic_write_text
from dmloco_gym.randomization import DomainRandomization

TRAINING = DomainRandomization()
"""The training ranges (the env's default randomization)."""

LEVELS: dict[str, dict[str, tuple[float, float]]] = {
    "training ranges": {},
    "payload +5 kg": {"added_mass": (5.0, 5.0)},
    "payload +8 kg": {"added_mass": (8.0, 8.0)},
    "friction 0.3": {"friction": (0.3, 0.3)},
    "friction 0.2": {"friction": (0.2, 0.2)},
    "motors x0.75": {"motor_strength": (0.75, 0.75)},
    "motors x0.6": {"motor_strength": (0.6, 0.6)},
    "lag 20 ms": {"action_delay": (0.02, 0.02)},
    "lag 40 ms": {"action_delay": (0.04, 0.04)},
    "sensor noise x1": {"obs_noise": (1.0, 1.0)},
    "sensor noise x2": {"obs_noise": (2.0, 2.0)},
}
"""Sweep level -> the fields it fixes. Training: mass -1..3 kg, friction 0.5..1.25, motors x0.9..1.1,
no lag, no noise."""


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--policies", nargs="+", default=["dmloco-pretrained", "dmloco"], help="policy names or paths")
    parser.add_argument("--episodes", type=int, default=25, help="episodes per gait and level")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--levels", nargs="+", default=list(LEVELS), choices=list(LEVELS), metavar="LEVEL")
    parser.add_argument("--out", type=Path, default=Path("examples/results"))
    parser.add_argument("--fresh", action="store_true", help="ignore cached results")
    return parser.parse_args()


def evaluate_level(policy_name: str, level: str, episodes: int, seed: int) -> dict:
    """Velocity-protocol summary of one policy at one sweep level."""
    randomization = replace(TRAINING, **LEVELS[level])
    result = evaluate_velocity(
        load_policy(policy_name), episodes=episodes, seed=seed, env_options={"randomization": randomization}
    )
    total = result["total"]
    return {
        "success_rate": total["success_rate"],
        "tracking_mse": total["tracking_mse"],
        "episodes": total["episodes"],
        "falls": {gait: sum(r["falls"].values()) for gait, r in result["per_gait"].items()},
    }


def table(results: dict, policies: list[str], levels: list[str]) -> str:
    """Markdown: one row per level, success % (tracking MSE) per policy."""
    lines = [
        "| level | " + " | ".join(f"{p} success % (MSE)" for p in policies) + " |",
        "|---|" + "---|" * len(policies),
    ]
    for level in levels:
        cells = []
        for policy in policies:
            r = results.get(policy, {}).get(level)
            cells.append("" if r is None else f"{100 * r['success_rate']:.1f} ({r['tracking_mse']:.3f})")
        lines.append(f"| {level} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    args = parse_args()
    torch.set_num_threads(1)
    path = args.out / "robustness.json"
    results = {} if args.fresh or not path.exists() else json.loads(path.read_text())["results"]
    for policy in args.policies:
        for level in args.levels:
            if level in results.get(policy, {}):
                continue
            results.setdefault(policy, {})[level] = evaluate_level(policy, level, args.episodes, args.seed)
            print(policy, level, results[policy][level]["success_rate"], flush=True)
            payload = {"episodes_per_gait": args.episodes, "seed": args.seed, "levels": LEVELS, "results": results}
            atomic_write_json(path, payload)
    levels = "" if args.levels == list(LEVELS) else " --levels " + " ".join(f'"{level}"' for level in args.levels)
    markdown = (
        f"# Robustness outside the training ranges\n\n`python examples/robustness_sweep.py --episodes {args.episodes}"
        f" --seed {args.seed}{levels}`: velocity protocol, {args.episodes} episodes per gait and level, one quantity fixed per"
        " level, the others in their training ranges.\n\n" + table(results, args.policies, args.levels) + "\n"
    )
    atomic_write_text(args.out / "robustness.md", markdown)
    print(markdown)


if __name__ == "__main__":
    main()
