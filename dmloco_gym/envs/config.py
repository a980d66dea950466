"""One place for every option of the Aliengo environments (single and vectorized)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from dmloco_gym.envs.core import ActionConfig, AliengoBatch
from dmloco_gym.randomization import DomainRandomization
from dmloco_gym.robots import aliengo
from dmloco_gym.tasks import Task, TransitionTask, make_task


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
        return self._task

    def make_batch(self, num_envs: int, num_threads: int = 0) -> AliengoBatch:
        """The simulation core for ``num_envs`` robots."""
        randomization = (self.randomization or DomainRandomization()) if self.randomize else None
        return AliengoBatch(
            num_envs,
            self._task,
            reward=self.reward,
            reward_scales=self.reward_scales,
            randomization=randomization,
            kp=self.kp,
            kd=self.kd,
            action=ActionConfig(self.action_scale, self.hip_scale),
            privileged_obs=self.privileged_obs,
            num_threads=num_threads,
            initial_phase=self.initial_phase,
        )
