"""Which velocity-protocol episodes a policy falls in: the command of every fall, per gait.

    python examples/velocity_falls.py --policy dmloco --seed 3 --json examples/results/velocity_falls/seed3.json

Runs the velocity protocol (the episodes of ``dmloco evaluate --episodes 100 --seed S``) and records,
for each episode that ended in a fall, its ``(vx, vy, wz)`` command and the fall time. It prints a
Markdown table and writes the JSON. Use a seed that no reported figure uses: this is for finding
where a policy fails, not for scoring it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dmloco_algos.registry import load_policy
from dmloco_gym import registration
from dmloco_gym.evaluation import GAITS, episode_seed, fall_times, gait_index, rollout
from dmloco_gym.io import atomic_write_text


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--policy", default="dmloco", help="policy name or .pt path")
    parser.add_argument("--seed", type=int, default=3, help="protocol seed (not a reported one)")
    parser.add_argument("--episodes", type=int, default=100, help="episodes per gait")
    parser.add_argument("--gaits", nargs="+", default=list(GAITS), choices=GAITS, help="gaits to run (default: all)")
    parser.add_argument("--json", type=Path, default=None, help="write the falls here")
    return parser.parse_args()


def gait_falls(policy: Any, gait: str, episodes: int, seed: int) -> dict[str, Any]:
    """The commands and fall times of one gait's fallen episodes, and the mean |command| of the others."""
    records = rollout(policy, registration.env_id(gait), episodes, episode_seed(seed, gait_index(gait)))
    command, fell = records.command[0], records.terminated
    return {
        "episodes": int(fell.size),
        "commands": command[fell].round(3).tolist(),
        "fall_times_s": fall_times(records).round(2).tolist(),
        "mean_abs_command_not_fallen": np.abs(command[~fell]).mean(axis=0).round(3).tolist(),
    }


def markdown(falls: dict[str, dict[str, Any]]) -> str:
    lines = ["| gait | falls | command (vx, vy, wz) @ fall time |", "|---|---|---|"]
    for gait, row in falls.items():
        cells = "; ".join(
            f"({vx:+.2f}, {vy:+.2f}, {wz:+.2f}) @ {t:.2f} s"
            for (vx, vy, wz), t in zip(row["commands"], row["fall_times_s"])
        )
        lines.append(f"| {gait} | {len(row['commands'])} / {row['episodes']} | {cells or '—'} |")
    return "\n".join(lines)


def main() -> None:
    args = parse_args()
    torch.set_num_threads(1)
    policy = load_policy(args.policy)
    falls = {gait: gait_falls(policy, gait, args.episodes, args.seed) for gait in args.gaits}
    print(markdown(falls))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(args.json, json.dumps({"policy": args.policy, "seed": args.seed, "falls": falls}, indent=1))


if __name__ == "__main__":
    main()
