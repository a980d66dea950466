"""Learning curves of DPPO runs: rollout success, transition success at 1.0 m/s (evaluation), return.

    python examples/plot_finetune.py --runs runs/finetune_main [runs/finetune_seed1 ...]

Reads each run's ``progress.jsonl`` (written by ``dmloco finetune``) and writes
``examples/results/finetune_curves.png`` and ``finetune_curves.md`` (the last row of each run, and
its best evaluation).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from dmloco_algos.dppo.finetune import read_progress  # noqa: E402
from dmloco_gym.io import atomic_write_text  # noqa: E402

PANELS: tuple[tuple[str, str], ...] = (
    ("success", "rollout success (no fall; finetuning noise; mean of 10 iterations)"),
    ("eval_transition_success_1.0", "transition success at 1.0 m/s (deterministic, eval seed)"),
    ("return", "rollout return (unscaled)"),
)
"""Progress-log key -> panel title."""


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", nargs="+", type=Path, default=[Path("runs/finetune_main")])
    parser.add_argument("--out", type=Path, default=Path("examples/results"))
    return parser.parse_args()


SMOOTHING: int = 10
"""Rollout curves are drawn raw (faint) and as a running mean over this many iterations."""


def rolling_mean(values: list[float], window: int) -> list[float]:
    """Mean of each value and the ``window - 1`` before it (fewer at the start)."""
    return [sum(values[max(0, i - window + 1) : i + 1]) / (i + 1 - max(0, i - window + 1)) for i in range(len(values))]


def curve(rows: list[dict], key: str) -> tuple[list[float], list[float]]:
    """(env steps in millions, values) of the rows that have ``key``."""
    points = [(row["timesteps"] / 1e6, row[key]) for row in rows if key in row]
    return [p[0] for p in points], [p[1] for p in points]


def plot(runs: dict[str, list[dict]], path: Path) -> Path:
    figure, axes = plt.subplots(1, len(PANELS), figsize=(5 * len(PANELS), 3.6))
    for axis, (key, title) in zip(axes, PANELS):
        for name, rows in runs.items():
            steps, values = curve(rows, key)
            if key.startswith("eval"):
                axis.plot(steps, values, marker=".", label=name)
                continue
            line = axis.plot(steps, values, alpha=0.25)[0]
            axis.plot(steps, rolling_mean(values, SMOOTHING), color=line.get_color(), label=name)
        axis.set_title(title, fontsize=9)
        axis.set_xlabel("env steps (M)")
        axis.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return path


def summary(runs: dict[str, list[dict]]) -> str:
    lines = [
        "| run | env steps | wall time | rollout success | transition success (rollout) | eval @1.0 m/s: last / best |",
        "|---|---|---|---|---|---|",
    ]
    for name, rows in runs.items():
        last = rows[-1]
        _, evals = curve(rows, "eval_transition_success_1.0")
        ev = f"{evals[-1]:.2f} / {max(evals):.2f}" if evals else ""
        lines.append(
            f"| {name} | {last['timesteps'] / 1e6:.2f} M | {last['wall_time_s'] / 60:.0f} min | "
            f"{last.get('success', float('nan')):.2f} | {last.get('transition_success', float('nan')):.2f} | {ev} |"
        )
    return "\n".join(lines)


def main() -> None:
    args = parse_args()
    runs = {str(run): read_progress(run) for run in args.runs}
    runs = {name: rows for name, rows in runs.items() if rows}
    if not runs:
        raise SystemExit(f"no progress.jsonl in {[str(r) for r in args.runs]}")
    png = plot(runs, args.out / "finetune_curves.png")
    command = "python examples/plot_finetune.py --runs " + " ".join(str(r) for r in args.runs)
    text = f"# DPPO learning curves\n\n`{command}`\n\n![curves]({png.name})\n\n{summary(runs)}\n"
    atomic_write_text(args.out / "finetune_curves.md", text)
    print(text)


if __name__ == "__main__":
    main()
