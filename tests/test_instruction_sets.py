"""The committed hand-written instruction sets are well formed and the held-out ones stay held out.

No encoder is loaded: this checks the files, not the scores (``examples/language_eval.py`` does that).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from dmloco_gym.gaits import COMMAND_RANGES, GAITS
from dmloco_gym.language import load_corpus

SETS = Path(__file__).resolve().parents[1] / "datasets" / "instructions"
FLAGS = ("clamped", "contradiction", "non_finite", "unknown_gait")


def rows(name: str) -> list[list[str]]:
    """Tab-separated rows of ``datasets/instructions/<name>``, without ``#`` lines."""
    lines = (SETS / name).read_text(encoding="utf-8").splitlines()
    return [line.split("\t") for line in lines if line.strip() and not line.startswith("#")]


def texts(name: str) -> set[str]:
    return {row[1].lower() for row in rows(name)}


@pytest.mark.parametrize("name", ["handwritten.tsv", "heldout.tsv"])
def test_goal_sets_are_well_formed(name):
    table = rows(name)
    assert len(table) >= 200
    for row in table:
        assert len(row) == 6, row
        assert row[2] in GAITS, row
        for value, (low, high) in zip(map(float, row[3:]), COMMAND_RANGES):
            assert low <= value <= high, row
    assert len({row[1] for row in table}) == len(table), f"{name} repeats an instruction"


@pytest.mark.parametrize("name", ["flagged.tsv", "heldout_flagged.tsv"])
def test_flagged_sets_are_well_formed(name):
    table = rows(name)
    assert len(table) >= 50
    assert all(len(row) == 2 and row[0] in FLAGS for row in table), name


def test_held_out_sets_share_no_instruction_with_the_tuned_sets_or_the_corpus():
    corpus = {i.text.lower() for split in load_corpus().values() for i in split}
    assert not texts("heldout.tsv") & texts("handwritten.tsv")
    assert not texts("heldout_flagged.tsv") & texts("flagged.tsv")
    assert not (texts("heldout.tsv") | texts("heldout_flagged.tsv")) & corpus
