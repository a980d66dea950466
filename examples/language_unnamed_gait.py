"""The gait of an instruction that names none: the documented default (trot) against the gait head's pick.

    python examples/language_unnamed_gait.py

Decodes the corpus' splits and every hand-written set with the shipped encoder (v2: the reader's
rules and the network) twice, with ``EncoderConfig.unnamed_gait="network"`` (the gait head picks the
gait of a text that names none; the earlier behaviour) and ``"default"`` (such a text means
:data:`~dmloco_gym.language.DEFAULT_GAIT`, the convention of the corpus and of the hand-written sets;
shipped). Counts the instructions whose gait is wrong, lists them (the training split only counted),
and writes ``examples/results/language_unnamed_gait.md``.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")

import torch  # noqa: E402
from language_eval import ROOT, load_cases  # noqa: E402

from dmloco_algos.language import LanguageGoalEncoder  # noqa: E402
from dmloco_algos.language.config import UNNAMED_GAIT_RULES  # noqa: E402
from dmloco_gym.language import load_corpus  # noqa: E402

HAND_WRITTEN_SETS: tuple[str, ...] = ("handwritten", "heldout", "heldout2", "heldout3")
LISTED_SPLITS: tuple[str, ...] = ("val", "test")
OUT_MD = ROOT / "examples" / "results" / "language_unnamed_gait.md"


def instruction_sets() -> dict[str, list[tuple[str, str]]]:
    """``(text, gait)`` rows of the corpus' splits and of the hand-written sets, by name."""
    corpus = load_corpus()
    sets = {split: [(item.text, item.gait) for item in corpus[split]] for split in ("train", *LISTED_SPLITS)}
    for name in HAND_WRITTEN_SETS:
        cases = load_cases(ROOT / "datasets" / "instructions" / f"{name}.tsv")
        sets[name] = [(case.text, case.gait) for case in cases]
    return sets


def gait_misses(encoder: LanguageGoalEncoder, rows: list[tuple[str, str]]) -> list[tuple[str, str, str]]:
    """``(text, expected gait, decoded gait or the reason it was not recognized)`` of each wrong gait."""
    results = encoder.interpret_batch([text for text, _ in rows])
    return [
        (text, gait, result.gait if result.recognized else f"not recognized: {result.reason}")
        for result, (text, gait) in zip(results, rows)
        if not (result.recognized and result.gait == gait)
    ]


def main() -> None:
    torch.set_num_threads(1)
    shipped = LanguageGoalEncoder.pretrained()
    sets = instruction_sets()
    misses = {}
    for rule in UNNAMED_GAIT_RULES:
        encoder = LanguageGoalEncoder(shipped.head, shipped.featurizer)
        encoder.config = dataclasses.replace(shipped.config, unnamed_gait=rule)
        misses[rule] = {name: gait_misses(encoder, rows) for name, rows in sets.items()}
    lines = [
        "# The gait of an instruction that names none",
        "",
        "`python examples/language_unnamed_gait.py`: the shipped encoder (v2), instructions with a wrong gait,",
        "by `EncoderConfig.unnamed_gait` (`network`: the gait head picks it; `default`: trot, the documented",
        "convention; shipped).",
        "",
        "| set | instructions | " + " | ".join(f"wrong gait, `{rule}`" for rule in UNNAMED_GAIT_RULES) + " |",
        "|---|---|" + "---|" * len(UNNAMED_GAIT_RULES),
    ]
    for name, rows in sets.items():
        counts = " | ".join(str(len(misses[rule][name])) for rule in UNNAMED_GAIT_RULES)
        lines.append(f"| {name} | {len(rows)} | {counts} |")
    for rule in UNNAMED_GAIT_RULES:
        lines += [
            "",
            f"## Wrong gaits with `{rule}` (all sets but train)",
            "",
            "| set | instruction | expected | decoded |",
        ]
        lines.append("|---|---|---|---|")
        for name in sets:
            if name != "train":
                lines += [f"| {name} | {text} | {gait} | {decoded} |" for text, gait, decoded in misses[rule][name]]
    text = "\n".join(lines) + "\n"
    Path(OUT_MD).write_text(text, encoding="utf-8")
    print(text)
    print(f"wrote {OUT_MD}")


if __name__ == "__main__":
    main()
