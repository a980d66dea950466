"""``dmloco train-expert`` and ``dmloco ship-expert``: the PPO-residual gait experts."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from dmloco_algos.common.config_cli import add_config_arguments, config_from_args
from dmloco_algos.experts.config import ALL_GAITS, DEFAULT_RUNS
from dmloco_gym.gaits import GAITS


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``train-expert`` and ``ship-expert``."""
    from dmloco_algos.experts.config import ExpertConfig

    train = subparsers.add_parser("train-expert", help="train a gait expert with PPO (checkpointed, resumable)")
    train.add_argument(
        "--gait",
        required=True,
        choices=[*GAITS, ALL_GAITS],
        help='the gait to train ("all": one gait-conditioned WTW policy)',
    )
    train.add_argument("--run-dir", type=Path, help="where checkpoints and logs go (default runs/experts/GAIT)")
    train.add_argument("--resume", action="store_true", help="continue from the run's last checkpoint")
    train.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_config_arguments(train, ExpertConfig, skip=("gait", "net_arch", "reward_scales"))
    train.add_argument(
        "--reward-scale",
        action="append",
        default=[],
        metavar="TERM=SCALE",
        help="override a gait-reward scale, e.g. contact_schedule_force=-1.0 (repeatable)",
    )
    train.set_defaults(run=run_train_expert)

    ship = subparsers.add_parser("ship-expert", help="copy a trained run into the package with its manifest entry")
    ship.add_argument(
        "--gait", required=True, choices=[*GAITS, ALL_GAITS], help='the gait whose run to ship ("all": wtw)'
    )
    ship.add_argument("--run-dir", type=Path, help="the run to ship (default runs/experts/GAIT)")
    ship.add_argument("--evaluation", type=Path, help="evaluation JSON to record in the manifest")
    ship.set_defaults(run=run_ship_expert)


def run_train_expert(args: argparse.Namespace) -> int:
    from dmloco_algos.experts.config import ExpertConfig
    from dmloco_algos.experts.training import train_expert

    config = config_from_args(ExpertConfig, args, reward_scales=_parse_scales(args.reward_scale))
    run_dir = args.run_dir or DEFAULT_RUNS / args.gait
    path = train_expert(config, run_dir, resume=args.resume, progress=not args.no_progress)
    print(f"checkpoint: {path}")
    return 0


def _parse_scales(items: list[str]) -> dict[str, float]:
    scales = {}
    for item in items:
        name, sep, value = item.partition("=")
        scale = _number(value)
        if not sep or not name.strip() or scale is None:
            raise ValueError(f"--reward-scale {item!r} must look like TERM=SCALE, e.g. contact_schedule_force=-1.0")
        scales[name.strip()] = scale
    return scales


def _number(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def run_ship_expert(args: argparse.Namespace) -> int:
    from dmloco_algos.experts.shipping import ship_expert

    evaluation = json.loads(args.evaluation.read_text()) if args.evaluation else None
    path = ship_expert(args.gait, args.run_dir or DEFAULT_RUNS / args.gait, evaluation)
    print(f"shipped {path}")
    return 0
