"""The shipped encoder (v2: reader + network) on the corpus' validation and training splits: what the reader is tuned on.

    python examples/language_splits.py       # ~3 min; examples/results/language_splits.{json,md}

The test split and the hand-written sets are scored by ``examples/language_eval.py``. The reader's fixes are
made by reading the failures listed here, so that those figures stay untuned. "Wrong" means not fully right:
the gait is wrong, or an axis is more than 0.05 off (:func:`language_eval.score`).
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from language_eval import score

from dmloco_algos.language import LanguageGoalEncoder
from dmloco_gym.language import load_corpus

SPLITS = ("val", "train")
OUT = Path("examples/results/language_splits")


def main() -> None:
    torch.set_num_threads(1)
    encoder = LanguageGoalEncoder.pretrained()
    corpus = load_corpus()
    report, lines = {}, ["| split | n | gait % | wrong (not fully right) |", "|---|---|---|---|"]
    failures = []
    for split in SPLITS:
        items = corpus[split]
        decoded = encoder.interpret_batch([i.text for i in items])
        scores = score(decoded, [i.gait for i in items], [(i.vx, i.vy, i.wz) for i in items])
        right = scores.pop("right")
        report[split] = {**scores, "wrong": right.count(False)}
        lines.append(f"| {split} | {scores['n']} | {100 * scores['gait_accuracy']:.1f} | {right.count(False)} |")
        failures += [
            f"| {split} | {i.text} | {i.gait}, ({i.vx:g}, {i.vy:g}, {i.wz:g}) | {g.gait}, "
            f"({g.goal[0]:.2f}, {g.goal[1]:.2f}, {g.goal[2]:.2f}) |"
            for i, g, ok in zip(items, decoded, right)
            if not ok
        ]
    lines += ["", "| split | instruction | expected | decoded |", "|---|---|---|---|", *failures]
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.with_suffix(".json").write_text(json.dumps(report, indent=2) + "\n")
    OUT.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines[: 2 + len(SPLITS)]))


if __name__ == "__main__":
    main()
