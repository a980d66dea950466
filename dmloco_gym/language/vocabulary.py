"""The corpus' words: speeds and their units, gait synonyms, directions and fillers.

Every phrase table of the instruction generator lives here, with the one rule that renders a speed
(:func:`speed_phrase`); the sentence frames that hold these words are in
:mod:`dmloco_gym.language.templates`.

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
- Speeds stated beyond an axis' range ("5 m/s") are labelled at the range's edge (1.0 m/s).
"""

from __future__ import annotations

import math
import random
from collections.abc import Iterable
from dataclasses import dataclass

from dmloco_gym.gaits import VX_RANGE, VY_RANGE, WZ_RANGE
from dmloco_gym.language.numbers import cardinal_words, decimal_words, fraction_words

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
# Speed phrases
# --------------------------------------------------------------------------------------------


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
_KMH, _MPH, _FTS = 1.0 / 3.6, 0.44704, 0.3048
UNIT_FORMS: tuple[UnitForm, ...] = (
    UnitForm("m/s", "linear", 1.0, (*_DECIMALS, "decimal_comma")),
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
    UnitForm("km/h", "linear", _KMH, ("digits", "digits_padded", "decimal_words", "decimal_comma")),
    UnitForm("kilometres per hour", "linear", _KMH, ("digits", "decimal_words")),
    UnitForm("mph", "linear", _MPH, ("digits", "digits_padded")),
    UnitForm("miles per hour", "linear", _MPH, ("digits", "decimal_words")),
    UnitForm("ft/s", "linear", _FTS, ("digits", "decimal_words")),
    UnitForm("feet per second", "linear", _FTS, ("digits", "digits_padded", "decimal_words")),
    UnitForm("bare", "any", 1.0, ("digits",)),
)  # fmt: skip
"""Every unit spelling of the corpus; ``bare`` writes the number alone ("at 0.4")."""

OTHER_UNITS: frozenset[str] = frozenset(u.name for u in UNIT_FORMS if u.scale not in (1.0, 0.01, math.pi / 180.0))
"""The units outside the metric m/s, cm/s, rad/s and deg/s families (km/h, mph, ft/s): category ``units``."""

BEYOND_RANGE_SHARE: float = 0.05
"""Share of numeric speeds stated beyond their axis' range (labelled at the range's edge: category ``range``)."""
BEYOND_RANGE_FACTORS: tuple[float, ...] = (1.5, 2.0, 3.0, 5.0, 10.0, 50.0)
"""A beyond-range speed is the axis' largest magnitude times one of these."""

ALL_COMBOS: tuple[str, ...] = tuple(f"{n}+{u.name}" for u in UNIT_FORMS for n in u.number_forms)
"""Every ``"<number form>+<unit form>"`` the generator can write."""

HELD_OUT_COMBOS: dict[str, frozenset[str]] = {
    "val": frozenset(
        {
            "decimal_words+rad/s",
            "cardinal_words+cm/s",
            "fraction_words+metres a second",
            "digits_padded+meters per second",
            "decimal_words+km/h",
            "digits+feet per second",
        }
    ),
    "test": frozenset(
        {
            "decimal_words+meters per second",
            "cardinal_digits+degrees per second",
            "fraction_words+radians per second",
            "digits_padded+rad/s",
            "cardinal_words+centimeters per second",
            "digits_padded+mph",
            "decimal_comma+km/h",
            "decimal_words+feet per second",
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
    beyond_range: bool = False  # stated beyond the axis' range; ``magnitude`` is the range's edge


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
    if unit.scale != 1.0:  # km/h, mph, ft/s: halves of the written unit
        return [(k / 2, k / 2 * unit.scale) for k in range(1, int(math.floor(2 * axis_max / unit.scale + 1e-9)) + 1)]
    top = int(round(axis_max * 20))
    return [(k / 20, k / 20) for k in range(2, top + 1)]


def _beyond_range_magnitudes(number_form: str, unit: UnitForm, axis_max: float) -> list[tuple]:
    """``(written value, SI magnitude)`` pairs beyond ``axis_max`` (:data:`BEYOND_RANGE_FACTORS`)."""
    written = [factor * axis_max / unit.scale for factor in BEYOND_RANGE_FACTORS]
    if number_form == "fraction_words" or unit.name == "bare":
        return []
    if number_form in _WHOLES:  # number words go up to a hundred
        return [
            (round(w), round(w) * unit.scale) for w in written if number_form != "cardinal_words" or round(w) <= 100
        ]
    words = number_form == "decimal_words"  # read digit by digit below twenty
    return [(round(w, 1), round(w, 1) * unit.scale) for w in written if not words or w < 20]


def _render_number(number_form: str, written, rng: random.Random) -> str:
    if number_form == "digits":
        return f"{written:g}"
    if number_form == "digits_padded":
        return f"{written:.2f}"
    if number_form == "decimal_comma":
        return f"{written:g}".replace(".", ",")
    if number_form == "decimal_words":
        return decimal_words(written, rng)
    if number_form == "fraction_words":
        return fraction_words(*written, rng)
    if number_form == "cardinal_digits":
        return str(written)
    return cardinal_words(written, rng)


def _numeric_speed(combo: str, axis: str, rng: random.Random, beyond_range: bool = False) -> SpeedPhrase:
    """Render a numeric speed for ``axis`` written as ``combo`` (``beyond_range``: past the axis'
    range, with the range's edge as its magnitude)."""
    number_form, unit_name = combo.split("+", 1)
    unit = _unit(unit_name)
    magnitudes = _beyond_range_magnitudes if beyond_range else _numeric_magnitudes
    written, magnitude = rng.choice(magnitudes(number_form, unit, AXIS_MAX[axis]))
    magnitude = min(magnitude, AXIS_MAX[axis])
    number = _render_number(number_form, written, rng)
    if unit.name == "bare":
        quantity = number
    elif number_form == "fraction_words":
        quantity = f"{number} {unit.singular}"
    else:
        quantity = f"{number} {unit.name}"
    family = "angular" if axis == "wz" else "linear"
    prefix = rng.choice(NUMERIC_PREFIXES[family]) if unit.name != "bare" else "at "
    return SpeedPhrase(prefix + quantity, float(magnitude), combo, beyond_range)


def speed_phrase(axis: str, split: str, rng: random.Random) -> SpeedPhrase:
    """Sample how fast ``axis`` (``"vx"``, ``"vy"``, ``"wz"``) moves and how that is said, obeying the
    combo rule of ``split`` (:data:`HELD_OUT_COMBOS`)."""
    draw = rng.random()
    if draw < 0.07:
        return SpeedPhrase("", min(UNSPECIFIED_SPEED, AXIS_MAX[axis]), "unspecified")
    if draw < 0.32:
        phrase = rng.choice(sorted(VAGUE_SPEEDS))
        return SpeedPhrase(phrase, vague_speed(phrase, axis), f"vague:{phrase}")
    ordinary, own = (_combos_for_axis(combos, axis) for combos in _allowed_combos(split))
    use_own = own and rng.random() < HELD_OUT_FRACTION_OF_NUMERIC
    combo = rng.choice(own if use_own else ordinary)
    number_form, unit_name = combo.split("+", 1)
    beyond = rng.random() < BEYOND_RANGE_SHARE and bool(_beyond_range_magnitudes(number_form, _unit(unit_name), 1.0))
    return _numeric_speed(combo, axis, rng, beyond_range=beyond)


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

LEG_PATTERN_PHRASES: dict[str, tuple[str, ...]] = {
    "trot": (
        "with diagonal legs together", "moving the diagonal pairs of legs together",
        "with opposite diagonal legs in step", "front left and rear right legs together",
    ),
    "bound": (
        "front pair then rear pair", "with the front legs together and then the hind legs together",
        "moving the front legs as a pair and the back legs as a pair", "both front feet, then both rear feet",
    ),
    "pace": (
        "with the left legs together and the right legs together", "moving the two left legs and then the two right legs",
        "with the lateral pairs of legs together", "left legs together, then right legs",
    ),
    "pronk": (
        "with all four feet at once", "all four legs together", "landing on all four feet at the same time",
        "with every leg leaving the ground together",
    ),
}  # fmt: skip
"""Gaits named by their leg pattern ("diagonal legs together" is a trot): category ``description``."""

STRUCTURED_KEYS: dict[str, tuple[str, ...]] = {
    "vx": ("vx", "forward", "speed", "x"),
    "vy": ("vy", "lateral", "y", "side"),
    "wz": ("wz", "yaw", "turn", "omega"),
}
"""Keys of a terse key=value command per axis (the keys ``dmloco_gym.language.reading`` reads exactly)."""
STRUCTURED_SEPARATORS: tuple[str, ...] = ("=", ": ", ":", " ")

TYPO_SHARE: float = 0.06
"""Share of instructions with one gait or direction word misspelt: category ``typos``."""
