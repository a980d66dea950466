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


CODE_PATH: str = "dmloco_algos/data/collection.py"
"""The collection code a dataset's ``code_permalink`` points at."""
CODE_URL_TEMPLATE: str = "https://github.com/{repository}/blob/{commit}/" + CODE_PATH
"""``code_permalink``'s URL; ``{repository}`` is the checkout's ``origin`` remote (left a placeholder without one)."""


def _git(root: Path, *args: str) -> str:
    return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, check=True).stdout.strip()


def code_permalink() -> str:
    """Where the collection code is: the URL template at the checkout's commit, the commit, and
    whether the working tree had uncommitted changes; the package version when installed."""
    root = checkout_root()
    if root is not None:
        try:
            commit = _git(root, "rev-parse", "HEAD")
            dirty = bool(_git(root, "status", "--porcelain", "--untracked-files=no"))
            remote = subprocess.run(
                ["git", "remote", "get-url", "origin"], cwd=root, capture_output=True, text=True
            ).stdout.strip()
        except (OSError, subprocess.CalledProcessError):
            pass
        else:
            repository = _repository(remote) or "{repository}"
            url = CODE_URL_TEMPLATE.format(repository=repository, commit=commit)
            tree = "working tree with uncommitted changes" if dirty else "clean working tree"
            return f"{url} (commit {commit}, {tree})"
    from dmloco_gym import __version__

    return f"{CODE_PATH}@dmloco-gym-{__version__} (installed package, no git commit)"


def _repository(remote: str) -> str:
    """``owner/name`` of a GitHub remote URL (empty for any other)."""
    for prefix in ("https://github.com/", "git@github.com:"):
        if remote.startswith(prefix):
            return remote[len(prefix) :].removesuffix(".git")
    return ""


def requirements() -> list[str]:
    """The packages (pip style) that rebuild a dataset's env: this package and the simulator it ran on."""
    import mujoco

    from dmloco_gym import __version__

    return [f"dmloco-gym=={__version__}", f"mujoco=={mujoco.__version__}"]


def recorded_env_options(spec: CollectionSpec) -> dict[str, Any]:
    """The env options a dataset's ``env_spec`` records: those the collection's envs were made with
    (randomization on, ``spec.env_options``), less the privileged observation the dataset does not store."""
    return {"randomize": True, **spec.env_options}


def write_dataset(
    name: str,
    episodes: Sequence[Episode],
    env_id: str,
    algorithm: str,
    description: str,
    spec: CollectionSpec | None = None,
    ref_scores: tuple[float, float, int] | None = None,
):
    """Write episodes as a Minari dataset ``name`` (replacing an older copy); returns it.

    :param env_id: the env the episodes ran in, recorded as the dataset's env and eval env with
        the options of ``spec`` (:func:`recorded_env_options`) and its episode length.
    :param algorithm: how the dataset's metadata names what collected it.
    :param spec: the collection; None: the env id's registered options.
    :param ref_scores: (ref_min_score, ref_max_score, episodes): mean returns of the reference
        controller and of the experts over that many episodes (see :func:`~dmloco_algos.data.collection.reference_scores`).
    """
    import warnings

    import minari

    if name in minari.list_local_datasets():
        minari.delete_dataset(name)
    options = recorded_env_options(spec) if spec is not None else {}
    steps = {"max_episode_steps": spec.steps} if spec is not None else {}
    env = gym.make(env_id, **steps, **options)
    scores = {}
    if ref_scores:
        scores = dict(
            ref_min_score=ref_scores[0], ref_max_score=ref_scores[1], num_episodes_average_score=ref_scores[2]
        )
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*author_email.*")  # none: a missing address beats a fake one
        dataset = minari.create_dataset_from_buffers(
            dataset_id=name,
            buffer=[episode.to_buffer(i) for i, episode in enumerate(episodes)],
            env=env.spec,
            eval_env=env.spec,
            algorithm_name=algorithm,
            author="DMLoco-Gym",
            code_permalink=code_permalink(),
            description=description,
            data_format="hdf5",
            observation_space=_policy_space(env),
            action_space=env.action_space,
            requirements=requirements(),
            **scores,
        )
    env.close()
    _describe_namespace()
    return dataset


NAMESPACE_DESCRIPTION: str = (
    "Aliengo quadruped locomotion demonstrations from DMLoco-Gym (MuJoCo): trot, bound, pace and pronk "
    "gait experts (PPO residuals on a clock-driven reference controller), their DART and DAgger variants. "
    "Observations are the policy-facing 'state' (42) and 'goal' (7) frames; infos carry the expert's label "
    "'expert_action'. Rebuild with `dmloco collect`."
)


def _describe_namespace() -> None:
    """Fill ``namespace_metadata.json`` of :data:`NAMESPACE` (Minari writes it empty)."""
    from minari.namespace import update_namespace_metadata

    update_namespace_metadata(NAMESPACE, description=NAMESPACE_DESCRIPTION, rebuild_commands=REBUILD_COMMANDS)


def _policy_space(env: gym.Env) -> gym.spaces.Dict:
    return gym.spaces.Dict({key: env.observation_space[key] for key in POLICY_KEYS})


def describe(gaits: Sequence[str], episodes: int, algorithm: str, spec: CollectionSpec) -> str:
    """The dataset's Minari description, generated from ``spec``: what was collected, how, the filter, the env options."""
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
        kept = f"Kept only episodes without a fall whose gait accuracy is >= {spec.keep_gait_accuracy:g}. "
        source = f"{episodes} complete {seconds:g} s episodes at 50 Hz collected with {algorithm}. {kept}{noise}"
    options = ", ".join(f"{key}={value!r}" for key, value in sorted(recorded_env_options(spec).items()))
    return (
        f"Aliengo ({', '.join(gaits)}) demonstrations from DMLoco-Gym: {source}"
        "Commands uniform in vx [-1, 1], vy [-0.6, 0.6] m/s, wz [-0.5, 0.5] rad/s. "
        f"Env options: {options} (recorded in env_spec). Seed {spec.seed}. "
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
