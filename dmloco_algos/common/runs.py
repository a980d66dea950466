"""Pieces every offline training run shares (diffusion pretraining, BeT): the run directory's
checkpoint and summary, resuming with a checked config, the loop state a checkpoint holds, shipping.

A run object here is any object with the attributes ``optimizer``, ``lr_scheduler``, ``generator``,
``step``, ``history``, ``window`` and ``wall_time_s`` (each trainer's ``_Run`` dataclass).
"""

from __future__ import annotations

import json
import math
import resource
import time
from collections.abc import Collection, Sized
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import torch

from dmloco_algos.common.manifest import is_shipped_path, record_artifact

if TYPE_CHECKING:
    from torch.utils.tensorboard import SummaryWriter
    from tqdm import tqdm

__all__ = [
    "LoopRun",
    "RunProgress",
    "check_resume_config",
    "finite_or_none",
    "load_loop_state",
    "loop_state",
    "read_summary",
    "resume_checkpoint",
    "run_checkpoint",
    "run_sizes",
    "ship_policy",
]


class LoopRun(Protocol):
    """What :func:`loop_state` and :func:`load_loop_state` read and write on a run."""

    optimizer: torch.optim.Optimizer
    lr_scheduler: torch.optim.lr_scheduler.LRScheduler
    generator: torch.Generator
    step: int
    history: list[list[float]]
    window: list[float]
    wall_time_s: float


class _Windows(Sized, Protocol):
    episodes: list[Any]


class _Shippable(Protocol):
    metadata: dict[str, Any]

    def save_checkpoint(self, path: str | Path, fp16: bool = False) -> Path: ...


class RunProgress:
    """A training session's TensorBoard writer (``run_dir/tb``), tqdm bar and wall clock.

    :param run: the run, fresh or restored (its step and earlier wall time carry on).
    :param run_dir: the run directory.
    :param total: the run's steps in total.
    :param desc: the bar's label.
    :param show: show the bar.
    :param resume: a resumed run (TensorBoard points after its step are dropped).
    :param started: ``time.perf_counter()`` when this session began.
    """

    def __init__(
        self, run: LoopRun, run_dir: Path, *, total: int, desc: str, show: bool, resume: bool, started: float
    ) -> None:
        from torch.utils.tensorboard import SummaryWriter
        from tqdm import tqdm

        self.writer: SummaryWriter = SummaryWriter(str(run_dir / "tb"), purge_step=run.step + 1 if resume else None)
        self.bar: tqdm = tqdm(total=total, initial=run.step, desc=desc, unit="step", disable=not show)
        self._started, self._wall_before = started, run.wall_time_s

    def wall_time_s(self) -> float:
        """The run's wall time: the earlier sessions' and this one's so far."""
        return self._wall_before + time.perf_counter() - self._started

    def close(self) -> None:
        self.bar.close()
        self.writer.close()


def finite_or_none(value: float) -> float | None:
    """``value``, or None where it is NaN or infinite (JSON has neither)."""
    return value if math.isfinite(value) else None


def read_summary(run_dir: str | Path) -> dict[str, Any]:
    """The run's ``summary.json``."""
    return json.loads((Path(run_dir) / "summary.json").read_text())


def run_checkpoint(run_dir_or_checkpoint: str | Path) -> Path:
    """``run_dir/checkpoint.pt`` for a run directory, else the path itself."""
    source = Path(run_dir_or_checkpoint)
    return source / "checkpoint.pt" if source.is_dir() else source


def resume_checkpoint(run_dir: Path) -> Path:
    """``run_dir/checkpoint.pt``; FileNotFoundError naming it when the run has none."""
    path = run_dir / "checkpoint.pt"
    if not path.exists():
        raise FileNotFoundError(f"resume: no checkpoint at {path}; start the run without --resume")
    return path


def check_resume_config(path: Path, saved: dict[str, Any], config: dict[str, Any], resumable: Collection[str]) -> None:
    """Refuse to resume the run of ``path`` (made with config ``saved``) with ``config`` where a
    field outside ``resumable`` differs; the error names the field and both values."""
    for name, value in config.items():
        if name not in resumable and saved[name] != value:
            raise ValueError(
                f"resume: {path} was trained with {name}={saved[name]!r}, not {value!r}; "
                f"resume with the same setting or start a new run directory"
            )


def loop_state(run: LoopRun) -> dict[str, Any]:
    """The optimizer, LR scheduler, RNG states, step, history, log window and wall time of ``run``
    (for a checkpoint; :func:`load_loop_state` puts them back)."""
    return {
        "optimizer": run.optimizer.state_dict(),
        "lr_scheduler": run.lr_scheduler.state_dict(),
        "rng": {"generator": run.generator.get_state(), "torch": torch.get_rng_state()},
        "step": run.step,
        "history": run.history,
        "window": run.window,
        "wall_time_s": run.wall_time_s,
    }


def load_loop_state(run: LoopRun, state: dict[str, Any]) -> None:
    """Put :func:`loop_state`'s entries of a checkpoint back into ``run`` (and torch's global RNG)."""
    run.optimizer.load_state_dict(state["optimizer"])
    run.lr_scheduler.load_state_dict(state["lr_scheduler"])
    run.generator.set_state(state["rng"]["generator"])
    torch.set_rng_state(state["rng"]["torch"])
    run.step, run.history, run.window = int(state["step"]), state["history"], state["window"]
    run.wall_time_s = float(state["wall_time_s"])


def run_sizes(
    run: LoopRun, parameters: int, batch_size: int, train_set: _Windows, val_set: _Windows | None
) -> dict[str, Any]:
    """The summary's cost and size entries: wall time, peak memory, ``parameters`` (the network's
    trainable ones), episodes, windows and epochs of the data."""
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # kilobytes on Linux
    return {
        "wall_time_s": round(run.wall_time_s, 2),
        "peak_memory_mb": round(peak_kb / 1024, 1),
        "parameters": parameters,
        "train_episodes": len(train_set.episodes),
        "train_windows": len(train_set),
        "epochs": round(run.step * batch_size / len(train_set), 2),
        "val_episodes": len(val_set.episodes) if val_set is not None else 0,
    }


def ship_policy(
    policy: _Shippable, source: Path, path: str | Path, *, name: str, kind: str, format_version: int, command: str
) -> Path:
    """Write ``policy`` (read from the run checkpoint ``source``) as a float16 checkpoint at ``path``;
    a file shipped into the package assets is recorded as the artifact ``name`` in the manifest,
    with ``command``, the run's wall time (from its ``summary.json``, when there is one) and step."""
    shipped = policy.save_checkpoint(path, fp16=True)
    if is_shipped_path(shipped):
        summary = source.parent / "summary.json"
        wall_time_s = json.loads(summary.read_text())["wall_time_s"] if summary.exists() else None
        record_artifact(
            name,
            shipped,
            kind=kind,
            steps=policy.metadata.get("step"),
            wall_time_s=wall_time_s,
            command=command,
            format_version=format_version,
            dataset=policy.metadata.get("dataset"),
        )
    return shipped
