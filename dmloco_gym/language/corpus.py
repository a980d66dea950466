"""Instruction corpus: free-form English locomotion commands with their goal labels.

The paper trains its language encoder on 1,000 GPT-4 instructions split 8:1:1. No language
model is available here, so this module generates the corpus itself, deterministically from a
seed, by filling hand-written phrase templates (:mod:`dmloco_gym.language.templates`). Every
instruction carries the goal it means, ``(vx, vy, wz, gait)`` in the layout of
:mod:`dmloco_gym.gaits`, and every value lies inside :data:`~dmloco_gym.gaits.VX_RANGE`,
:data:`~dmloco_gym.gaits.VY_RANGE` and :data:`~dmloco_gym.gaits.WZ_RANGE`.

Split rule (train / val / test = 8 : 1 : 1)
-------------------------------------------
An instruction is a *frame* filled with a *motion phrase* and slot words. A frame is a lead-in
(``"I want you to "``, ``"could you "``, or nothing) followed by a core clause (``"switch to
{noun} and {vp}"``) and a filler suffix (``" for 5 seconds"``). Its ``template_id`` is
``"<lead-in id>+<core id>/<motion phrase id>"``.

1. Every lead-in and core (:data:`~dmloco_gym.language.templates.LEAD_INS`,
   :data:`~dmloco_gym.language.templates.CORES`) is owned by one split (its
   ``split`` field). Train instructions use train parts only. A val (test) instruction uses at
   least one val-owned (test-owned) part, the other part from train or val (test); so no val or
   test frame occurs in train, and val and test share none either.
2. Every numeric speed has a *combo* ``"<number form>+<unit form>"`` (e.g.
   ``"decimal_words+meters per second"``). The combos in
   :data:`~dmloco_gym.language.vocabulary.HELD_OUT_COMBOS` ``["val"]`` and ``["test"]`` appear
   only in that split; in val and test about half of the numeric speeds use one. Each held-out
   combo's number form and unit form both occur in train, in other pairings.
3. Slot vocabulary (gait synonyms, directions, suffixes, vague adverbs, motion phrases) is
   shared by all splits; split sizes are ``round(0.8 n)``, ``round(0.1 n)`` and the rest; a text never occurs
   twice in the corpus.

Non-instructions (:func:`generate_distractors`: "make me a sandwich", keyboard mashes, ...) are
split the same way, by template, for training and testing a "no locomotion" outcome.
"""

from __future__ import annotations

import json
import random
from dataclasses import asdict, dataclass

import numpy as np

from dmloco_gym.gaits import GAITS, make_goal, validate_command
from dmloco_gym.language.templates import (
    LEAD_INS,
    draw_frame,
    draw_motion,
    fill_gait,
    fill_motion,
    fill_structured,
    finish_sentence,
    misspell,
)
from dmloco_gym.language.vocabulary import DEFAULT_GAIT, OTHER_UNITS, SUFFIXES, TYPO_SHARE

SPLITS: tuple[str, ...] = ("train", "val", "test")
CORPUS_SIZE: int = 6000
"""Instructions in the shipped corpus (4,800 / 600 / 600): the default of :func:`generate_corpus`,
:func:`~dmloco_gym.language.io.write_corpus` and ``dmloco corpus`` alike."""
CORPUS_SEED: int = 0
"""Seed of the shipped corpus; the default seed everywhere the corpus is generated."""
DISTRACTOR_RATIO: int = 4
"""One distractor is drawn per this many instructions (1,500 for the shipped corpus)."""
SPLIT_FRACTIONS: dict[str, float] = {"train": 0.8, "val": 0.1, "test": 0.1}
CATEGORY_NOTES: dict[str, str] = {
    "units": "a speed in km/h, mph or ft/s",
    "numbers": "a decimal comma (`0,5 m/s`)",
    "negation": "a gait not wanted, then the one wanted (`don't trot, bound ... instead`, `never mind ...`)",
    "description": "the gait named by its leg pattern (`with diagonal legs together`)",
    "typos": "one gait or direction word misspelt (a letter dropped, doubled or swapped)",
    "range": "a speed beyond the axis' range, labelled at the range's edge",
    "terse": "key=value pairs (`gait=pace vx=0.4, wz=-0.1`)",
    "compound": "two or more stated speeds",
}
"""What each instruction category is; the categories of the hand-written set
(``datasets/instructions/handwritten.tsv``) bar ``plain`` and ``format``."""
CATEGORIES: tuple[str, ...] = tuple(CATEGORY_NOTES)
"""The categories an instruction may belong to (:attr:`Instruction.categories`)."""


def distractor_count(instructions: int) -> int:
    """How many distractors go with a corpus of ``instructions`` instructions."""
    return instructions // DISTRACTOR_RATIO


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
    :param categories: the :data:`CATEGORIES` it belongs to (none: a plain instruction).
    """

    text: str
    vx: float
    vy: float
    wz: float
    gait: str
    template_id: str
    speed_forms: tuple[str, ...]
    split: str
    categories: tuple[str, ...] = ()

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
        fields["categories"] = tuple(fields.get("categories", ()))
        return cls(**fields)


def _split_sizes(n: int) -> dict[str, int]:
    train, val = round(n * SPLIT_FRACTIONS["train"]), round(n * SPLIT_FRACTIONS["val"])
    return {"train": train, "val": val, "test": n - train - val}


def _speed_categories(forms: tuple[str, ...], beyond_range: bool) -> set[str]:
    """The categories the written speeds make: ``units``, ``numbers``, ``range``, ``compound``."""
    combos = [f.split("+", 1) for f in forms if "+" in f]
    categories = {"units"} if any(unit in OTHER_UNITS for _, unit in combos) else set()
    categories |= {"numbers"} if any(number == "decimal_comma" for number, _ in combos) else set()
    categories |= {"range"} if beyond_range else set()
    return categories | ({"compound"} if len([f for f in forms if f != "unspecified"]) >= 2 else set())


def _make_instruction(split: str, rng: random.Random) -> Instruction:
    lead, core = draw_frame(split, rng)
    gait = rng.choice(GAITS) if core.names_gait else DEFAULT_GAIT
    motion = draw_motion(rng, verb_phrase="{vp}" in core.pattern)
    if "{kv}" in core.pattern:
        motion_text, command, forms, beyond = (*fill_structured(motion, rng), False)
    else:
        motion_text, command, forms, beyond = fill_motion(motion, split, rng)
    pattern = lead.pattern + core.pattern + ("" if "{kv}" in core.pattern else rng.choice(SUFFIXES))
    text = pattern.format(motion=motion_text, vp=motion_text, kv=motion_text, **fill_gait(gait, rng))
    text = finish_sentence(text, question=lead.question, rng=rng)
    categories = _speed_categories(forms, beyond) | ({core.category} if core.category else set())
    misspelt = misspell(text, rng) if rng.random() < TYPO_SHARE else None
    if misspelt is not None:
        text, categories = misspelt, categories | {"typos"}
    values = validate_command((command["vx"], command["vy"], command["wz"]))
    vx, vy, wz = (round(float(v), 6) + 0.0 for v in values)  # + 0.0 turns -0.0 into 0.0
    template_id = f"{lead.id}+{core.id}/{motion.id}"
    ordered = tuple(c for c in CATEGORIES if c in categories)
    return Instruction(text, vx, vy, wz, gait, template_id, forms, split, ordered)


def generate_corpus(seed: int = CORPUS_SEED, n: int = CORPUS_SIZE) -> list[Instruction]:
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
    :param template_id: its template; templates are owned by one split, like
        :data:`~dmloco_gym.language.templates.CORES`.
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
    return Distractor(finish_sentence(text, lead.question, rng), template_id, split)


def generate_distractors(seed: int = CORPUS_SEED, n: int = distractor_count(CORPUS_SIZE)) -> list[Distractor]:
    """Generate up to ``n`` distinct non-instructions, split 8:1:1 by template.

    A few templates have fewer distinct fillings than asked for; they yield what they have.

    :param seed: random seed; the same seed gives the same list.
    :param n: total number asked for; :func:`distractor_count` of the corpus size by default.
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
