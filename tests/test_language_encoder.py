"""The language goal encoder (dmloco_algos.language): number reader, features, head, loss, decoding, checkpoints."""

from __future__ import annotations

import dataclasses
import math
import socket
from pathlib import Path

import numpy as np
import pytest
import torch

from dmloco_algos.language import (
    CLASSES,
    FORMAT_VERSION,
    PRETRAINED_PATH,
    STOP_GOAL,
    EncoderConfig,
    GoalHead,
    LanguageGoalEncoder,
    MiniLMFeaturizer,
    alignment_loss,
    parse_quantities,
)
from dmloco_gym.gaits import COMMAND_RANGES, GAITS, GOAL_SIZE
from dmloco_gym.language import DEFAULT_GAIT
from dmloco_gym.language.reading import read_instruction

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


@pytest.mark.parametrize(
    ("text", "gait"),
    [
        ("go forward at full speed, bounding, for five seconds", "bound"),
        ("move right at top speed, all four legs together, thank you", "pronk"),
        ("go on and move without going anywhere, with the left legs together and the right legs together", "pace"),
    ],
)
def test_a_gait_the_text_names_is_the_gait(encoder, text, gait):
    result = encoder.interpret(text)
    assert result.recognized, result.reason
    assert result.gait == gait


def test_a_text_that_names_no_gait_gets_the_default_gait_whatever_the_network_leans_to(encoder):
    text = "go forward at 0.4 m/s"
    reading = read_instruction(text)
    assert reading.gait is None
    logits = np.zeros(len(CLASSES))
    logits[CLASSES.index("pace")], logits[CLASSES.index("none")] = 8.0, -8.0  # the network sure it is a pace
    velocity = np.array([0.4, 0.0, 0.0])
    attention = np.zeros((encoder.config.max_quantities, 3))
    assert encoder.decide(logits, velocity, reading, attention).gait == "trot"
    network = LanguageGoalEncoder(encoder.head)
    network.config = dataclasses.replace(encoder.config, unnamed_gait="network")
    assert network.decide(logits, velocity, reading, attention).gait == "pace"
    logits[CLASSES.index("none")] = 20.0  # no locomotion still rejects
    assert not encoder.decide(logits, velocity, reading, attention).recognized


@pytest.mark.parametrize(
    "text",
    ["go backward at 0.55 m/s with diagonal legs together", "go ahead at 0.3 m/s while turning right at 0.25 rad/s"],
)
def test_no_sideways_motion_without_a_side_or_a_sideways_word(encoder, text):
    result = encoder.interpret(text)
    assert result.recognized, result.reason
    assert result.goal[1] == 0.0


@pytest.mark.parametrize(
    ("text", "axis", "value"),
    [("rotate left at 200 deg/s", 2, 0.5), ("spin clockwise at 3 rad/s", 2, -0.5), ("trot backward at 9 m/s", 0, -1.0)],
)
def test_the_texts_direction_gives_the_sign_even_far_out_of_range(encoder, text, axis, value):
    result = encoder.interpret(text)
    assert result.recognized and result.clamped, result.reason
    assert result.goal[axis] == pytest.approx(value)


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
    with pytest.raises(ValueError, match="unnamed_gait='guess'"):
        EncoderConfig(unnamed_gait="guess")


def test_alignment_loss_scores_speed_only_on_moving_axes():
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


def test_onnx_runtime_minilm_gives_the_pytorch_features(tmp_path, monkeypatch):
    monkeypatch.setenv("DMLOCO_CACHE_DIR", str(tmp_path))
    texts = ["trot forward at 0.5 m/s", "pace left slowly while turning right at 0.2 rad/s", "stop"]
    in_torch = MiniLMFeaturizer(backend="torch")(texts)
    onnx = MiniLMFeaturizer(backend="onnx")
    in_onnx = onnx(texts)
    assert len(list(tmp_path.glob("minilm-*.onnx"))) == 1  # exported once, into the cache
    for name in ("sentence", "tokens"):
        np.testing.assert_allclose(getattr(in_onnx, name), getattr(in_torch, name), atol=1e-5)
    for name in ("token_mask", "token_slot", "kinds", "values", "mask"):
        np.testing.assert_array_equal(getattr(in_onnx, name), getattr(in_torch, name))
    with pytest.raises(ValueError, match="backend='tensorflow'"):
        MiniLMFeaturizer(backend="tensorflow")
