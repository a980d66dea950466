"""Instruction corpus (dmloco_gym.language.corpus) and language goal encoder (dmloco_algos.language.encoder)."""

from __future__ import annotations

import math
import socket
from pathlib import Path

import numpy as np
import pytest
import torch

from dmloco_algos.language.encoder import (
    FORMAT_VERSION,
    PRETRAINED_PATH,
    STOP_GOAL,
    EncoderConfig,
    GoalHead,
    LanguageGoalEncoder,
    parse_quantities,
)
from dmloco_gym.gaits import COMMAND_RANGES, GAITS, GOAL_SIZE, VY_RANGE
from dmloco_gym.language.corpus import (
    CORES,
    DATASET_DIR,
    DEFAULT_GAIT,
    HELD_OUT_COMBOS,
    LEAD_INS,
    SPLITS,
    Instruction,
    generate_corpus,
    generate_distractors,
    vague_speed,
    write_corpus,
)

SMALL_N = 400


@pytest.fixture(scope="module")
def corpus() -> list[Instruction]:
    return generate_corpus(seed=0, n=3000)


def _by_split(instructions):
    return {s: [i for i in instructions if i.split == s] for s in SPLITS}


# ---- corpus ---------------------------------------------------------------------------------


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
        shipped = DATASET_DIR / name
        assert shipped.exists(), f"{shipped} missing; run `python -m dmloco_gym.language.corpus`"
        assert shipped.read_bytes() == path.read_bytes(), f"{shipped} is stale; regenerate it"


# ---- number reader --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("trot at 0.5 m/s", [(0.5, "linear")]),
        ("pace at zero point three five meters per second", [(0.35, "linear")]),
        ("three quarters of a metre per second", [(0.75, "linear")]),
        ("half a metre a second", [(0.5, "linear")]),
        ("forty-five centimetres per second", [(0.45, "linear")]),
        ("spin at 20 deg/s for 5 seconds", [(math.radians(20), "angular"), (5.0, "duration")]),
        ("point four rad/s", [(0.4, "angular")]),
        ("bounce on all four legs at 0.3", [(4.0, "bare"), (0.3, "bare")]),
        ("at this point, go", []),
        ("bound backwards very slowly", [(0.1, "vague")]),
        ("trot as fast as you can for 3 s", [(1.0, "vague"), (3.0, "duration")]),
        ("a fast breakfast", [(0.7, "vague")]),
    ],
)
def test_parse_quantities(text, expected):
    found = [(q.value, q.kind) for q in parse_quantities(text)]
    assert len(found) == len(expected)
    for (value, kind), (want_value, want_kind) in zip(found, expected):
        assert kind == want_kind and value == pytest.approx(want_value)


# ---- encoder --------------------------------------------------------------------------------


def _refuse_network(*args, **kwargs):
    raise OSError("network access is disabled in this test")


@pytest.fixture(scope="module")
def encoder() -> LanguageGoalEncoder:
    """The shipped encoder, loaded and warmed up with every socket connection refused."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("HF_HUB_OFFLINE", "1")
        patch.setenv("TRANSFORMERS_OFFLINE", "1")
        patch.setattr(socket.socket, "connect", _refuse_network)
        patch.setattr(socket, "create_connection", _refuse_network)
        torch.set_num_threads(1)
        loaded = LanguageGoalEncoder.pretrained()
        loaded.interpret("trot forward")  # loads MiniLM while the network is off
    return loaded


def test_shipped_weights_are_small():
    assert PRETRAINED_PATH.stat().st_size < 2 * 1024 * 1024


@pytest.mark.parametrize(
    ("text", "gait", "velocity"),
    [
        ("trot forward at 0.5 m/s", "trot", (0.5, 0.0, 0.0)),
        ("pronk in place", "pronk", (0.0, 0.0, 0.0)),
        ("bound backwards slowly", "bound", (-0.3, 0.0, 0.0)),
        ("pace to the left at 30 cm/s", "pace", (0.0, 0.3, 0.0)),
        ("Please trot while turning right at 0.2 rad/s", "trot", (0.0, 0.0, -0.2)),
    ],
)
def test_known_phrases(encoder, text, gait, velocity):
    result = encoder.interpret(text)
    assert result.recognized, result.reason
    assert result.gait == gait
    np.testing.assert_allclose(result.goal[:3], velocity, atol=0.1)
    assert result.goal[3 + GAITS.index(gait)] == 1.0


@pytest.mark.parametrize("text", ["make me a sandwich", "", "   ", "x" * 5000, "what's the weather in Oslo?"])
def test_nonsense_gives_the_flagged_stop_goal(encoder, text):
    result = encoder.interpret(text)
    assert not result.recognized
    assert result.reason
    assert result.gait == DEFAULT_GAIT
    np.testing.assert_array_equal(result.goal, STOP_GOAL)


def test_encode_batch_layout(encoder):
    texts = ["trot forward at full speed", "make me a sandwich", "strafe right at 0.6 m/s while hopping"]
    goals = encoder.encode(texts)
    assert goals.shape == (3, GOAL_SIZE) and goals.dtype == np.float32
    np.testing.assert_array_equal(goals[:, 3:].sum(axis=1), 1.0)
    for column, (low, high) in enumerate(COMMAND_RANGES):
        assert np.all((goals[:, column] >= low) & (goals[:, column] <= high))
    np.testing.assert_array_equal(goals[1], STOP_GOAL)
    assert encoder.encode([]).shape == (0, GOAL_SIZE)


def test_encoder_rejects_non_strings(encoder):
    with pytest.raises(TypeError):
        encoder.interpret(42)  # type: ignore[arg-type]
    with pytest.raises(TypeError):
        encoder.encode("one string, not a list")  # type: ignore[arg-type]


def test_save_load_round_trip(encoder, tmp_path: Path):
    path = encoder.save(tmp_path / "encoder.pt")
    assert not list(tmp_path.glob("*.tmp"))
    loaded = LanguageGoalEncoder.load(path, featurizer=encoder.featurizer)
    texts = ["trot forward at 0.5 m/s", "spin left slowly while pacing"]
    np.testing.assert_array_equal(loaded.encode(texts), encoder.encode(texts))
    assert loaded.config == encoder.config


def test_load_refuses_another_format_version(tmp_path: Path):
    head = GoalHead(EncoderConfig())
    path = LanguageGoalEncoder(head).save(tmp_path / "encoder.pt")
    checkpoint = torch.load(path, weights_only=True)
    checkpoint["format_version"] = FORMAT_VERSION + 1
    torch.save(checkpoint, path)
    with pytest.raises(ValueError, match="format version"):
        LanguageGoalEncoder.load(path)


def test_config_validation():
    with pytest.raises(ValueError, match="readout"):
        EncoderConfig(readout="bag-of-words")
    with pytest.raises(ValueError, match="min_confidence"):
        EncoderConfig(min_confidence=1.5)


@pytest.mark.slow
def test_training_entry_point_runs(tmp_path: Path):
    from dmloco_algos.language.encoder import train_language_encoder

    write_corpus(tmp_path / "corpus", n=200)
    metrics = train_language_encoder(tmp_path / "corpus", tmp_path / "encoder.pt", seed=0, epochs=2, cache_dir=None)
    assert {"val", "test"} <= metrics.keys()
    assert 0.0 <= metrics["test"]["gait_accuracy"] <= 1.0
    assert LanguageGoalEncoder.load(tmp_path / "encoder.pt").config == EncoderConfig()


def test_alignment_loss_scores_speed_only_on_moving_axes():
    from dmloco_algos.language.encoder import CLASSES, alignment_loss

    logits = torch.zeros(2, len(CLASSES))
    classes = torch.tensor([0, CLASSES.index("none")])
    target = torch.tensor([[0.5, 0.0, 0.0], [0.0, 0.0, 0.0]])
    moves = torch.tensor([[10.0, -10.0, -10.0], [10.0, 10.0, 10.0]])  # the distractor row is ignored
    speed = torch.tensor([[0.5, 7.0, -3.0], [9.0, 9.0, 9.0]])  # a still axis' speed is never used
    _, parts = alignment_loss(logits, moves, speed, classes, target)
    assert parts["mse"] == pytest.approx(0.0)
    assert parts["bce"] == pytest.approx(0.0, abs=1e-4)
    _, parts = alignment_loss(logits, -moves, speed + 0.1, classes, target)
    assert parts["mse"] == pytest.approx(0.01, rel=1e-4)
    assert parts["bce"] > 5.0


@pytest.mark.parametrize("readout", ["tokens", "sentence"])
def test_head_zeroes_axes_it_judges_still(readout):
    from dmloco_algos.language.encoder import MiniLMFeaturizer

    head = GoalHead(EncoderConfig(readout=readout)).eval()
    features = MiniLMFeaturizer()(["trot forward at 0.5 m/s", "pace left slowly"]).to_torch()
    with torch.no_grad():
        logits, moves, speed = head.outputs(**features)
        _, velocity = head(**features)
    assert logits.shape == (2, 5) and moves.shape == speed.shape == velocity.shape == (2, 3)
    torch.testing.assert_close(velocity, torch.where(moves > 0, speed, torch.zeros_like(speed)))


def test_decoding_does_not_depend_on_the_batch(encoder):
    alone = encoder.encode(["bound backwards slowly"])
    batched = encoder.encode(
        ["bound backwards slowly", "could you please trot forward at zero point six metres per second now"]
    )
    np.testing.assert_allclose(batched[:1], alone, atol=1e-5)


def test_language_policy_exposes_its_encoder():
    from dmloco_algos.experts.reference import reference_controller
    from dmloco_algos.language.policy import LanguagePolicy

    encoder = LanguageGoalEncoder(GoalHead(EncoderConfig()))
    inner = reference_controller()
    policy = LanguagePolicy(inner, encoder)
    assert policy.encoder is encoder
    assert (policy.privileged_obs, policy.history_length) == (inner.privileged_obs, inner.history_length)


def test_language_evaluation_needs_an_encoder(capsys):
    from dmloco_algos.cli import main

    assert main(["evaluate", "--policy", "reference", "--task", "language", "--episodes", "1"]) == 2
    assert "needs a policy with a language encoder" in capsys.readouterr().err


class _StubEncoder:
    """Decodes "pronk" to a pronk in place and anything else to a 0.4 m/s trot."""

    def interpret(self, text):
        from types import SimpleNamespace

        from dmloco_gym.gaits import make_goal

        gait, vx = ("pronk", 0.0) if "pronk" in text else ("trot", 0.4)
        return SimpleNamespace(goal=make_goal(vx, 0.0, 0.0, gait), gait=gait, recognized=True, reason="stub")


def test_language_wrapper_sets_the_goal_through_a_history_wrapper():
    import gymnasium as gym

    import dmloco_gym  # noqa: F401
    from dmloco_gym.wrappers import FrameHistory, LanguageGoalWrapper

    env = LanguageGoalWrapper(FrameHistory(gym.make("DMLoco-MultiGait-v0"), 5), _StubEncoder())
    observation, info = env.reset(seed=0, options={"instruction": "trot forward"})
    assert observation["goal"].shape == (5, GOAL_SIZE)
    np.testing.assert_allclose(observation["goal"][-1], _StubEncoder().interpret("trot").goal, atol=1e-6)
    assert info["language"]["instruction"] == "trot forward"
    env.set_instruction("now pronk")
    observation, _, _, _, info = env.step(np.zeros(12, dtype=np.float32))
    np.testing.assert_allclose(observation["goal"][-1], _StubEncoder().interpret("pronk").goal, atol=1e-6)
    assert info["language"]["gait"] == "pronk"
    env.close()
