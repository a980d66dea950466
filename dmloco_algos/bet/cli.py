"""``dmloco pretrain-bet``: offline training of the BeT baseline (checkpointed, resumable).

A sibling of ``dmloco pretrain`` (the diffusion policies, ``--model unet`` / ``transformer``):
BeT has its own model (bins, window, GPT) and loss, so its own config and flags. Registered
by ``dmloco_algos.cli``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from dmloco_algos.common.config_cli import add_config_arguments, config_flags, config_from_args
from dmloco_algos.diffusion.cli import run_command_line

DEFAULT_RUN_DIR = Path("runs/bet")

TRAIN_FIELDS: tuple[str, ...] = (
    "dataset",
    "steps",
    "batch_size",
    "learning_rate",
    "history_length",
    "n_bins",
    "n_layers",
    "n_heads",
    "embed_dim",
    "dropout",
    "focal_gamma",
    "offset_loss_scale",
    "warmup_steps",
    "val_every",
    "checkpoint_every",
    "seed",
)
"""The :class:`~dmloco_algos.bet.config.BetTrainConfig` fields ``dmloco pretrain-bet`` takes as flags."""
FLAGS: dict[str, str] = {"history_length": "--window"}
"""BeT calls its history the window."""


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``pretrain-bet``."""
    from dmloco_algos.bet.config import BetTrainConfig  # light: no torch at registration

    parser = subparsers.add_parser(
        "pretrain-bet", help="train the BeT baseline (k-means bins + causal GPT) on an expert dataset"
    )
    parser.add_argument("--run-dir", type=Path, default=DEFAULT_RUN_DIR, help="checkpoints, summary, TensorBoard logs")
    parser.add_argument("--resume", action="store_true", help="continue from the run's last checkpoint")
    add_config_arguments(parser, BetTrainConfig, only=TRAIN_FIELDS, flags=FLAGS)
    parser.add_argument(
        "--ship",
        type=Path,
        metavar="PATH",
        help="also write the policy in float16 here (dmloco_algos/assets/bet.pt; "
        "a file in the package assets is recorded in its manifest)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(run=run_train_bet)


def train_command(config, run_dir: Path, ship: Path | None = None) -> str:
    """The ``dmloco pretrain-bet`` command line that runs ``config`` (recorded with a shipped policy)."""
    return run_command_line("pretrain-bet", config_flags(config, only=TRAIN_FIELDS, flags=FLAGS), run_dir, ship)


def run_train_bet(args: argparse.Namespace) -> int:
    """Run (or resume) BeT training, then optionally ship the fp16 policy."""
    from dmloco_algos.bet.config import BetTrainConfig
    from dmloco_algos.bet.train import read_summary, ship, train_bet

    config = config_from_args(BetTrainConfig, args)
    policy_path = train_bet(config, args.run_dir, resume=args.resume, progress=not args.no_progress)
    summary = read_summary(args.run_dir)
    mse = "n/a" if summary["val_action_mse"] is None else f"{summary['val_action_mse']:.4f}"
    print(
        f"policy: {policy_path} (step {summary['step']}, train loss {summary['train_loss']:.4f}, "
        f"val action MSE {mse}, {summary['wall_time_s']:.0f} s, peak {summary['peak_memory_mb']:.0f} MB)"
    )
    if args.ship:
        print(f"shipped {ship(args.run_dir, args.ship, command=train_command(config, args.run_dir, args.ship))}")
    return 0
