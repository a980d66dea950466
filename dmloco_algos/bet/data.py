"""BeT's training windows: the diffusion package's history windows with an action target for every frame.

:class:`BetWindows` is :class:`~dmloco_algos.diffusion.data.HistoryWindows` with Ta = 1 (the
same storage, the same zero frames before an episode's first one); a window also gets the
actions taken at each of its frames, ``action_sequence`` (B, W, Da), and ``action_mask``
(B, W), false on the zero frames before the episode began (they have no action).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from dmloco_algos.diffusion.data import EpisodeArrays, HistoryWindows

__all__ = ["BetWindows"]


class BetWindows(HistoryWindows):
    """All windows of some episodes, with per-frame action targets.

    :param episodes: the episodes to draw from.
    :param history_length: W, the window.
    """

    def __init__(self, episodes: Sequence[EpisodeArrays], history_length: int) -> None:
        super().__init__(episodes, history_length, action_horizon=1)
        # per window: its step t in the episode (the action index a_t is action_starts)
        self.window_steps = torch.from_numpy(np.concatenate([np.arange(len(e.action)) for e in self.episodes]))

    def gather(self, index: torch.Tensor) -> dict[str, torch.Tensor]:
        """Windows ``index`` (B,) -> ``state``, ``goal`` (B, W, ...), ``action`` (B, 1, Da),
        ``action_sequence`` (B, W, Da) (a_{t-W+1} .. a_t) and ``action_mask`` (B, W)."""
        batch = super().gather(index)
        back = torch.arange(self.history_length) - (self.history_length - 1)  # -(W-1) .. 0
        mask = self.window_steps[index, None] + back >= 0
        rows = (self.action_starts[index, None] + back).clamp(min=0)
        batch["action_sequence"] = self.actions[rows] * mask[..., None]
        batch["action_mask"] = mask
        return batch
