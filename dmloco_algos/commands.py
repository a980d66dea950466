"""``dmloco`` subcommands of the algorithms package: experts, datasets, pretraining, language."""

from __future__ import annotations

import argparse
from dataclasses import fields
from pathlib import Path

from dmloco_gym.gaits import GAITS

SAMPLE_ID = "dmloco/aliengo-sample-v0"


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``train-expert`` and ``ship-expert``."""
    from dmloco_algos.experts import ExpertConfig

    train = subparsers.add_parser("train-expert", help="train a gait expert with PPO (checkpointed, resumable)")
    train.add_argument("--gait", required=True, choices=GAITS)
    train.add_argument("--run-dir", type=Path, help="where checkpoints and logs go (default runs/experts/GAIT)")
    train.add_argument("--resume", action="store_true", help="continue from the run's last checkpoint")
    train.add_argument("--no-progress", action="store_true", help="no progress bar")
    for f in fields(ExpertConfig):
        if f.name in ("gait", "net_arch"):
            continue
        default = ExpertConfig.__dataclass_fields__[f.name].default
        train.add_argument(f"--{f.name.replace('_', '-')}", type=type(default), default=default)
    train.set_defaults(run=run_train_expert)

    ship = subparsers.add_parser("ship-expert", help="copy a trained run into the package with its manifest entry")
    ship.add_argument("--gait", required=True, choices=GAITS)
    ship.add_argument("--run-dir", type=Path)
    ship.add_argument("--evaluation", type=Path, help="evaluation JSON to record in the manifest")
    ship.set_defaults(run=run_ship_expert)

    collect = subparsers.add_parser("collect", help="build the Minari expert datasets under datasets/")
    collect.add_argument("--gait", action="append", choices=GAITS, help="gaits to collect (default all four)")
    collect.add_argument("--episodes-per-gait", type=int, default=75, help="kept episodes per gait (75 x 4 = 300)")
    collect.add_argument("--policy", default="expert", help="'expert' (expert-<gait> for each gait) or a policy name")
    collect.add_argument("--seed", type=int, default=0)
    collect.add_argument(
        "--sample", action="store_true", help=f"the small committed test dataset {SAMPLE_ID}: 1 episode of 2 s per gait"
    )
    collect.set_defaults(run=run_collect)


def run_train_expert(args: argparse.Namespace) -> int:
    from dmloco_algos.experts import ExpertConfig, train_expert

    values = {f.name: getattr(args, f.name) for f in fields(ExpertConfig) if hasattr(args, f.name)}
    config = ExpertConfig(**values)
    run_dir = args.run_dir or Path("runs/experts") / args.gait
    path = train_expert(config, run_dir, resume=args.resume, progress=not args.no_progress)
    print(f"checkpoint: {path}")
    return 0


def run_ship_expert(args: argparse.Namespace) -> int:
    import json

    from dmloco_algos.experts import ship_expert

    evaluation = json.loads(args.evaluation.read_text()) if args.evaluation else None
    path = ship_expert(args.gait, args.run_dir or Path("runs/experts") / args.gait, evaluation)
    print(f"shipped {path}")
    return 0


def run_collect(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from dmloco_algos.datasets import collect
    from dmloco_gym.policies import load_policy

    gaits = args.gait or list(GAITS)
    policies = {gait: load_policy(f"expert-{gait}" if args.policy == "expert" else args.policy) for gait in gaits}
    algorithm = (
        "DMLoco-Gym gait experts (PPO residual on the reference controller)" if args.policy == "expert" else args.policy
    )
    kwargs = {}
    if args.sample:  # short episodes, no quality filter: a fixture for tests, not training data
        kwargs = dict(names={"multigait": SAMPLE_ID}, steps=100, keep_gait_accuracy=0.0, per_gait=False)
    episodes = 1 if args.sample else args.episodes_per_gait
    with tqdm(desc="collect", unit="episode") as bar:
        datasets = collect(policies, episodes, args.seed, algorithm, progress=bar.update, **kwargs)
    for name, dataset in datasets.items():
        print(f"{name}: {dataset.total_episodes} episodes, {dataset.total_steps} steps")
    return 0
