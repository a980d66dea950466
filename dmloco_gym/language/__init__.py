"""The instruction corpus: free-form English locomotion commands with their goal labels.

Modules, in the order they build on each other:

- :mod:`~dmloco_gym.language.numbers`: English number words (shared with the encoder's number reader);
- :mod:`~dmloco_gym.language.vocabulary`: speeds, units, gait synonyms, directions, fillers, and how a
  speed is said;
- :mod:`~dmloco_gym.language.templates`: sentence frames and motion phrases, and how they are filled;
- :mod:`~dmloco_gym.language.corpus`: :class:`Instruction`, :class:`Distractor`, the split rule and the
  generators; :data:`CORPUS_SIZE` and :data:`CORPUS_SEED` are the shipped corpus' size and seed;
- :mod:`~dmloco_gym.language.io`: JSON-lines files, the generated README, :data:`CORPUS_DIR` (the shipped
  corpus, package data).

``dmloco corpus`` regenerates the shipped corpus (:func:`write_corpus` with the defaults).
"""

from dmloco_gym.language.corpus import (
    CATEGORIES,
    CORPUS_SEED,
    CORPUS_SIZE,
    SPLITS,
    Distractor,
    Instruction,
    distractor_count,
    generate_corpus,
    generate_distractors,
)
from dmloco_gym.language.io import CORPUS_DIR, load_corpus, load_distractors, write_corpus
from dmloco_gym.language.numbers import FRACTIONS, ONES, TENS
from dmloco_gym.language.templates import CORES, LEAD_INS, MOTION_PHRASES
from dmloco_gym.language.vocabulary import (
    DEFAULT_GAIT,
    HELD_OUT_COMBOS,
    UNSPECIFIED_SPEED,
    VAGUE_SPEEDS,
    vague_speed,
)

__all__ = [
    "CATEGORIES",
    "CORES",
    "CORPUS_DIR",
    "CORPUS_SEED",
    "CORPUS_SIZE",
    "DEFAULT_GAIT",
    "FRACTIONS",
    "HELD_OUT_COMBOS",
    "LEAD_INS",
    "MOTION_PHRASES",
    "ONES",
    "SPLITS",
    "TENS",
    "UNSPECIFIED_SPEED",
    "VAGUE_SPEEDS",
    "Distractor",
    "Instruction",
    "distractor_count",
    "generate_corpus",
    "generate_distractors",
    "load_corpus",
    "load_distractors",
    "vague_speed",
    "write_corpus",
]
