"""The paper's evaluation protocols, for any batched policy, run on the native vector env.

Velocity tracking: per gait, N episodes of 10 s in ``DMLoco-<Gait>-v0`` with commands uniform in
vx [-1, 1] m/s, vy [-0.6, 0.6] m/s, wz [-0.5, 0.5] rad/s and domain randomization on.

Gait transitions: in ``DMLoco-Transition-v0``, for each of the four pairs and the three speeds,
N episodes walking forward in the first gait and switched to the second at 5 s.

Metrics (after a 1 s warm-up, over the steps the robot is upright):

* ``success_rate``: fraction of episodes without a fall in which the commanded gait was followed
  (gait accuracy >= :data:`GAIT_SUCCESS_THRESHOLD`; for transitions, the gait after the switch);
* ``tracking_mse``: mean over steps of |v_xy - v*_xy|^2, m^2/s^2 (base frame);
* ``yaw_mse``: mean over steps of (wz - wz*)^2, rad^2/s^2;
* ``gait_accuracy``: fraction of contact windows recognised as the commanded gait
  (:mod:`dmloco_gym.metrics`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from dmloco_gym import registration
from dmloco_gym.gaits import GAITS, gait_index, split_goal
from dmloco_gym.metrics import WINDOW, recognise_gait, tracking_errors
from dmloco_gym.policies import BatchPolicy, PolicyLike, as_batch_policy
from dmloco_gym.registration import EPISODE_STEPS
from dmloco_gym.robots.aliengo import CONTROL_DT
from dmloco_gym.tasks import TRANSITION_PAIRS, TRANSITION_SPEEDS
from dmloco_gym.wrappers import GoalEncoder, VectorFrameHistory, VectorGoalOverride

Progress = Callable[[], Any]
"""Called once per simulated batch step (e.g. a tqdm bar's ``update``)."""

WARMUP_STEPS: int = int(round(1.0 / CONTROL_DT))
"""Steps ignored by the metrics at the start of an episode (and after a transition)."""
GAIT_SUCCESS_THRESHOLD: float = 0.5
"""An episode follows its gait when at least this fraction of its contact windows match."""
MAX_BATCH: int = 128
"""Most robots simulated at once."""
SEED_STRIDE: int = 10_000_000
"""Seeds of different protocol seeds never overlap (up to 10,000 episodes per group)."""


def episode_seed(seed: int, group: int, episode: int = 0) -> int:
    """Env seed of an episode: disjoint across protocol seeds and groups (gaits, transitions)."""
    return seed * SEED_STRIDE + group * 10_000 + episode


@dataclass
class Rollouts:
    """Per-step records of a batch of episodes: arrays (T, N, ...) and per-episode (N,)."""

    contacts: np.ndarray
    base_lin_vel: np.ndarray
    base_ang_vel: np.ndarray
    command: np.ndarray
    gait: np.ndarray
    alive: np.ndarray
    terminated: np.ndarray
    termination_reason: np.ndarray

    @classmethod
    def concatenate(cls, parts: Sequence[Rollouts]) -> Rollouts:
        """Join batches along the episode axis (axis 1 of per-step arrays, 0 of per-episode ones)."""
        per_episode = ("terminated", "termination_reason")
        return cls(
            **{
                name: np.concatenate([getattr(p, name) for p in parts], axis=0 if name in per_episode else 1)
                for name in cls.__dataclass_fields__
            }
        )


def make_eval_env(
    env_id: str,
    num_envs: int,
    policy: BatchPolicy,
    randomize: bool = True,
    override_goals: bool = False,
    **env_kwargs: Any,
):
    """The vector env a policy is evaluated in (with the observation keys and history it needs).

    :param override_goals: insert a :class:`VectorGoalOverride`, so that the policy can be shown
        goals other than the commanded ones (decoded from language).
    """
    env = gym.make_vec(
        env_id,
        num_envs=num_envs,
        vectorization_mode="vector_entry_point",
        privileged_obs=bool(policy.privileged_obs),
        randomize=randomize,
        **env_kwargs,
    )
    if override_goals:
        env = VectorGoalOverride(env)
    if policy.history_length:
        env = VectorFrameHistory(env, history_length=policy.history_length)
    return env


@dataclass
class EvaluationGoals:
    """Per-episode goals of an evaluation: what the env commands (and scores), and optionally what the policy sees.

    :param commands: (episodes, 3) commanded velocities.
    :param gaits: (episodes,) commanded gait indices.
    :param shown: (episodes, 7) goals shown to the policy instead (e.g. decoded from text).
    """

    commands: np.ndarray
    gaits: np.ndarray
    shown: np.ndarray | None = None

    def rows(self, start: int, stop: int) -> EvaluationGoals:
        """Episodes ``start..stop - 1``."""
        shown = None if self.shown is None else self.shown[start:stop]
        return EvaluationGoals(self.commands[start:stop], self.gaits[start:stop], shown)


def rollout(
    policy: PolicyLike,
    env_id: str,
    episodes: int,
    seed: int,
    options: dict[str, Any] | None = None,
    randomize: bool = True,
    steps: int = EPISODE_STEPS,
    progress: Progress | None = None,
    goals: EvaluationGoals | None = None,
    env_options: dict[str, Any] | None = None,
) -> Rollouts:
    """Run ``episodes`` episodes of ``steps`` steps (batched); a fallen robot stops counting.

    :param goals: per-episode goals (else the task draws them).
    :param env_options: extra Aliengo env options (e.g. ``{"initial_phase": None}``).
    """
    policy = as_batch_policy(policy)
    parts = []
    for start in range(0, episodes, MAX_BATCH):
        n = min(MAX_BATCH, episodes - start)
        batch_goals = None if goals is None else goals.rows(start, start + n)
        override = batch_goals is not None and batch_goals.shown is not None
        env = make_eval_env(env_id, n, policy, randomize=randomize, override_goals=override, **(env_options or {}))
        parts.append(rollout_batch(policy, env, seed + start, options, steps, progress, batch_goals))
        env.close()
    return Rollouts.concatenate(parts)


def _goal_override(env) -> VectorGoalOverride:
    layer = env
    while not isinstance(layer, VectorGoalOverride):
        layer = layer.env
    return layer


class StepRecorder(Protocol):
    """Sees every frame of a :func:`rollout_batch`: the reset's, then each step's (e.g. to write a dataset)."""

    def on_reset(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> None: ...

    def on_step(
        self,
        action: np.ndarray,
        observation: dict[str, np.ndarray],
        reward: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
        info: dict[str, Any],
    ) -> None: ...


def rollout_batch(
    policy: BatchPolicy,
    env: gym.vector.VectorEnv,
    seed: int,
    options: dict[str, Any] | None = None,
    steps: int = EPISODE_STEPS,
    progress: Progress | None = None,
    goals: EvaluationGoals | None = None,
    recorder: StepRecorder | None = None,
) -> Rollouts:
    """Run one batch of ``env.num_envs`` episodes in ``env`` (seeded ``seed``..): the one rollout loop.

    :param policy: decides every executed action (N, 12) from the observation.
    :param recorder: also shown the reset and every transition (actions as executed).
    """
    n = env.num_envs
    if goals is not None:
        options = {**(options or {}), "command": goals.commands, "gait": [int(g) for g in goals.gaits]}
        if goals.shown is not None:
            _goal_override(env).set_goals(goals.shown)
    observation, info = env.reset(seed=seed, options=options)
    policy.reset(None)
    if recorder is not None:
        recorder.on_reset(observation, info)
    record = {key: [] for key in ("foot_contact", "base_lin_vel", "base_ang_vel", "command", "gait")}
    alive = np.ones(n, dtype=bool)
    alive_steps, terminated = [], np.zeros(n, dtype=bool)
    reasons = np.full(n, "", dtype=object)
    for _ in range(steps):
        action = policy(observation)
        observation, reward, term, trunc, info = env.step(action)
        if recorder is not None:
            recorder.on_step(action, observation, reward, term, trunc, info)
        for key, values in record.items():
            values.append(np.array(info[key]))
        newly = term & alive
        reasons[newly] = info["termination_reason"][newly]
        terminated |= newly
        alive &= ~term
        alive_steps.append(alive.copy())  # the step a robot falls on no longer counts
        if progress is not None:
            progress()
    return Rollouts(
        contacts=np.stack(record["foot_contact"]),
        base_lin_vel=np.stack(record["base_lin_vel"]),
        base_ang_vel=np.stack(record["base_ang_vel"]),
        command=np.stack(record["command"]),
        gait=np.stack(record["gait"]),
        alive=np.stack(alive_steps),
        terminated=terminated,
        termination_reason=reasons,
    )


def episode_metrics(
    rollouts: Rollouts, start: int = WARMUP_STEPS, gait_from: int | None = None
) -> dict[str, np.ndarray]:
    """Per-episode metrics over steps ``start..`` (``gait_from``: where gait accuracy starts)."""
    valid = rollouts.alive.copy()
    valid[:start] = False
    planar, yaw = tracking_errors(rollouts.base_lin_vel, rollouts.base_ang_vel, rollouts.command)
    count = valid.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        tracking = np.where(count > 0, (planar * valid).sum(axis=0) / count, np.nan)
        yaw_mse = np.where(count > 0, (yaw * valid).sum(axis=0) / count, np.nan)
    recognised = recognise_gait(rollouts.contacts)
    window_valid = valid[WINDOW - 1 :].copy()
    if gait_from is not None:
        window_valid[: max(0, gait_from - WINDOW + 1)] = False
    correct = (recognised == rollouts.gait[WINDOW - 1 :]) & window_valid
    with np.errstate(invalid="ignore", divide="ignore"):
        accuracy = np.where(window_valid.sum(axis=0) > 0, correct.sum(axis=0) / window_valid.sum(axis=0), 0.0)
    success = ~rollouts.terminated & (accuracy >= GAIT_SUCCESS_THRESHOLD)
    return {"success": success, "tracking_mse": tracking, "yaw_mse": yaw_mse, "gait_accuracy": accuracy}


def summarize(metrics: Iterable[dict[str, np.ndarray]]) -> dict[str, float]:
    """Pool per-episode metrics: rates and means (NaN tracking of robots that fell at once is skipped)."""
    pooled = {
        key: np.concatenate([m[key] for m in metrics])
        for key in ("success", "tracking_mse", "yaw_mse", "gait_accuracy")
    }
    return {
        "success_rate": float(pooled["success"].mean()),
        "tracking_mse": float(np.nanmean(pooled["tracking_mse"]))
        if np.isfinite(pooled["tracking_mse"]).any()
        else float("nan"),
        "yaw_mse": float(np.nanmean(pooled["yaw_mse"])) if np.isfinite(pooled["yaw_mse"]).any() else float("nan"),
        "gait_accuracy": float(pooled["gait_accuracy"].mean()),
        "episodes": int(pooled["success"].size),
    }


def evaluate_velocity(
    policy: PolicyLike,
    gaits: Sequence[str] = GAITS,
    episodes: int = 100,
    seed: int = 0,
    randomize: bool = True,
    progress: Progress | None = None,
    env_options: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The velocity-tracking protocol; returns ``{"per_gait": {gait: metrics}, "total": metrics}``.

    Gait ``g``'s episode ``i`` is seeded ``episode_seed(seed, index(g), i)``: a gait's figures do not depend on which
    other gaits are evaluated. ``env_options``: extra Aliengo env options (e.g. ``{"initial_phase": None}``).
    """
    per_gait, pooled = {}, []
    for gait in gaits:
        records = rollout(
            policy,
            registration.env_id(gait),
            episodes,
            episode_seed(seed, gait_index(gait)),
            randomize=randomize,
            progress=progress,
            env_options=env_options,
        )
        metrics = episode_metrics(records)
        per_gait[gait] = summarize([metrics])
        per_gait[gait]["falls"] = _fall_counts(records)
        per_gait[gait]["fall_times_s"] = fall_times(records).tolist()
        pooled.append(metrics)
    return {"task": "velocity", "seed": seed, "randomize": randomize, "per_gait": per_gait, "total": summarize(pooled)}


def evaluate_transition(
    policy: PolicyLike,
    pairs: Sequence[tuple[str, str]] = TRANSITION_PAIRS,
    speeds: Sequence[float] = TRANSITION_SPEEDS,
    episodes: int = 20,
    seed: int = 0,
    randomize: bool = True,
    switch_time: float = 5.0,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """The gait-transition protocol: ``{"per_transition": {"trot->bound@0.5": metrics}, "per_speed", "total"}``.

    Success needs no fall over the whole episode and the new gait followed after the switch
    (accuracy measured from 1 s after it). Each transition also records its falls by reason and the
    time of each fall (``fall_times_s``, seconds after reset; the switch is at ``switch_time_s``).
    """
    switch_step = int(round(switch_time / CONTROL_DT))
    per_transition, per_speed, pooled = {}, {}, []
    for k, (first, second) in enumerate(pairs):
        for j, speed in enumerate(speeds):
            records = rollout(
                policy,
                registration.env_id("transition"),
                episodes,
                episode_seed(seed, len(GAITS) + len(speeds) * k + j),
                options={"pair": (first, second), "speed": speed},
                randomize=randomize,
                progress=progress,
            )
            metrics = episode_metrics(records, gait_from=switch_step + WARMUP_STEPS)
            name = f"{first}->{second}@{speed}"
            per_transition[name] = summarize([metrics])
            per_transition[name]["falls"] = _fall_counts(records)
            per_transition[name]["fall_times_s"] = fall_times(records).tolist()
            per_speed.setdefault(f"{speed}", []).append(metrics)
            pooled.append(metrics)
    return {
        "task": "transition",
        "seed": seed,
        "randomize": randomize,
        "switch_time_s": switch_time,
        "per_transition": per_transition,
        "per_speed": {speed: summarize(metrics) for speed, metrics in per_speed.items()},
        "total": summarize(pooled),
    }


def language_goals(
    encoder: GoalEncoder, instructions: Sequence[Any], gait: str, episodes: int
) -> tuple[list[Any], EvaluationGoals | None]:
    """The language protocol's episodes of one gait: its instructions in turn, each episode commanded
    (and scored) on the instruction's true goal and shown the goal ``encoder`` decodes from its text.
    ``([], None)`` when no instruction has that gait."""
    mine = [item for item in instructions if item.gait == gait]
    if not mine:
        return [], None
    chosen = [mine[i % len(mine)] for i in range(episodes)]
    goals = EvaluationGoals(
        commands=np.array([[item.vx, item.vy, item.wz] for item in chosen]),
        gaits=np.full(episodes, gait_index(gait)),
        shown=np.asarray(encoder.encode([item.text for item in chosen]), dtype=np.float32),
    )
    return chosen, goals


def evaluate_language(
    policy: PolicyLike,
    encoder: GoalEncoder,
    instructions: Sequence[Any],
    episodes: int = 100,
    seed: int = 0,
    randomize: bool = True,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """The velocity protocol driven by text: each episode gets an instruction of its gait.

    The env commands (and the metrics score) the instruction's true goal; the policy sees the goal
    ``encoder`` decodes from the text. ``instructions``: objects with ``text``, ``vx``, ``vy``,
    ``wz`` and ``gait`` (e.g. the corpus' test split); each gait cycles through its own.
    """
    per_gait, pooled = {}, []
    for gait in GAITS:
        chosen, goals = language_goals(encoder, instructions, gait, episodes)
        if not chosen:
            continue
        records = rollout(
            policy,
            registration.env_id(gait),
            episodes,
            episode_seed(seed, gait_index(gait)),
            randomize=randomize,
            progress=progress,
            goals=goals,
        )
        metrics = episode_metrics(records)
        per_gait[gait] = summarize([metrics])
        per_gait[gait]["decoded_gait_accuracy"] = float(np.mean(split_goal(goals.shown)[1] == gait_index(gait)))
        pooled.append(metrics)
    return {"task": "language", "seed": seed, "randomize": randomize, "per_gait": per_gait, "total": summarize(pooled)}


def fall_times(records: Rollouts) -> np.ndarray:
    """Seconds into the episode at which each fallen robot fell (one entry per fall, episode order)."""
    steps_upright = records.alive.sum(axis=0)
    return (steps_upright[records.terminated] + 1) * CONTROL_DT


def _fall_counts(records: Rollouts) -> dict[str, int]:
    reasons, counts = np.unique(records.termination_reason[records.terminated], return_counts=True)
    return {str(reason): int(count) for reason, count in zip(reasons, counts)}


def format_table(result: dict[str, Any]) -> str:
    """A Markdown table of an evaluation result."""
    rows = result.get("per_gait") or result.get("per_transition") or {}
    lines = ["| | success % | tracking MSE (m²/s²) | yaw MSE | gait accuracy | episodes |", "|---|---|---|---|---|---|"]
    for name, m in list(rows.items()) + [("total", result["total"])]:
        lines.append(
            f"| {name} | {100 * m['success_rate']:.1f} | {m['tracking_mse']:.3f} | {m['yaw_mse']:.3f} | "
            f"{m['gait_accuracy']:.3f} | {m['episodes']} |"
        )
    return "\n".join(lines)
