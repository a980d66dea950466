"""Configuration dataclasses of BeT (no torch import: the ``dmloco`` CLI reads them).

* :class:`BetConfig`: the model (bin count, GPT sizes);
* :class:`BetTrainConfig`: one offline training run (data, window, loss weights, optimizer, schedule).

Defaults sit in the ranges BeT was tuned in (REFERENCE §6: 24-64 bins, 4-6 layers, 4-6 heads,
72-120 embedding, window 5-10, AdamW lr 1e-4, weight decay 0.1, dropout 0.1).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any

from dmloco_algos.diffusion.config import PRETRAINED_DATASET, split_dataset_ids
from dmloco_algos.diffusion.config import RESUMABLE_CHANGES as RESUMABLE_CHANGES  # the same for BeT runs


@dataclass(frozen=True)
class BetConfig:
    """Sizes of :class:`~dmloco_algos.bet.network.BetGPT` and its action bins.

    :param n_bins: K, k-means action bins (BeT: 24-64).
    :param n_layers: GPT blocks (BeT: 4-6).
    :param n_heads: attention heads (must divide ``embed_dim``).
    :param embed_dim: token size E (BeT: 72-120).
    :param dropout: dropout on embeddings, attention and MLPs (training only).
    """

    n_bins: int = 32
    n_layers: int = 4
    n_heads: int = 4
    embed_dim: int = 96
    dropout: float = 0.1

    def __post_init__(self) -> None:
        for name in ("n_bins", "n_layers", "n_heads", "embed_dim"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}={getattr(self, name)} must be at least 1")
        if self.embed_dim % self.n_heads:
            raise ValueError(f"n_heads={self.n_heads} must divide embed_dim={self.embed_dim}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout={self.dropout} must be in [0, 1)")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class BetTrainConfig:
    """Hyperparameters of one BeT training run.

    :param dataset: Minari dataset id, or several joined by commas (their episodes are pooled).
    :param history_length: the window, frames of observation and goal the GPT reads (BeT: 5-10).
    :param n_bins: K, k-means action bins fit on the training actions.
    :param n_layers: GPT blocks.
    :param n_heads: attention heads.
    :param embed_dim: GPT token size.
    :param dropout: GPT dropout.
    :param focal_gamma: gamma of the focal loss on the bin (BeT: 2; 0 is cross-entropy).
    :param offset_loss_scale: weight of the offset MSE (normalized action units) beside the focal loss.
    :param kmeans_iterations: Lloyd iterations of the k-means fit.
    :param kmeans_samples: training actions the k-means is fit on (a seeded subset when there are more).
    :param batch_size: windows per optimizer step.
    :param learning_rate: AdamW peak learning rate.
    :param weight_decay: AdamW weight decay (on the weight matrices only).
    :param adam_betas: AdamW betas.
    :param warmup_steps: linear LR warm-up from 0, then a cosine decay to 0 at ``steps``.
    :param steps: optimizer steps in total.
    :param val_fraction: share of the episodes held out for validation (split by episode).
    :param val_every: steps between validations.
    :param val_batches: batches of a validation (the same windows every time).
    :param checkpoint_every: steps between atomic checkpoints.
    :param log_every: steps between TensorBoard points.
    :param seed: seeds the split, the k-means, the initial weights and every draw of the loop.
    :param num_threads: torch CPU threads.
    """

    dataset: str = PRETRAINED_DATASET
    history_length: int = 10
    n_bins: int = 32
    n_layers: int = 4
    n_heads: int = 4
    embed_dim: int = 96
    dropout: float = 0.1
    focal_gamma: float = 2.0
    offset_loss_scale: float = 100.0
    kmeans_iterations: int = 50
    kmeans_samples: int = 200_000
    batch_size: int = 256
    learning_rate: float = 1e-4
    weight_decay: float = 0.1
    adam_betas: tuple[float, float] = (0.9, 0.95)
    warmup_steps: int = 500
    steps: int = 20_000
    val_fraction: float = 0.05
    val_every: int = 500
    val_batches: int = 4
    checkpoint_every: int = 1000
    log_every: int = 50
    seed: int = 0
    num_threads: int = 1
    _model: BetConfig = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.adam_betas = tuple(float(b) for b in self.adam_betas)
        for name in (
            "history_length",
            "kmeans_iterations",
            "kmeans_samples",
            "batch_size",
            "steps",
            "val_every",
            "val_batches",
            "checkpoint_every",
            "log_every",
            "num_threads",
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}={getattr(self, name)} must be at least 1")
        for name in ("warmup_steps", "seed", "focal_gamma", "offset_loss_scale"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name}={getattr(self, name)} must be >= 0")
        self._model = BetConfig(self.n_bins, self.n_layers, self.n_heads, self.embed_dim, self.dropout)

    @property
    def model(self) -> BetConfig:
        """The model sizes of this run."""
        return self._model

    @property
    def dataset_ids(self) -> list[str]:
        """The Minari ids named by :attr:`dataset`."""
        return split_dataset_ids(self.dataset)

    def to_dict(self) -> dict[str, Any]:
        data = {f.name: getattr(self, f.name) for f in fields(self) if f.init}
        data["adam_betas"] = list(self.adam_betas)
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> BetTrainConfig:
        known = {f.name for f in fields(cls) if f.init}
        return cls(**{key: value for key, value in data.items() if key in known})
