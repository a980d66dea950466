"""Shared pieces of the ``dmloco`` command line: argument types, output checks, the help format.

Argument types (``type=seed``) refuse a bad value while the command line is parsed, so the
error names the flag (``argument --seed: -1 is negative; a seed is an integer >= 0``) and nothing
has run yet. :func:`check_output` refuses, before the work, an output file that could not be
written after it (an unwritable folder, an extension nothing can write).
"""

from __future__ import annotations

import argparse
import math
import tempfile
from collections.abc import Iterable
from pathlib import Path

VIDEO_SUFFIXES: tuple[str, ...] = (".mp4", ".gif")
"""What ``--video`` writes (:func:`dmloco_gym.rendering.write_video`: imageio-ffmpeg and Pillow)."""


def seed(text: str) -> int:
    """``type=`` of a seed flag: an integer >= 0 (what NumPy and Gymnasium accept)."""
    value = _integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{value} is negative; a seed is an integer >= 0")
    return value


def positive_int(text: str) -> int:
    """``type=`` of a count flag (episodes, steps): an integer >= 1."""
    value = _integer(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be at least 1")
    return value


def positive_seconds(text: str) -> float:
    """``type=`` of a duration flag: a finite number of seconds > 0 (not ``inf`` or ``nan``)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text} must be a finite number of seconds > 0")
    return value


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None


def check_output(path: Path | None, flag: str, suffixes: Iterable[str] | None = None) -> None:
    """Refuse, before any work, an output ``path`` that could not be written afterwards.

    :param path: the file a flag asks for (None: the flag was not given; nothing to check).
    :param flag: the flag, for the message (``--json``).
    :param suffixes: the extensions the writer handles (lower case; matched case-insensitively); None: any.
    :raises ValueError: the extension is not one of ``suffixes``, ``path`` is a directory, or the
        folder it goes in (the nearest one that exists, as missing ones are created) is not a
        writable directory.
    """
    if path is None:
        return
    path = Path(path)
    allowed = tuple(suffixes or ())
    if allowed and path.suffix.lower() not in allowed:
        raise ValueError(
            f"{flag} {path}: cannot write a {path.suffix or 'suffix-less'} file; use {' or '.join(allowed)}"
        )
    if path.is_dir():
        raise ValueError(f"{flag} {path} is a directory; give a file name")
    folder = _nearest_existing(path.parent)
    if not folder.is_dir():
        raise ValueError(f"{flag} {path}: {folder} is not a directory")
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as error:
        raise ValueError(f"{flag} {path}: cannot write in {folder} ({error.strerror or error})") from None


def check_live_outputs(video: Path | None, gait_diagram: Path | None) -> None:
    """Refuse, before the run, a ``--video`` or ``--gait-diagram`` file that could not be written after it."""
    check_output(video, "--video", VIDEO_SUFFIXES)
    if gait_diagram is not None:
        from matplotlib.figure import Figure

        others = sorted(set(Figure().canvas.get_supported_filetypes()) - {"png"})
        check_output(gait_diagram, "--gait-diagram", [".png", *(f".{name}" for name in others)])


def _nearest_existing(folder: Path) -> Path:
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    return folder


class DefaultsHelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Help that ends each option with ``(default: ...)``, except where there is nothing to show:
    no default (None), a flag that is off (False), an empty list, or help that already states it."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        if (
            default is None
            or default is False
            or default == argparse.SUPPRESS
            or (isinstance(default, (list, tuple)) and not default)
            or "(default" in text
            or "%(default)" in text
        ):
            return action.help
        shown = (" ".join(map(str, default)) if isinstance(default, (list, tuple)) else str(default)).replace("%", "%%")
        if text.endswith("."):
            return f"{text[:-1]} (default: {shown})."
        return f"{text} (default: {shown})".lstrip()
