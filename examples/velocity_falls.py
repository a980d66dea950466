"""Which velocity-protocol episodes a policy falls in: the command of every fall, per gait.

    python examples/velocity_falls.py --policy dmloco --seed 3 --json examples/results/velocity_falls/seed3.json

Runs the velocity protocol (the episodes of ``dmloco evaluate --episodes 100 --seed S``) and records,
for each episode that ended in a fall, its ``(vx, vy, wz)`` command and the fall time. It prints a
Markdown table and writes the JSON. Use a seed that no reported figure uses: this is for finding
where a policy fails, not for scoring it.

``--nominal friction added_mass`` fixes those domain-randomization ranges at the nominal robot's
values (``--nominal all``: every range) on the same episodes: a fixed range still takes its draw,
so the commands and the other ranges' values do not change. It tells which randomized quantity
the falls need.

``--language`` runs DMLoco-lang's episodes instead (those of ``dmloco evaluate --policy dmloco-lang
--task language --episodes 100 --seed S``: the corpus' test split, goals decoded by the policy's
encoder) and records each fall's instruction, true goal and decoded goal.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dmloco_algos.registry import load_policy
from dmloco_gym import registration
from dmloco_gym.evaluation import GAITS, episode_seed, fall_times, gait_index, language_goals, rollout
from dmloco_gym.gaits import split_goal
from dmloco_gym.io import atomic_write_text
from dmloco_gym.language import load_corpus
from dmloco_gym.randomization import DomainRandomization

RANGES: tuple[str, ...] = tuple(field.name for field in dataclasses.fields(DomainRandomization))


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--policy", default="dmloco", help="policy name or .pt path")
    parser.add_argument("--seed", type=int, default=3, help="protocol seed (not a reported one)")
    parser.add_argument("--episodes", type=int, default=100, help="episodes per gait")
    parser.add_argument("--gaits", nargs="+", default=list(GAITS), choices=GAITS, help="gaits to run (default: all)")
    parser.add_argument(
        "--nominal", nargs="+", default=[], choices=("all", *RANGES), help="randomization ranges fixed at nominal"
    )
    parser.add_argument("--language", action="store_true", help="the language protocol's episodes (dmloco-lang)")
    parser.add_argument("--json", type=Path, default=None, help="write the falls here")
    return parser.parse_args()


def randomization(nominal: list[str]) -> DomainRandomization:
    """The env's training ranges with those named in ``nominal`` fixed at the nominal robot's values."""
    fixed = RANGES if "all" in nominal else nominal
    return dataclasses.replace(
        DomainRandomization(), **{name: getattr(DomainRandomization.nominal(), name) for name in fixed}
    )


def gait_falls(
    policy: Any, gait: str, episodes: int, seed: int, ranges: DomainRandomization | None = None
) -> dict[str, Any]:
    """The commands and fall times of one gait's fallen episodes, and the mean |command| of the others."""
    env_options = None if ranges is None else {"randomization": ranges}
    records = rollout(
        policy, registration.env_id(gait), episodes, episode_seed(seed, gait_index(gait)), env_options=env_options
    )
    command, fell = records.command[0], records.terminated
    return {
        "episodes": int(fell.size),
        "commands": command[fell].round(3).tolist(),
        "fall_times_s": fall_times(records).round(2).tolist(),
        "mean_abs_command_not_fallen": np.abs(command[~fell]).mean(axis=0).round(3).tolist(),
    }


def language_falls(policy: Any, instructions: list[Any], gait: str, episodes: int, seed: int) -> dict[str, Any]:
    """The instructions, true and decoded goals and fall times of one gait's fallen language-protocol episodes."""
    chosen, goals = language_goals(policy.encoder, instructions, gait, episodes)
    records = rollout(policy, registration.env_id(gait), episodes, episode_seed(seed, gait_index(gait)), goals=goals)
    fell = np.flatnonzero(records.terminated)
    commands, gaits = split_goal(goals.shown)
    return {
        "episodes": int(records.terminated.size),
        "commands": goals.commands[fell].round(3).tolist(),
        "fall_times_s": fall_times(records).round(2).tolist(),
        "instructions": [chosen[i].text for i in fell],
        "decoded": [[*commands[i].astype(float).round(3).tolist(), GAITS[int(gaits[i])]] for i in fell],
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
    if args.language and args.nominal:
        raise SystemExit("--language runs the language protocol as it is; it takes no --nominal")
    if args.language and getattr(policy, "encoder", None) is None:
        raise SystemExit(f"--language needs a policy with a language encoder (dmloco-lang), not {args.policy!r}")
    ranges = randomization(args.nominal) if args.nominal else None
    instructions = load_corpus()["test"] if args.language else []
    falls = {
        gait: language_falls(policy, instructions, gait, args.episodes, args.seed)
        if args.language
        else gait_falls(policy, gait, args.episodes, args.seed, ranges)
        for gait in args.gaits
    }
    print(markdown(falls))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        result = {"policy": args.policy, "seed": args.seed, "nominal": args.nominal, "language": args.language}
        result["falls"] = falls
        atomic_write_text(args.json, json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
