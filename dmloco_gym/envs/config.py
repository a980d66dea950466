"""One place for every option of the Aliengo environments (single and vectorized)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from dmloco_gym.randomization import DomainRandomization
from dmloco_gym.robots import aliengo
from dmloco_gym.tasks import Task, TransitionTask, make_task


@dataclass(frozen=True)
class ActionConfig:
    """How an action becomes PD joint targets.

    ``target = DEFAULT_POSE + action_scale * action``, with the hip abduction joints' scale
    multiplied by ``hip_scale``. Actions are clipped to ``[-1, 1]``.
    """

    action_scale: float = 1.0
    hip_scale: float = 0.5

    def scales(self) -> np.ndarray:
        """Radians of joint target per unit of action, (12,) in joint order."""
        per_leg = np.array([self.hip_scale, 1.0, 1.0]) * self.action_scale
        return np.tile(per_leg, 4)


@dataclass(frozen=True)
class AliengoConfig:
    """Options of ``AliengoEnv`` and ``AliengoVectorEnv`` (pass them as keyword arguments).

    :param task: ``"velocity"`` (one gait), ``"multigait"`` (gait drawn per episode),
        ``"transition"`` (gait switched inside the episode), or a :class:`~dmloco_gym.tasks.Task`.
    :param gait: the gait of the ``"velocity"`` task: trot, bound, pace or pronk.
    :param command_sampling: ``"uniform"`` over the paper's ranges or ``"single_axis"``
        (velocity and multigait tasks).
    :param resample_interval: seconds between new goals inside an episode (velocity and
        multigait tasks); ``None`` keeps one goal per episode.
    :param switch_time: seconds into a transition episode at which the gait changes.
    :param reward: ``"tracking"`` (velocity tracking + survival - fall; the default) or
        ``"gait"`` (Walk-These-Ways style shaping for experts).
    :param reward_scales: overrides of the preset's term scales; unknown names raise.
    :param randomize: per-episode domain randomization on (``True``) or the nominal robot.
    :param randomization: the ranges used when ``randomize`` (default
        :class:`~dmloco_gym.randomization.DomainRandomization`).
    :param kp: nominal PD stiffness, N m/rad (40).
    :param kd: nominal PD damping, N m s/rad (2).
    :param action_scale: radians of joint target per unit of action (1.0).
    :param hip_scale: extra factor on the hip abduction joints' scale (0.5).
    :param privileged_obs: add the ``privileged`` key (base velocity, contacts, gait clock).
    :param initial_phase: gait clock phase at reset, in [0, 1) (0: every episode starts its
        gait cycle the same way, as in Walk-These-Ways); ``None`` draws it U(0, 1).
    """

    task: str | Task = "velocity"
    gait: str | None = "trot"
    command_sampling: str = "uniform"
    resample_interval: float | None = None
    switch_time: float = 5.0
    reward: str = "tracking"
    reward_scales: Mapping[str, float] | None = None
    randomize: bool = True
    randomization: DomainRandomization | None = None
    kp: float = aliengo.KP
    kd: float = aliengo.KD
    action_scale: float = 1.0
    hip_scale: float = 0.5
    privileged_obs: bool = False
    initial_phase: float | None = 0.0
    _task: Task = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("action_scale", "hip_scale"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name}={value} must be a positive number")
        object.__setattr__(self, "_task", self._make_task())
        phase = self.initial_phase
        if phase is not None and not (np.isfinite(phase) and 0.0 <= phase < 1.0):
            raise ValueError(f"initial_phase={phase} must be in [0, 1) or None (random)")
        for name in ("kp", "kd"):
            gain = getattr(self, name)
            if not (np.isfinite(gain) and gain >= 0):
                raise ValueError(f"{name}={gain} must be a finite, non-negative gain")

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> AliengoConfig:
        """Build from keyword arguments, naming any unknown one."""
        known = {f.name for f in fields(cls) if f.init}
        unknown = sorted(set(kwargs) - known)
        if unknown:
            raise TypeError(f"unknown Aliengo env option(s) {unknown}; expected some of {sorted(known)}")
        return cls(**kwargs)

    def _make_task(self) -> Task:
        if self.task == "transition":
            return TransitionTask(switch_time=self.switch_time)
        task_kwargs = (
            {}
            if isinstance(self.task, Task)
            else {
                "command_sampling": self.command_sampling,
                "resample_interval": self.resample_interval,
            }
        )
        return make_task(self.task, gait=self.gait if self.task == "velocity" else None, **task_kwargs)

    @property
    def task_object(self) -> Task:
        """The goal schedule that ``task`` names (or ``task`` itself when it is a :class:`Task`)."""
        return self._task

    @property
    def action(self) -> ActionConfig:
        """The action-to-target mapping of ``action_scale`` and ``hip_scale``."""
        return ActionConfig(self.action_scale, self.hip_scale)

    @property
    def episode_randomization(self) -> DomainRandomization:
        """The ranges each episode draws from: ``randomization`` (or the default ranges) when
        ``randomize``, else the nominal robot."""
        if not self.randomize:
            return DomainRandomization.nominal()
        return self.randomization or DomainRandomization()
