"""Gait recognition from foot contacts, and the tracking errors of the evaluation protocols.

The contact-phase measure
-------------------------
Over a sliding window of ``WINDOW`` control steps (0.5 s, more than one 3 Hz stride) take, for
each of the six foot pairs, the fraction ``a_ij`` of steps on which feet ``i`` and ``j`` are in
the same contact state. A gait says which pairs move in phase (trot: the diagonals; pace: the
left and the right pair; bound: the front and the rear pair; pronk: all six) and which move in
anti-phase (all others). Its score is

    score(G) = mean over in-phase pairs of a_ij + mean over anti-phase pairs of (1 - a_ij)

(pronk has no anti-phase pairs: its score is the first mean). A window is *recognised* as the
gait with the highest score, provided every foot changes contact state at least once in the
window (a robot that stands still or drags a foot follows no gait). Gait accuracy is the
fraction of windows recognised as the commanded gait.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np

from dmloco_gym.gaits import GAIT_TABLE, GAITS

WINDOW: int = 25
"""Window of the contact-phase measure, control steps (0.5 s)."""

FOOT_PAIRS: tuple[tuple[int, int], ...] = tuple(combinations(range(4), 2))
"""The six foot pairs, in FEET indices."""


def _in_phase_pairs(gait: str) -> np.ndarray:
    offsets = GAIT_TABLE[gait].offsets
    return np.array([np.isclose(offsets[i], offsets[j]) for i, j in FOOT_PAIRS])


IN_PHASE: np.ndarray = np.stack([_in_phase_pairs(gait) for gait in GAITS])
"""(gaits, pairs) bool: which pairs each gait moves together."""


def _window_sums(values: np.ndarray, window: int) -> np.ndarray:
    """Sums over the trailing ``window`` steps along axis 0, for each full window: (T - window + 1, ...)."""
    csum = np.cumsum(values, axis=0, dtype=np.float64)
    csum = np.concatenate([np.zeros((1,) + values.shape[1:]), csum], axis=0)
    return csum[window:] - csum[:-window]


def gait_scores(contacts: np.ndarray, window: int = WINDOW) -> tuple[np.ndarray, np.ndarray]:
    """Per-window gait scores and stepping flags.

    :param contacts: (T, ..., 4) foot contacts, bool or 0/1.
    :return: ``scores`` (T - window + 1, ..., len(GAITS)) and ``stepping``
        (T - window + 1, ...) bool: every foot changed contact state inside the window.
    """
    contacts = np.asarray(contacts, dtype=bool)
    if contacts.shape[0] < window:
        raise ValueError(f"need at least {window} steps of contacts, got {contacts.shape[0]}")
    same = np.stack([contacts[..., i] == contacts[..., j] for i, j in FOOT_PAIRS], axis=-1)
    agreement = _window_sums(same, window) / window  # (W, ..., 6)
    in_phase = IN_PHASE.astype(np.float64)
    anti = 1.0 - in_phase
    with np.errstate(invalid="ignore", divide="ignore"):
        together = agreement @ in_phase.T / in_phase.sum(axis=1)
        apart = np.where(anti.sum(axis=1) > 0, (1.0 - agreement) @ anti.T / np.maximum(anti.sum(axis=1), 1), 0.0)
    scores = np.where(anti.sum(axis=1) > 0, 0.5 * (together + apart), together)
    changes = np.concatenate([np.zeros_like(contacts[:1]), contacts[1:] != contacts[:-1]], axis=0)
    # a change at the window's first step is a change from before the window: drop it
    window_changes = _window_sums(changes, window) - changes[: changes.shape[0] - window + 1]
    stepping = (window_changes >= 1).all(axis=-1)
    return scores, stepping


def recognise_gait(contacts: np.ndarray, window: int = WINDOW) -> np.ndarray:
    """Gait index per window (T - window + 1, ...), or -1 where the feet are not stepping."""
    scores, stepping = gait_scores(contacts, window)
    return np.where(stepping, np.argmax(scores, axis=-1), -1)


def gait_accuracy(contacts: np.ndarray, gait: np.ndarray | int, window: int = WINDOW) -> np.ndarray:
    """Fraction of windows recognised as the commanded gait.

    :param contacts: (T, ..., 4) foot contacts.
    :param gait: commanded gait index, scalar or per step (T, ...): the window's last step counts.
    :return: accuracy per trailing batch entry (shape ``contacts.shape[1:-1]``).
    """
    recognised = recognise_gait(contacts, window)
    gait = np.asarray(gait)
    if gait.ndim > 0:
        gait = gait[window - 1 :]
    return (recognised == gait).mean(axis=0)


def contact_schedule(gait: str, steps: int, dt: float = 0.02, phase: float = 0.0) -> np.ndarray:
    """The ideal contact sequence (steps, 4) of a gait from the gait table (for tests and plots)."""
    table = GAIT_TABLE[gait]
    t = np.arange(steps)[:, None] * dt
    foot_phase = np.mod(phase + table.frequency * t + np.asarray(table.offsets)[None], 1.0)
    return foot_phase < table.duty


def tracking_errors(
    base_lin_vel: np.ndarray, base_ang_vel: np.ndarray, command: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Squared planar velocity error |v_xy - v*_xy|^2 (m^2/s^2) and yaw-rate error (rad^2/s^2)."""
    planar = np.sum(np.square(base_lin_vel[..., :2] - command[..., :2]), axis=-1)
    yaw = np.square(base_ang_vel[..., 2] - command[..., 2])
    return planar, yaw
