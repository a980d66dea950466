"""``dmloco finetune``: DPPO on gait transitions (checkpointed, resumable, shipped as the ``dmloco`` policy)."""

from __future__ import annotations

import argparse
from pathlib import Path

from dmloco_algos.common.config_cli import add_config_arguments, config_flags, config_from_args

DEFAULT_RUN_DIR = Path("runs/finetune")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``finetune``."""
    from dmloco_algos.dppo.config import FinetuneConfig  # light: no torch at registration

    parser = subparsers.add_parser(
        "finetune", help="finetune a diffusion policy online with DPPO on gait transitions (resumable)"
    )
    parser.add_argument("--run-dir", type=Path, default=DEFAULT_RUN_DIR, help="checkpoints, progress log, TensorBoard")
    parser.add_argument("--resume", action="store_true", help="continue from the run's last checkpoint, exactly")
    add_config_arguments(parser, FinetuneConfig, metavar={"policy": "POLICY"})
    parser.add_argument(
        "--ship",
        type=Path,
        metavar="PATH",
        help="also write the finetuned policy in float16 here (dmloco_algos/assets/dmloco_finetuned.pt is the "
        "named policy `dmloco`; a file in the package assets is recorded in its manifest)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(run=run_finetune)


def finetune_command(config, run_dir: Path) -> str:
    """The ``dmloco finetune`` command line that runs ``config``."""
    return " ".join(["dmloco finetune", *config_flags(config), f"--run-dir {run_dir}"])


def run_finetune(args: argparse.Namespace) -> int:
    """Run (or resume) DPPO finetuning, then optionally ship the fp16 policy."""
    from dmloco_algos.dppo.config import FinetuneConfig
    from dmloco_algos.dppo.finetune import finetune, ship

    config = config_from_args(FinetuneConfig, args)
    path = finetune(config, args.run_dir, resume=args.resume, progress=not args.no_progress)
    print(f"policy: {path}")
    if args.ship:
        print(f"shipped {ship(args.run_dir, args.ship, finetune_command(config, args.run_dir))}")
    return 0
