"""The ``dmloco`` command.

Each pipeline stage registers its own subcommands: :data:`STAGE_CLIS` lists the modules, each
with ``register(subparsers)`` adding parsers with ``set_defaults(run=function)``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

STAGE_CLIS: tuple[str, ...] = (
    "dmloco_algos.common.cli",
    "dmloco_algos.experts.cli",
    "dmloco_algos.data.cli",
    "dmloco_algos.diffusion.cli",
    "dmloco_algos.language.cli",
    "dmloco_algos.dppo.cli",
)
"""Modules whose ``register(subparsers)`` adds a stage's ``dmloco`` subcommands."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="dmloco", description="DMLoco-Gym: environments, experts, diffusion policies")
    subparsers = parser.add_subparsers(dest="command_name", required=True)
    for name in STAGE_CLIS:
        importlib.import_module(name).register(subparsers)
    return parser


def one_torch_thread() -> None:
    """Policies share the CPU with the simulator: PyTorch gets one thread (if it is installed).

    With a thread per core, two ``dmloco`` jobs on a 2-core machine oversubscribe it and run tens of
    times slower. ``dmloco pretrain`` then sets its configured count (``PretrainConfig.num_threads``).
    """
    try:
        import torch
    except ImportError:
        return
    torch.set_num_threads(1)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``dmloco`` console script."""
    args = build_parser().parse_args(argv)
    one_torch_thread()
    try:
        return int(args.run(args) or 0)
    except (ValueError, FileNotFoundError) as error:
        print(f"dmloco: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
