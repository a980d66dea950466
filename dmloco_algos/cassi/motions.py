"""Motion features and windows: what CASSI's discriminators see, from the env and from the dataset.

A frame's features are the policy state less the last action (base angular velocity, projected
gravity, joint positions and velocities: 30 numbers); a window is ``horizon`` consecutive frames,
flattened. The expert's windows come from a Minari dataset's ``state`` observations, with its gait
labels unused.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from dmloco_gym.envs.observation import STATE_SLICES

FEATURE_SIZE: int = STATE_SLICES["joint_vel"].stop
"""Features per frame: ``state[:30]`` (everything before ``last_action``)."""


def motion_features(state: np.ndarray) -> np.ndarray:
    """(..., FEATURE_SIZE) features of (..., 42) policy states."""
    return np.asarray(state, dtype=np.float32)[..., :FEATURE_SIZE]


def episode_windows(states: np.ndarray, horizon: int) -> np.ndarray:
    """(T - horizon + 1, horizon * FEATURE_SIZE) every window of one episode's (T, 42) states."""
    features = motion_features(states)
    if len(features) < horizon:
        return np.zeros((0, horizon * FEATURE_SIZE), np.float32)
    index = np.arange(len(features) - horizon + 1)[:, None] + np.arange(horizon)
    return features[index].reshape(len(index), -1)


class ExpertMotions:
    """Every ``horizon``-frame window of a dataset's episodes, with the mean and std that normalize them.

    Pickled by reference (dataset id and horizon) and reloaded on unpickling: a checkpoint does not
    carry the dataset.

    :param dataset_id: a Minari dataset id (several joined by commas are pooled).
    :param horizon: frames per window.
    """

    def __init__(self, dataset_id: str, horizon: int) -> None:
        self.dataset_id, self.horizon = dataset_id, horizon
        self.windows = _dataset_windows(dataset_id, horizon)
        self.mean = self.windows.mean(axis=0)
        self.std = self.windows.std(axis=0) + 1e-3

    def __reduce__(self):
        return ExpertMotions, (self.dataset_id, self.horizon)

    def __len__(self) -> int:
        return len(self.windows)

    def normalize(self, windows: np.ndarray) -> np.ndarray:
        """Windows in units of the dataset's per-feature std, centred on its mean."""
        return ((windows - self.mean) / self.std).astype(np.float32)

    def sample(self, rng: np.random.Generator, count: int) -> np.ndarray:
        """``count`` normalized windows drawn uniformly (with replacement)."""
        return self.normalize(self.windows[rng.integers(len(self.windows), size=count)])


@lru_cache(maxsize=4)
def _dataset_windows(dataset_id: str, horizon: int) -> np.ndarray:
    from dmloco_algos.diffusion.data import load_episodes

    windows = [episode_windows(e.state, horizon) for i in dataset_id.split(",") for e in load_episodes(i.strip())]
    stacked = np.concatenate(windows) if windows else np.zeros((0, horizon * FEATURE_SIZE), np.float32)
    if len(stacked) == 0:
        raise ValueError(f"dataset {dataset_id!r} has no episode of {horizon} frames or more")
    return stacked
