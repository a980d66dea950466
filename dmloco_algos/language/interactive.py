"""Relative commands for ``dmloco run --interactive``: a small state machine over the encoder.

:class:`InteractiveGoals` keeps the current goal. An absolute instruction ("trot forward at 0.5
m/s") is decoded by the :class:`~dmloco_algos.language.encoder.LanguageGoalEncoder` and becomes
the current goal; a relative command changes it by these steps (:data:`STEPS`), within the
command ranges (a change past a range's edge is clamped there, and flagged ``"clamped"``):

============================  ======================================================================
command                       change of the current goal
============================  ======================================================================
``faster`` / ``slower``       every moving axis' magnitude +/- 0.2 m/s (vx), 0.1 m/s (vy), 0.1 rad/s
                              (wz), sign kept; ``slower`` stops an axis at 0, never reverses it
``more to the left/right``    vy +/- 0.1 m/s (left is +)
``turn more`` / ``turn less`` the turn's magnitude +/- 0.1 rad/s; ``turn more to the left/right``:
                              wz +/- 0.1 rad/s
``switch to <gait>``          the gait (a name, a synonym or a leg pattern), the velocity kept
``reverse``                   vx and vy change sign; the turn is kept
``stop``                      zero velocity, the gait kept (also with no current goal)
``keep going``                no change
============================  ======================================================================

"a bit", "a little", "slightly" halve a step; "much" or "a lot" double it. A relative command
with no current goal (nothing decoded yet, or the last instruction was not understood), or one
that has nothing to change ("turn more" while not turning), leaves the goal as it is and says why.
"""

from __future__ import annotations

import queue
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from dmloco_algos.language.encoder import AXES, AXIS_UNITS, STOP_GOAL, LanguageGoal, LanguageGoalEncoder, clamp_axis
from dmloco_gym.gaits import make_goal, split_goal
from dmloco_gym.language.reading import GAIT_SYNONYMS, name_described_gaits, normalize_text

STEPS: dict[str, float] = {"vx": 0.2, "vy": 0.1, "wz": 0.1}
"""One step of ``faster``/``slower`` per axis, and of ``more to the left`` (vy) and ``turn more`` (wz)."""
SCALES: dict[str, float] = {"a bit": 0.5, "a little": 0.5, "slightly": 0.5, "much": 2.0, "a lot": 2.0}
"""Words that scale a step."""


@dataclass(frozen=True)
class RelativeCommand:
    """A parsed relative command.

    :param kind: ``faster``, ``slower``, ``lateral``, ``turn_more``, ``turn_less``, ``turn``, ``gait``,
        ``reverse``, ``stop`` or ``keep``.
    :param scale: step multiplier (:data:`SCALES`).
    :param sign: +1 left, -1 right, for ``lateral`` and ``turn``.
    :param gait: the gait of ``gait``.
    """

    kind: str
    scale: float = 1.0
    sign: int = 0
    gait: str = ""


_SCALE_RE = re.compile(r"\b(?:" + "|".join(SCALES) + r")\b")
_FILLER_RE = re.compile(r"\b(?:please|now|robot|ok|okay|and|then|just|go|a bit|a little|slightly|much|a lot)\b")
_SIDE = r"(?:to the |towards the )?(?P<side>left|right)"
_PATTERNS: tuple[tuple[str, re.Pattern], ...] = (
    ("faster", re.compile(r"^(?:faster|quicker|speed up|more speed|increase (?:the )?speed)$")),
    ("slower", re.compile(r"^(?:slower|slow down|less speed|decrease (?:the )?speed|reduce (?:the )?speed)$")),
    ("turn", re.compile(rf"^(?:turn|rotate|spin) more {_SIDE}$")),
    ("turn_more", re.compile(r"^(?:turn|rotate|spin) (?:more|faster|harder|sharper)$")),
    ("turn_less", re.compile(r"^(?:turn|rotate|spin) (?:less|slower)$")),
    ("lateral", re.compile(rf"^(?:move |step |shift )?more {_SIDE}$")),
    ("reverse", re.compile(r"^(?:reverse|reverse direction|the other way|back the other way|other direction)$")),
    ("stop", re.compile(r"^(?:stop|halt|freeze|stop moving|stop there)$")),
    ("keep", re.compile(r"^(?:keep going|keep it up|carry on|continue|on|keep moving|as you were)$")),
)


def parse_relative(text: str) -> RelativeCommand | None:
    """The relative command ``text`` is, or ``None`` for an absolute instruction.

    >>> parse_relative("a bit more to the left!")
    RelativeCommand(kind='lateral', scale=0.5, sign=1, gait='')
    """
    clean = normalize_text(text).strip(" .!?")
    scale = 1.0
    for phrase, factor in SCALES.items():
        if re.search(rf"\b{phrase}\b", clean):
            scale = factor
    core = " ".join(_FILLER_RE.sub(" ", clean).split())
    for kind, pattern in _PATTERNS:
        match = pattern.match(core)
        if match:
            side = match.groupdict().get("side")
            return RelativeCommand(kind, scale, {"left": 1, "right": -1}.get(side or "", 0))
    gait = _gait_switch(clean)
    return RelativeCommand("gait", gait=gait) if gait else None


def _gait_switch(clean: str) -> str | None:
    """The gait of "switch to pace", "pace", "use a trotting gait" or "now diagonal legs together"; else ``None``."""
    named = name_described_gaits(clean, [])
    core = re.sub(r"^(?:switch|change|go|now|use|try)?\s*(?:the gait |gait )?(?:to |into )?(?:an? )?", "", named)
    core = re.sub(r"\s*(?:gait|instead|please|now)$", "", core).strip()
    return GAIT_SYNONYMS.get(core)


class InteractiveGoals:
    """The current goal of an interactive run, changed by instructions and relative commands.

    It has the encoder's ``interpret``/``encode``, so :class:`~dmloco_gym.wrappers.LanguageGoalWrapper`
    drives the env with it like with an encoder.

    :param encoder: decodes absolute instructions.
    """

    def __init__(self, encoder: LanguageGoalEncoder):
        self.encoder = encoder
        self.current: LanguageGoal | None = None
        self.before: LanguageGoal | None = None

    def interpret(self, text: str) -> LanguageGoal:
        """Apply ``text`` to the current goal; returns the new goal (see the module docstring)."""
        self.before = self.current
        command = parse_relative(text)
        if command is None:
            result = self.encoder.interpret(text)
            self.current = result if result.recognized else None
            return result
        if command.kind == "stop":
            gait = self.current.gait if self.current else "trot"
            result = _goal((0.0, 0.0, 0.0), gait, "stop: zero velocity, gait kept")
        elif self.current is None:
            return _stop(f"{text.strip()!r} changes the current goal, and there is none: give an instruction first")
        else:
            result = apply_relative(self.current, command)
        self.current = result
        return result

    def encode(self, texts: Sequence[str]) -> np.ndarray:
        """Goals of ``texts`` applied one after the other, shape (N, GOAL_SIZE)."""
        return np.stack([self.interpret(text).goal for text in texts]) if texts else STOP_GOAL[None][:0]

    def rows(self) -> dict[str, str]:
        """The live view's rows: the goal before and after the last command, and its flags."""
        after = self.current
        return {"goal before": describe_goal(self.before), "goal after": describe_goal(after)}


def describe_goal(goal: LanguageGoal | None) -> str:
    """``"trot, vx 0.50 m/s, vy 0.00 m/s, wz 0.00 rad/s"``, or ``"none"``."""
    if goal is None:
        return "none"
    command, _ = split_goal(goal.goal)
    axes = ", ".join(f"{a} {v:.2f} {AXIS_UNITS[a]}" for a, v in zip(AXES, command))
    return f"{goal.gait}, {axes}" + (f" [{', '.join(goal.flags)}]" if goal.flags else "")


def apply_relative(current: LanguageGoal, command: RelativeCommand) -> LanguageGoal:
    """The goal after ``command``, clamped to the ranges; the reason says what changed or why nothing did."""
    velocity, _ = split_goal(current.goal)
    velocity = [float(v) for v in velocity]
    step = {axis: STEPS[axis] * command.scale for axis in AXES}
    if command.kind == "keep":
        return replace(current, reason="keep going: no change", flags=(), clamped=False)
    if command.kind == "gait":
        return _goal(velocity, command.gait, f"switch to {command.gait}, velocity kept")
    if command.kind in ("faster", "slower"):
        moving = [i for i, v in enumerate(velocity) if v != 0]
        if not moving:
            return replace(current, reason=f"{command.kind}: standing still, nothing to change; say which way")
        delta = 1.0 if command.kind == "faster" else -1.0
        for i in moving:
            magnitude = max(abs(velocity[i]) + delta * step[AXES[i]], 0.0)
            velocity[i] = float(np.sign(velocity[i])) * magnitude
        return _clamped(velocity, current.gait, f"{command.kind}: moving axes {delta * 1:+.0f} step")
    if command.kind == "lateral":
        velocity[1] += command.sign * step["vy"]
        return _clamped(velocity, current.gait, f"vy {command.sign * step['vy']:+.2f} m/s")
    if command.kind == "turn":
        velocity[2] += command.sign * step["wz"]
        return _clamped(velocity, current.gait, f"wz {command.sign * step['wz']:+.2f} rad/s")
    if command.kind in ("turn_more", "turn_less"):
        if velocity[2] == 0:
            return replace(
                current, reason=f"{command.kind.replace('_', ' ')}: not turning; say 'turn left' or 'turn right'"
            )
        delta = step["wz"] if command.kind == "turn_more" else -step["wz"]
        velocity[2] = float(np.sign(velocity[2])) * max(abs(velocity[2]) + delta, 0.0)
        return _clamped(velocity, current.gait, f"turn {delta:+.2f} rad/s")
    if command.kind == "reverse":
        if velocity[0] == 0 and velocity[1] == 0:
            return replace(current, reason="reverse: not moving forward, backward or sideways; nothing to reverse")
        return _goal([-velocity[0], -velocity[1], velocity[2]], current.gait, "reverse: vx and vy change sign")
    raise ValueError(f"unknown relative command kind {command.kind!r}")


def _clamped(velocity: list[float], gait: str, reason: str) -> LanguageGoal:
    values, notes = [], []
    for axis, value in enumerate(velocity):
        clamped, note = clamp_axis(axis, round(value, 6))
        values.append(clamped)
        notes += [note] if note else []
    if notes:
        return _goal(values, gait, f"{reason}; clamped: " + "; ".join(notes), ("clamped",))
    return _goal(values, gait, reason)


def _goal(velocity: Iterable[float], gait: str, reason: str, flags: tuple[str, ...] = ()) -> LanguageGoal:
    vx, vy, wz = (float(v) + 0.0 for v in velocity)
    return LanguageGoal(make_goal(vx, vy, wz, gait), gait, True, reason, 1.0, bool(flags), flags)


def _stop(reason: str) -> LanguageGoal:
    return LanguageGoal(STOP_GOAL.copy(), "trot", False, reason)


def feed_lines(lines: Iterable[str], instructions: queue.Queue) -> None:
    """Put each non-empty line of ``lines`` (standard input) on ``instructions``, then ``None`` for end of input."""
    for line in lines:
        if line.strip():
            instructions.put(line.strip())
    instructions.put(None)
