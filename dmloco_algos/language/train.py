"""Training and evaluation of the goal head on the instruction corpus.

:func:`train_language_encoder` featurizes the corpus' splits (:func:`build_labelled_set`), fits
the head on train with the alignment loss, keeping the epoch of least val loss (:func:`fit_head`),
and reports val and test (:func:`evaluate_encoder`).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from dmloco_algos.language.config import EncoderConfig, EncoderTrainConfig
from dmloco_algos.language.encoder import LanguageGoalEncoder
from dmloco_algos.language.features import FEATURE_CACHE_DIR, MiniLMFeaturizer, TextFeatures, cached_features
from dmloco_algos.language.head import CLASSES, NO_LOCOMOTION, GoalHead, alignment_loss
from dmloco_gym.gaits import GAITS, gait_index
from dmloco_gym.language import CORPUS_DIR, HELD_OUT_COMBOS, Distractor, Instruction, load_corpus, load_distractors


def configure_cpu(threads: int) -> None:
    """Set PyTorch's CPU threads and flush subnormal floats to zero, as the shipped encoder was trained.

    :param threads: ``torch.set_num_threads`` count, at least 1.
    """
    if threads < 1:
        raise ValueError(f"threads={threads} must be at least 1")
    torch.set_num_threads(threads)
    torch.set_flush_denormal(True)  # subnormal gradients late in training slow CPU epochs ~3x


@dataclass
class LabelledSet:
    """Features and labels of instructions followed by distractors.

    :param features: (N, ...) inputs.
    :param classes: (N,) index into :data:`CLASSES`.
    :param velocity: (N, 3) target command; zero for distractors.
    :param instructions: the instructions, rows ``0 .. len(instructions) - 1``.
    :param distractors: the distractors, the remaining rows.
    """

    features: TextFeatures
    classes: np.ndarray
    velocity: np.ndarray
    instructions: list[Instruction] = field(default_factory=list)
    distractors: list[Distractor] = field(default_factory=list)


def build_labelled_set(
    featurizer: MiniLMFeaturizer,
    instructions: Sequence[Instruction],
    distractors: Sequence[Distractor],
    cache_dir: Path | None = FEATURE_CACHE_DIR,
) -> LabelledSet:
    """Featurize a split and attach its labels."""
    texts = [i.text for i in instructions] + [d.text for d in distractors]
    classes = [gait_index(i.gait) for i in instructions] + [CLASSES.index(NO_LOCOMOTION)] * len(distractors)
    velocity = [(i.vx, i.vy, i.wz) for i in instructions] + [(0.0, 0.0, 0.0)] * len(distractors)
    return LabelledSet(
        cached_features(featurizer, texts, cache_dir),
        np.asarray(classes, np.int64),
        np.asarray(velocity, np.float32).reshape(-1, 3),
        list(instructions),
        list(distractors),
    )


def _dataset_loss(head: GoalHead, data: LabelledSet, **weights: float) -> float:
    head.eval()
    with torch.no_grad():
        outputs = head.outputs(**data.features.to_torch())
        loss, _ = alignment_loss(*outputs, torch.as_tensor(data.classes), torch.as_tensor(data.velocity), **weights)
    return float(loss)


def fit_head(
    config: EncoderConfig,
    train: LabelledSet,
    val: LabelledSet,
    training: EncoderTrainConfig | None = None,
    progress: bool = False,
) -> tuple[GoalHead, list[dict[str, float]]]:
    """Train a :class:`GoalHead` with Adam; keep the weights of the epoch with least val loss.

    :param config: the head's architecture.
    :param train: the split trained on.
    :param val: the split that picks the epoch.
    :param training: optimiser settings; default :class:`EncoderTrainConfig`.
    :param progress: show a tqdm bar over epochs.
    :return: the head and one log row per epoch (``train/loss``, ``train/mse``, ``train/ce``,
        ``val/loss``).
    """
    training = training or EncoderTrainConfig()
    torch.manual_seed(training.seed)
    generator = torch.Generator().manual_seed(training.seed)
    head = GoalHead(config)
    optimizer = torch.optim.Adam(head.parameters(), lr=training.learning_rate, weight_decay=training.weight_decay)
    classes, target = torch.as_tensor(train.classes), torch.as_tensor(train.velocity)
    weights = {"velocity_weight": training.velocity_weight, "gait_weight": training.gait_weight}
    best_loss, best_state, history = math.inf, None, []
    epoch_iter = range(training.epochs)
    if progress:
        from tqdm import tqdm

        epoch_iter = tqdm(epoch_iter, desc="train language head")
    for epoch in epoch_iter:
        head.train()
        totals = {"loss": 0.0, "mse": 0.0, "bce": 0.0, "ce": 0.0}
        order = torch.randperm(len(classes), generator=generator)
        batches = order.split(training.batch_size)
        for batch in batches:
            outputs = head.outputs(**train.features.select(batch.numpy()).to_torch())
            loss, parts = alignment_loss(*outputs, classes[batch], target[batch], **weights)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            totals["loss"] += loss.item() / len(batches)
            for name, value in parts.items():
                totals[name] += value / len(batches)
        val_loss = _dataset_loss(head, val, **weights)
        history.append({"epoch": epoch, **{f"train/{k}": v for k, v in totals.items()}, "val/loss": val_loss})
        if val_loss < best_loss:
            best_loss = val_loss
            best_state = {k: v.detach().clone() for k, v in head.state_dict().items()}
        if progress:
            epoch_iter.set_postfix(loss=f"{totals['loss']:.4f}", val=f"{val_loss:.4f}")
    head.load_state_dict(best_state)
    return head.eval(), history


def evaluate_encoder(encoder: LanguageGoalEncoder, data: LabelledSet) -> dict:
    """Gait accuracy, velocity MAE, distractor rejection and the confusion matrix on ``data``.

    A not recognized instruction counts as predicted ``none`` with the STOP goal's zero
    velocity. The confusion matrix has rows = true class, columns = predicted class, both in
    :data:`CLASSES` order.
    """
    logits, velocity = encoder.predict(data.features)
    results = [encoder.decide(lg, v) for lg, v in zip(logits, velocity)]
    predicted = np.asarray([CLASSES.index(r.gait) if r.recognized else len(GAITS) for r in results])
    goals = np.stack([r.goal for r in results])
    n = len(data.instructions)
    confusion = np.zeros((len(CLASSES), len(CLASSES)), np.int64)
    np.add.at(confusion, (data.classes, predicted), 1)
    error = np.abs(goals[:n, :3] - data.velocity[:n])
    held_out = HELD_OUT_COMBOS.get(data.instructions[0].split, frozenset()) if n else frozenset()
    with_held_out = np.asarray([bool(set(i.combos) & held_out) for i in data.instructions], bool)
    metrics = {
        "n_instructions": n,
        "n_distractors": len(data.distractors),
        "gait_accuracy": float((predicted[:n] == data.classes[:n]).mean()) if n else math.nan,
        "recognized_rate": float(np.mean([r.recognized for r in results[:n]])) if n else math.nan,
        "mae_vx": float(error[:, 0].mean()),
        "mae_vy": float(error[:, 1].mean()),
        "mae_wz": float(error[:, 2].mean()),
        "distractor_rejection": float(np.mean([not r.recognized for r in results[n:]]))
        if data.distractors
        else math.nan,
        "confusion": confusion.tolist(),
        "classes": list(CLASSES),
    }
    if with_held_out.any():
        metrics["held_out_combo"] = {
            "n": int(with_held_out.sum()),
            "gait_accuracy": float((predicted[:n] == data.classes[:n])[with_held_out].mean()),
            "mae_vx": float(error[with_held_out, 0].mean()),
            "mae_vy": float(error[with_held_out, 1].mean()),
            "mae_wz": float(error[with_held_out, 2].mean()),
        }
    return metrics


def train_language_encoder(
    corpus_dir: str | os.PathLike = CORPUS_DIR,
    out_path: str | os.PathLike | None = None,
    config: EncoderConfig | None = None,
    training: EncoderTrainConfig | None = None,
    cache_dir: str | os.PathLike | None = FEATURE_CACHE_DIR,
    progress: bool = False,
) -> dict:
    """Train the head on the train split, pick the epoch by val loss, evaluate val and test.

    ``dmloco train-language`` is this function's command.

    :param corpus_dir: folder written by :func:`dmloco_gym.language.write_corpus`; default the
        shipped corpus.
    :param out_path: where to save the encoder; ``None`` (default) saves nothing. The shipped
        encoder is :data:`~dmloco_algos.language.encoder.PRETRAINED_PATH`.
    :param config: head architecture; default :class:`EncoderConfig`.
    :param training: optimiser settings; default :class:`EncoderTrainConfig`.
    :param cache_dir: where MiniLM features are memoised; ``None`` disables the cache.
    :param progress: show a tqdm bar over epochs.
    :return: ``{"val": metrics, "test": metrics, "train_seconds", "n_parameters", "config",
        "training", "history"}`` with the metrics of :func:`evaluate_encoder`.

    Speed: call :func:`configure_cpu` first (``dmloco train-language`` does); late in training
    tiny gradients become subnormal floats and a CPU epoch slows down about threefold.
    """
    config = config or EncoderConfig()
    training = training or EncoderTrainConfig()
    corpus, distractors = load_corpus(corpus_dir), load_distractors(corpus_dir)
    featurizer = MiniLMFeaturizer(config.max_quantities)
    cache = Path(cache_dir) if cache_dir is not None else None
    data = {s: build_labelled_set(featurizer, corpus[s], distractors[s], cache) for s in corpus}
    start = time.perf_counter()
    head, history = fit_head(config, data["train"], data["val"], training, progress)
    train_seconds = time.perf_counter() - start
    encoder = LanguageGoalEncoder(head, featurizer)
    metrics = {
        "val": evaluate_encoder(encoder, data["val"]),
        "test": evaluate_encoder(encoder, data["test"]),
        "train_seconds": train_seconds,
        "n_parameters": sum(p.numel() for p in head.parameters()),
        "config": asdict(config),
        "training": asdict(training),
        "history": history,
    }
    if out_path is not None:
        summary = {s: {k: v for k, v in metrics[s].items() if k != "confusion"} for s in ("val", "test")}
        encoder.save(out_path, metadata={"seed": training.seed, "epochs": training.epochs, "metrics": summary})
    return metrics


def format_metrics(metrics: dict) -> str:
    """A few lines per split of :func:`train_language_encoder`'s result: gait accuracy, MAE, distractor rejection."""
    lines = [f"{metrics['n_parameters']} head parameters, {metrics['train_seconds']:.0f} s of head training"]
    for split in ("val", "test"):
        m = metrics[split]
        lines.append(
            f"{split}: gait accuracy {100 * m['gait_accuracy']:.1f} % over {m['n_instructions']} instructions, "
            f"MAE vx {m['mae_vx']:.4f} m/s, vy {m['mae_vy']:.4f} m/s, wz {m['mae_wz']:.4f} rad/s, "
            f"distractors rejected {100 * m['distractor_rejection']:.1f} %"
        )
    return "\n".join(lines)
