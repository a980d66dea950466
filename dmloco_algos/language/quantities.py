"""The number reader: numbers, their units and vague speed phrases found in an instruction.

Digits and English number words ("0.5", "zero point five", "three quarters", "forty-five") become
values, and a unit written right after a number is normalised to SI (cm/s -> m/s, deg/s -> rad/s)
or marks it a duration or a bare number. A vague speed phrase of the corpus' table
(:data:`~dmloco_gym.language.VAGUE_SPEEDS`: "slowly" 0.3, "at full speed" 1.0) is read as a
quantity of kind ``vague`` with the table's magnitude. The reader never decides which axis a
quantity drives, its sign, whether it is a speed at all, nor anything about gaits: the goal head
(:mod:`dmloco_algos.language.head`) does. Number words come from
:mod:`dmloco_gym.language.numbers`, the words the corpus is written with.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

from dmloco_gym.language import FRACTIONS, ONES, TENS, VAGUE_SPEEDS

QUANTITY_KINDS: tuple[str, ...] = ("linear", "angular", "duration", "bare", "vague")
"""What the unit after a number says (a speed in m/s, a rate in rad/s, a time in s, nothing), or
``vague``: a phrase of the vague-speed table, whose magnitude serves for m/s or rad/s alike."""

# (kind, SI value of one unit, pattern matched right after the number)
_UNITS: tuple[tuple[str, float, str], ...] = (
    ("linear", 0.01, r"cm\s*/\s*s(?:ec)?\b|centimet(?:er|re)s?\s+(?:per|a|each)\s+second\b"),
    ("linear", 1 / 3.6, r"km\s*/\s*h\b|kilomet(?:er|re)s?\s+(?:per|an)\s+hour\b"),
    ("linear", 1.0, r"m\s*/\s*s(?:ec)?\b|mps\b|met(?:er|re)s?\s+(?:per|a|each)\s+second\b"),
    ("angular", 1.0, r"rad\s*/\s*s\b|radians?\s+(?:per|a|each)\s+second\b"),
    ("angular", math.pi / 180, r"(?:deg|°)\s*/\s*s\b|degrees?\s+(?:per|a|each)\s+second\b"),
    ("duration", 60.0, r"minutes?\b|mins?\b"),
    ("duration", 1.0, r"seconds?\b|secs?\b|s\b"),
)
_UNIT_RES = tuple(
    (kind, scale, re.compile(r"\s*(?:of\s+)?(?:an?\s+)?(?:" + pattern + ")", re.IGNORECASE))
    for kind, scale, pattern in _UNITS
)
_NUMERAL_RE = re.compile(r"\d+(?:\.\d+)?|\.\d+")
_TOKEN_RE = re.compile(_NUMERAL_RE.pattern + r"|[a-z]+|[^\sa-z\d]", re.IGNORECASE)
_ONES = {word: value for value, word in enumerate(ONES)}
_VAGUE_RE = re.compile(
    r"\b(?:" + "|".join(re.escape(p) for p in sorted(VAGUE_SPEEDS, key=len, reverse=True)) + r")\b", re.IGNORECASE
)  # longest phrase first: "very slowly" before "slowly"
_FRACTION_WORDS = {word: d for d, forms in FRACTIONS.items() for word in forms}


@dataclass(frozen=True)
class Quantity:
    """A number found in an instruction.

    :param value: the number in SI units (m/s, rad/s, s) when a unit follows it, else as
        written.
    :param kind: one of :data:`QUANTITY_KINDS`.
    :param start: index of its first character in the text.
    :param end: index one past its last character, unit included.
    """

    value: float
    kind: str
    start: int
    end: int


@dataclass(frozen=True)
class _Token:
    text: str
    start: int
    end: int


def _cardinal(tokens: Sequence[_Token], i: int) -> tuple[int, int] | None:
    """Parse an English cardinal 0..999 starting at token ``i``: ``(value, next index)``."""
    if i >= len(tokens):
        return None
    word = tokens[i].text
    if word in ("a", "one") and i + 1 < len(tokens) and tokens[i + 1].text == "hundred":
        return 100, i + 2
    if word in _ONES:
        value, j = _ONES[word], i + 1
    elif word in TENS:
        value, j = TENS[word], i + 1
        k = j + 1 if j < len(tokens) and tokens[j].text == "-" else j
        if k < len(tokens) and tokens[k].text in _ONES and 0 < _ONES[tokens[k].text] < 10:
            value, j = value + _ONES[tokens[k].text], k + 1
    else:
        return None
    if j < len(tokens) and tokens[j].text == "hundred" and 0 < value < 10:
        value, j = value * 100, j + 1
    return value, j


def _decimal_digits(tokens: Sequence[_Token], i: int) -> tuple[str, int]:
    """Single digit words after "point": ``("35", next index)``."""
    digits = ""
    while i < len(tokens) and tokens[i].text in _ONES and _ONES[tokens[i].text] < 10:
        digits, i = digits + str(_ONES[tokens[i].text]), i + 1
    return digits, i


def _fraction(tokens: Sequence[_Token], i: int, numerator: int | None) -> tuple[float, int] | None:
    """A fraction word at token ``i`` (``"quarters"``) over an optional numerator."""
    if i < len(tokens) and tokens[i].text == "-":
        i += 1
    if i < len(tokens) and tokens[i].text in _FRACTION_WORDS:
        return (numerator or 1) / _FRACTION_WORDS[tokens[i].text], i + 1
    return None


def _number(tokens: Sequence[_Token], i: int) -> tuple[float, int] | None:
    """Parse a number starting at token ``i``: ``(value, next index)`` or ``None``."""
    word = tokens[i].text
    if _NUMERAL_RE.fullmatch(word):
        return float(word), i + 1
    if word == "point":
        digits, j = _decimal_digits(tokens, i + 1)
        return (float("0." + digits), j) if digits else None
    if word in ("a", "an") and (fraction := _fraction(tokens, i + 1, None)) is not None:
        return fraction
    if word in _FRACTION_WORDS and _FRACTION_WORDS[word] == 2:  # "half" on its own
        return 0.5, i + 1
    cardinal = _cardinal(tokens, i)
    if cardinal is None:
        return None
    value, j = cardinal
    fraction = _fraction(tokens, j, value)
    if fraction is not None:
        return fraction
    if j < len(tokens) and tokens[j].text == "point":
        digits, k = _decimal_digits(tokens, j + 1)
        if digits:
            return float(f"{value}.{digits}"), k
    if j + 2 < len(tokens) and [t.text for t in tokens[j : j + 3]] == ["and", "a", "half"]:
        return value + 0.5, j + 3
    return float(value), j


def _unit_after(text: str, position: int) -> tuple[str, float, int]:
    """The unit written right after ``position``: ``(kind, SI scale, end)``; bare if none."""
    for kind, scale, pattern in _UNIT_RES:
        match = pattern.match(text, position)
        if match:
            return kind, scale, match.end()
    return "bare", 1.0, position


def parse_quantities(text: str) -> list[Quantity]:
    """Every number in ``text`` with the unit that follows it, and every vague speed phrase, in reading order.

    Reads digits ("0.5", ".5", "-0.3"), decimal words ("zero point five", "point three five"),
    cardinals up to 999 ("forty-five", "a hundred"), fractions ("half", "a quarter",
    "three quarters", "two thirds") and "minus"/"negative". Units: m/s, cm/s, km/h, rad/s,
    deg/s (spelled out or abbreviated), seconds and minutes.

    >>> parse_quantities("trot at three quarters of a metre per second")
    [Quantity(value=0.75, kind='linear', start=8, end=44)]
    """
    lowered = text.lower()
    tokens = [_Token(m.group(), m.start(), m.end()) for m in _TOKEN_RE.finditer(lowered)]
    quantities: list[Quantity] = []
    i = 0
    while i < len(tokens):
        parsed = _number(tokens, i)
        if parsed is None:
            i += 1
            continue
        value, j = parsed
        start = tokens[i].start
        if (
            i > 0
            and tokens[i - 1].text in ("minus", "negative", "-")
            and (tokens[i - 1].text != "-" or tokens[i - 1].end == start)
        ):
            value, start = -value, tokens[i - 1].start
        kind, scale, end = _unit_after(lowered, tokens[j - 1].end)
        quantities.append(Quantity(value * scale, kind, start, end))
        while j < len(tokens) and tokens[j].start < end:
            j += 1
        i = j
    numbers = [(q.start, q.end) for q in quantities]
    for match in _VAGUE_RE.finditer(lowered):
        if not any(start < match.end() and match.start() < end for start, end in numbers):
            quantities.append(Quantity(VAGUE_SPEEDS[match.group()], "vague", match.start(), match.end()))
    return sorted(quantities, key=lambda q: q.start)
