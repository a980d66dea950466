"""One place for every option of the Aliengo environments (single and vectorized)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from numbers import Real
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


TASK_OPTIONS: dict[str, frozenset[str]] = {
    "velocity": frozenset({"gait", "command_sampling", "resample_interval"}),
    "multigait": frozenset({"command_sampling", "resample_interval"}),
    "transition": frozenset({"switch_time"}),
    "transition-mix": frozenset(),
}
"""The goal-schedule options each named task reads; given to any other task they raise (a
:class:`~dmloco_gym.tasks.Task` object reads none: it is configured itself)."""
GOAL_OPTIONS: tuple[str, ...] = ("gait", "command_sampling", "resample_interval", "switch_time")
"""The options of :class:`AliengoConfig` that configure a named task (``None``: not given)."""
DEFAULT_GAIT: str = "trot"
"""``gait`` of the velocity task when not given."""
DEFAULT_COMMAND_SAMPLING: str = "uniform"
"""``command_sampling`` of the velocity and multigait tasks when not given."""
DEFAULT_SWITCH_TIME: float = 5.0
"""``switch_time`` of the transition task when not given, seconds."""


@dataclass(frozen=True)
class AliengoConfig:
    """Options of ``AliengoEnv`` and ``AliengoVectorEnv`` (pass them as keyword arguments).

    Every option is checked when the env is made; a value of the wrong type, out of range, or
    that the chosen task would ignore (see :data:`TASK_OPTIONS`) raises, naming it.

    :param task: ``"velocity"`` (one gait), ``"multigait"`` (gait drawn per episode),
        ``"transition"`` (gait switched inside the episode), ``"transition-mix"``, or a
        :class:`~dmloco_gym.tasks.Task`.
    :param gait: the gait of the ``"velocity"`` task: trot (default), bound, pace or pronk.
    :param command_sampling: ``"uniform"`` (default) over the paper's ranges or
        ``"single_axis"`` (velocity and multigait tasks).
    :param resample_interval: seconds between new goals inside an episode (velocity and
        multigait tasks); ``None`` keeps one goal per episode.
    :param switch_time: seconds into a transition episode at which the gait changes (5.0).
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
    gait: str | None = None
    command_sampling: str | None = None
    resample_interval: float | None = None
    switch_time: float | None = None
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
        self._check_types()
        for name in ("action_scale", "hip_scale"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name}={value} must be a positive number")
        self._fill_task_defaults()
        object.__setattr__(self, "_task", self._make_task())
        phase = self.initial_phase
        if phase is not None and not (np.isfinite(phase) and 0.0 <= phase < 1.0):
            raise ValueError(f"initial_phase={phase} must be in [0, 1) or None (random)")
        for name in ("kp", "kd"):
            gain = getattr(self, name)
            if not (np.isfinite(gain) and gain >= 0):
                raise ValueError(f"{name}={gain} must be a finite, non-negative gain")

    def _check_types(self) -> None:
        """Refuse values of the wrong type (a string gain, a truthy non-bool flag, a dict of ranges)."""
        if not isinstance(self.task, (str, Task)):
            raise TypeError(f"task={self.task!r} must be a task name or a dmloco_gym.tasks.Task")
        for name in ("kp", "kd", "action_scale", "hip_scale"):
            _require_number(name, getattr(self, name))
        for name in ("initial_phase", "resample_interval", "switch_time"):
            if getattr(self, name) is not None:
                _require_number(name, getattr(self, name))
        for name in ("randomize", "privileged_obs"):
            value = getattr(self, name)
            if not isinstance(value, (bool, np.bool_)):
                raise TypeError(f"{name}={value!r} must be True or False")
        if self.randomization is not None and not isinstance(self.randomization, DomainRandomization):
            raise TypeError(
                f"randomization={self.randomization!r} must be a DomainRandomization (or None), "
                f"e.g. DomainRandomization(**ranges), not a {type(self.randomization).__name__}"
            )
        if not isinstance(self.reward, str):
            raise TypeError(f"reward={self.reward!r} must be a reward preset name")
        if self.reward_scales is not None:
            if not isinstance(self.reward_scales, Mapping):
                raise TypeError(f"reward_scales={self.reward_scales!r} must be a mapping of term name to scale")
            for term, scale in self.reward_scales.items():
                _require_number(f"reward_scales[{term!r}]", scale)

    def _fill_task_defaults(self) -> None:
        """Refuse goal options the task would ignore, then fill in the defaults of those it reads."""
        if isinstance(self.task, str) and self.task not in TASK_OPTIONS:
            raise ValueError(f"unknown task {self.task!r}; expected one of {list(TASK_OPTIONS)} or a Task")
        accepted = TASK_OPTIONS.get(self.task, frozenset()) if isinstance(self.task, str) else frozenset()
        what = f"the {self.task!r} task" if isinstance(self.task, str) else "a Task object (configure the Task itself)"
        for name in GOAL_OPTIONS:
            value = getattr(self, name)
            if value is not None and name not in accepted:
                readers = sorted(task for task, names in TASK_OPTIONS.items() if name in names)
                raise ValueError(f"{name}={value!r} is ignored by {what}; only {readers} read it")
        defaults = {
            "gait": DEFAULT_GAIT,
            "command_sampling": DEFAULT_COMMAND_SAMPLING,
            "switch_time": DEFAULT_SWITCH_TIME,
        }
        for name, default in defaults.items():
            if name in accepted and getattr(self, name) is None:
                object.__setattr__(self, name, default)

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> AliengoConfig:
        """Build from keyword arguments, naming any unknown one."""
        known = {f.name for f in fields(cls) if f.init}
        unknown = sorted(set(kwargs) - known)
        if unknown:
            raise TypeError(f"unknown Aliengo env option(s) {unknown}; expected some of {sorted(known)}")
        return cls(**kwargs)

    def _make_task(self) -> Task:
        if isinstance(self.task, Task):
            return self.task
        if self.task == "transition":
            return TransitionTask(switch_time=self.switch_time)
        if self.task not in ("velocity", "multigait"):
            return make_task(self.task)
        return make_task(
            self.task,
            gait=self.gait,
            command_sampling=self.command_sampling,
            resample_interval=self.resample_interval,
        )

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


def _require_number(name: str, value: Any) -> None:
    """Refuse a ``value`` that is not a real number (a string, a bool, None), naming ``name``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, Real):
        raise TypeError(f"{name}={value!r} must be a number, not a {type(value).__name__}")
