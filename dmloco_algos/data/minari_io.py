"""Minari I/O of the expert datasets: ids, the episode format, writing, loading, provenance.

Datasets live where Minari keeps them: ``MINARI_DATASETS_PATH`` if set, else (in a source
checkout) its ``datasets/`` folder, which ``import dmloco_gym`` makes the default, else Minari's
own default ``~/.minari/datasets``. Only the small test fixture :data:`SAMPLE_DATASET` is committed;
:func:`load` names the ``dmloco collect`` command that rebuilds a missing or damaged dataset.

Format: observations are the policy-facing single frames :data:`POLICY_KEYS` (the expert also saw
the privileged signals); per-step infos carry :data:`INFO_KEYS`, the episode's randomization values
and ``expert_action``, the expert's label for every frame (the last one too). The datasets record
the env id they came from (``recover_environment()`` rebuilds it) with the policy-facing space.
"""

from __future__ import annotations

import os
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from dmloco_algos.data.spec import MULTIGAIT, CollectionSpec
from dmloco_gym.gaits import gait_index

NAMESPACE: str = "dmloco"
POLICY_KEYS: tuple[str, ...] = ("state", "goal")
"""The observation keys a dataset stores: what the policy sees, one frame per step."""
INFO_KEYS: tuple[str, ...] = ("gait", "command", "foot_contact", "base_lin_vel", "base_ang_vel")
"""Per-step env infos a dataset stores (with ``randomization`` and ``expert_action``)."""
SAMPLE_DATASET: str = f"{NAMESPACE}/aliengo-sample-v0"
"""The small committed test fixture (``dmloco collect --sample --policy reference``)."""
DART_DATASET: str = f"{NAMESPACE}/aliengo-multigait-dart-v0"
"""The combined dataset collected with executed-action noise (``dmloco collect --action-noise``)."""
DAGGER_DATASET: str = f"{NAMESPACE}/aliengo-multigait-dagger-v0"
"""The combined dataset driven by a cloned policy and labelled by the experts (``dmloco collect --driver``)."""
REBUILD_COMMANDS: dict[str, str] = {
    SAMPLE_DATASET: "dmloco collect --sample --policy reference",
    DART_DATASET: "dmloco collect --action-noise 0.1 --episodes-per-gait 150",
    DAGGER_DATASET: "dmloco collect --driver dmloco-pretrained --episodes-per-gait 100",
}
"""Dataset id -> the command that rebuilds it (any other id: ``dmloco collect``)."""
MINARI_DEFAULT_ROOT: Path = Path("~/.minari/datasets")
"""Where Minari keeps datasets when ``MINARI_DATASETS_PATH`` is not set."""


def dataset_id(gait: str) -> str:
    """``dmloco/aliengo-<gait>-expert-v0`` (``gait="multigait"`` for the combined one)."""
    if gait != MULTIGAIT:
        gait_index(gait)
    return f"{NAMESPACE}/aliengo-{gait}-expert-v0"


def datasets_root() -> Path:
    """The folder Minari reads and writes now: ``MINARI_DATASETS_PATH``, else Minari's default."""
    configured = os.environ.get("MINARI_DATASETS_PATH")
    return Path(configured) if configured else MINARI_DEFAULT_ROOT.expanduser()


@dataclass
class Episode:
    """One recorded episode, in the dataset format (T steps).

    :param seed: the env seed it ran on.
    :param observations: :data:`POLICY_KEYS` -> (T+1, D) float32 frames.
    :param actions: (T, 12) executed actions, float32.
    :param rewards: (T,) rewards.
    :param terminations: (T,) True on the step of a fall.
    :param truncations: (T,) True on the last step of an episode that did not fall.
    :param infos: per-frame infos, every leaf (T+1, ...), nested ``randomization``.
    """

    seed: int
    observations: dict[str, np.ndarray]
    actions: np.ndarray
    rewards: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray
    infos: dict[str, Any]

    def to_buffer(self, episode_id: int):
        """This episode as Minari's ``EpisodeBuffer`` number ``episode_id``."""
        from minari.data_collector import EpisodeBuffer

        return EpisodeBuffer(
            id=episode_id,
            seed=self.seed,
            observations=self.observations,
            actions=self.actions,
            rewards=list(self.rewards),
            terminations=list(self.terminations),
            truncations=list(self.truncations),
            infos=self.infos,
        )


def checkout_root() -> Path | None:
    """The source checkout this package runs from (its git work tree), or None when installed."""
    root = Path(__file__).resolve().parents[2]
    return root if (root / ".git").exists() and (root / "pyproject.toml").is_file() else None


def code_permalink() -> str:
    """The collection code at the checkout's git commit, or the package version when installed."""
    root = checkout_root()
    if root is not None:
        try:
            commit = subprocess.run(
                ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True
            ).stdout.strip()
            return f"dmloco_algos/data/collection.py@{commit}"
        except (OSError, subprocess.CalledProcessError):
            pass
    from dmloco_gym import __version__

    return f"dmloco_algos/data/collection.py@dmloco-gym-{__version__}"


def write_dataset(name: str, episodes: Sequence[Episode], env_id: str, algorithm: str, description: str):
    """Write episodes as a Minari dataset ``name`` (replacing an older copy); returns it.

    :param env_id: the env the episodes ran in, recorded as the dataset's env and eval env.
    :param algorithm: how the dataset's metadata names what collected it.
    """
    import minari

    if name in minari.list_local_datasets():
        minari.delete_dataset(name)
    env = gym.make(env_id)
    dataset = minari.create_dataset_from_buffers(
        dataset_id=name,
        buffer=[episode.to_buffer(i) for i, episode in enumerate(episodes)],
        env=env.spec,
        eval_env=env.spec,
        algorithm_name=algorithm,
        author="DMLoco-Gym",
        author_email="the DMLoco-Gym issue tracker",
        code_permalink=code_permalink(),
        description=description,
        data_format="hdf5",
        observation_space=_policy_space(env),
        action_space=env.action_space,
    )
    env.close()
    return dataset


def _policy_space(env: gym.Env) -> gym.spaces.Dict:
    return gym.spaces.Dict({key: env.observation_space[key] for key in POLICY_KEYS})


def describe(gaits: Sequence[str], episodes: int, algorithm: str, spec: CollectionSpec) -> str:
    """The dataset's Minari description: what was collected, how, and the filter."""
    seconds = spec.steps * 0.02
    if spec.driven:
        source = (
            f"{episodes} episodes of up to {seconds:g} s at 50 Hz driven by {spec.driver_name} and labelled by "
            f"{algorithm} (DAgger): actions are the driver's, infos['expert_action'] the expert's label for every "
            "frame; an episode in which the driver fell ends at the fall (terminated), none are filtered out. "
        )
    else:
        noise = (
            f"Executed actions carry Gaussian noise of std {spec.action_noise:g} (DART); infos['expert_action'] "
            "holds the expert's label for every frame. "
            if spec.action_noise
            else "infos['expert_action'] repeats the expert's action for every frame. "
        )
        source = (
            f"{episodes} complete {seconds:g} s episodes at 50 Hz collected with {algorithm}. Kept only "
            f"episodes without a fall whose gait accuracy is >= {spec.keep_gait_accuracy:g}. {noise}"
        )
    return (
        f"Aliengo ({', '.join(gaits)}) demonstrations from DMLoco-Gym: {source}"
        "Commands uniform in vx [-1, 1], vy [-0.6, 0.6] m/s, wz [-0.5, 0.5] rad/s, domain randomization on. "
        "Observations: policy-facing frames 'state' (42) and 'goal' (7); infos: gait, command, "
        "foot_contact, base_lin_vel, base_ang_vel, randomization, expert_action."
    )


def load(name: str):
    """``minari.load_dataset(name)`` with an error that names the folder and the rebuild command.

    :raises FileNotFoundError: no such dataset under :func:`datasets_root`.
    :raises OSError: the dataset's files are damaged (the error lists them).
    """
    import minari
    from minari.storage import get_dataset_path

    path = Path(get_dataset_path(name))
    rebuild = REBUILD_COMMANDS.get(name, "dmloco collect")
    if not path.exists():
        raise FileNotFoundError(
            f"dataset {name!r} not found under {path.parent} (MINARI_DATASETS_PATH, else the checkout's "
            f"datasets/, else {MINARI_DEFAULT_ROOT}); rebuild it with `{rebuild}`"
        )
    try:
        dataset = minari.load_dataset(name)
        next(dataset.iterate_episodes())  # reads the data file: a damaged copy fails here
        return dataset
    except Exception as error:  # h5py / json errors of a damaged copy
        files = sorted(str(p) for p in path.rglob("*") if p.is_file())
        raise OSError(f"dataset {name!r} is corrupt ({error}); files: {files}; rebuild it with `{rebuild}`") from error
