"""The number and unit reader: every number in an instruction, with the unit written after it, in SI.

Numbers
-------
- digits, with a sign, a decimal point or a decimal comma, scientific notation and fractions:
  ``0.5``, ``.5``, ``+0.5``, ``-0.3``, ``0,5`` (decimal comma), ``7.5e-1``, ``1/2``, ``inf``, ``nan``;
- English words, read by `text2num <https://pypi.org/project/text2num/>`_: ``zero point three
  five``, ``nought point four``, ``forty-five``, ``a hundred``;
- fraction words, read here (text2num turns "a third" into the ordinal "a 3rd" and leaves
  "three quarters" half read): ``half a``, ``a quarter of a``, ``three fifths of a``, ``two
  and a half``.

Units (after the number) are converted by `pint <https://pypi.org/project/Pint/>`_ from any
length or angle over any time: m/s, cm/s, mm/s, km/h (kph), mph (mi/h), ft/s (fps), knots, metres
per minute, rad/s, deg/s (°/s), rpm, spelled out or abbreviated, with ``per``, ``a``, ``an``,
``each`` or ``/``; any other length or time pint knows is read too (``furlongs per hour``,
``m/fortnight``). A time alone (``for 5 seconds``) is a duration; a number with no unit is ``bare``.
A rate whose unit cannot be converted (``3 bananas per second``, ``0.5 m/blah``) stays ``bare``
here, and :func:`unread_unit` names it, so that the reader can reject it rather than take it as m/s.

A vague speed phrase of :data:`~dmloco_gym.language.vocabulary.VAGUE_SPEEDS` ("slowly" 0.3) is a
quantity of kind ``vague``. The reader never decides which axis a quantity drives, nor its sign
as a direction: the encoder does.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from functools import lru_cache

from dmloco_gym.language.numbers import FRACTIONS, ONES, TENS
from dmloco_gym.language.vocabulary import VAGUE_SPEEDS

QUANTITY_KINDS: tuple[str, ...] = ("linear", "angular", "duration", "bare", "vague")
"""What the unit after a number says (a speed in m/s, a rate in rad/s, a time in s, nothing), or
``vague``: a phrase of the vague-speed table, whose magnitude serves for m/s or rad/s alike."""


@dataclass(frozen=True)
class Quantity:
    """A number found in an instruction.

    :param value: the number in SI units (m/s, rad/s, s) when a unit follows it, else as
        written; may be ``inf`` or ``nan`` when written so.
    :param kind: one of :data:`QUANTITY_KINDS`.
    :param start: index of its first character in the text.
    :param end: index one past its last character, unit included.
    """

    value: float
    kind: str
    start: int
    end: int


# ---- units (pint) -------------------------------------------------------------------------

_LENGTH_WORDS = {
    "m": "meter", "metre": "meter", "metres": "meter", "meter": "meter", "meters": "meter",
    "cm": "centimeter", "centimetre": "centimeter", "centimetres": "centimeter", "centimeter": "centimeter",
    "centimeters": "centimeter", "mm": "millimeter", "millimetre": "millimeter", "millimetres": "millimeter",
    "millimeter": "millimeter", "millimeters": "millimeter", "km": "kilometer", "kilometre": "kilometer",
    "kilometres": "kilometer", "kilometer": "kilometer", "kilometers": "kilometer", "mile": "mile", "miles": "mile",
    "mi": "mile",
    "ft": "foot", "foot": "foot", "feet": "foot", "inch": "inch", "inches": "inch", "in": "inch", "yard": "yard",
    "yards": "yard", "yd": "yard",
}  # fmt: skip
_ANGLE_WORDS = {
    "rad": "radian", "rads": "radian", "radian": "radian", "radians": "radian", "deg": "degree", "degs": "degree",
    "degree": "degree", "degrees": "degree", "°": "degree", "rev": "revolution", "revs": "revolution",
    "revolution": "revolution", "revolutions": "revolution", "turn": "revolution", "turns": "revolution",
}  # fmt: skip
_TIME_WORDS = {
    "s": "second", "sec": "second", "secs": "second", "second": "second", "seconds": "second",
    "min": "minute", "mins": "minute", "minute": "minute", "minutes": "minute", "h": "hour", "hr": "hour",
    "hrs": "hour", "hour": "hour", "hours": "hour",
}  # fmt: skip
_COMPOUND_WORDS = {
    "mps": "meter/second", "kph": "kilometer/hour", "kmh": "kilometer/hour", "kmph": "kilometer/hour",
    "mph": "mile/hour", "fps": "foot/second", "rpm": "revolution/minute", "knot": "knot", "knots": "knot",
    "kn": "knot", "kts": "knot",
}  # fmt: skip
"""One-word units; pint reads "fps" as frames per second, so the speeds are spelled out for it."""

_WORD = r"[a-z°]+"
_UNIT_RE = re.compile(
    rf"\s*(?:(?:of\s+)?an?\s+)?(?P<top>{_WORD})(?:\s*(?:/|⁄|∕|\bper\b|\ban?\b|\beach\b)\s*(?P<bottom>{_WORD}))?",
    re.IGNORECASE,
)


@lru_cache(maxsize=1)
def _registry():
    """The pint unit registry, built on first use (it takes about a second)."""
    import pint

    return pint.UnitRegistry()


@lru_cache(maxsize=512)
def _si_scale(expression: str) -> tuple[str, float] | None:
    """``(kind, SI value of one unit)`` of a pint expression such as ``"mile/hour"``; ``None`` if not a speed or time."""
    quantity = _registry().Quantity(1.0, expression)
    dimensions = dict(quantity.dimensionality)
    if dimensions == {"[length]": 1, "[time]": -1}:
        return "linear", float(quantity.to("meter/second").magnitude)
    if dimensions == {"[time]": -1} and "/" in expression:
        return "angular", float(quantity.to("radian/second").magnitude)
    if dimensions == {"[time]": 1}:
        return "duration", float(quantity.to("second").magnitude)
    return None


@lru_cache(maxsize=512)
def _pint_unit(word: str, dimension: str) -> str | None:
    """``word`` as a pint unit of ``dimension`` (``"[length]"`` or ``"[time]"``), or ``None`` if pint
    does not know it as one (``("furlongs", "[length]")`` -> ``"furlong"``; ``"bananas"`` -> ``None``).
    Words under three letters are not asked (pint reads ``a`` as a year and ``am`` as attometres)."""
    import pint

    if len(word) < 3:
        return None
    try:
        units = _registry().Unit(word)
    except (pint.errors.PintError, AttributeError, ValueError, TypeError):
        return None
    return str(units) if dict(units.dimensionality) == {dimension: 1} else None


def _numerator(word: str) -> str | None:
    """A length or angle unit, by our tables or else any length pint knows."""
    return _LENGTH_WORDS.get(word) or _ANGLE_WORDS.get(word) or _pint_unit(word, "[length]")


def _denominator(word: str) -> str | None:
    """A time unit, by our table or else any time pint knows."""
    return _TIME_WORDS.get(word) or _pint_unit(word, "[time]")


def _pint_expression(top: str, bottom: str | None) -> str | None:
    """The pint expression for a unit written as ``top`` [per ``bottom``], or ``None``."""
    top, bottom = top.lower(), bottom.lower() if bottom else None
    if top in _COMPOUND_WORDS:
        return _COMPOUND_WORDS[top]
    if bottom is not None:
        numerator, denominator = _numerator(top), _denominator(bottom)
        return f"{numerator}/{denominator}" if numerator and denominator else None
    if top in _TIME_WORDS and top not in ("h", "min"):  # "5 h" or "3 min" alone are rarely meant
        return _TIME_WORDS[top]
    return None


def unit_after(text: str, position: int) -> tuple[str, float, int]:
    """The unit written right after ``position``: ``(kind, SI scale, end)``; ``("bare", 1.0, position)`` if none.

    >>> unit_after("at 2 mph now", 4)[:2]
    ('linear', 0.44704)
    """
    match = _UNIT_RE.match(text, position)
    if match:
        for bottom, end in ((match["bottom"], match.end()), (None, match.end("top"))):
            expression = _pint_expression(match["top"], bottom)
            scaled = _si_scale(expression) if expression else None
            if scaled is not None:
                return scaled[0], scaled[1], end
    return "bare", 1.0, position


_RATE_RE = re.compile(
    rf"\s*(?P<top>{_WORD}(?:[ -]{_WORD})?)\s*(?P<sep>/|⁄|∕|\bper\b|\ban?\b|\beach\b)\s*(?P<bottom>{_WORD})\b",
    re.IGNORECASE,
)


def unread_unit(text: str, position: int) -> str | None:
    """The unit written right after ``position`` when it looks like a rate but cannot be converted, else ``None``.

    A rate is a word over a time (``bananas per second``, ``nautical miles per hour``), or a length
    or angle over a word with ``/`` or ``per`` (``m/blah``); a unit :func:`unit_after` reads is no
    such thing, nor is text that names no unit (``0.5 forward``).

    >>> unread_unit("at 3 bananas per second", 4)
    'bananas per second'
    >>> unread_unit("at 3 furlongs per hour", 4) is None
    True
    """
    if unit_after(text, position)[0] != "bare":
        return None
    match = _RATE_RE.match(text, position)
    if match is None:
        return None
    top, bottom = match["top"].lower(), match["bottom"].lower()
    over_time = _denominator(bottom) is not None
    length_over_word = match["sep"] not in ("a", "an", "each") and _numerator(top.split()[-1]) is not None
    return match.group().strip() if over_time or length_over_word else None


# ---- numbers --------------------------------------------------------------------------------

_DIGITS_RE = re.compile(
    r"(?<![\w.])(?P<sign>[-+−])?(?:(?P<num>\d+)\s*/\s*(?P<den>\d+)(?![\d.])"
    r"|(?P<dec>(?:\d+(?:[.,]\d+)?|[.,]\d+)(?:e[-+]?\d+)?)|(?P<special>inf(?:inity)?|nan)\b)",
    re.IGNORECASE,
)
_NUMBER_WORDS = frozenset(
    {*ONES, *TENS, "hundred", "thousand", "million", "nought", "naught", "oh", "point", "and", "a", "-", "minus"}
)
_FRACTION_WORDS = {word: d for d, forms in FRACTIONS.items() for word in forms}
_WORD_TOKEN_RE = re.compile(r"[a-z]+|-", re.IGNORECASE)


def _decimal(text: str) -> float:
    """``"0,5"`` or ``"7,5e-1"`` -> float: a comma between digits is a decimal comma, except in
    thousands (``"1,000"``: a non-zero integer part, then groups of exactly three digits)."""
    if re.fullmatch(r"[1-9]\d{0,2}(?:,\d{3})+", text):
        return float(text.replace(",", ""))
    return float(text.replace(",", "."))


def _digit_numbers(text: str) -> list[tuple[float, int, int]]:
    """``(value, start, end)`` of every number written with digits (or ``inf``/``nan``)."""
    found = []
    for match in _DIGITS_RE.finditer(text):
        sign = -1.0 if match["sign"] in ("-", "−") else 1.0
        if match["num"]:
            denominator = int(match["den"])
            value = int(match["num"]) / denominator if denominator else math.inf
        elif match["dec"]:
            value = _decimal(match["dec"])
        else:
            value = math.nan if match["special"].lower() == "nan" else math.inf
        found.append((sign * value, match.start(), match.end()))
    return found


def _words_value(words: list[str]) -> float | None:
    """The value of a run of English number words, read by text2num; ``None`` if it is not a number."""
    from text_to_num import alpha2digit

    phrase = " ".join(w for w in words if w not in ("a", "minus")).replace(" - ", "-")
    phrase = re.sub(r"\b(?:nought|naught|oh)\b", "zero", phrase)
    if phrase.startswith(("point ", "hundred", "thousand")):
        phrase = ("zero " if phrase.startswith("point") else "one ") + phrase
    try:
        return float(alpha2digit(phrase, "en", threshold=0))
    except ValueError:
        return None


def _run_end(tokens: list[tuple[str, int, int]], i: int) -> int:
    """One past the last token of the run of adjacent number words starting at ``i``."""
    j = i
    while j < len(tokens) and tokens[j][0] in _NUMBER_WORDS and (j == i or tokens[j][1] - tokens[j - 1][2] <= 1):
        j += 1
    while j > i and tokens[j - 1][0] in ("and", "a", "-", "point", "minus"):  # trailing glue is no number
        j -= 1
    return j


def _word_numbers(text: str, taken: list[tuple[int, int]]) -> list[tuple[float, int, int]]:
    """``(value, start, end)`` of numbers written in words, fractions included, outside ``taken`` spans."""
    tokens = [(m.group().lower(), m.start(), m.end()) for m in _WORD_TOKEN_RE.finditer(text)]
    tokens = [t for t in tokens if not any(s <= t[1] < e for s, e in taken)]
    words = [t[0] for t in tokens]
    found, i = [], 0
    while i < len(tokens):
        j = _run_end(tokens, i)
        if j == i:
            if words[i] in ("a", "an") and i + 1 < len(words) and words[i + 1] in _FRACTION_WORDS:
                value, j = 1.0, i + 1  # "a quarter"
            elif words[i] in _FRACTION_WORDS and _FRACTION_WORDS[words[i]] == 2:
                found.append((0.5, tokens[i][1], tokens[i][2]))  # "half" on its own
                i += 1
                continue
            else:
                i += 1
                continue
        else:
            value = _words_value(words[i:j]) if set(words[i:j]) - {"point", "and", "a", "-", "minus"} else None
            if value is None:
                i = j
                continue
        end = tokens[j - 1][2]
        if j < len(words) and words[j] in _FRACTION_WORDS:  # "three quarters", "a third"
            value, end, j = value / _FRACTION_WORDS[words[j]], tokens[j][2], j + 1
        elif words[j : j + 3] == ["and", "a", "half"]:
            value, end, j = value + 0.5, tokens[j + 2][2], j + 3
        if words[i] == "minus" or (i > 0 and words[i - 1] in ("minus", "negative")):
            value = -value
        found.append((value, tokens[i][1], end))
        i = j
    return found


_VAGUE_RE = re.compile(
    r"\b(?:" + "|".join(re.escape(p) for p in sorted(VAGUE_SPEEDS, key=len, reverse=True)) + r")\b", re.IGNORECASE
)  # longest phrase first: "very slowly" before "slowly"


def parse_quantities(text: str) -> list[Quantity]:
    """Every number in ``text`` with the unit that follows it, and every vague speed phrase, in reading order.

    >>> parse_quantities("trot at three quarters of a metre per second")
    [Quantity(value=0.75, kind='linear', start=8, end=44)]
    >>> [round(q.value, 3) for q in parse_quantities("go at 2 km/h, then at 0,5 m/s")]
    [0.556, 0.5]
    """
    digits = _digit_numbers(text)
    numbers = sorted(digits + _word_numbers(text, [(s, e) for _, s, e in digits]), key=lambda n: n[1])
    quantities: list[Quantity] = []
    for value, start, end in numbers:
        if quantities and start < quantities[-1].end:
            continue  # inside the unit of the previous number
        kind, scale, unit_end = unit_after(text, end)
        quantities.append(Quantity(value * scale if math.isfinite(value) else value, kind, start, unit_end))
    spans = [(q.start, q.end) for q in quantities]
    for match in _VAGUE_RE.finditer(text):
        if not any(start < match.end() and match.start() < end for start, end in spans):
            quantities.append(Quantity(VAGUE_SPEEDS[match.group().lower()], "vague", match.start(), match.end()))
    return sorted(quantities, key=lambda q: q.start)
