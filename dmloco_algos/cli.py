"""The ``dmloco`` command.

Each pipeline stage registers its own subcommands: :data:`STAGE_CLIS` lists the modules, each
with ``register(subparsers)`` adding parsers with ``set_defaults(run=function)``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from dmloco_algos.common.arguments import DefaultsHelpFormatter

STAGE_CLIS: tuple[str, ...] = (
    "dmloco_algos.common.cli",
    "dmloco_algos.experts.cli",
    "dmloco_algos.data.cli",
    "dmloco_algos.diffusion.cli",
    "dmloco_algos.bet.cli",
    "dmloco_algos.cassi.cli",
    "dmloco_algos.language.cli",
    "dmloco_algos.dppo.cli",
    "dmloco_algos.deploy.cli",
)
"""Modules whose ``register(subparsers)`` adds a stage's ``dmloco`` subcommands."""


USER_ERRORS: tuple[type[BaseException], ...] = (ValueError, OSError)
"""What a bad input raises (a bad value, a missing, unreadable or damaged file, an unwritable path):
``dmloco`` reports these as ``dmloco: error: ...`` with exit status 2; ``--debug`` shows the traceback."""


def version() -> str:
    """The installed ``dmloco-gym`` version (the checkout's own when it is not installed)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as installed_version

    try:
        return installed_version("dmloco-gym")
    except PackageNotFoundError:
        from dmloco_gym import __version__

        return __version__


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dmloco",
        description="DMLoco-Gym: environments, experts, diffusion policies",
        formatter_class=DefaultsHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {version()}")
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error instead of one line")
    subparsers = parser.add_subparsers(dest="command_name", required=True)
    for name in STAGE_CLIS:
        importlib.import_module(name).register(subparsers)
    for subparser in subparsers.choices.values():
        subparser.formatter_class = DefaultsHelpFormatter
        # also after the subcommand (`dmloco evaluate ... --debug`); SUPPRESS keeps a --debug given before it
        subparser.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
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
    except USER_ERRORS as error:
        if args.debug:
            raise
        print(f"dmloco: error: {error or type(error).__name__}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
