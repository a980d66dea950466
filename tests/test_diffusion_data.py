"""Training windows: what FrameHistory shows, action chunks, the split by episode."""

import numpy as np
import torch

from dmloco_algos.diffusion.data import EpisodeArrays, HistoryWindows, split_episodes
from dmloco_gym.wrappers import HistoryBuffer


def test_windows_show_what_frame_history_shows():
    steps, horizon, chunk = 6, 3, 2
    frames = np.arange(steps + 1, dtype=np.float32)[:, None] + 1.0
    episode = EpisodeArrays(
        state=np.repeat(frames, 42, 1),
        goal=np.repeat(frames, 7, 1) * 10,
        action=np.repeat(np.arange(steps, dtype=np.float32)[:, None], 12, 1),
    )
    windows = HistoryWindows([episode], horizon, chunk)
    assert len(windows) == steps - chunk + 1
    batch = windows.gather(torch.arange(len(windows)))
    buffer = HistoryBuffer(1, horizon, {"state": 42, "goal": 7})
    for t in range(len(windows)):
        seen = buffer.push({"state": episode.state[t][None], "goal": episode.goal[t][None]})
        np.testing.assert_array_equal(batch["state"][t].numpy(), seen["state"][0])
        np.testing.assert_array_equal(batch["goal"][t].numpy(), seen["goal"][0])
        np.testing.assert_array_equal(batch["action"][t, :, 0].numpy(), [t, t + 1])  # a_t .. a_{t+Ta-1}
    assert batch["state"][0, :2].abs().sum() == 0  # zero frames before o_0


def test_validation_split_is_by_episode():
    train, val = split_episodes(40, 0.05, seed=0)
    assert len(val) == 2 and not set(train) & set(val) and len(train) + len(val) == 40
    assert split_episodes(4, 0.05, seed=0)[1] and split_episodes(4, 0.0, seed=0)[1] == []
