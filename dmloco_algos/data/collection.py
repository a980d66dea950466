"""Minari expert datasets: collected from the gait experts, filtered, written offline.

``dmloco collect`` builds ``dmloco/aliengo-<gait>-expert-v0`` for each gait and the combined
``dmloco/aliengo-multigait-expert-v0``. Observations are the policy-facing single frames
(``state``, ``goal``); the expert itself saw the privileged signals too. Per-step infos carry the
gait label, the command, foot contacts, base velocities and the episode's randomization values.

Filter: an episode is kept only if it lasted the full 10 s without a fall and followed its gait
(gait accuracy >= :data:`KEEP_GAIT_ACCURACY` by :mod:`dmloco_gym.metrics`).

Every frame's info also carries ``expert_action``: what the expert asked for at that frame's
observation (for the last frame too). With ``action_noise`` = sigma > 0 (DART, Laskey et al.
2017), the env executes ``clip(expert_action + N(0, sigma^2))`` instead, ``actions`` holds what
was executed, and the expert's label stays in the info: the states then cover the neighbourhood
of the expert's trajectories that a cloned policy drifts into, each labelled with the expert's
correction. ``dmloco collect --action-noise SIGMA`` writes :data:`DART_DATASET`.

With a ``driver`` (DAgger, Ross et al. 2011), another policy, typically the cloned diffusion
policy, chooses the executed actions and the expert only labels the states it visits. These are
exactly the states the cloned policy reaches on its own, including the drift that precedes its
falls. A driven episode is therefore kept even when the driver falls, cut at the fall (its last
step is ``terminated``); the gait filter does not apply. ``dmloco collect --driver POLICY``
writes :data:`DAGGER_DATASET`.

Datasets live under ``datasets/`` of this repository (``dmloco_gym`` points
``MINARI_DATASETS_PATH`` there unless the user set it).
"""

from __future__ import annotations

import subprocess
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from dmloco_algos.data.phase_alignment import PhaseAlignedExpert
from dmloco_gym.evaluation import Rollouts, episode_metrics, episode_seed, make_eval_env
from dmloco_gym.gaits import gait_index
from dmloco_gym.policies import BatchPolicy, as_batch_policy
from dmloco_gym.registration import EPISODE_STEPS

NAMESPACE = "dmloco"
KEEP_GAIT_ACCURACY: float = 0.9
"""Episodes whose gait accuracy is below this are dropped."""
POLICY_KEYS: tuple[str, ...] = ("state", "goal")
COLLECT_GROUP: int = 100
"""Collection seeds use their own groups: never the episodes the evaluation protocols run."""
INFO_KEYS: tuple[str, ...] = ("gait", "command", "foot_contact", "base_lin_vel", "base_ang_vel")
SAMPLE_DATASET: str = f"{NAMESPACE}/aliengo-sample-v0"
"""The small committed test fixture (``dmloco collect --sample --policy reference``)."""
DART_DATASET: str = f"{NAMESPACE}/aliengo-multigait-dart-v0"
"""The combined dataset collected with executed-action noise (``dmloco collect --action-noise``)."""
DAGGER_DATASET: str = f"{NAMESPACE}/aliengo-multigait-dagger-v0"
"""The combined dataset driven by a cloned policy and labelled by the experts (``dmloco collect --driver``)."""
DRIVEN_GROUP: int = 110
"""Seed groups of driven collection: other commands and robots than the DART and expert datasets."""


def dataset_id(gait: str) -> str:
    """``dmloco/aliengo-<gait>-expert-v0`` (``gait="multigait"`` for the combined one)."""
    if gait != "multigait":
        gait_index(gait)
    return f"{NAMESPACE}/aliengo-{gait}-expert-v0"


@dataclass
class Episode:
    """One recorded episode: observations (T+1), actions (T), rewards, flags and infos (T+1)."""

    seed: int
    observations: dict[str, np.ndarray]
    actions: np.ndarray
    rewards: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray
    infos: dict[str, Any]

    def to_buffer(self, episode_id: int):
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


def record_episodes(
    policy: BatchPolicy,
    env_id: str,
    num_envs: int,
    seed: int,
    steps: int = EPISODE_STEPS,
    keep_gait_accuracy: float = KEEP_GAIT_ACCURACY,
    action_noise: float = 0.0,
    driver: BatchPolicy | None = None,
    align_phase: bool = True,
    env_options: dict[str, Any] | None = None,
) -> tuple[list[Episode], np.ndarray]:
    """Run ``num_envs`` episodes at once; returns the episodes and which ones to keep.

    :param policy: the expert: its action is every frame's label ``infos["expert_action"]``.
    :param action_noise: std of the Gaussian added to the executed action (DART; 0: none).
    :param driver: executes its own actions instead of the expert's (DAgger); the episodes are
        then cut at their first fall and all kept (see the module docstring).
    :param align_phase: with a driver, label at the gait phase the driver steps in
        (:class:`~dmloco_algos.data.phase_alignment.PhaseAlignedExpert`) instead of the env's clock.
    :param env_options: extra Aliengo env options (e.g. ``{"initial_phase": None}``).
    """
    if not np.isfinite(action_noise) or action_noise < 0:
        raise ValueError(f"action_noise={action_noise} must be a finite number >= 0")
    needs = _EnvNeeds(policy.privileged_obs, driver.history_length if driver is not None else policy.history_length)
    env = make_eval_env(env_id, num_envs, needs, **(env_options or {}))
    observation, info = env.reset(seed=seed)
    policy.reset(None)
    if driver is not None:
        driver.reset(None)
    noise = np.random.default_rng(seed)
    frames = {key: [_newest(observation[key])] for key in POLICY_KEYS}
    infos = [_info_frame(info)]
    actions, rewards, terms, truncs = [], [], [], []
    alive = np.ones(num_envs, dtype=bool)
    alive_steps = []
    labeller = PhaseAlignedExpert(policy) if driver is not None and align_phase else None  # fresh: no phase yet
    for _ in range(steps):
        view = _expert_view(observation)
        if driver is None:
            action = label = policy(view)
        else:
            action = np.asarray(driver(_driver_view(observation, driver)))
            label = policy(view) if labeller is None else labeller.label(view, action)
        infos[-1]["expert_action"] = np.asarray(label, dtype=np.float32)
        if action_noise:
            action = np.clip(action + noise.normal(0.0, action_noise, action.shape), -1, 1)
        observation, reward, terminated, truncated, info = env.step(action)
        for key in POLICY_KEYS:
            frames[key].append(_newest(observation[key]))
        infos.append(_info_frame(info))
        actions.append(action)
        rewards.append(reward)
        terms.append(terminated)
        truncs.append(truncated)
        alive &= ~terminated
        alive_steps.append(alive.copy())
    final = policy(_expert_view(observation)) if labeller is None else labeller.label(_expert_view(observation), None)
    infos[-1]["expert_action"] = np.asarray(final, dtype=np.float32)
    env.close()
    stacked = {key: np.stack(values, axis=1) for key, values in frames.items()}  # (N, T+1, ...)
    info_arrays = _stack_infos(infos)
    records = Rollouts(
        contacts=info_arrays["foot_contact"][:, 1:].swapaxes(0, 1),
        base_lin_vel=info_arrays["base_lin_vel"][:, 1:].swapaxes(0, 1),
        base_ang_vel=info_arrays["base_ang_vel"][:, 1:].swapaxes(0, 1),
        command=info_arrays["command"][:, 1:].swapaxes(0, 1),
        gait=info_arrays["gait"][:, 1:].swapaxes(0, 1),
        alive=np.stack(alive_steps),
        terminated=~alive,
        termination_reason=np.full(num_envs, "", dtype=object),
    )
    if driver is None:
        keep = alive & (episode_metrics(records)["gait_accuracy"] >= keep_gait_accuracy)
    else:
        keep = np.ones(num_envs, dtype=bool)
    actions_arr, rewards_arr = np.stack(actions, axis=1), np.stack(rewards, axis=1)
    terms_arr, truncs_arr = np.stack(terms, axis=1), np.stack(truncs, axis=1)
    lengths = np.where(alive, steps, np.argmax(terms_arr, axis=1) + 1)  # a fall ends the episode
    episodes = []
    for i, length in enumerate(lengths):
        last = np.arange(length) == length - 1
        episodes.append(
            Episode(
                seed=seed + i,
                observations={key: values[i, : length + 1].astype(np.float32) for key, values in stacked.items()},
                actions=actions_arr[i, :length].astype(np.float32),
                rewards=rewards_arr[i, :length],
                terminations=terms_arr[i, :length],
                truncations=(truncs_arr[i, :length] | last) & ~terms_arr[i, :length],
                infos=_index_tree(info_arrays, i, length + 1),
            )
        )
    return episodes, keep


@dataclass
class _EnvNeeds:
    """What the collection env must provide: the expert's privileged key, the driver's history."""

    privileged_obs: bool
    history_length: int


def _newest(frames: np.ndarray) -> np.ndarray:
    """The newest frame of a history-stacked (N, H, D) key; single frames (N, D) unchanged."""
    return frames[:, -1] if frames.ndim == 3 else frames


def _driver_view(observation: dict[str, np.ndarray], driver: BatchPolicy) -> dict[str, np.ndarray]:
    """What the driver reads: the privileged key only if it asks for it."""
    return {key: value for key, value in observation.items() if key != "privileged" or driver.privileged_obs}


def _expert_view(observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """What the expert reads: single frames, even where a driver needs a history."""
    return {key: _newest(value) if key in POLICY_KEYS else value for key, value in observation.items()}


def _info_frame(info: dict[str, Any]) -> dict[str, Any]:
    frame = {key: np.asarray(info[key]) for key in INFO_KEYS}
    frame["randomization"] = {
        key: np.asarray(value) for key, value in info["randomization"].items() if not key.startswith("_")
    }
    return frame


def _stack_infos(frames: list[dict[str, Any]]) -> dict[str, Any]:
    """List over time of {key: (N, ...)} -> {key: (N, T+1, ...)} (nested dicts too)."""
    out: dict[str, Any] = {}
    for key, value in frames[0].items():
        if isinstance(value, dict):
            out[key] = _stack_infos([frame[key] for frame in frames])
        else:
            out[key] = np.stack([frame[key] for frame in frames], axis=1)
    return out


def _index_tree(tree: dict[str, Any], i: int, length: int | None = None) -> dict[str, Any]:
    """Row ``i`` of every (N, T+1, ...) leaf, its first ``length`` frames."""
    return {
        key: _index_tree(value, i, length) if isinstance(value, dict) else value[i, :length]
        for key, value in tree.items()
    }


def collect_gait(
    policy: Any,
    gait: str,
    episodes: int,
    seed: int = 0,
    batch: int = 64,
    max_attempts: int = 4,
    progress: Callable[[int], None] | None = None,
    steps: int = EPISODE_STEPS,
    keep_gait_accuracy: float = KEEP_GAIT_ACCURACY,
    action_noise: float = 0.0,
    driver: Any = None,
    align_phase: bool = True,
    env_options: dict[str, Any] | None = None,
) -> tuple[list[Episode], int]:
    """Keep ``episodes`` filtered episodes of ``gait``; returns them and how many were run.

    :param driver: the policy that acts while ``policy`` labels (see :func:`record_episodes`).
    :param align_phase: with a driver, label at the driver's gait phase (see :func:`record_episodes`).
    :param env_options: extra Aliengo env options (see :func:`record_episodes`).
    """
    policy = as_batch_policy(policy)
    driver = as_batch_policy(driver) if driver is not None else None
    group = (DRIVEN_GROUP if driver is not None else COLLECT_GROUP) + gait_index(gait)
    kept: list[Episode] = []
    run = 0
    while len(kept) < episodes and run < max_attempts * episodes:
        n = min(batch, max(episodes - len(kept), 8))
        recorded, keep = record_episodes(
            policy,
            f"DMLoco-{gait.capitalize()}-v0",
            n,
            episode_seed(seed, group, run),
            steps,
            keep_gait_accuracy,
            action_noise,
            driver,
            align_phase,
            env_options,
        )
        kept.extend(episode for episode, ok in zip(recorded, keep) if ok)
        run += n
        if progress is not None:
            progress(n)
    if len(kept) < episodes:
        raise RuntimeError(
            f"only {len(kept)} of {run} {gait} episodes passed the filter (no fall, gait accuracy >= "
            f"{keep_gait_accuracy}); {episodes} were asked for: the policy is not good enough"
        )
    return kept[:episodes], run


def code_permalink() -> str:
    """This module at the current git commit (or the package version outside a checkout)."""
    root = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True
        ).stdout.strip()
        return f"dmloco_algos/datasets.py@{commit}"
    except (OSError, subprocess.CalledProcessError):
        from dmloco_gym import __version__

        return f"dmloco_algos/datasets.py@dmloco-gym-{__version__}"


def write_dataset(name: str, episodes: Sequence[Episode], env_id: str, algorithm: str, description: str):
    """Write episodes as a Minari dataset ``name`` (replacing an older copy); returns it."""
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


def describe(
    gaits: Sequence[str],
    episodes: int,
    algorithm: str,
    steps: int = EPISODE_STEPS,
    action_noise: float = 0.0,
    driven_by: str = "",
) -> str:
    """The dataset's Minari description: what was collected, how, and the filter."""
    if driven_by:
        source = (
            f"{episodes} episodes of up to {steps * 0.02:g} s at 50 Hz driven by {driven_by} and labelled by "
            f"{algorithm} (DAgger): actions are the driver's, infos['expert_action'] the expert's label for every "
            "frame; an episode in which the driver fell ends at the fall (terminated), none are filtered out. "
        )
    else:
        noise = (
            f"Executed actions carry Gaussian noise of std {action_noise:g} (DART); infos['expert_action'] holds "
            "the expert's label for every frame. "
            if action_noise
            else "infos['expert_action'] repeats the expert's action for every frame. "
        )
        source = (
            f"{episodes} complete {steps * 0.02:g} s episodes at 50 Hz collected with {algorithm}. Kept only "
            f"episodes without a fall whose gait accuracy is >= {KEEP_GAIT_ACCURACY}. {noise}"
        )
    return (
        f"Aliengo ({', '.join(gaits)}) demonstrations from DMLoco-Gym: {source}"
        "Commands uniform in vx [-1, 1], vy [-0.6, 0.6] m/s, wz [-0.5, 0.5] rad/s, domain randomization on. "
        "Observations: policy-facing frames 'state' (42) and 'goal' (7); infos: gait, command, "
        "foot_contact, base_lin_vel, base_ang_vel, randomization, expert_action."
    )


def collect(
    policies: dict[str, Any],
    episodes_per_gait: int,
    seed: int = 0,
    algorithm: str = "gait experts",
    progress: Callable[[int], None] | None = None,
    names: dict[str, str] | None = None,
    steps: int = EPISODE_STEPS,
    keep_gait_accuracy: float = KEEP_GAIT_ACCURACY,
    per_gait: bool = True,
    action_noise: float = 0.0,
    driver: Any = None,
    driver_name: str = "",
    align_phase: bool = True,
    env_options: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Build the per-gait datasets and the combined one; returns {dataset id: dataset}.

    :param policies: gait -> the policy that demonstrates it.
    :param names: gait (and ``"multigait"``) -> dataset id, default :func:`dataset_id`.
    :param per_gait: also write one dataset per gait (else only the combined one).
    :param action_noise: DART noise on the executed actions (see the module docstring).
    :param driver: one policy that acts in every gait while the experts label (DAgger).
    :param driver_name: how the description names the driver.
    :param align_phase: with a driver, the experts label at the driver's gait phase.
    :param env_options: extra Aliengo env options for every episode (e.g. ``{"initial_phase": None}``).
    """
    names = names or {gait: dataset_id(gait) for gait in list(policies) + ["multigait"]}
    if driver is not None and not driver_name:
        driver_name = type(driver).__name__
    out, everything = {}, []
    for gait, policy in policies.items():
        kept, _ = collect_gait(
            policy,
            gait,
            episodes_per_gait,
            seed,
            progress=progress,
            steps=steps,
            keep_gait_accuracy=keep_gait_accuracy,
            action_noise=action_noise,
            driver=driver,
            align_phase=align_phase,
            env_options=env_options,
        )
        everything.extend(kept)
        if not per_gait:
            continue
        out[names[gait]] = write_dataset(
            names[gait],
            kept,
            f"DMLoco-{gait.capitalize()}-v0",
            algorithm,
            describe([gait], len(kept), algorithm, steps, action_noise, driver_name),
        )
    out[names["multigait"]] = write_dataset(
        names["multigait"],
        everything,
        "DMLoco-MultiGait-v0",
        algorithm,
        describe(list(policies), len(everything), algorithm, steps, action_noise, driver_name),
    )
    return out


def load(name: str):
    """``minari.load_dataset(name)`` with an error that names the file and the rebuild command."""
    import minari
    from minari.storage import get_dataset_path

    path = Path(get_dataset_path(name))
    rebuild = {
        SAMPLE_DATASET: "dmloco collect --sample --policy reference",
        DART_DATASET: "dmloco collect --action-noise 0.1 --episodes-per-gait 150",
        DAGGER_DATASET: "dmloco collect --driver dmloco-pretrained --episodes-per-gait 100",
    }.get(name, "dmloco collect")
    if not path.exists():
        raise FileNotFoundError(f"dataset {name!r} not found under {path.parent}; rebuild it with `{rebuild}`")
    try:
        dataset = minari.load_dataset(name)
        next(dataset.iterate_episodes())  # reads the data file: a damaged copy fails here
        return dataset
    except Exception as error:  # h5py / json errors of a damaged copy
        files = sorted(str(p) for p in path.rglob("*") if p.is_file())
        raise OSError(f"dataset {name!r} is corrupt ({error}); files: {files}; rebuild it with `{rebuild}`") from error
