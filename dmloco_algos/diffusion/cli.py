"""``dmloco pretrain``: offline pretraining of the diffusion policy (checkpointed, resumable).

Registered by ``dmloco_algos.cli``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

DEFAULT_RUN_DIR = Path("runs/pretrain")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``pretrain``."""
    from dmloco_algos.diffusion.config import PretrainConfig  # light: no torch at registration

    defaults = PretrainConfig()
    parser = subparsers.add_parser("pretrain", help="pretrain the diffusion policy on an expert dataset")
    parser.add_argument("--dataset", default=defaults.dataset, help="Minari dataset id (several: comma-separated)")
    parser.add_argument("--run-dir", type=Path, default=DEFAULT_RUN_DIR, help="checkpoints, summary, TensorBoard logs")
    parser.add_argument("--resume", action="store_true", help="continue from the run's last checkpoint")
    parser.add_argument("--steps", type=int, default=defaults.steps, help="optimizer steps in total")
    parser.add_argument("--batch-size", type=int, default=defaults.batch_size)
    parser.add_argument("--learning-rate", type=float, default=defaults.learning_rate)
    parser.add_argument("--state-horizon", type=int, default=defaults.state_horizon, help="frames of history (To)")
    parser.add_argument("--action-horizon", type=int, default=defaults.action_horizon, help="actions per sample (Ta)")
    parser.add_argument("--warmup-steps", type=int, default=defaults.warmup_steps, help="linear LR warm-up")
    parser.add_argument(
        "--init-from",
        default=defaults.init_from,
        metavar="CHECKPOINT",
        help="start from this policy's weights and normalizer (finetune, e.g. after a DAgger round)",
    )
    parser.add_argument("--checkpoint-every", type=int, default=defaults.checkpoint_every)
    parser.add_argument("--seed", type=int, default=defaults.seed)
    parser.add_argument(
        "--ship",
        type=Path,
        metavar="PATH",
        help="also write the EMA policy in float16 here (dmloco_algos/assets/dmloco_pretrained.pt)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(run=run_pretrain)


def run_pretrain(args: argparse.Namespace) -> int:
    """Run (or resume) pretraining, then optionally ship the fp16 EMA policy."""
    from dmloco_algos.diffusion.config import PretrainConfig
    from dmloco_algos.diffusion.pretrain import pretrain, read_summary, ship

    config = PretrainConfig(
        dataset=args.dataset,
        steps=args.steps,
        batch_size=args.batch_size,
        learning_rate=args.learning_rate,
        state_horizon=args.state_horizon,
        action_horizon=args.action_horizon,
        checkpoint_every=args.checkpoint_every,
        seed=args.seed,
        warmup_steps=args.warmup_steps,
        init_from=args.init_from,
    )
    policy_path = pretrain(config, args.run_dir, resume=args.resume, progress=not args.no_progress)
    summary = read_summary(args.run_dir)
    val = "n/a" if summary["val_loss"] is None else f"{summary['val_loss']:.4f}"
    print(
        f"policy: {policy_path} (step {summary['step']}, train loss {summary['train_loss']:.4f}, val loss {val}, "
        f"{summary['wall_time_s']:.0f} s, peak {summary['peak_memory_mb']:.0f} MB)"
    )
    if args.ship:
        print(f"shipped {ship(args.run_dir, args.ship)}")
    return 0
