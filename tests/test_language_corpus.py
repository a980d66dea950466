"""The instruction corpus (dmloco_gym.language): number words, templates, splits, files and ``dmloco corpus``."""

from __future__ import annotations

import configparser
import inspect
from pathlib import Path

import pytest

from dmloco_gym.gaits import COMMAND_RANGES, GAITS, GOAL_SIZE, VY_RANGE
from dmloco_gym.language import (
    CORES,
    CORPUS_DIR,
    CORPUS_SEED,
    CORPUS_SIZE,
    HELD_OUT_COMBOS,
    LEAD_INS,
    SPLITS,
    Instruction,
    distractor_count,
    generate_corpus,
    generate_distractors,
    load_corpus,
    load_distractors,
    vague_speed,
    write_corpus,
)

SMALL_N = 400
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def corpus() -> list[Instruction]:
    return generate_corpus(seed=0, n=3000)


def _by_split(instructions):
    return {s: [i for i in instructions if i.split == s] for s in SPLITS}


def test_corpus_is_deterministic_under_a_seed():
    assert generate_corpus(seed=5, n=SMALL_N) == generate_corpus(seed=5, n=SMALL_N)
    assert generate_corpus(seed=5, n=SMALL_N) != generate_corpus(seed=6, n=SMALL_N)
    assert generate_distractors(seed=5, n=100) == generate_distractors(seed=5, n=100)


def test_corpus_size_split_and_ranges(corpus):
    sizes = {s: len(v) for s, v in _by_split(corpus).items()}
    assert sizes == {"train": 2400, "val": 300, "test": 300}
    assert len({i.text.lower() for i in corpus}) == len(corpus)
    for instruction in corpus:
        assert instruction.gait in GAITS
        for value, (low, high) in zip((instruction.vx, instruction.vy, instruction.wz), COMMAND_RANGES):
            assert low <= value <= high
        assert instruction.goal.shape == (GOAL_SIZE,)


def test_corpus_covers_gaits_and_speed_forms(corpus):
    assert {i.gait for i in corpus} == set(GAITS)
    forms = {f.split(":")[0].split("+")[0] for i in corpus for f in i.speed_forms}
    assert {"digits", "decimal_words", "fraction_words", "cardinal_words", "vague", "unspecified"} <= forms
    assert any(i.vx < 0 for i in corpus) and any(i.vy > 0 for i in corpus) and any(i.wz < 0 for i in corpus)
    assert any(i.vx == i.vy == i.wz == 0.0 for i in corpus)


def test_splits_share_no_templates(corpus):
    split = _by_split(corpus)
    templates = {s: {i.template_id for i in split[s]} for s in SPLITS}
    assert not templates["train"] & templates["val"]
    assert not templates["train"] & templates["test"]
    assert not templates["val"] & templates["test"]
    owner = {part.id: part.split for part in (*LEAD_INS, *CORES)}
    for instruction in corpus:
        lead, core = instruction.template_id.split("/")[0].split("+")
        parts = {owner[lead], owner[core]}
        if instruction.split == "train":
            assert parts == {"train"}
        else:
            assert instruction.split in parts and parts <= {"train", instruction.split}


@pytest.mark.parametrize("held_split", ["val", "test"])
def test_held_out_number_combos(corpus, held_split):
    split = _by_split(corpus)
    used = {s: {c for i in split[s] for c in i.combos} for s in SPLITS}
    held = HELD_OUT_COMBOS[held_split]
    assert used[held_split] & held == held, "every held-out combo should occur in its split"
    for other in set(SPLITS) - {held_split}:
        assert not used[other] & held
    # each part of a held-out combo is seen in train, in another pairing
    train_numbers = {c.split("+", 1)[0] for c in used["train"]}
    train_units = {c.split("+", 1)[1] for c in used["train"]}
    for combo in held:
        number_form, unit_form = combo.split("+", 1)
        assert number_form in train_numbers and unit_form in train_units


def test_every_category_occurs_in_every_split_and_is_what_it_says(corpus):
    from dmloco_gym.language import CATEGORIES
    from dmloco_gym.language.templates import TYPO_WORDS, _misspellings
    from dmloco_gym.language.vocabulary import AXIS_MAX, OTHER_UNITS

    misspelt = {m.lower() for word in TYPO_WORDS for m in _misspellings(word)}

    for split, rows in _by_split(corpus).items():
        assert {c for i in rows for c in i.categories} == set(CATEGORIES), split
    for instruction in corpus:
        words = {w.strip(",.!?:;").lower() for w in instruction.text.split()}
        combos = [f.split("+", 1) for f in instruction.combos]
        categories = set(instruction.categories)
        assert ("units" in categories) == any(unit in OTHER_UNITS for _, unit in combos), instruction
        assert ("numbers" in categories) == any(number == "decimal_comma" for number, _ in combos), instruction
        if "range" in categories:  # labelled at the edge of some axis' range
            values = {"vx": instruction.vx, "vy": instruction.vy, "wz": instruction.wz}
            assert any(abs(values[a]) == AXIS_MAX[a] for a in values), instruction
        if "terse" in categories:
            assert "=" in instruction.text or ":" in instruction.text or set(instruction.speed_forms) == {"structured"}
        assert ("typos" in categories) == bool(words & misspelt), instruction


def test_a_speed_beyond_the_range_is_labelled_at_its_edge():
    import random

    from dmloco_gym.language.units import parse_quantities
    from dmloco_gym.language.vocabulary import AXIS_MAX, speed_phrase

    rng, seen = random.Random(4), 0
    for _ in range(3000):
        axis = rng.choice(("vx", "vy", "wz"))
        speed = speed_phrase(axis, "train", rng)
        if speed.beyond_range:
            seen += 1
            (quantity,) = parse_quantities(speed.text)
            assert quantity.value > AXIS_MAX[axis] and speed.magnitude == AXIS_MAX[axis], speed
    assert seen > 50


def test_a_misspelling_keeps_the_first_letter_and_is_no_vocabulary_word():
    import random

    from dmloco_gym.language.templates import TYPO_WORDS, misspell

    rng = random.Random(0)
    for _ in range(200):
        text = misspell("trot forward while turning left", rng)
        changed = [(a, b) for a, b in zip("trot forward while turning left".split(), text.split()) if a != b]
        assert len(changed) == 1
        before, after = changed[0]
        assert after[0] == before[0] and after not in TYPO_WORDS and abs(len(after) - len(before)) <= 1
    assert misspell("stand still", rng) is None


def test_vague_speeds_are_clamped_to_the_axis():
    assert vague_speed("slowly", "vx") == 0.3
    assert vague_speed("at full speed", "vx") == 1.0
    assert vague_speed("at full speed", "vy") == VY_RANGE[1]
    assert vague_speed("briskly", "wz") == 0.5


def test_instruction_json_round_trip(corpus):
    for instruction in corpus[:20]:
        assert Instruction.from_json(instruction.to_json()) == instruction


def test_shipped_corpus_files_are_up_to_date(tmp_path):
    written = write_corpus(tmp_path)
    for name, path in written.items():
        shipped = CORPUS_DIR / name
        assert shipped.exists(), f"{shipped} missing; run `dmloco corpus`"
        assert shipped.read_bytes() == path.read_bytes(), f"{shipped} is stale; regenerate it"


# ---- one home for the corpus' size and seed (the old `--n 3000` trap) ---------------------


def test_default_corpus_size_is_the_shipped_size():
    from dmloco_algos.cli import build_parser

    assert sum(len(rows) for rows in load_corpus().values()) == CORPUS_SIZE == 6000
    assert sum(len(rows) for rows in load_distractors().values()) == distractor_count(CORPUS_SIZE)
    for function in (generate_corpus, write_corpus):
        parameters = inspect.signature(function).parameters
        assert (parameters["n"].default, parameters["seed"].default) == (CORPUS_SIZE, CORPUS_SEED)
    distractors = inspect.signature(generate_distractors).parameters
    assert (distractors["n"].default, distractors["seed"].default) == (distractor_count(CORPUS_SIZE), CORPUS_SEED)
    args = build_parser().parse_args(["corpus"])
    assert (args.n, args.seed, args.out) == (CORPUS_SIZE, CORPUS_SEED, CORPUS_DIR)


def test_dmloco_corpus_with_defaults_regenerates_the_shipped_files(tmp_path, capsys):
    from dmloco_algos.cli import main

    assert main(["corpus", "--out", str(tmp_path)]) == 0
    names = sorted(path.name for path in tmp_path.iterdir())
    assert names == sorted(path.name for path in CORPUS_DIR.iterdir())
    for name in names:
        assert (tmp_path / name).read_bytes() == (CORPUS_DIR / name).read_bytes(), name
    assert str(tmp_path / "test.jsonl") in capsys.readouterr().out


def test_dmloco_corpus_writes_a_small_corpus(tmp_path):
    from dmloco_algos.cli import main

    assert main(["corpus", "--n", "100", "--seed", "3", "--out", str(tmp_path / "small")]) == 0
    corpus, distractors = load_corpus(tmp_path / "small"), load_distractors(tmp_path / "small")
    assert {s: len(rows) for s, rows in corpus.items()} == {"train": 80, "val": 10, "test": 10}
    assert [i for s in SPLITS for i in corpus[s]] == generate_corpus(seed=3, n=100)
    assert sum(len(rows) for rows in distractors.values()) <= distractor_count(100)
    assert "dmloco corpus --seed 3 --n 100" in (tmp_path / "small" / "README.md").read_text()


def test_dmloco_corpus_refuses_a_corpus_too_small_to_split(tmp_path, capsys):
    from dmloco_algos.cli import main

    assert main(["corpus", "--n", "50", "--out", str(tmp_path)]) == 2
    assert "n=50" in capsys.readouterr().err


def test_missing_corpus_names_the_command_that_writes_it(tmp_path):
    with pytest.raises(FileNotFoundError, match="dmloco corpus --out"):
        load_corpus(tmp_path)


# ---- the shipped corpus is package data ----------------------------------------------------


def test_shipped_corpus_is_package_data():
    package = REPO / "dmloco_gym"
    assert CORPUS_DIR.resolve().is_relative_to(package)
    setup = configparser.ConfigParser()
    setup.read(REPO / "setup.cfg")
    patterns = [p.strip() for p in setup["options.package_data"]["dmloco_gym"].split(",")]
    relative = CORPUS_DIR.resolve().relative_to(package).as_posix()
    assert f"{relative}/*" in patterns
    pointer = (REPO / "datasets" / "instructions" / "README.md").read_text()
    assert "dmloco_gym/language/data" in pointer and f"{CORPUS_SIZE:,} instructions" in pointer
