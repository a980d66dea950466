"""``dmloco train-cassi`` and ``dmloco ship-cassi``: the CASSI baseline."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from dmloco_algos.common.config_cli import add_config_arguments, config_from_args

DEFAULT_RUN = Path("runs/cassi")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``train-cassi`` and ``ship-cassi``."""
    from dmloco_algos.cassi.config import UNFLAGGED_FIELDS, CassiConfig

    train = subparsers.add_parser(
        "train-cassi",
        help="train CASSI: PPO with an adversarial style reward and latent skills (checkpointed, resumable)",
    )
    train.add_argument("--run-dir", type=Path, default=DEFAULT_RUN, help="where checkpoints and logs go")
    train.add_argument("--resume", action="store_true", help="continue from the run's last checkpoint")
    train.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_config_arguments(train, CassiConfig, skip=UNFLAGGED_FIELDS)
    train.set_defaults(run=run_train)

    ship = subparsers.add_parser("ship-cassi", help="map a CASSI run's skills to gaits and ship it as `cassi`")
    ship.add_argument("--run-dir", type=Path, default=DEFAULT_RUN, help="the run to ship")
    ship.add_argument("--episodes", type=int, default=8, help="robots per skill for the skill-to-gait map")
    ship.add_argument("--seed", type=int, default=0, help="seed of the mapping rollouts")
    ship.add_argument("--map-only", action="store_true", help="write RUN_DIR/skills.json only, ship nothing")
    ship.add_argument("--evaluation", type=Path, help="evaluation JSON to record in the manifest")
    ship.set_defaults(run=run_ship)


def run_train(args: argparse.Namespace) -> int:
    from dmloco_algos.cassi.config import CassiConfig
    from dmloco_algos.experts.training import train_expert

    config = config_from_args(CassiConfig, args)
    print(f"checkpoint: {train_expert(config, args.run_dir, resume=args.resume, progress=not args.no_progress)}")
    return 0


def run_ship(args: argparse.Namespace) -> int:
    from dmloco_algos.cassi.shipping import map_run, ship_cassi

    if args.map_only:
        mapping = map_run(args.run_dir, args.episodes, args.seed)
    else:
        evaluation = json.loads(args.evaluation.read_text()) if args.evaluation else None
        print(f"shipped {ship_cassi(args.run_dir, args.episodes, args.seed, evaluation)}")
        mapping = json.loads((args.run_dir / "skills.json").read_text())
    for gait, entry in mapping["gaits"].items():
        state = "emerged" if entry["emerged"] else "did not emerge"
        print(f"{gait}: skill {entry['skill']} ({100 * entry['share']:.0f} % of its windows), {state}")
    return 0
