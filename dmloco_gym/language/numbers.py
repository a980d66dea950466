"""English number words, shared by the corpus generator and the encoder's number reader (one home).

``ONES[i]`` is the word for ``i`` (0..19), :data:`TENS` the multiples of ten, :data:`FRACTIONS`
the fraction words by denominator; the three functions write numbers as the corpus says them.
"""

from __future__ import annotations

import random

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
