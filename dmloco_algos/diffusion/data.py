"""Training windows from Minari episodes: (history of T_o frames, the next T_a actions).

An episode has observations o_0..o_T (T + 1 frames of ``state`` (42) and ``goal`` (7)) and
actions a_0..a_{T-1}; a_t was taken after observing o_t. The window for step t is

    state, goal: frames o_{t-To+1} .. o_t, newest last, zero frames before o_0
                 (exactly what ``FrameHistory(env, To)`` shows at step t of an episode)
    action:      a_t .. a_{t+Ta-1}

for t = 0 .. T - Ta: a window whose action chunk would run past the episode's end is not
made (no action is invented after the last one; with Ta = 1 every step is used). The final
observation o_T has no action and only appears as history.

Batches are drawn uniformly with replacement through a caller-provided ``torch.Generator``, so
a training run that restores the generator's state draws the same batches again.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch


@dataclass
class EpisodeArrays:
    """One episode's policy-facing arrays: ``state`` (T+1, Ds), ``goal`` (T+1, Dg), ``action`` (T, Da)."""

    state: np.ndarray
    goal: np.ndarray
    action: np.ndarray

    def __post_init__(self) -> None:
        steps = len(self.action)
        if len(self.state) != steps + 1 or len(self.goal) != steps + 1:
            raise ValueError(
                f"an episode needs T+1 observations for T actions: state {len(self.state)}, "
                f"goal {len(self.goal)}, actions {steps}"
            )


def load_episodes(dataset_id: str) -> list[EpisodeArrays]:
    """All episodes of a Minari dataset (through :func:`dmloco_algos.data.minari_io.load`), as float32 arrays.

    The action targets are the expert's labels ``infos["expert_action"]`` where the dataset has
    them (they differ from the executed ``actions`` in a DART dataset), else ``actions``.
    """
    from dmloco_algos.data.minari_io import load

    dataset = load(dataset_id)
    return [
        EpisodeArrays(
            state=np.asarray(episode.observations["state"], dtype=np.float32),
            goal=np.asarray(episode.observations["goal"], dtype=np.float32),
            action=_action_targets(episode),
        )
        for episode in dataset.iterate_episodes()
    ]


def _action_targets(episode) -> np.ndarray:
    labels = episode.infos.get("expert_action") if isinstance(episode.infos, dict) else None
    if labels is None:
        return np.asarray(episode.actions, dtype=np.float32)
    return np.asarray(labels, dtype=np.float32)[: len(episode.actions)]


def split_episodes(count: int, val_fraction: float, seed: int) -> tuple[list[int], list[int]]:
    """Episode indices for training and validation: a seeded shuffle, ``round(val_fraction * count)``
    validation episodes (at least one when ``val_fraction > 0`` and there are two or more)."""
    if not 0.0 <= val_fraction < 1.0:
        raise ValueError(f"val_fraction={val_fraction} must be in [0, 1)")
    order = np.random.default_rng(seed).permutation(count).tolist()
    val = int(round(val_fraction * count))
    if val_fraction > 0 and count >= 2:
        val = max(val, 1)
    val = min(val, count - 1)
    return sorted(order[val:]), sorted(order[:val])


class HistoryWindows:
    """All (history, action chunk) windows of some episodes, gathered into batches on demand.

    Storage: per episode, ``To - 1`` zero frames followed by its frames (so a window is one
    contiguous slice), concatenated over episodes; the window of step t of an episode starts at
    the episode's offset + t.

    :param episodes: the episodes to draw from.
    :param history_length: To.
    :param action_horizon: Ta.
    """

    def __init__(self, episodes: Sequence[EpisodeArrays], history_length: int, action_horizon: int) -> None:
        if history_length < 1 or action_horizon < 1:
            raise ValueError(f"history_length={history_length} and action_horizon={action_horizon} must be >= 1")
        self.history_length, self.action_horizon = history_length, action_horizon
        usable = [e for e in episodes if len(e.action) >= action_horizon]
        if not usable:
            raise ValueError(f"no episode has the {action_horizon} actions an action chunk needs")
        pad = history_length - 1
        frames, actions, obs_starts, act_starts = [], [], [], []
        frame_offset = action_offset = 0
        for episode in usable:
            zeros = np.zeros((pad, episode.state.shape[1] + episode.goal.shape[1]), dtype=np.float32)
            frames += [zeros, np.concatenate([episode.state, episode.goal], axis=1)]
            actions.append(episode.action)
            windows = len(episode.action) - action_horizon + 1
            obs_starts.append(frame_offset + np.arange(windows))
            act_starts.append(action_offset + np.arange(windows))
            frame_offset += pad + len(episode.state)
            action_offset += len(episode.action)
        self.state_dim = usable[0].state.shape[1]
        self.frames = torch.from_numpy(np.concatenate(frames))
        self.actions = torch.from_numpy(np.concatenate(actions))
        self.obs_starts = torch.from_numpy(np.concatenate(obs_starts))
        self.action_starts = torch.from_numpy(np.concatenate(act_starts))
        self.episodes = usable

    def __len__(self) -> int:
        return int(self.obs_starts.numel())

    def gather(self, index: torch.Tensor) -> dict[str, torch.Tensor]:
        """Windows ``index`` (B,) -> ``state`` (B, To, Ds), ``goal`` (B, To, Dg), ``action`` (B, Ta, Da)."""
        frames = self.frames[self.obs_starts[index, None] + torch.arange(self.history_length)]
        action = self.actions[self.action_starts[index, None] + torch.arange(self.action_horizon)]
        return {"state": frames[..., : self.state_dim], "goal": frames[..., self.state_dim :], "action": action}

    def sample(self, batch_size: int, generator: torch.Generator) -> dict[str, torch.Tensor]:
        """A batch of ``batch_size`` windows drawn uniformly with replacement."""
        return self.gather(torch.randint(len(self), (batch_size,), generator=generator))

    def real_frames(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Every recorded frame, without the zero padding: ``state`` (N, Ds), ``goal`` (N, Dg)
        (what the observation normalizer is fitted on)."""
        state = np.concatenate([e.state for e in self.episodes])
        goal = np.concatenate([e.goal for e in self.episodes])
        return torch.from_numpy(state), torch.from_numpy(goal)
