"""The paper's gait-transition figure: success per speed, pretrained against finetuned and the baselines, beside the paper's.

    dmloco evaluate --policy dmloco-pretrained --task transition --episodes 25 --json examples/results/transition_pretrained.json
    dmloco evaluate --policy dmloco --task transition --episodes 25 --json examples/results/transition_dmloco.json
    dmloco evaluate --policy bet --task transition --episodes 25 --json examples/results/transition_bet.json
    dmloco evaluate --policy diffuseloco --task transition --episodes 25 --json examples/results/transition_diffuseloco.json
    dmloco evaluate --policy wtw --task transition --episodes 25 --json examples/results/transition_wtw.json
    dmloco evaluate --policy cassi --task transition --episodes 25 --json examples/results/transition_cassi.json
    dmloco evaluate --policy runs/wtw/checkpoint.zip --task transition --episodes 25 --json examples/results/transition_wtw_residual.json
    python examples/reproduce_transitions.py

A policy without a JSON is left out of the figure and the table.

Add ``--seed 1`` runs as ``transition_<policy>_seed1.json``: every seed found is drawn. Writes
``examples/results/transitions.png`` and ``transitions.md`` (success, gait accuracy after the switch,
falls within 1.5 s of it, per speed and seed).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from dmloco_gym.io import atomic_write_text  # noqa: E402
from dmloco_gym.tasks import TRANSITION_SPEEDS  # noqa: E402

PAPER: dict[str, tuple[float, ...]] = {"pretrained": (0.85, 0.76, 0.63), "finetuned": (1.00, 0.99, 0.91)}
"""The paper's simulated transition success at 0.1, 0.5, 1.0 m/s."""
POLICIES: dict[str, str] = {
    "pretrained": "transition_pretrained",
    "finetuned": "transition_dmloco",
    "BeT": "transition_bet",
    "DiffuseLoco": "transition_diffuseloco",
    "WTW": "transition_wtw",
    "WTW-style, residual": "transition_wtw_residual",
    "Cassi": "transition_cassi",
}
"""Figure label -> JSON stem in the results folder (``<stem>.json`` is seed 0, ``<stem>_seed<N>.json`` seed N)."""
QUICK_FALL_S: float = 1.5
"""A fall within this many seconds of the switch counts as caused by the transition."""


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--results", type=Path, default=Path("examples/results"))
    return parser.parse_args()


def load_runs(results: Path) -> dict[str, dict[int, dict]]:
    """label -> seed -> transition JSON, for the files that exist."""
    runs: dict[str, dict[int, dict]] = {}
    for label, stem in POLICIES.items():
        for path in sorted([*results.glob(f"{stem}.json"), *results.glob(f"{stem}_seed*.json")]):
            data = json.loads(path.read_text())
            runs.setdefault(label, {})[int(data.get("seed", 0))] = data
    return runs


def quick_falls(data: dict, speed: float) -> int:
    """Falls within QUICK_FALL_S after the switch, over the pairs at ``speed``."""
    switch = float(data.get("switch_time_s", 5.0))
    count = 0
    for name, entry in data["per_transition"].items():
        if name.endswith(f"@{speed}"):
            count += sum(switch <= t <= switch + QUICK_FALL_S for t in entry.get("fall_times_s", []))
    return count


def plot(runs: dict[str, dict[int, dict]], path: Path) -> Path:
    figure, axis = plt.subplots(figsize=(11, 4))
    speeds = [str(s) for s in TRANSITION_SPEEDS]
    x = np.arange(len(speeds))
    bars = [(f"paper {label}", PAPER[label], {}) for label in PAPER]
    for label, seeds in runs.items():
        for seed, data in sorted(seeds.items()):
            values = [data["per_speed"][s]["success_rate"] for s in speeds]
            bars.append((f"ours {label} (seed {seed})", values, {}))
    width = 0.8 / len(bars)
    colors = plt.get_cmap("tab20").colors  # one color per bar: more bars than tab10 has colors
    for i, (name, values, _) in enumerate(bars):
        hatch = "//" if name.startswith("paper") else None
        offset = (i - (len(bars) - 1) / 2) * width
        axis.bar(x + offset, values, width, label=name, hatch=hatch, alpha=0.9, color=colors[i % len(colors)])
    axis.set_xticks(x, [f"{s} m/s" for s in speeds])
    axis.set_ylabel("transition success")
    axis.set_ylim(0, 1.05)
    axis.legend(fontsize=7, ncol=1, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # beside the bars, not on them
    axis.set_title("Gait transitions (trot->bound, bound->pace, pace->pronk, pronk->trot), switch at 5 s", fontsize=9)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return path


def table(runs: dict[str, dict[int, dict]]) -> str:
    lines = [
        "| policy | seed | "
        + " | ".join(f"{s} m/s success / gait acc / falls <= 1.5 s after the switch" for s in TRANSITION_SPEEDS)
        + " |",
        "|---|---|" + "---|" * len(TRANSITION_SPEEDS),
    ]
    for label, seeds in runs.items():
        for seed, data in sorted(seeds.items()):
            cells = []
            for speed in TRANSITION_SPEEDS:
                entry = data["per_speed"][str(speed)]
                cells.append(
                    f"{100 * entry['success_rate']:.0f} % / {entry['gait_accuracy']:.2f} / {quick_falls(data, speed)}"
                )
            lines.append(f"| {label} | {seed} | " + " | ".join(cells) + " |")
    for label, values in PAPER.items():
        lines.append(f"| paper {label} | | " + " | ".join(f"{100 * v:.0f} %" for v in values) + " |")
    return "\n".join(lines)


def main() -> None:
    args = parse_args()
    runs = load_runs(args.results)
    if not runs:
        raise SystemExit(
            f"no transition_*.json in {args.results}; run the dmloco evaluate commands of this script's doc"
        )
    png = plot(runs, args.results / "transitions.png")
    text = f"# Gait transitions\n\n`python examples/reproduce_transitions.py`\n\n![transitions]({png.name})\n\n{table(runs)}\n"
    atomic_write_text(args.results / "transitions.md", text)
    print(text)


if __name__ == "__main__":
    main()
