"""``dmloco pretrain``: offline pretraining of the diffusion policy (checkpointed, resumable).

Registered by ``dmloco_algos.cli``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from dmloco_algos.common.config_cli import add_config_arguments, config_flags, config_from_args

DEFAULT_RUN_DIR = Path("runs/pretrain")

PRETRAIN_FIELDS: tuple[str, ...] = (
    "model",
    "dataset",
    "steps",
    "batch_size",
    "learning_rate",
    "history_length",
    "action_horizon",
    "action_steps",
    "num_train_timesteps",
    "warmup_steps",
    "init_from",
    "checkpoint_every",
    "seed",
)
"""The :class:`~dmloco_algos.diffusion.config.PretrainConfig` fields ``dmloco pretrain`` takes as flags."""
SHIPPED_NAMES: dict[str, str] = {"unet": "dmloco-pretrained", "transformer": "diffuseloco"}
"""The manifest entry ``--ship`` records per ``--model``."""
FLAGS: dict[str, str] = {"history_length": "--state-horizon"}
"""Flags that keep their name after a field was renamed."""


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``pretrain``."""
    from dmloco_algos.diffusion.config import PretrainConfig  # light: no torch at registration

    parser = subparsers.add_parser(
        "pretrain",
        help="pretrain the diffusion policy (--model unet: DMLoco; transformer: DiffuseLoco) on an expert dataset",
    )
    parser.add_argument("--run-dir", type=Path, default=DEFAULT_RUN_DIR, help="checkpoints, summary, TensorBoard logs")
    parser.add_argument("--resume", action="store_true", help="continue from the run's last checkpoint")
    add_config_arguments(parser, PretrainConfig, only=PRETRAIN_FIELDS, flags=FLAGS, metavar={"init_from": "CHECKPOINT"})
    parser.add_argument(
        "--ship",
        type=Path,
        metavar="PATH",
        help="also write the EMA policy in float16 here (dmloco_algos/assets/dmloco_pretrained.pt; "
        "a file in the package assets is recorded in its manifest)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(run=run_pretrain)


def pretrain_command(config, run_dir: Path, ship: Path | None = None) -> str:
    """The ``dmloco pretrain`` command line that runs ``config`` (recorded with a shipped policy)."""
    return run_command_line("pretrain", config_flags(config, only=PRETRAIN_FIELDS, flags=FLAGS), run_dir, ship)


def run_command_line(subcommand: str, flags: list[str], run_dir: Path, ship: Path | None = None) -> str:
    """``dmloco SUBCOMMAND FLAGS --run-dir RUN_DIR [--ship SHIP]``: a training run's command line."""
    return " ".join([f"dmloco {subcommand}", *flags, f"--run-dir {run_dir}", *([f"--ship {ship}"] if ship else [])])


def run_pretrain(args: argparse.Namespace) -> int:
    """Run (or resume) pretraining, then optionally ship the fp16 EMA policy."""
    from dmloco_algos.diffusion.config import PretrainConfig
    from dmloco_algos.diffusion.pretrain import pretrain, read_summary, ship

    config = config_from_args(PretrainConfig, args)
    policy_path = pretrain(config, args.run_dir, resume=args.resume, progress=not args.no_progress)
    summary = read_summary(args.run_dir)
    val = "n/a" if summary["val_loss"] is None else f"{summary['val_loss']:.4f}"
    print(
        f"policy: {policy_path} (step {summary['step']}, train loss {summary['train_loss']:.4f}, val loss {val}, "
        f"{summary['wall_time_s']:.0f} s, peak {summary['peak_memory_mb']:.0f} MB)"
    )
    if args.ship:
        name = SHIPPED_NAMES[config.model]
        print(f"shipped {ship(args.run_dir, args.ship, pretrain_command(config, args.run_dir, args.ship), name)}")
    return 0
