"""The number reader, as the encoder's features use it: numbers, their units and vague speed phrases.

It lives in :mod:`dmloco_gym.language.units` (pure text, shared with the corpus and the rule-based
reader); this module keeps the encoder's names for it. The reader never decides which axis a
quantity drives, its sign, whether it is a speed at all, nor anything about gaits: the goal head
(:mod:`dmloco_algos.language.head`) does.
"""

from __future__ import annotations

from dmloco_gym.language.units import QUANTITY_KINDS, Quantity, parse_quantities

__all__ = ["QUANTITY_KINDS", "Quantity", "parse_quantities"]
