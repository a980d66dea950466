"""The goal head: small MLPs from MiniLM features to gait logits and velocities, and its alignment loss.

Shapes (B batch, T word pieces, K = ``max_quantities`` number slots, E = 384, C = 5 classes
[trot, bound, pace, pronk, none]) are in :class:`GoalHead`; the reasons for the token readout are in
:mod:`dmloco_algos.language`.

Alignment loss (:func:`alignment_loss`)
---------------------------------------
The paper's velocity regression plus gait classification, with the velocity split into
"does this axis move" and "how fast"::

    velocity_weight * MSE(speed, target) + moves_weight * BCE(moves, target != 0) + gait_weight * CE(logits, class)

with weights 10, 1 and 1 by default. The MSE (m/s and rad/s) runs over the moving axes of
instructions, the BCE over every axis of instructions, the cross-entropy over instructions and
distractors (class ``none``).
"""

from __future__ import annotations

import math

import torch
from torch import nn

from dmloco_algos.language.config import EMBEDDING_DIM, EncoderConfig
from dmloco_algos.language.quantities import QUANTITY_KINDS
from dmloco_gym.gaits import GAITS

NO_LOCOMOTION: str = "none"
CLASSES: tuple[str, ...] = (*GAITS, NO_LOCOMOTION)
"""Classes of the gait head: the four gaits, then "no locomotion meaning"."""


class GoalHead(nn.Module):
    """Small MLPs from MiniLM features to class logits and velocities.

    ``readout="tokens"`` (see :mod:`dmloco_algos.language`)::

        x_t        = [W token_t, kind_t, is_number_t]                       (B, T, P + Q + 1)
        h_t        = window_mlp(x_{t-w..t+w})  two layers over a window     (B, T, H)
        evidence_t = class_layer(h_t)          word pieces outside numbers  (B, T, C)
        logits     = logsumexp over t of [evidence_t, null_evidence]        (B, C)
        h_k        = mean of h_t over the word pieces of number k           (B, K, H)
        score, offset, coefficient = candidate_layer(h_j)                   (B, J, 3) each
        moves_a    = logsumexp_j(score_ja) - null_score_a    log-odds that axis a moves   (B, 3)
        speed_a    = sum_j softmax_j(score_ja) * (offset_ja + coefficient_ja * value_j)   (B, 3)
        velocity_a = speed_a if moves_a > 0 else 0

    over candidates j = word pieces outside numbers (``value_j = 0``), then numbers; the learned
    ``null_score`` is the evidence for a still axis. Whether an axis moves and how fast are
    separate outputs, trained separately (:func:`alignment_loss`) and combined by a hard
    decision: a soft ``P(moves) * speed`` lets training trade one against the other, and new
    phrasings then come out too slow ("bound backwards slowly" at -0.12 m/s instead of -0.3).
    ``readout="sentence"``: ``sentence_mlp(sentence) -> [logits, moves, speed]``, the paper's
    design with the same three outputs.

    :param config: sizes and options.
    """

    def __init__(self, config: EncoderConfig):
        super().__init__()
        self.config = config
        hidden, classes = config.hidden, len(CLASSES)
        if config.readout == "sentence":
            self.sentence_mlp = nn.Sequential(
                nn.Linear(EMBEDDING_DIM, hidden), nn.ReLU(), nn.Dropout(config.dropout), nn.Linear(hidden, classes + 6)
            )  # fmt: skip
            return
        width = 2 * config.window + 1
        self.project = nn.Linear(EMBEDDING_DIM, config.projection)
        self.window_mlp = nn.Sequential(
            nn.Conv1d(config.projection + len(QUANTITY_KINDS) + 1, hidden, width, padding=config.window),
            nn.ReLU(),
            nn.Dropout(config.dropout),
            nn.Conv1d(hidden, hidden, width, padding=config.window),
            nn.ReLU(),
        )
        self.class_layer = nn.Linear(hidden, classes)
        self.candidate_layer = nn.Linear(hidden, 3 * 3)
        self.null_evidence = nn.Parameter(torch.zeros(classes))
        self.null_score = nn.Parameter(torch.zeros(3))

    def _window(self, x: torch.Tensor, real: torch.Tensor) -> torch.Tensor:
        """The window MLP over (B, T, F) inputs, zeroing padded word pieces after every layer.

        Padding then reads exactly like the convolutions' own zero padding at the sequence end,
        so a text decodes the same alone and in a batch with longer texts.
        """
        h, keep = x.transpose(1, 2), real.transpose(1, 2)
        for layer in self.window_mlp:
            h = layer(h)
            if isinstance(layer, nn.ReLU):
                h = h * keep
        return h.transpose(1, 2)

    def forward(self, **features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Class logits (B, C) and velocity ``(vx, vy, wz)`` (B, 3), unclipped.

        Arguments as in :class:`~dmloco_algos.language.features.TextFeatures`; an axis whose ``moves``
        log-odds are not positive is 0.
        """
        logits, moves, speed = self.outputs(**features)
        return logits, torch.where(moves > 0, speed, torch.zeros_like(speed))

    def outputs(
        self,
        sentence: torch.Tensor,
        tokens: torch.Tensor,
        token_mask: torch.Tensor,
        token_slot: torch.Tensor,
        kinds: torch.Tensor,
        values: torch.Tensor,
        mask: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Class logits (B, C), per-axis log-odds that the axis moves (B, 3) and its speed if it does (B, 3)."""
        logits, moves, speed, _ = self.readout(sentence, tokens, token_mask, token_slot, kinds, values, mask)
        return logits, moves, speed

    def readout(
        self,
        sentence: torch.Tensor,
        tokens: torch.Tensor,
        token_mask: torch.Tensor,
        token_slot: torch.Tensor,
        kinds: torch.Tensor,
        values: torch.Tensor,
        mask: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """:meth:`outputs` plus the attention each axis pays to each number slot, (B, K, 3).

        The attention is the softmax weight of a number among all candidates; it tells which stated
        number an axis' speed was read from (zeros for the ``sentence`` readout).
        """
        if self.config.readout == "sentence":
            out = self.sentence_mlp(sentence)
            classes = len(CLASSES)
            attention = out.new_zeros(len(sentence), kinds.shape[1], 3)
            return out[:, :classes], out[:, classes : classes + 3], out[:, classes + 3 :], attention
        batch, slots = len(sentence), kinds.shape[1]
        real = token_mask.unsqueeze(-1)
        slot = token_slot.long() if self.config.use_numbers else torch.zeros_like(token_slot, dtype=torch.long)
        in_slot = (slot.unsqueeze(-1) == torch.arange(1, slots + 1)).float()  # (B, T, K)
        token_kind = in_slot @ kinds  # (B, T, Q)
        x = torch.cat([self.project(tokens), token_kind, in_slot.sum(-1, keepdim=True)], -1) * real
        h = self._window(x, real)  # (B, T, H)
        words = token_mask.bool() & (slot == 0)
        evidence = self.class_layer(h).masked_fill(~words.unsqueeze(-1), -math.inf)
        evidence = torch.cat([evidence, self.null_evidence.expand(batch, 1, -1)], 1)
        logits = torch.logsumexp(evidence, dim=1)  # a smooth max: every token gets a gradient
        # candidates: word pieces, then numbers
        count = in_slot.sum(dim=1)  # (B, K) word pieces per number
        number_h = (in_slot.transpose(1, 2) @ h) / count.clamp(min=1).unsqueeze(-1)
        keep = torch.cat([words, count > 0], 1)
        clip = self.config.value_clip
        value = torch.cat([h.new_zeros(words.shape), values.clamp(-clip, clip) * mask], 1)
        out = self.candidate_layer(torch.cat([h, number_h], 1)).view(batch, -1, 3, 3)
        score = out[..., 0].masked_fill(~keep.unsqueeze(-1), -math.inf)
        proposal = out[..., 1] + out[..., 2] * value.unsqueeze(-1)  # value is 0 for a word piece
        moves = torch.logsumexp(score, dim=1) - self.null_score
        weights = score.softmax(dim=1)
        speed = (weights * proposal).sum(dim=1)
        return logits, moves, speed, weights[:, words.shape[1] :]


def alignment_loss(
    logits: torch.Tensor,
    moves: torch.Tensor,
    speed: torch.Tensor,
    classes: torch.Tensor,
    target_velocity: torch.Tensor,
    velocity_weight: float = 10.0,
    gait_weight: float = 1.0,
    moves_weight: float = 1.0,
) -> tuple[torch.Tensor, dict[str, float]]:
    """The paper's alignment loss (velocity MSE plus gait cross-entropy), with the velocity in two parts.

    ``velocity_weight * MSE(speed, target) over moving axes + moves_weight * BCE(moves, target != 0)
    + gait_weight * CE(logits, class)``; both velocity terms run over instructions only.

    :param logits: (B, C) class logits.
    :param moves: (B, 3) log-odds that each axis moves.
    :param speed: (B, 3) predicted ``(vx, vy, wz)`` of a moving axis.
    :param classes: (B,) class index into :data:`CLASSES`.
    :param target_velocity: (B, 3); ignored on ``none`` rows.
    :return: the loss and its parts (``mse``, ``bce``, ``ce``) for logging.
    """
    ce = nn.functional.cross_entropy(logits, classes)
    instruction = classes != CLASSES.index(NO_LOCOMOTION)
    target, moves, speed = target_velocity[instruction], moves[instruction], speed[instruction]
    axis_moves = target != 0
    zero = speed.sum() * 0
    mse = ((speed - target) ** 2)[axis_moves].mean() if axis_moves.any() else zero
    bce = nn.functional.binary_cross_entropy_with_logits(moves, axis_moves.float()) if len(target) else zero
    loss = velocity_weight * mse + moves_weight * bce + gait_weight * ce
    return loss, {"mse": mse.item(), "bce": bce.item(), "ce": ce.item()}
