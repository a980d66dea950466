"""Language goals: MiniLM features, the goal head aligned to structured goals, and DMLoco-lang.

An instruction becomes the goal ``[vx, vy, wz, one-hot gait]``. Following the paper's "Language
Embedding" section, it is embedded by the frozen, pretrained all-MiniLM-L6-v2 (384-d) and small
two-layer MLPs, trained with an alignment loss, map the embedding to the velocity command and the
gait label.

What differs from the paper, and why
------------------------------------
The paper feeds the mean-pooled sentence embedding to one MLP. On our corpus that design
(``readout="sentence"``, kept as an ablation; figures in ``examples/results/language_encoder.md``)
cannot read numbers ("0.35" and "0.55 m/s" embed almost alike) and cannot pair a direction with
its speed in a compound command once the sentence frame is new. Two honest changes:

1. **Token-level readout.** The same kind of two-layer MLPs run on each of MiniLM's contextual
   token embeddings instead of their mean. Gait: per-token class evidence, max-pooled (a gait
   word anywhere decides; unseen filler words add little). Velocity: per axis, a softmax over
   candidates (tokens, numbers, and a "null" candidate for a still axis) of per-candidate
   proposals; each token embedding is contextual, so "slowly" after "backwards" proposes about
   -0.3 on ``vx``.
2. **Number reader** (:mod:`~dmloco_algos.language.quantities`): numbers, units and vague speed
   phrases become values; a quantity's proposal is ``offset + coefficient * value`` with offset,
   coefficient and attention score produced by the candidate MLP from the number's MiniLM token
   embeddings and unit kind (about -1 on ``vx`` for "backwards at 0.4 m/s", ignored for "for 5
   seconds").

Modules: :mod:`~dmloco_algos.language.config` (:class:`EncoderConfig`, :class:`EncoderTrainConfig`),
:mod:`~dmloco_algos.language.quantities` (the number reader), :mod:`~dmloco_algos.language.features`
(MiniLM features), :mod:`~dmloco_algos.language.head` (:class:`GoalHead`, :func:`alignment_loss`),
:mod:`~dmloco_algos.language.encoder` (:class:`LanguageGoalEncoder`, :class:`LanguageGoal`),
:mod:`~dmloco_algos.language.train` (:func:`train_language_encoder`), :mod:`~dmloco_algos.language.policy`
(DMLoco-lang) and :mod:`~dmloco_algos.language.cli` (``dmloco corpus``, ``dmloco train-language``,
``dmloco run``).

Names are imported on first use: torch takes seconds to import, and the ``dmloco`` command
should not pay for it until the encoder is used.
"""

from __future__ import annotations

from dmloco_algos.common.lazy import lazy_exports

_EXPORTS: dict[str, str] = {
    "EMBEDDING_MODEL": "config",
    "MAX_INSTRUCTION_CHARS": "config",
    "READOUTS": "config",
    "EncoderConfig": "config",
    "EncoderTrainConfig": "config",
    "QUANTITY_KINDS": "quantities",
    "Quantity": "quantities",
    "parse_quantities": "quantities",
    "MiniLMFeaturizer": "features",
    "TextFeatures": "features",
    "load_sentence_model": "features",
    "CLASSES": "head",
    "NO_LOCOMOTION": "head",
    "GoalHead": "head",
    "alignment_loss": "head",
    "FORMAT_VERSION": "encoder",
    "PRETRAINED_PATH": "encoder",
    "STOP_GOAL": "encoder",
    "LanguageGoal": "encoder",
    "LanguageGoalEncoder": "encoder",
    "LabelledSet": "train",
    "build_labelled_set": "train",
    "configure_cpu": "train",
    "evaluate_encoder": "train",
    "fit_head": "train",
    "train_language_encoder": "train",
    "LanguagePolicy": "policy",
    "load_dmloco_lang": "policy",
}

__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
