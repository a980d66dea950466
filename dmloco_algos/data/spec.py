"""What a dataset collection records: :class:`CollectionSpec`, one frozen, validated value.

``dmloco collect`` builds it from its flags, :func:`~dmloco_algos.data.collection.collect` and
the functions below it read it; the experts that demonstrate (and the driver that acts, for
DAgger) are policies, passed beside the spec.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from dmloco_gym.gaits import GAITS
from dmloco_gym.registration import EPISODE_STEPS

KEEP_GAIT_ACCURACY: float = 0.9
"""Episodes whose gait accuracy is below this are dropped (clean and DART collection)."""
MULTIGAIT: str = "multigait"
"""The key of the combined dataset in :attr:`CollectionSpec.names`."""
_CHOSEN_ENV_OPTIONS: tuple[str, ...] = ("privileged_obs", "randomize", "gait", "task")
"""Env options the collection itself sets: the experts' observation, randomization on, the env id's task and gait."""


@dataclass(frozen=True)
class CollectionSpec:
    """How episodes are collected and which datasets they are written to.

    :param episodes_per_gait: kept episodes per gait, >= 1.
    :param seed: protocol seed, >= 0: episode ``i`` of a gait runs on
        ``episode_seed(seed, group + gait index, i)`` (collection groups, never evaluation ones).
    :param steps: control steps per episode (50 Hz), in [1, 500]; 500 is the full 10 s.
    :param keep_gait_accuracy: an undriven episode is kept only without a fall and with a gait
        accuracy of at least this, in [0, 1] (0: every episode without a fall).
    :param action_noise: std of the Gaussian added to every executed action (DART, in action
        units, i.e. rad of joint target), finite and >= 0; 0: none. Not with a driver.
    :param align_phase: with a driver, label at the gait phase the driver steps in instead of the
        env's clock (see :mod:`dmloco_algos.data.phase_alignment`); False needs a driver.
    :param driver: a policy that executes its actions while the experts only label (DAgger);
        its episodes end at a fall and are all kept. None: the experts act.
    :param driver_name: how the dataset description names the driver (default its class name).
    :param env_options: extra Aliengo env options for every episode (``AliengoConfig`` fields,
        e.g. ``{"initial_phase": None}``); ``privileged_obs``, ``randomize``, ``gait`` and ``task`` are the
        collection's own.
    :param per_gait: also write one dataset per gait (else only the combined one).
    :param names: gait (and ``"multigait"``) -> dataset id; missing keys get
        :func:`~dmloco_algos.data.minari_io.dataset_id`.
    :param batch: most robots simulated at once, >= 1.
    :param max_attempts: give up on a gait after ``max_attempts x episodes_per_gait`` episodes, >= 1.
    """

    episodes_per_gait: int
    seed: int = 0
    steps: int = EPISODE_STEPS
    keep_gait_accuracy: float = KEEP_GAIT_ACCURACY
    action_noise: float = 0.0
    align_phase: bool = True
    driver: Any = None
    driver_name: str = ""
    env_options: Mapping[str, Any] = field(default_factory=dict)
    per_gait: bool = True
    names: Mapping[str, str] = field(default_factory=dict)
    batch: int = 64
    max_attempts: int = 4

    def __post_init__(self) -> None:
        _check_count("episodes_per_gait", self.episodes_per_gait)
        _check_count("seed", self.seed, low=0)
        _check_count("steps", self.steps)
        if self.steps > EPISODE_STEPS:
            raise ValueError(f"steps={self.steps} is longer than an episode ({EPISODE_STEPS} steps, 10 s)")
        _check_count("batch", self.batch)
        _check_count("max_attempts", self.max_attempts)
        if not 0.0 <= self.keep_gait_accuracy <= 1.0:
            raise ValueError(f"keep_gait_accuracy={self.keep_gait_accuracy} must be in [0, 1]")
        if not (np.isfinite(self.action_noise) and self.action_noise >= 0):
            raise ValueError(f"action_noise={self.action_noise} must be a finite number >= 0")
        self._check_driving()
        object.__setattr__(self, "env_options", MappingProxyType(dict(self.env_options or {})))  # None: none
        object.__setattr__(self, "names", MappingProxyType(dict(self.names or {})))
        _check_env_options(self.env_options)
        _check_names(self.names)
        if self.driver is not None and not self.driver_name:
            object.__setattr__(self, "driver_name", type(self.driver).__name__)

    @property
    def driven(self) -> bool:
        """Whether a driver acts (DAgger) rather than the experts."""
        return self.driver is not None

    def replace(self, **changes: Any) -> CollectionSpec:
        """A copy with ``changes`` applied (validated again)."""
        return dataclasses.replace(self, **changes)

    def _check_driving(self) -> None:
        if self.driven and self.action_noise:
            raise ValueError(
                f"action_noise={self.action_noise} with a driver: DART noise on a driver's actions is not "
                "supported; collect DART (no driver) and DAgger (action_noise=0) separately"
            )
        if not self.driven and not self.align_phase:
            raise ValueError("align_phase=False needs a driver: without one the experts act on their own clock")
        if self.driver_name and not self.driven:
            raise ValueError(f"driver_name={self.driver_name!r} without a driver")


def _check_count(name: str, value: Any, low: int = 1) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name}={value!r} must be an integer >= {low}")


def _check_env_options(options: Mapping[str, Any]) -> None:
    if not options:
        return
    from dmloco_gym.envs import AliengoConfig  # the simulator: imported only when options are given

    known = {f.name for f in dataclasses.fields(AliengoConfig) if not f.name.startswith("_")}
    chosen = sorted(set(options) & set(_CHOSEN_ENV_OPTIONS))
    if chosen:
        raise ValueError(f"env_options {chosen} are set by the collection itself, not by env_options")
    unknown = sorted(set(options) - known)
    if unknown:
        raise ValueError(f"env_options {unknown} are not AliengoConfig fields; known: {sorted(known)}")


def _check_names(names: Mapping[str, str]) -> None:
    if not names:
        return
    unknown = sorted(set(names) - {*GAITS, MULTIGAIT})
    if unknown:
        raise ValueError(f"names has keys {unknown}; keys are gaits {list(GAITS)} and {MULTIGAIT!r}")
    for key, name in names.items():
        error = dataset_id_error(name)
        if error:
            raise ValueError(f"names[{key!r}]={name!r}: {error}")


DATASET_ID_FORM: str = "NAMESPACE/NAME-vVERSION, e.g. dmloco/aliengo-multigait-v0"


def dataset_id_error(name: str) -> str:
    """Why ``name`` is not a Minari dataset id (``namespace/name-v0``), or ``""`` when it is one."""
    from minari.dataset.minari_dataset import parse_dataset_id

    try:
        parse_dataset_id(name)
    except TypeError:  # minari's parser fails this way on a missing or non-numeric -vN
        return f"not a Minari dataset id: it lacks the -vN version suffix; ids read {DATASET_ID_FORM}"
    except Exception as error:  # minari raises its own error types for other malformed ids
        return f"not a Minari dataset id ({error}); ids read {DATASET_ID_FORM}"
    return ""
