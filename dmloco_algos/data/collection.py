"""Collecting expert datasets: clean, DART and DAgger episodes, recorded on the evaluation loop.

``dmloco collect`` builds ``dmloco/aliengo-<gait>-expert-v0`` for each gait and the combined
``dmloco/aliengo-multigait-expert-v0`` (:mod:`dmloco_algos.data.minari_io` writes them). What is
collected, and how, is one :class:`~dmloco_algos.data.spec.CollectionSpec`.

Filter: an episode is kept only if it lasted all its steps without a fall and followed its gait
(gait accuracy >= ``spec.keep_gait_accuracy`` by :mod:`dmloco_gym.metrics`).

Every frame's info also carries ``expert_action``: what the expert asked for at that frame's
observation (for the last frame too). With ``action_noise`` = sigma > 0 (DART, Laskey et al.
2017), the env executes ``clip(expert_action + N(0, sigma^2))`` instead, ``actions`` holds what
was executed, and the expert's label stays in the info: the states then cover the neighbourhood
of the expert's trajectories that a cloned policy drifts into, each labelled with the expert's
correction. ``dmloco collect --action-noise SIGMA`` writes ``DART_DATASET``.

With a ``driver`` (DAgger, Ross et al. 2011), another policy, typically the cloned diffusion
policy, chooses the executed actions and the expert only labels the states it visits. These are
exactly the states the cloned policy reaches on its own, including the drift that precedes its
falls. A driven episode is therefore kept even when the driver falls, cut at the fall (its last
step is ``terminated``); the gait filter does not apply. ``dmloco collect --driver POLICY``
writes ``DAGGER_DATASET``.

Episodes run on :func:`dmloco_gym.evaluation.rollout_batch`, the loop the evaluation protocols
use: :class:`LabellingExecutor` decides each executed action there and records every frame.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from dmloco_algos.data.minari_io import INFO_KEYS, POLICY_KEYS, Episode, dataset_id, describe, write_dataset
from dmloco_algos.data.phase_alignment import PhaseAlignedExpert
from dmloco_algos.data.spec import MULTIGAIT, CollectionSpec
from dmloco_gym import registration
from dmloco_gym.evaluation import episode_metrics, episode_seed, make_eval_env, rollout_batch
from dmloco_gym.gaits import gait_index
from dmloco_gym.policies import BatchPolicy, as_batch_policy

COLLECT_GROUP: int = 100
"""Collection seeds use their own groups: never the episodes the evaluation protocols run."""
DRIVEN_GROUP: int = 110
"""Seed groups of driven collection: other commands and robots than the DART and expert datasets."""
SCORE_GROUP: int = 120
"""Seed groups of the reference-score episodes (:func:`reference_scores`)."""
SCORE_EPISODES: int = 8
"""Episodes per gait and policy behind a dataset's ``ref_min_score`` / ``ref_max_score``."""


class LabellingExecutor:
    """Acts in a collection env and records its frames, each labelled by the expert.

    The executed action is the expert's (plus DART noise, if any) or, with a driver, the driver's;
    the label of every frame is the expert's action there (at the driver's phase with
    ``spec.align_phase``). Pass it to :func:`~dmloco_gym.evaluation.rollout_batch` as both the
    policy and the recorder, then read :meth:`episodes`.

    :param expert: labels every frame; reads single frames (and ``privileged``).
    :param spec: ``action_noise``, ``driver`` and ``align_phase`` are read here.
    :param seed: seeds the DART noise generator.
    """

    def __init__(self, expert: BatchPolicy, spec: CollectionSpec, seed: int) -> None:
        self.expert, self.spec = expert, spec
        self.driver = as_batch_policy(spec.driver) if spec.driven else None
        self.privileged_obs = expert.privileged_obs
        self.history_length = (self.driver or expert).history_length
        self._noise = np.random.default_rng(seed)
        self._labeller = self._fresh_labeller()

    def _fresh_labeller(self) -> PhaseAlignedExpert | None:
        return PhaseAlignedExpert(self.expert) if self.driver is not None and self.spec.align_phase else None

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Reset the expert and the driver (and the phase estimates); only whole batches (``mask=None``)."""
        if mask is not None:
            raise ValueError("LabellingExecutor resets whole batches only (mask=None)")
        self.expert.reset(None)
        if self.driver is not None:
            self.driver.reset(None)
        self._labeller = self._fresh_labeller()

    def __call__(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """The executed actions (N, 12); the frame's label goes into its info."""
        view = _expert_view(observation)
        if self.driver is None:
            action = label = self.expert(view)
        else:
            action = np.asarray(self.driver(_driver_view(observation, self.driver)))
            label = self.expert(view) if self._labeller is None else self._labeller.label(view, action)
        self._infos[-1]["expert_action"] = np.asarray(label, dtype=np.float32)
        if self.spec.action_noise:
            action = np.clip(action + self._noise.normal(0.0, self.spec.action_noise, action.shape), -1, 1)
        return action

    def on_reset(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        """Start the record with the reset's frame."""
        self._observation = observation
        self._frames = {key: [_newest(observation[key])] for key in POLICY_KEYS}
        self._infos = [_info_frame(info)]
        self._actions, self._rewards, self._terms, self._truncs = [], [], [], []

    def on_step(
        self,
        action: np.ndarray,
        observation: dict[str, np.ndarray],
        reward: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
        info: dict[str, Any],
    ) -> None:
        """Record a transition (``action`` as executed)."""
        self._observation = observation
        for key in POLICY_KEYS:
            self._frames[key].append(_newest(observation[key]))
        self._infos.append(_info_frame(info))
        self._actions.append(action)
        self._rewards.append(reward)
        self._terms.append(terminated)
        self._truncs.append(truncated)

    def label_last_frame(self) -> None:
        """Label the final frame, which no action follows."""
        view = _expert_view(self._observation)
        final = self.expert(view) if self._labeller is None else self._labeller.label(view, None)
        self._infos[-1]["expert_action"] = np.asarray(final, dtype=np.float32)

    def episodes(self, seed: int, alive: np.ndarray) -> list[Episode]:
        """The recorded episodes (robot ``i`` ran on ``seed + i``), each cut after its fall, if any.

        :param alive: (N,) which robots never fell.
        """
        stacked = {key: np.stack(values, axis=1) for key, values in self._frames.items()}  # (N, T+1, ...)
        infos = _stack_infos(self._infos)
        actions, rewards = np.stack(self._actions, axis=1), np.stack(self._rewards, axis=1)
        terms, truncs = np.stack(self._terms, axis=1), np.stack(self._truncs, axis=1)
        steps = actions.shape[1]
        lengths = np.where(alive, steps, np.argmax(terms, axis=1) + 1)  # a fall ends the episode
        out = []
        for i, length in enumerate(lengths):
            last = np.arange(length) == length - 1
            out.append(
                Episode(
                    seed=seed + i,
                    observations={key: values[i, : length + 1].astype(np.float32) for key, values in stacked.items()},
                    actions=actions[i, :length].astype(np.float32),
                    rewards=rewards[i, :length],
                    terminations=terms[i, :length],
                    truncations=(truncs[i, :length] | last) & ~terms[i, :length],
                    infos=_index_tree(infos, i, length + 1),
                )
            )
        return out


def record_episodes(
    policy: BatchPolicy, env_id: str, num_envs: int, seed: int, spec: CollectionSpec
) -> tuple[list[Episode], np.ndarray]:
    """Run ``num_envs`` episodes of ``spec.steps`` steps at once; returns them and which ones to keep.

    :param policy: the expert: its action is every frame's label ``infos["expert_action"]``.
    :param seed: the env seed of the first robot (robot ``i`` runs on ``seed + i``) and of the DART noise.
    :param spec: how to act (``action_noise``, ``driver``, ``align_phase``), the env options and the
        filter (``keep_gait_accuracy``; driven episodes are cut at their first fall and all kept).
    :returns: the episodes and a (num_envs,) mask of those that pass the filter.
    """
    executor = LabellingExecutor(policy, spec, seed)
    env = make_eval_env(env_id, num_envs, executor, **spec.env_options)
    records = rollout_batch(executor, env, seed, steps=spec.steps, recorder=executor)
    executor.label_last_frame()
    env.close()
    alive = ~records.terminated
    if spec.driven:
        keep = np.ones(num_envs, dtype=bool)
    else:
        keep = alive & (episode_metrics(records)["gait_accuracy"] >= spec.keep_gait_accuracy)
    return executor.episodes(seed, alive), keep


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
    policy: Any, gait: str, spec: CollectionSpec, progress: Callable[[int], None] | None = None
) -> tuple[list[Episode], int]:
    """Keep ``spec.episodes_per_gait`` filtered episodes of ``gait``; returns them and how many were run.

    Batches of up to ``spec.batch`` robots (at least 8) run until enough pass the filter, at most
    ``spec.max_attempts x spec.episodes_per_gait`` episodes.

    :param policy: the expert of ``gait`` (anything :func:`~dmloco_gym.policies.as_batch_policy` takes).
    :param progress: called with the number of episodes of each batch run.
    :raises RuntimeError: too few episodes passed the filter.
    """
    policy = as_batch_policy(policy)
    wanted = spec.episodes_per_gait
    group = (DRIVEN_GROUP if spec.driven else COLLECT_GROUP) + gait_index(gait)
    kept: list[Episode] = []
    run = 0
    while len(kept) < wanted and run < spec.max_attempts * wanted:
        n = min(spec.batch, max(wanted - len(kept), 8))
        recorded, keep = record_episodes(
            policy, registration.env_id(gait), n, episode_seed(spec.seed, group, run), spec
        )
        kept.extend(episode for episode, ok in zip(recorded, keep) if ok)
        run += n
        if progress is not None:
            progress(n)
    if len(kept) < wanted:
        raise RuntimeError(
            f"only {len(kept)} of {run} {gait} episodes passed the filter (no fall, gait accuracy >= "
            f"{spec.keep_gait_accuracy}); {wanted} were asked for: the policy is not good enough"
        )
    return kept[:wanted], run


def mean_return(policy: Any, gait: str, spec: CollectionSpec, episodes: int = SCORE_EPISODES) -> float:
    """Mean undiscounted return of ``policy`` acting alone (no noise, no driver) over ``episodes``
    episodes of ``gait`` with the collection's env options and length, on the score seeds."""
    clean = spec.replace(action_noise=0.0, driver=None, driver_name="", align_phase=True)
    seed = episode_seed(spec.seed, SCORE_GROUP + gait_index(gait), 0)
    recorded, _ = record_episodes(as_batch_policy(policy), registration.env_id(gait), episodes, seed, clean)
    return float(np.mean([episode.rewards.sum() for episode in recorded]))


def reference_scores(policies: Mapping[str, Any], spec: CollectionSpec) -> dict[str, tuple[float, float, int]]:
    """Gait -> (ref_min_score, ref_max_score, episodes): the mean return of the reference controller (the
    floor the experts are trained on top of) and of the gait's expert, by :func:`mean_return`."""
    from dmloco_algos.experts.reference import ReferenceController

    reference = ReferenceController()
    return {
        gait: (mean_return(reference, gait, spec), mean_return(policy, gait, spec), SCORE_EPISODES)
        for gait, policy in policies.items()
    }


def collect(
    policies: Mapping[str, Any],
    spec: CollectionSpec,
    algorithm: str = "gait experts",
    progress: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Build the per-gait datasets (with ``spec.per_gait``) and the combined one; returns {dataset id: dataset}.

    :param policies: gait -> the policy that demonstrates it (and labels, with a driver).
    :param spec: what to collect and the dataset ids (``spec.names``, else :func:`dataset_id`).
    :param algorithm: how the datasets' metadata and description name the experts.
    :param progress: called with the number of episodes of each batch run.
    """
    names = {gait: spec.names.get(gait) or dataset_id(gait) for gait in [*policies, MULTIGAIT]}
    scores = reference_scores(policies, spec)
    out, everything = {}, []
    for gait, policy in policies.items():
        kept, _ = collect_gait(policy, gait, spec, progress)
        everything.extend(kept)
        if spec.per_gait:
            description = describe([gait], len(kept), algorithm, spec)
            out[names[gait]] = write_dataset(
                names[gait], kept, registration.env_id(gait), algorithm, description, spec, scores[gait]
            )
    description = describe(list(policies), len(everything), algorithm, spec)
    pooled = (*(float(np.mean([score[k] for score in scores.values()])) for k in (0, 1)), SCORE_EPISODES * len(scores))
    out[names[MULTIGAIT]] = write_dataset(
        names[MULTIGAIT], everything, registration.env_id(MULTIGAIT), algorithm, description, spec, pooled
    )
    return out
