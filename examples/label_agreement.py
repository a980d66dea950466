"""How far the executed actions of a dataset are from the expert's labels (``infos["expert_action"]``).

    python examples/label_agreement.py                       # the DART and DAgger datasets
    python examples/label_agreement.py --datasets ID,ID,...

For each dataset: the mean over frames of the per-frame mean squared difference between the action
that was executed and the expert's label for that frame, with its 10th, 50th and 90th percentiles.
In a clean expert dataset it is 0; in a DART dataset it is about sigma^2 (the injected noise).
In a DAgger dataset it measures how much the driver disagrees with the expert on the driver's own
states. Writes ``examples/results/label_agreement.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

import dmloco_gym  # noqa: F401  (in a checkout, points Minari at its datasets/)
from dmloco_algos.data.minari_io import DAGGER_DATASET, DART_DATASET, load
from dmloco_algos.diffusion.experiments import parse_args


@dataclass
class Args:
    datasets: str = f"{DART_DATASET},{DAGGER_DATASET}"
    """comma-separated Minari dataset ids with infos['expert_action']"""
    out: str = "examples/results/label_agreement.md"
    """Markdown table"""


def disagreement(dataset_id: str) -> np.ndarray:
    """Per-frame mean squared difference between executed action and expert label, over all episodes."""
    per_frame = []
    for episode in load(dataset_id).iterate_episodes():
        if "expert_action" not in episode.infos:
            raise ValueError(f"{dataset_id} has no infos['expert_action'] to compare the actions with")
        labels = np.asarray(episode.infos["expert_action"])[: len(episode.actions)]
        per_frame.append(np.mean((np.asarray(episode.actions) - labels) ** 2, axis=1))
    return np.concatenate(per_frame)


def main() -> None:
    args = parse_args(Args, __doc__)
    rows = [
        "| dataset | frames | mean | p10 | p50 | p90 |",
        "|---|---|---|---|---|---|",
    ]
    for dataset_id in args.datasets.split(","):
        values = disagreement(dataset_id)
        p10, p50, p90 = np.percentile(values, [10, 50, 90])
        rows.append(f"| `{dataset_id}` | {len(values):,} | {values.mean():.4f} | {p10:.4f} | {p50:.4f} | {p90:.4f} |")
        print(rows[-1], flush=True)
    text = (
        "Executed action vs the expert's label, mean squared difference per frame "
        "(`python examples/label_agreement.py`):\n\n" + "\n".join(rows) + "\n"
    )
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(text)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
