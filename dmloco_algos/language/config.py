"""Settings of the language goal encoder: its architecture (saved with the weights) and its training.

Light on purpose (no torch): ``dmloco train-language`` builds its arguments from these classes when
the ``dmloco`` parser is assembled.
"""

from __future__ import annotations

from dataclasses import dataclass

EMBEDDING_MODEL: str = "all-MiniLM-L6-v2"
EMBEDDING_DIM: int = 384
MAX_INSTRUCTION_CHARS: int = 400
"""Longest accepted instruction; the corpus' longest is about 200 characters."""
READOUTS: tuple[str, ...] = ("tokens", "sentence")
"""``tokens``: per-token MLPs with max/attention pooling (shipped); ``sentence``: the paper's
MLP on the pooled sentence embedding (ablation)."""
UNNAMED_GAIT_RULES: tuple[str, ...] = ("default", "network")
"""The gait of an instruction that names none: ``default``, the corpus' and the hand-written sets'
convention (:data:`~dmloco_gym.language.DEFAULT_GAIT`, trot; shipped); ``network``, the gait head's
most probable gait (before; ablation)."""


@dataclass(frozen=True)
class EncoderConfig:
    """Architecture and decision settings, saved with the weights.

    :param readout: one of :data:`READOUTS`.
    :param use_numbers: feed the number reader's values (``tokens`` readout only); ``False``
        treats number word pieces as ordinary tokens (ablation).
    :param hidden: width of the hidden layers.
    :param projection: width each 384-d token embedding is projected to (``tokens`` readout).
    :param window: the window MLP sees ``window`` word pieces either side, per layer.
    :param max_quantities: number slots K read per instruction.
    :param dropout: dropout on the hidden layers while training.
    :param min_confidence: least gait probability for ``recognized=True``, in (0, 1), where the network
        picks the gait (``unnamed_gait="network"``, or decoding without the reader's rules).
    :param unnamed_gait: one of :data:`UNNAMED_GAIT_RULES`: the gait of a text that names none.
    :param max_chars: longest accepted instruction, characters.
    :param value_clip: numbers are clipped to [-value_clip, value_clip] before use.
    :param embedding_model: the frozen sentence encoder (informational).
    """

    readout: str = "tokens"
    use_numbers: bool = True
    hidden: int = 96
    projection: int = 96
    window: int = 3
    max_quantities: int = 4
    dropout: float = 0.1
    min_confidence: float = 0.5
    unnamed_gait: str = "default"
    max_chars: int = MAX_INSTRUCTION_CHARS
    value_clip: float = 1.0
    embedding_model: str = EMBEDDING_MODEL

    def __post_init__(self):
        if self.readout not in READOUTS:
            raise ValueError(f"readout={self.readout!r}; expected one of {list(READOUTS)}")
        if not 0.0 < self.min_confidence < 1.0:
            raise ValueError(f"min_confidence={self.min_confidence} must lie in (0, 1)")
        if self.unnamed_gait not in UNNAMED_GAIT_RULES:
            raise ValueError(f"unnamed_gait={self.unnamed_gait!r}; expected one of {list(UNNAMED_GAIT_RULES)}")


@dataclass(frozen=True)
class EncoderTrainConfig:
    """How the goal head is trained (:func:`~dmloco_algos.language.train.fit_head`): Adam on the alignment loss.

    :param seed: seed of initialisation and minibatch order.
    :param epochs: passes over the train split (4,800 instructions and 1,200 distractors); the
        weights of the epoch with the least val loss are kept.
    :param batch_size: minibatch size.
    :param learning_rate: Adam step size.
    :param weight_decay: Adam L2 penalty.
    :param velocity_weight: weight of the velocity MSE in the alignment loss.
    :param gait_weight: weight of the gait cross-entropy in the alignment loss.
    """

    seed: int = 0
    epochs: int = 75
    batch_size: int = 128
    learning_rate: float = 2e-3
    weight_decay: float = 1e-4
    velocity_weight: float = 10.0
    gait_weight: float = 1.0

    def __post_init__(self):
        if self.epochs < 1:
            raise ValueError(f"epochs={self.epochs} must be at least 1")
        if self.batch_size < 1:
            raise ValueError(f"batch_size={self.batch_size} must be at least 1")
        if self.learning_rate <= 0.0:
            raise ValueError(f"learning_rate={self.learning_rate} must be positive")
        for name in ("weight_decay", "velocity_weight", "gait_weight"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"{name}={getattr(self, name)} must not be negative")
