"""Instruction corpus: free-form English locomotion commands with their goal labels.

The paper trains its language encoder on 1,000 GPT-4 instructions split 8:1:1. No language
model is available here, so this module generates the corpus itself, deterministically from a
seed, by filling hand-written phrase templates. Every instruction carries the goal it means,
``(vx, vy, wz, gait)`` in the layout of :mod:`dmloco_gym.gaits`, and every value lies inside
:data:`~dmloco_gym.gaits.VX_RANGE`, :data:`~dmloco_gym.gaits.VY_RANGE` and
:data:`~dmloco_gym.gaits.WZ_RANGE`.

Conventions
-----------
- Body frame: ``vx`` > 0 is forward, ``vy`` > 0 is to the robot's left, ``wz`` > 0 is a
  counter-clockwise (left) turn seen from above.
- A speed is given as digits (``0.5 m/s``), decimal words (``zero point five metres per
  second``), a fraction (``three quarters of a metre per second``), whole centimetres or degrees
  (``forty cm/s``, ``20 deg/s``), a bare number (``at 0.4``), or a vague adverb looked up in
  :data:`VAGUE_SPEEDS`; an axis that moves without any stated speed uses
  :data:`UNSPECIFIED_SPEED`. Vague speeds are clamped to the axis' range (``at full speed`` is
  1.0 m/s forward, 0.6 m/s sideways, 0.5 rad/s turning).
- Instructions that name no gait ("walk forward", "stand still") are labelled
  :data:`DEFAULT_GAIT`.

Split rule (train / val / test = 8 : 1 : 1)
-------------------------------------------
An instruction is a *frame* filled with a *motion phrase* and slot words. A frame is a lead-in
(``"I want you to "``, ``"could you "``, or nothing) followed by a core clause (``"switch to
{noun} and {vp}"``) and a filler suffix (``" for 5 seconds"``). Its ``template_id`` is
``"<lead-in id>+<core id>/<motion phrase id>"``.

1. Every lead-in (:data:`LEAD_INS`) and core (:data:`CORES`) is owned by one split (its
   ``split`` field). Train instructions use train parts only. A val (test) instruction uses at
   least one val-owned (test-owned) part, the other part from train or val (test); so no val or
   test frame occurs in train, and val and test share none either.
2. Every numeric speed has a *combo* ``"<number form>+<unit form>"`` (e.g.
   ``"decimal_words+meters per second"``). The combos in :data:`HELD_OUT_COMBOS` ``["val"]`` and
   ``["test"]`` appear only in that split; in val and test about half of the numeric speeds use
   one. Each held-out combo's number form and unit form both occur in train, in other pairings.
3. Slot vocabulary (gait synonyms, directions, suffixes, vague adverbs, motion phrases) is
   shared by all splits; split sizes are ``round(0.8 n)``, ``round(0.1 n)`` and the rest; a text never occurs
   twice in the corpus.

Non-instructions (:func:`generate_distractors`: "make me a sandwich", keyboard mashes, ...) are
split the same way, by template, for training and testing a "no locomotion" outcome.
"""

from __future__ import annotations

import json
import math
import os
import random
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from dmloco_gym.gaits import GAITS, VX_RANGE, VY_RANGE, WZ_RANGE, make_goal, validate_command
from dmloco_gym.io import atomic_write_text

SPLITS: tuple[str, ...] = ("train", "val", "test")
CORPUS_SIZE: int = 6000
"""Instructions in the shipped corpus (4,800 / 600 / 600), plus ``CORPUS_SIZE // 4`` distractors."""
SPLIT_FRACTIONS: dict[str, float] = {"train": 0.8, "val": 0.1, "test": 0.1}

DEFAULT_GAIT: str = "trot"
"""Gait of an instruction that names none, and of the STOP goal."""

VAGUE_SPEEDS: dict[str, float] = {
    # adverbial phrase: speed magnitude (m/s when moving, rad/s when turning), before clamping
    "very slowly": 0.1,
    "at a crawl": 0.1,
    "inch by inch": 0.1,
    "slowly": 0.3,
    "gently": 0.3,
    "unhurriedly": 0.3,
    "at a gentle pace": 0.3,
    "at a moderate speed": 0.5,
    "steadily": 0.5,
    "at a normal speed": 0.5,
    "briskly": 0.7,
    "quickly": 0.7,
    "fast": 0.7,
    "at a brisk pace": 0.7,
    "at full speed": 1.0,
    "at top speed": 1.0,
    "as fast as you can": 1.0,
    "flat out": 1.0,
}
"""The one table from vague speed words to numbers; clamp with :func:`vague_speed`."""

UNSPECIFIED_SPEED: float = VAGUE_SPEEDS["at a moderate speed"]
"""Speed of an axis that an instruction moves without saying how fast ("trot forward")."""

AXIS_MAX: dict[str, float] = {"vx": VX_RANGE[1], "vy": VY_RANGE[1], "wz": WZ_RANGE[1]}
"""Largest magnitude per axis; the ranges are symmetric."""

# --------------------------------------------------------------------------------------------
# Number words: shared with the number parser of the language encoder (one home).
# --------------------------------------------------------------------------------------------

ONES: tuple[str, ...] = (
    "zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten",
    "eleven", "twelve", "thirteen", "fourteen", "fifteen", "sixteen", "seventeen", "eighteen",
    "nineteen",
)  # fmt: skip
"""English words for 0..19; ``ONES[i]`` is ``i``."""
TENS: dict[str, int] = {
    "twenty": 20, "thirty": 30, "forty": 40, "fifty": 50, "sixty": 60, "seventy": 70,
    "eighty": 80, "ninety": 90,
}  # fmt: skip
FRACTIONS: dict[int, tuple[str, str]] = {
    # denominator: (singular, plural)
    2: ("half", "halves"),
    3: ("third", "thirds"),
    4: ("quarter", "quarters"),
    5: ("fifth", "fifths"),
    10: ("tenth", "tenths"),
}
"""Fraction words by denominator."""


def cardinal_words(value: int, rng: random.Random | None = None) -> str:
    """English words for an integer in [0, 100], e.g. ``35 -> "thirty-five"``.

    With ``rng`` the spelling varies ("thirty five", "a hundred").
    """
    if not 0 <= value <= 100:
        raise ValueError(f"cardinal_words covers 0..100, got {value}")
    if value == 100:
        return rng.choice(("one hundred", "a hundred")) if rng else "one hundred"
    if value < 20:
        return ONES[value]
    tens = next(word for word, number in TENS.items() if number == value // 10 * 10)
    if value % 10 == 0:
        return tens
    joiner = rng.choice(("-", " ")) if rng else "-"
    return f"{tens}{joiner}{ONES[value % 10]}"


def decimal_words(value: float, rng: random.Random | None = None) -> str:
    """Digit-by-digit reading of a decimal, e.g. ``0.35 -> "zero point three five"``."""
    text = f"{value:.2f}".rstrip("0")
    text = text + "0" if text.endswith(".") else text
    whole, fraction = text.split(".")
    digits = " ".join(ONES[int(d)] for d in fraction)
    lead = "" if whole == "0" and rng is not None and rng.random() < 0.5 else ONES[int(whole)] + " "
    return f"{lead}point {digits}"


def fraction_words(numerator: int, denominator: int, rng: random.Random | None = None) -> str:
    """A fraction as a determiner phrase before a singular unit: ``(3, 4) -> "three quarters of a"``."""
    singular, plural = FRACTIONS[denominator]
    if numerator == 1 and denominator == 2:
        return rng.choice(("half a", "one half of a")) if rng else "half a"
    if numerator == 1:
        article = rng.choice(("a", "one")) if rng else "a"
        return f"{article} {singular} of a"
    return f"{ONES[numerator]} {plural} of a"


# --------------------------------------------------------------------------------------------
# Speed phrases
# --------------------------------------------------------------------------------------------

NUMBER_FORMS: tuple[str, ...] = (
    "digits", "digits_padded", "decimal_words", "fraction_words", "cardinal_digits",
    "cardinal_words",
)  # fmt: skip
"""How a numeric speed is written: ``0.5``, ``0.50``, ``zero point five``, ``half a``, ``50``,
``fifty``."""


@dataclass(frozen=True)
class UnitForm:
    """One way of writing a speed unit.

    :param name: the unit as written in plural, also its key in combos.
    :param family: ``"linear"`` (m/s) or ``"angular"`` (rad/s); ``"any"`` for a bare number.
    :param scale: SI value of one written unit (0.01 for cm/s, pi/180 for deg/s).
    :param number_forms: the number forms this unit is written with.
    :param singular: the unit after a fraction ("metre per second").
    """

    name: str
    family: str
    scale: float
    number_forms: tuple[str, ...]
    singular: str = ""


_DECIMALS = ("digits", "digits_padded", "decimal_words")
_WHOLES = ("cardinal_digits", "cardinal_words")
UNIT_FORMS: tuple[UnitForm, ...] = (
    UnitForm("m/s", "linear", 1.0, _DECIMALS),
    UnitForm("metres per second", "linear", 1.0, (*_DECIMALS, "fraction_words"), "metre per second"),
    UnitForm("meters per second", "linear", 1.0, (*_DECIMALS, "fraction_words"), "meter per second"),
    UnitForm("metres a second", "linear", 1.0, ("digits", "decimal_words", "fraction_words"), "metre a second"),
    UnitForm("cm/s", "linear", 0.01, _WHOLES),
    UnitForm("centimetres per second", "linear", 0.01, _WHOLES),
    UnitForm("centimeters per second", "linear", 0.01, _WHOLES),
    UnitForm("rad/s", "angular", 1.0, _DECIMALS),
    UnitForm("radians per second", "angular", 1.0, (*_DECIMALS, "fraction_words"), "radian per second"),
    UnitForm("deg/s", "angular", math.pi / 180.0, _WHOLES),
    UnitForm("degrees per second", "angular", math.pi / 180.0, _WHOLES),
    UnitForm("bare", "any", 1.0, ("digits",)),
)  # fmt: skip
"""Every unit spelling of the corpus; ``bare`` writes the number alone ("at 0.4")."""

ALL_COMBOS: tuple[str, ...] = tuple(f"{n}+{u.name}" for u in UNIT_FORMS for n in u.number_forms)
"""Every ``"<number form>+<unit form>"`` the generator can write."""

HELD_OUT_COMBOS: dict[str, frozenset[str]] = {
    "val": frozenset(
        {
            "decimal_words+rad/s",
            "cardinal_words+cm/s",
            "fraction_words+metres a second",
            "digits_padded+meters per second",
        }
    ),
    "test": frozenset(
        {
            "decimal_words+meters per second",
            "cardinal_digits+degrees per second",
            "fraction_words+radians per second",
            "digits_padded+rad/s",
            "cardinal_words+centimeters per second",
        }
    ),
}
"""Number-form/unit pairings that occur only in val or only in test."""

FRACTION_VALUES: tuple[tuple[int, int], ...] = ((1, 10), (1, 5), (1, 4), (1, 3), (1, 2), (2, 3), (3, 4))
HELD_OUT_FRACTION_OF_NUMERIC: float = 0.5
"""Share of numeric speeds in val/test that use one of that split's held-out combos."""

NUMERIC_PREFIXES: dict[str, tuple[str, ...]] = {
    "linear": ("at ", "at ", "at ", "at a speed of ", "with a speed of ", ""),
    "angular": ("at ", "at ", "at a rate of ", "at a yaw rate of ", ""),
}


def vague_speed(phrase: str, axis: str) -> float:
    """Magnitude of a vague speed ``phrase`` on ``axis`` (``"vx"``, ``"vy"``, ``"wz"``), clamped."""
    return min(VAGUE_SPEEDS[phrase], AXIS_MAX[axis])


@dataclass(frozen=True)
class SpeedPhrase:
    """A rendered speed: its words, its magnitude in SI units and how it was written."""

    text: str
    magnitude: float
    form: str  # combo ("digits+m/s"), "vague:<phrase>" or "unspecified"


def _allowed_combos(split: str) -> tuple[list[str], list[str]]:
    """Combos a split may use: (ordinary, held out for this split)."""
    others = {c for s, combos in HELD_OUT_COMBOS.items() for c in combos if s != split}
    own = HELD_OUT_COMBOS.get(split, frozenset())
    ordinary = [c for c in ALL_COMBOS if c not in others and c not in own]
    return ordinary, sorted(own)


def _unit(name: str) -> UnitForm:
    return next(u for u in UNIT_FORMS if u.name == name)


def _combos_for_axis(combos: Iterable[str], axis: str) -> list[str]:
    """The combos whose unit can express a speed on ``axis``."""
    family = "angular" if axis == "wz" else "linear"
    return [c for c in combos if _unit(c.split("+", 1)[1]).family in (family, "any")]


def _numeric_magnitudes(number_form: str, unit: UnitForm, axis_max: float) -> list[tuple]:
    """Candidate values for a number form and unit: ``(written value, SI magnitude)`` pairs."""
    if number_form == "fraction_words":
        return [(f, f[0] / f[1]) for f in FRACTION_VALUES if f[0] / f[1] <= axis_max]
    if number_form in _WHOLES:
        step_max = int(math.floor(axis_max / unit.scale + 1e-9))
        low = 5 if unit.family == "angular" else 10
        return [(k, k * unit.scale) for k in range(low, step_max + 1, 5)]
    top = int(round(axis_max * 20))
    return [(k / 20, k / 20) for k in range(2, top + 1)]


def _render_number(number_form: str, written, rng: random.Random) -> str:
    if number_form == "digits":
        return f"{written:g}"
    if number_form == "digits_padded":
        return f"{written:.2f}"
    if number_form == "decimal_words":
        return decimal_words(written, rng)
    if number_form == "fraction_words":
        return fraction_words(*written, rng)
    if number_form == "cardinal_digits":
        return str(written)
    return cardinal_words(written, rng)


def _numeric_speed(combo: str, axis: str, rng: random.Random) -> SpeedPhrase:
    """Render a numeric speed for ``axis`` written as ``combo``."""
    number_form, unit_name = combo.split("+", 1)
    unit = _unit(unit_name)
    written, magnitude = rng.choice(_numeric_magnitudes(number_form, unit, AXIS_MAX[axis]))
    number = _render_number(number_form, written, rng)
    if unit.name == "bare":
        quantity = number
    elif number_form == "fraction_words":
        quantity = f"{number} {unit.singular}"
    else:
        quantity = f"{number} {unit.name}"
    family = "angular" if axis == "wz" else "linear"
    prefix = rng.choice(NUMERIC_PREFIXES[family]) if unit.name != "bare" else "at "
    return SpeedPhrase(prefix + quantity, float(magnitude), combo)


def _speed_phrase(axis: str, split: str, rng: random.Random) -> SpeedPhrase:
    """Sample how fast ``axis`` moves and how that is said, obeying the split's combo rule."""
    draw = rng.random()
    if draw < 0.07:
        return SpeedPhrase("", min(UNSPECIFIED_SPEED, AXIS_MAX[axis]), "unspecified")
    if draw < 0.32:
        phrase = rng.choice(sorted(VAGUE_SPEEDS))
        return SpeedPhrase(phrase, vague_speed(phrase, axis), f"vague:{phrase}")
    ordinary, own = (_combos_for_axis(combos, axis) for combos in _allowed_combos(split))
    use_own = own and rng.random() < HELD_OUT_FRACTION_OF_NUMERIC
    return _numeric_speed(rng.choice(own if use_own else ordinary), axis, rng)


# --------------------------------------------------------------------------------------------
# Words for gaits, directions and fillers
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GaitWords:
    """Ways to name one gait: imperative verb, gerund, noun phrase and bare name."""

    verbs: tuple[str, ...]
    gerunds: tuple[str, ...]
    nouns: tuple[str, ...]
    names: tuple[str, ...]


GAIT_WORDS: dict[str, GaitWords] = {
    "trot": GaitWords(
        ("trot", "jog-trot", "trot along"),
        ("trotting", "jog-trotting"),
        ("a trot", "a trotting gait", "a trot gait", "a diagonal trot"),
        ("trot", "trotting"),
    ),
    "bound": GaitWords(
        ("bound", "leap", "do a gallop-like bound"),
        ("bounding", "leaping"),
        ("a bound", "a bounding gait", "a gallop-like bound", "a leaping gait"),
        ("bound", "bounding"),
    ),
    "pace": GaitWords(
        ("pace", "amble"),
        ("pacing", "ambling"),
        ("a pace gait", "a pacing gait", "an amble", "an ambling gait"),
        ("pace", "pacing"),
    ),
    "pronk": GaitWords(
        ("pronk", "hop", "jump on all fours", "stot", "bounce on all four legs"),
        ("pronking", "hopping", "jumping on all fours", "stotting", "bouncing on all four legs"),
        ("a pronk", "a pronking gait", "a hopping gait", "a stotting gait"),
        ("pronk", "pronking"),
    ),
}
"""Synonyms per gait; the keys are :data:`~dmloco_gym.gaits.GAITS`."""

X_WORDS: dict[int, tuple[str, ...]] = {
    1: ("forward", "forwards", "ahead", "straight ahead"),
    -1: ("backward", "backwards", "back", "in reverse"),
}
Y_WORDS: dict[int, tuple[str, ...]] = {
    1: ("sideways to the left", "to the left", "left", "leftward", "sideways left"),
    -1: ("sideways to the right", "to the right", "right", "rightward", "sideways right"),
}
SIDE_WORDS: dict[int, tuple[str, ...]] = {1: ("left", "to the left"), -1: ("right", "to the right")}
TURN_WORDS: dict[int, tuple[str, ...]] = {
    1: ("left", "to the left", "counter-clockwise", "anticlockwise", "counterclockwise"),
    -1: ("right", "to the right", "clockwise"),
}

SUFFIXES: tuple[str, ...] = (
    "", "", "", "", "", "", "", "", "", "", "", "", " please", " now", " right now", " immediately", ", thanks",
    ", thank you", " for a while", " for a few seconds", " for 5 seconds", " for ten seconds",
    " for 3 s", " for two minutes", " until I say stop",
)  # fmt: skip

# --------------------------------------------------------------------------------------------
# Sentence frames and motion phrases
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FramePart:
    """Half of a sentence frame: a lead-in ("I want you to ") or a core clause.

    Core slots: ``{verb}``/``{ing}``/``{noun}``/``{name}`` the gait, ``{motion}`` a motion
    complement ("forward at 0.5 m/s") or ``{vp}`` a motion verb phrase ("go forward at 0.5
    m/s"). A core without a gait slot is labelled :data:`DEFAULT_GAIT`. A frame is a lead-in
    followed by a core, plus a shared filler suffix; cores with ``takes_lead_in=False`` stand
    alone ("trotting forward ...").

    :param id: unique id; its first letter says the kind (``L`` lead-in, ``C`` core).
    :param pattern: the text with slots.
    :param split: the split that owns this part.
    :param weight: relative sampling weight.
    :param question: the lead-in makes the sentence a question ("could you ").
    :param takes_lead_in: whether a core may follow a lead-in.
    """

    id: str
    pattern: str
    split: str = "train"
    weight: float = 1.0
    question: bool = False
    takes_lead_in: bool = True

    @property
    def names_gait(self) -> bool:
        """Whether the part has a gait slot."""
        return any(slot in self.pattern for slot in ("{verb}", "{ing}", "{noun}", "{name}"))


def _lead_ins(split: str, start: int, patterns: Sequence[str], questions: Sequence[str] = ()) -> tuple[FramePart, ...]:
    parts = [FramePart(f"L{start + i:02d}", p, split) for i, p in enumerate(patterns)]
    parts += [FramePart(f"L{start + len(parts) + i:02d}", p, split, question=True) for i, p in enumerate(questions)]
    return tuple(parts)


LEAD_INS: tuple[FramePart, ...] = (
    FramePart("L00", "", weight=15.0),  # short, direct commands are the common case
    *_lead_ins("train", 1, (
        "please ", "now ", "robot, ", "hey robot, ", "okay, ", "alright, ", "I want you to ",
        "I'd like you to ", "I need you to ", "let's ", "make the robot ", "time to ",
        "the next command is to ", "you should ", "try to ", "your job is to ", "it's time to ",
        "when you're ready, ", "on my mark, ", "listen up: ", "next, ", "and now ",
        "for the next test, ", "command: ", "robot, please ", "okay robot, now ", "go on and ",
        "be a good robot and ", "I'd love for you to ", "you're going to ", "go ahead and ",
    ), ("could you ", "can you ", "would you ", "would you kindly ", "could you please ")),
    *_lead_ins("val", 40, ("what I need is for you to ", "kindly ", "so, "), ("I would love it if you could ",)),
    *_lead_ins("test", 50, ("proceed to ", "your task is to ", "I'm asking you to ", "attention robot: "),
               ("would it be possible to ",)),
)  # fmt: skip
"""Sentence openings, each owned by one split (the first half of the template split rule)."""

CORES: tuple[FramePart, ...] = (
    FramePart("C01", "{verb} {motion}", weight=4.0),
    FramePart("C02", "move {motion} using {noun}"),
    FramePart("C03", "go {motion} with {noun}"),
    FramePart("C04", "switch to {noun} and {vp}"),
    FramePart("C05", "keep {ing} {motion}"),
    FramePart("C06", "start {ing} {motion}"),
    FramePart("C07", "{vp} while {ing}", weight=2.0),
    FramePart("C08", "{vp} using {noun}"),
    FramePart("C09", "{vp} in {noun}"),
    FramePart("C10", "{verb}, {motion}"),
    FramePart("C11", "{vp}, {ing}"),
    FramePart("C12", "{vp} with {noun}"),
    FramePart("C13", "{vp} and keep {ing}"),
    FramePart("C14", "get into {noun} and {vp}"),
    FramePart("C15", "{verb} {motion}, if you can"),
    FramePart("C16", "use {noun} to {vp}"),
    FramePart("C17", "{verb}: {motion}"),
    FramePart("C18", "{vp} as you {verb}"),
    FramePart("C19", "{vp}", weight=1.5),
    FramePart("C20", "walk {motion}", weight=0.5),
    FramePart("C21", "move {motion}", weight=0.5),
    FramePart("C22", "{ing} {motion}", takes_lead_in=False),
    FramePart("C23", "gait {name}, {motion}", takes_lead_in=False),
    FramePart("C24", "{name} mode: {motion}", takes_lead_in=False),
    FramePart("C40", "{vp}, and do it while {ing}", "val"),
    FramePart("C41", "set your gait to {name} and {vp}", "val"),
    FramePart("C42", "just {vp}", "val", weight=0.5),
    FramePart("C43", "{name}: {motion}", "val", takes_lead_in=False),
    FramePart("C50", "{vp} while maintaining {noun}", "test"),
    FramePart("C51", "change the gait to {name}, then {vp}", "test"),
    FramePart("C52", "calmly {vp}", "test", weight=0.5),
    FramePart("C53", "{motion}, {ing}", "test", takes_lead_in=False),
)
"""Core clauses, each owned by one split (the second half of the template split rule)."""


@dataclass(frozen=True)
class MotionPhrase:
    """A way to say a motion.

    Slots: ``{xdir}``/``{xs}`` forward direction and speed, ``{ydir}``/``{side}``/``{ys}``
    lateral, ``{turn}``/``{ws}`` yaw.

    :param id: unique id, ``"<kind>.<c|v><n>"``; ``c`` is a complement, ``v`` a verb phrase.
    :param pattern: the phrase.
    :param x_sign: if set, the only forward sign the phrase can express ("advance" is forward).
    """

    id: str
    pattern: str
    x_sign: int | None = None

    @property
    def kind(self) -> str:
        """Motion kind: which axes move (``x``, ``y``, ``turn``, ``still``, ``x_turn``, ...)."""
        return self.id.split(".")[0]

    @property
    def is_verb_phrase(self) -> bool:
        """Whether the phrase fills ``{vp}`` (else ``{motion}``)."""
        return self.id.split(".")[1].startswith("v")


MOTION_PHRASES: tuple[MotionPhrase, ...] = (
    MotionPhrase("x.c1", "{xdir} {xs}"),
    MotionPhrase("x.c2", "{xs} {xdir}"),
    MotionPhrase("x.v1", "go {xdir} {xs}"),
    MotionPhrase("x.v2", "move {xdir} {xs}"),
    MotionPhrase("x.v3", "head {xdir} {xs}"),
    MotionPhrase("x.v4", "travel {xdir} {xs}"),
    MotionPhrase("x.v5", "advance {xs}", x_sign=1),
    MotionPhrase("x.v6", "back up {xs}", x_sign=-1),
    MotionPhrase("x.v7", "reverse {xs}", x_sign=-1),
    MotionPhrase("y.c1", "{ydir} {ys}"),
    MotionPhrase("y.c2", "{ys} {ydir}"),
    MotionPhrase("y.v1", "strafe {side} {ys}"),
    MotionPhrase("y.v2", "sidestep {side} {ys}"),
    MotionPhrase("y.v3", "step sideways {side} {ys}"),
    MotionPhrase("y.v4", "move {ydir} {ys}"),
    MotionPhrase("y.v5", "shift {ydir} {ys}"),
    MotionPhrase("turn.c1", "in place while turning {turn} {ws}"),
    MotionPhrase("turn.c2", "on the spot, turning {turn} {ws}"),
    MotionPhrase("turn.c3", "in place and rotate {turn} {ws}"),
    MotionPhrase("turn.c4", "while spinning {turn} on the spot {ws}"),
    MotionPhrase("turn.c5", "while turning {turn} {ws}"),
    MotionPhrase("turn.v1", "turn {turn} {ws} on the spot"),
    MotionPhrase("turn.v2", "spin {turn} {ws}"),
    MotionPhrase("turn.v3", "rotate {turn} in place {ws}"),
    MotionPhrase("turn.v4", "turn {turn} in place {ws}"),
    MotionPhrase("turn.v5", "yaw {turn} {ws}"),
    MotionPhrase("still.c1", "in place"),
    MotionPhrase("still.c2", "on the spot"),
    MotionPhrase("still.c3", "in position"),
    MotionPhrase("still.c4", "without going anywhere"),
    MotionPhrase("still.v1", "stay in place"),
    MotionPhrase("still.v2", "hold your position"),
    MotionPhrase("still.v3", "stay on the spot"),
    MotionPhrase("still.v4", "march in place"),
    MotionPhrase("still.v5", "stand still"),
    MotionPhrase("still.v6", "stop moving"),
    MotionPhrase("x_turn.c1", "{xdir} {xs} while turning {turn} {ws}"),
    MotionPhrase("x_turn.c2", "{xdir} {xs} and turn {turn} {ws}"),
    MotionPhrase("x_turn.c3", "{xdir} {xs}, turning {turn} {ws}"),
    MotionPhrase("x_turn.c4", "{xdir} {xs} while yawing {turn} {ws}"),
    MotionPhrase("x_turn.v1", "go {xdir} {xs} while turning {turn} {ws}"),
    MotionPhrase("x_turn.v2", "turn {turn} {ws} while moving {xdir} {xs}"),
    MotionPhrase("x_turn.v3", "move {xdir} {xs} and rotate {turn} {ws}"),
    MotionPhrase("x_turn.v4", "curve {turn} {ws} as you go {xdir} {xs}"),
    MotionPhrase("y_turn.c1", "{ydir} {ys} while turning {turn} {ws}"),
    MotionPhrase("y_turn.c2", "{ydir} {ys} and rotate {turn} {ws}"),
    MotionPhrase("y_turn.v1", "strafe {side} {ys} while turning {turn} {ws}"),
    MotionPhrase("y_turn.v2", "turn {turn} {ws} while sidestepping {side} {ys}"),
    MotionPhrase("y_turn.v3", "move {ydir} {ys} and spin {turn} {ws}"),
    MotionPhrase("x_y.c1", "{xdir} {xs} while drifting {ydir} {ys}"),
    MotionPhrase("x_y.c2", "{xdir} {xs} and {ydir} {ys}"),
    MotionPhrase("x_y.v1", "go {xdir} {xs} while drifting {ydir} {ys}"),
    MotionPhrase("x_y.v2", "move {xdir} {xs} and {ydir} {ys} at the same time"),
    MotionPhrase("x_y.v3", "strafe {side} {ys} while moving {xdir} {xs}"),
)
"""Every motion phrase; shared by all splits."""

MOTION_KIND_WEIGHTS: dict[str, float] = {
    "x": 0.30, "y": 0.15, "turn": 0.15, "still": 0.08, "x_turn": 0.14, "y_turn": 0.10, "x_y": 0.08,
}  # fmt: skip
"""How often each motion kind is drawn."""

# --------------------------------------------------------------------------------------------
# The corpus
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Instruction:
    """One instruction and the goal it means.

    :param text: the instruction.
    :param vx: forward velocity, m/s, in :data:`~dmloco_gym.gaits.VX_RANGE`.
    :param vy: lateral velocity (left positive), m/s, in :data:`~dmloco_gym.gaits.VY_RANGE`.
    :param wz: yaw rate (counter-clockwise positive), rad/s, in
        :data:`~dmloco_gym.gaits.WZ_RANGE`.
    :param gait: one of :data:`~dmloco_gym.gaits.GAITS`.
    :param template_id: ``"<lead-in id>+<core id>/<motion phrase id>"``.
    :param speed_forms: how each stated speed is written, in order: a combo
        (``"digits+m/s"``), ``"vague:<phrase>"`` or ``"unspecified"``.
    :param split: ``"train"``, ``"val"`` or ``"test"``.
    """

    text: str
    vx: float
    vy: float
    wz: float
    gait: str
    template_id: str
    speed_forms: tuple[str, ...]
    split: str

    @property
    def goal(self) -> np.ndarray:
        """The goal vector ``[vx, vy, wz, one-hot gait]``, shape (GOAL_SIZE,)."""
        return make_goal(self.vx, self.vy, self.wz, self.gait)

    @property
    def combos(self) -> tuple[str, ...]:
        """The numeric ``number form+unit form`` combos of this instruction."""
        return tuple(f for f in self.speed_forms if "+" in f)

    def to_json(self) -> str:
        """One JSON line."""
        return json.dumps(asdict(self), ensure_ascii=False)

    @classmethod
    def from_json(cls, line: str) -> Instruction:
        """Inverse of :meth:`to_json`."""
        fields = json.loads(line)
        fields["speed_forms"] = tuple(fields["speed_forms"])
        return cls(**fields)


def _split_sizes(n: int) -> dict[str, int]:
    train, val = round(n * SPLIT_FRACTIONS["train"]), round(n * SPLIT_FRACTIONS["val"])
    return {"train": train, "val": val, "test": n - train - val}


def _finish_sentence(text: str, question: bool, rng: random.Random) -> str:
    """Collapse spaces, capitalise maybe, and add end punctuation."""
    text = " ".join(text.split()).replace(" ,", ",").replace(" :", ":")
    if rng.random() < 0.6:
        text = text[0].upper() + text[1:]
    if text[-1] in ".!?)":
        return text
    return text + ("?" if question else rng.choice(("", "", ".", "!")))


def _draw_motion(rng: random.Random, verb_phrase: bool) -> MotionPhrase:
    kinds = list(MOTION_KIND_WEIGHTS)
    kind = rng.choices(kinds, weights=[MOTION_KIND_WEIGHTS[k] for k in kinds])[0]
    options = [m for m in MOTION_PHRASES if m.kind == kind and m.is_verb_phrase == verb_phrase]
    return rng.choice(options)


def _fill_motion(motion: MotionPhrase, split: str, rng: random.Random):
    """Render a motion phrase: its text, the command ``(vx, vy, wz)`` and the speed forms."""
    slots, command, forms = {}, {"vx": 0.0, "vy": 0.0, "wz": 0.0}, []
    # speeds follow the order they are written in, so forms line up with the text.
    order = sorted((p for p in ("{xs}", "{ys}", "{ws}") if p in motion.pattern), key=motion.pattern.index)
    sign = {
        "vx": motion.x_sign or rng.choice((1, -1)),
        "vy": rng.choice((1, -1)),
        "wz": rng.choice((1, -1)),
    }
    for placeholder in order:
        axis = {"{xs}": "vx", "{ys}": "vy", "{ws}": "wz"}[placeholder]
        speed = _speed_phrase(axis, split, rng)
        slots[placeholder[1:-1]] = speed.text
        command[axis] = sign[axis] * speed.magnitude
        forms.append(speed.form)
    slots["xdir"] = rng.choice(X_WORDS[sign["vx"]])
    slots["ydir"] = rng.choice(Y_WORDS[sign["vy"]])
    slots["side"] = rng.choice(SIDE_WORDS[sign["vy"]])
    slots["turn"] = rng.choice(TURN_WORDS[sign["wz"]])
    return motion.pattern.format(**slots), command, tuple(forms)


def _fill_gait(gait: str, rng: random.Random) -> dict[str, str]:
    words = GAIT_WORDS[gait]
    return {
        "verb": rng.choice(words.verbs),
        "ing": rng.choice(words.gerunds),
        "noun": rng.choice(words.nouns),
        "name": rng.choice(words.names),
    }


def _draw_frame(split: str, rng: random.Random) -> tuple[FramePart, FramePart]:
    """A (lead-in, core) pair allowed in ``split``: train parts only for train; for val and
    test, train or own parts with at least one own part."""
    allowed = ("train",) if split == "train" else ("train", split)
    cores = [c for c in CORES if c.split in allowed]
    leads = [lead for lead in LEAD_INS if lead.split in allowed]
    while True:
        core = rng.choices(cores, [c.weight for c in cores])[0]
        lead = rng.choices(leads, [lead.weight for lead in leads])[0] if core.takes_lead_in else LEAD_INS[0]
        if split == "train" or split in (core.split, lead.split):
            return lead, core


def _make_instruction(split: str, rng: random.Random) -> Instruction:
    lead, core = _draw_frame(split, rng)
    gait = rng.choice(GAITS) if core.names_gait else DEFAULT_GAIT
    motion = _draw_motion(rng, verb_phrase="{vp}" in core.pattern)
    motion_text, command, forms = _fill_motion(motion, split, rng)
    pattern = lead.pattern + core.pattern + rng.choice(SUFFIXES)
    text = pattern.format(motion=motion_text, vp=motion_text, **_fill_gait(gait, rng))
    text = _finish_sentence(text, question=lead.question, rng=rng)
    values = validate_command((command["vx"], command["vy"], command["wz"]))
    vx, vy, wz = (round(float(v), 6) + 0.0 for v in values)  # + 0.0 turns -0.0 into 0.0
    template_id = f"{lead.id}+{core.id}/{motion.id}"
    return Instruction(text, vx, vy, wz, gait, template_id, forms, split)


def generate_corpus(seed: int = 0, n: int = CORPUS_SIZE) -> list[Instruction]:
    """Generate ``n`` distinct instructions, split 8:1:1 by the rule in the module docstring.

    :param seed: random seed; the same seed gives the same corpus, in the same order.
    :param n: total number of instructions, at least 100.
    :return: train instructions, then val, then test.
    """
    if n < 100:
        raise ValueError(f"n={n} is too small to split 8:1:1 by template; use n >= 100")
    rng = random.Random(seed)
    seen: set[str] = set()
    corpus: list[Instruction] = []
    for split, size in _split_sizes(n).items():
        count, attempts = 0, 0
        while count < size:
            attempts += 1
            if attempts > 50 * size:
                raise RuntimeError(f"could not draw {size} distinct {split} instructions")
            instruction = _make_instruction(split, rng)
            if instruction.text.lower() in seen:
                continue
            seen.add(instruction.text.lower())
            corpus.append(instruction)
            count += 1
    return corpus


# --------------------------------------------------------------------------------------------
# Distractors: sentences without locomotion meaning
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Distractor:
    """A sentence that asks for no locomotion; the encoder must flag it, not guess a gait.

    :param text: the sentence.
    :param template_id: its template; templates are owned by one split, like :data:`CORES`.
    :param split: ``"train"``, ``"val"`` or ``"test"``.
    """

    text: str
    template_id: str
    split: str

    def to_json(self) -> str:
        """One JSON line."""
        return json.dumps(asdict(self), ensure_ascii=False)

    @classmethod
    def from_json(cls, line: str) -> Distractor:
        """Inverse of :meth:`to_json`."""
        return cls(**json.loads(line))


_FOODS = ("sandwich", "cup of coffee", "pizza", "salad", "cup of tea", "smoothie", "cake")
_THINGS = ("the newspaper", "my keys", "a glass of water", "the remote", "my phone", "a towel")
_DEVICES = ("lights", "TV", "radio", "oven", "heater", "fan", "computer")
_PLACES = ("Paris", "Tokyo", "Berlin", "Lima", "Cairo", "Oslo", "Toronto")
_TOPICS = ("the sea", "autumn", "robots", "friendship", "the moon", "coffee", "mountains")
_FILLER_WORDS = (
    "banana", "cloud", "purple", "seven", "quantum", "table", "whisper", "orbit", "maybe",
    "elephant", "green", "under", "jazz", "pillow", "river", "silent", "paper", "engine",
)  # fmt: skip

# template id -> (split, pattern); "{word*}" draws from _FILLER_WORDS, "{mash}" is random letters.
DISTRACTOR_TEMPLATES: dict[str, tuple[str, str]] = {
    "d01": ("train", "{pre}make me a {food}"),
    "d02": ("train", "{pre}bring me {thing}"),
    "d03": ("train", "{pre}turn on the {device}"),
    "d04": ("train", "{pre}turn off the {device}"),
    "d05": ("train", "what is the weather like in {place}?"),
    "d06": ("train", "what time is it in {place}?"),
    "d07": ("train", "{pre}write a poem about {topic}"),
    "d08": ("train", "{pre}set a timer for {number} minutes"),
    "d09": ("train", "{pre}tell me a joke"),
    "d10": ("train", "hello there"),
    "d11": ("train", "good morning, robot"),
    "d12": ("train", "{word} {word} {word}"),
    "d13": ("train", "{mash}"),
    "d14": ("train", "{pre}sit down"),
    "d15": ("train", "{pre}roll over"),
    "d16": ("train", "{pre}give me your paw"),
    "d17": ("train", "the answer is {number}"),
    "d18": ("train", "{number}"),
    "d19": ("train", "{pre}play some {topic} music"),
    "d20": ("train", "I had {food} for lunch"),
    "d21": ("train", "how far is {place} from here?"),
    "d22": ("train", "{pre}call my mother"),
    "d23": ("train", "{pre}clean the kitchen"),
    "d24": ("train", "{pre}order {food} for two"),
    "d25": ("train", "{pre}turn the {device} up a bit"),
    "d26": ("train", "{pre}translate {word} into French"),
    "d27": ("train", "print('{word}')"),
    "d28": ("train", "thank you so much"),
    "d29": ("train", "{pre}wag your tail"),
    "d30": ("train", "{pre}speak!"),
    "d31": ("train", "{pre}remind me about {topic} at {number} pm"),
    "d32": ("train", "my {word} is {word}"),
    "v01": ("val", "{pre}could you charge {thing}"),
    "v02": ("val", "{pre}lie down and play dead"),
    "v03": ("val", "I think {topic} is {word}"),
    "v04": ("val", "{pre}show me pictures of {place}"),
    "t01": ("test", "{pre}make me a {food} with extra {word}"),
    "t02": ("test", "{pre}fetch {thing} from the kitchen"),
    "t03": ("test", "why is the sky {word}?"),
    "t04": ("test", "{pre}switch the {device} off at {number}"),
}
"""Non-instruction templates with their split."""


def _random_mash(rng: random.Random) -> str:
    letters = "abcdefghijklmnopqrstuvwxyz"
    words = ["".join(rng.choice(letters) for _ in range(rng.randint(2, 8))) for _ in range(rng.randint(1, 4))]
    return " ".join(words)


def _make_distractor(template_id: str, rng: random.Random) -> Distractor:
    split, pattern = DISTRACTOR_TEMPLATES[template_id]
    text = pattern
    for slot, choices in (
        ("{food}", _FOODS), ("{thing}", _THINGS), ("{device}", _DEVICES), ("{place}", _PLACES),
        ("{topic}", _TOPICS), ("{word}", _FILLER_WORDS),
    ):  # fmt: skip
        while slot in text:
            text = text.replace(slot, rng.choice(choices), 1)
    text = text.replace("{number}", str(rng.randint(1, 12)))
    text = text.replace("{mash}", _random_mash(rng))
    lead = rng.choice([lead for lead in LEAD_INS if lead.split == "train"]) if "{pre}" in text else LEAD_INS[0]
    text = text.replace("{pre}", lead.pattern)
    return Distractor(_finish_sentence(text, lead.question, rng), template_id, split)


def generate_distractors(seed: int = 0, n: int = 750) -> list[Distractor]:
    """Generate up to ``n`` distinct non-instructions, split 8:1:1 by template.

    A few templates have fewer distinct fillings than asked for; they yield what they have.

    :param seed: random seed; the same seed gives the same list.
    :param n: total number asked for.
    """
    rng = random.Random(seed + 7919)  # independent of the instruction stream of the same seed
    seen: set[str] = set()
    distractors: list[Distractor] = []
    for split, size in _split_sizes(n).items():
        ids = sorted(t for t, (s, _) in DISTRACTOR_TEMPLATES.items() if s == split)
        for _ in range(20 * size):
            if sum(d.split == split for d in distractors) >= size:
                break
            distractor = _make_distractor(rng.choice(ids), rng)
            if distractor.text.lower() not in seen:
                seen.add(distractor.text.lower())
                distractors.append(distractor)
    return distractors


# --------------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------------

DATASET_DIR: Path = Path(__file__).resolve().parents[2] / "datasets" / "instructions"
"""Where :func:`write_corpus` puts the corpus by default."""


def _jsonl(rows: Iterable[Instruction | Distractor]) -> str:
    return "".join(row.to_json() + "\n" for row in rows)


def _readme(corpus: Sequence[Instruction], distractors: Sequence[Distractor], seed: int) -> str:
    """README text for the dataset folder, generated from the code so it cannot drift."""
    counts = {s: sum(i.split == s for i in corpus) for s in SPLITS}
    neg = {s: sum(d.split == s for d in distractors) for s in SPLITS}
    parts = {s: [p for p in (*LEAD_INS, *CORES) if p.split == s] for s in SPLITS}
    quoted = {s: ", ".join(f"{p.id} `{p.pattern.strip()}`" for p in parts[s]) for s in ("val", "test")}
    train_leads = sum(p.id.startswith("L") for p in parts["train"])
    vague = "\n".join(f"| {p} | {v:g} |" for p, v in VAGUE_SPEEDS.items())
    held = "\n".join(f"   - {s}: " + ", ".join(f"`{c}`" for c in sorted(HELD_OUT_COMBOS[s])) for s in ("val", "test"))
    return (
        f"""# Locomotion instruction corpus

Generated by `dmloco_gym.language.write_corpus` (seed {seed}); do not edit by hand, rerun
`python -m dmloco_gym.language.corpus datasets/instructions` instead.

| split | instructions | distractors |
|---|---|---|
"""
        + "\n".join(f"| {s} | {counts[s]} | {neg[s]} |" for s in SPLITS)
        + f"""

## Files

- `train.jsonl`, `val.jsonl`, `test.jsonl`: one instruction per line with fields
  - `text`: the instruction;
  - `vx` (m/s, forward +, [{VX_RANGE[0]}, {VX_RANGE[1]}]), `vy` (m/s, left +,
    [{VY_RANGE[0]}, {VY_RANGE[1]}]), `wz` (rad/s, counter-clockwise +,
    [{WZ_RANGE[0]}, {WZ_RANGE[1]}]): the velocity command it means;
  - `gait`: one of {", ".join(GAITS)} (`{DEFAULT_GAIT}` when the text names no gait);
  - `template_id`: `<sentence frame>/<motion phrase>`;
  - `speed_forms`: how each stated speed is written, in text order: `<number form>+<unit
    form>` (e.g. `decimal_words+rad/s`), `vague:<phrase>`, or `unspecified`;
  - `split`.
- `distractors_{{train,val,test}}.jsonl`: sentences with no locomotion meaning (`text`,
  `template_id`, `split`), for the encoder's "not recognized" outcome.

The goal vector of a line is `dmloco_gym.gaits.make_goal(vx, vy, wz, gait)`.

## Split rule (8 : 1 : 1)

1. A frame is a lead-in plus a core clause (`dmloco_gym.language.LEAD_INS`, `CORES`), each
   owned by one split; `template_id` is `<lead-in>+<core>/<motion phrase>`. Train uses train
   parts only; a val (test) line uses at least one val (test) part and otherwise train parts,
   so no val or test frame occurs in train. Parts by split:
   - train: {train_leads} lead-ins and {len(parts["train"]) - train_leads} cores;
   - val: {quoted["val"]};
   - test: {quoted["test"]}.
2. These number-form/unit pairings occur only in the named split (about half of the numeric
   speeds there use one); their parts occur in train in other pairings:
{held}
3. Gait synonyms, direction words, motion phrases, suffixes and the vague-speed table are
   shared; no text occurs twice.

## Vague speeds

Magnitude before clamping to the axis range (m/s for vx and vy, rad/s for wz); a moving axis
with no stated speed uses {UNSPECIFIED_SPEED:g}.

| phrase | speed |
|---|---|
{vague}
"""
    )


def write_corpus(directory: str | os.PathLike = DATASET_DIR, seed: int = 0, n: int = CORPUS_SIZE) -> dict[str, Path]:
    """Write the corpus and distractors as JSON lines plus a README into ``directory``.

    Files are written atomically (:func:`dmloco_gym.io.atomic_write_text`).

    :param directory: target folder, created if missing.
    :param seed: random seed of :func:`generate_corpus` and :func:`generate_distractors`.
    :param n: number of instructions; ``n // 4`` distractors are drawn.
    :return: the path of every file written, by name.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    corpus = generate_corpus(seed, n)
    distractors = generate_distractors(seed, n // 4)
    texts = {f"{s}.jsonl": _jsonl(i for i in corpus if i.split == s) for s in SPLITS}
    texts |= {f"distractors_{s}.jsonl": _jsonl(d for d in distractors if d.split == s) for s in SPLITS}
    texts["README.md"] = _readme(corpus, distractors, seed)
    return {name: atomic_write_text(directory / name, text) for name, text in texts.items()}


def load_corpus(directory: str | os.PathLike = DATASET_DIR) -> dict[str, list[Instruction]]:
    """Read ``{train,val,test}.jsonl`` from ``directory``, by split."""
    directory = Path(directory)
    return {
        split: [Instruction.from_json(line) for line in _read_lines(directory / f"{split}.jsonl")] for split in SPLITS
    }


def load_distractors(directory: str | os.PathLike = DATASET_DIR) -> dict[str, list[Distractor]]:
    """Read ``distractors_{train,val,test}.jsonl`` from ``directory``, by split."""
    directory = Path(directory)
    return {
        split: [Distractor.from_json(line) for line in _read_lines(directory / f"distractors_{split}.jsonl")]
        for split in SPLITS
    }


def _read_lines(path: Path) -> list[str]:
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing; run `python -m dmloco_gym.language.corpus {path.parent}`")
    return [line for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description="Write the instruction corpus.")
    parser.add_argument("directory", nargs="?", default=str(DATASET_DIR))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n", type=int, default=3000)
    arguments = parser.parse_args()
    for written in write_corpus(arguments.directory, arguments.seed, arguments.n).values():
        print(written)
