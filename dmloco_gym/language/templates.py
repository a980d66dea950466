"""Sentence templates: the frames (lead-ins and core clauses) and motion phrases, and how they are filled.

An instruction is a *frame* (a lead-in such as ``"could you "`` followed by a core clause such as
``"switch to {noun} and {vp}"``) filled with a *motion phrase* and slot words from
:mod:`dmloco_gym.language.vocabulary`. Lead-ins and cores are owned by one split each (the
template half of the split rule in :mod:`dmloco_gym.language.corpus`); motion phrases are shared.
"""

from __future__ import annotations

import random
from collections.abc import Sequence
from dataclasses import dataclass

from dmloco_gym.gaits import GAITS
from dmloco_gym.language.vocabulary import (
    AXIS_MAX,
    GAIT_WORDS,
    LEG_PATTERN_PHRASES,
    SIDE_WORDS,
    STRUCTURED_KEYS,
    STRUCTURED_SEPARATORS,
    TURN_WORDS,
    X_WORDS,
    Y_WORDS,
    speed_phrase,
)

# --------------------------------------------------------------------------------------------
# Sentence frames and motion phrases
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FramePart:
    """Half of a sentence frame: a lead-in ("I want you to ") or a core clause.

    Core slots: ``{verb}``/``{ing}``/``{noun}``/``{name}`` the gait, ``{legs}`` the gait's leg
    pattern ("with diagonal legs together"), ``{not_verb}``/``{not_ing}``/``{not_noun}``/``{not_name}``
    another gait, the one *not* wanted ("don't {not_verb}, ..."), ``{motion}`` a motion
    complement ("forward at 0.5 m/s"), ``{vp}`` a motion verb phrase ("go forward at 0.5
    m/s") or ``{kv}`` the motion as terse key=value pairs ("vx=0.5, wz=-0.2"). A core without a gait slot is labelled
    :data:`~dmloco_gym.language.vocabulary.DEFAULT_GAIT`. A frame is a lead-in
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
        return any(slot in self.pattern for slot in ("{verb}", "{ing}", "{noun}", "{name}", "{legs}"))

    @property
    def category(self) -> str | None:
        """The instruction category this part makes (``negation``, ``description``, ``terse``), if any."""
        if "{not_" in self.pattern:
            return "negation"
        if "{legs}" in self.pattern:
            return "description"
        return "terse" if "{kv}" in self.pattern else None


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
    FramePart("C25", "don't {not_verb}, {verb} {motion} instead", takes_lead_in=False),
    FramePart("C26", "{verb} {motion}, not {not_ing}"),
    FramePart("C27", "{vp} in {noun} rather than {not_noun}"),
    FramePart("C28", "{not_verb}... no wait, {verb} {motion}"),
    FramePart("C29", "instead of {not_ing}, {verb} {motion}", takes_lead_in=False),
    FramePart("C30", "{vp} {legs}", weight=1.5),
    FramePart("C31", "move {motion}, {legs}"),
    FramePart("C32", "{legs}, {vp}", takes_lead_in=False),
    FramePart("C33", "{name} {kv}", takes_lead_in=False),
    FramePart("C34", "gait={name} {kv}", takes_lead_in=False),
    FramePart("C35", "{name}; {kv}", takes_lead_in=False),
    FramePart("C36", "{kv}", weight=0.5, takes_lead_in=False),
    FramePart("C40", "{vp}, and do it while {ing}", "val"),
    FramePart("C41", "set your gait to {name} and {vp}", "val"),
    FramePart("C42", "just {vp}", "val", weight=0.5),
    FramePart("C43", "{name}: {motion}", "val", takes_lead_in=False),
    FramePart("C44", "forget {not_ing}; {vp} with {noun}", "val"),
    FramePart("C45", "go {motion} {legs}", "val"),
    FramePart("C46", "gait: {name}, {kv}", "val", takes_lead_in=False),
    FramePart("C50", "{vp} while maintaining {noun}", "test"),
    FramePart("C51", "change the gait to {name}, then {vp}", "test"),
    FramePart("C52", "calmly {vp}", "test", weight=0.5),
    FramePart("C53", "{motion}, {ing}", "test", takes_lead_in=False),
    FramePart("C54", "never mind {not_ing}, {verb} {motion}", "test", takes_lead_in=False),
    FramePart("C55", "{vp}; leg pattern: {legs}", "test"),
    FramePart("C56", "mode {name} {kv}", "test", takes_lead_in=False),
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
# Filling a frame
# --------------------------------------------------------------------------------------------


def finish_sentence(text: str, question: bool, rng: random.Random) -> str:
    """Collapse spaces, capitalise maybe, and add end punctuation (``?`` after a ``question`` lead-in)."""
    text = " ".join(text.split()).replace(" ,", ",").replace(" :", ":")
    if rng.random() < 0.6:
        text = text[0].upper() + text[1:]
    if text[-1] in ".!?)":
        return text
    return text + ("?" if question else rng.choice(("", "", ".", "!")))


def draw_motion(rng: random.Random, verb_phrase: bool) -> MotionPhrase:
    """A motion phrase of a kind drawn by :data:`MOTION_KIND_WEIGHTS`; a verb phrase when ``verb_phrase``."""
    kinds = list(MOTION_KIND_WEIGHTS)
    kind = rng.choices(kinds, weights=[MOTION_KIND_WEIGHTS[k] for k in kinds])[0]
    options = [m for m in MOTION_PHRASES if m.kind == kind and m.is_verb_phrase == verb_phrase]
    return rng.choice(options)


def fill_motion(
    motion: MotionPhrase, split: str, rng: random.Random
) -> tuple[str, dict[str, float], tuple[str, ...], bool]:
    """Render a motion phrase: its text, the command ``(vx, vy, wz)``, the speed forms and whether a
    speed was stated beyond its axis' range (the command holds the range's edge)."""
    slots, command, forms, beyond = {}, {"vx": 0.0, "vy": 0.0, "wz": 0.0}, [], False
    # speeds follow the order they are written in, so forms line up with the text.
    order = sorted((p for p in ("{xs}", "{ys}", "{ws}") if p in motion.pattern), key=motion.pattern.index)
    sign = {
        "vx": motion.x_sign or rng.choice((1, -1)),
        "vy": rng.choice((1, -1)),
        "wz": rng.choice((1, -1)),
    }
    for placeholder in order:
        axis = {"{xs}": "vx", "{ys}": "vy", "{ws}": "wz"}[placeholder]
        speed = speed_phrase(axis, split, rng)
        slots[placeholder[1:-1]] = speed.text
        command[axis] = sign[axis] * speed.magnitude
        forms.append(speed.form)
        beyond = beyond or speed.beyond_range
    slots["xdir"] = rng.choice(X_WORDS[sign["vx"]])
    slots["ydir"] = rng.choice(Y_WORDS[sign["vy"]])
    slots["side"] = rng.choice(SIDE_WORDS[sign["vy"]])
    slots["turn"] = rng.choice(TURN_WORDS[sign["wz"]])
    return motion.pattern.format(**slots), command, tuple(forms), beyond


def _gait_slots(gait: str, rng: random.Random, prefix: str = "") -> dict[str, str]:
    words = GAIT_WORDS[gait]
    return {
        f"{prefix}verb": rng.choice(words.verbs),
        f"{prefix}ing": rng.choice(words.gerunds),
        f"{prefix}noun": rng.choice(words.nouns),
        f"{prefix}name": rng.choice(words.names),
    }


def fill_gait(gait: str, rng: random.Random) -> dict[str, str]:
    """Slot words naming ``gait`` (``verb``, ``ing``, ``noun``, ``name``, ``legs``) and another gait
    (``not_verb``, ...), see :class:`FramePart`."""
    other = rng.choice([g for g in GAITS if g != gait])
    return {**_gait_slots(gait, rng), "legs": rng.choice(LEG_PATTERN_PHRASES[gait]), **_gait_slots(other, rng, "not_")}


def fill_structured(motion: MotionPhrase, rng: random.Random) -> tuple[str, dict[str, float], tuple[str, ...]]:
    """Render the axes of ``motion``'s kind as terse key=value pairs ("vx=0.5, wz=-0.2"): the text, the
    command and the speed forms (``"structured"`` per axis)."""
    axes = {"x": ("vx",), "y": ("vy",), "turn": ("wz",), "still": ("vx",)}
    names = [a for part in motion.kind.split("_") for a in axes[part]]
    command = {"vx": 0.0, "vy": 0.0, "wz": 0.0}
    separator = rng.choice(STRUCTURED_SEPARATORS)
    pairs = []
    for axis in names:
        top = int(round(AXIS_MAX[axis] * 20))
        value = 0.0 if motion.kind == "still" else rng.choice((1, -1)) * rng.randint(1, top) / 20
        command[axis] = value
        pairs.append(f"{rng.choice(STRUCTURED_KEYS[axis])}{separator}{value:g}")
    return rng.choice((", ", " ", "; ")).join(pairs), command, ("structured",) * len(names)


def draw_frame(split: str, rng: random.Random) -> tuple[FramePart, FramePart]:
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


def _typo_words() -> frozenset[str]:
    """The gait and direction words a typo may hit (single words of four letters or more)."""
    phrases = [p for w in GAIT_WORDS.values() for p in (*w.verbs, *w.gerunds, *w.names)]
    phrases += [p for table in (X_WORDS, Y_WORDS, TURN_WORDS) for words in table.values() for p in words]
    fillers = {"four", "fours", "legs", "along"}  # words of gait phrases that name no gait
    return frozenset(w for p in phrases for w in p.split() if w.isalpha() and len(w) >= 4 and w not in fillers)


TYPO_WORDS: frozenset[str] = _typo_words()
"""Words :func:`misspell` may change."""


def _misspellings(word: str) -> list[str]:
    """One-edit misspellings of ``word`` that keep its first letter: a dropped, doubled or swapped inner letter."""
    inner = range(1, len(word) - 1)
    dropped = [word[:i] + word[i + 1 :] for i in inner]
    doubled = [word[: i + 1] + word[i] + word[i + 1 :] for i in inner]
    swapped = [word[:i] + word[i + 1] + word[i] + word[i + 2 :] for i in inner if word[i] != word[i + 1]]
    return sorted(
        {w for w in (*dropped, *doubled, *swapped) if w != word and w.lower() not in TYPO_WORDS and len(w) >= 4}
    )


def misspell(text: str, rng: random.Random) -> str | None:
    """``text`` with one gait or direction word misspelt (:data:`TYPO_WORDS`); ``None`` if it has none."""
    words = text.split(" ")
    targets = [i for i, w in enumerate(words) if w.lower().strip(",.!?:;") in TYPO_WORDS]
    if not targets:
        return None
    i = rng.choice(targets)
    core = words[i].rstrip(",.!?:;")
    words[i] = rng.choice(_misspellings(core)) + words[i][len(core) :]
    return " ".join(words)
