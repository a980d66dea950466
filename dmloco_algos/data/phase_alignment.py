"""Expert labels at the learner's gait phase, so that DAgger can use clock-driven experts.

A gait expert steps to the env's gait clock, which only it observes. A cloned policy keeps a
rhythm of its own, and over an episode its phase drifts from the clock; the expert's action on the
learner's state then asks for a step at a phase the learner is not in, and regressing on such
labels teaches nothing usable (``examples/label_agreement.py`` measured a per-frame MSE of 0.29
against 0.01-0.04 for DART).

:class:`PhaseAlignedExpert` gives the expert the learner's phase instead. It keeps, per robot, an
estimate of the phase the learner is stepping in: every control step the estimate advances by
``frequency x dt``; among the candidate phases within ``search`` cycles of that prediction it keeps
the one whose expert action is nearest to the action the learner took, and labels the frame with
the expert's action at that phase. The estimate starts at the env's clock (both start together at
reset). One degree of freedom per step, bounded in how fast it may move, cannot make the label copy
the learner: everything else in the label is still the expert's correction.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dmloco_gym import gaits
from dmloco_gym.envs.observation import PRIVILEGED_SLICES, decode_phase, encode_phase
from dmloco_gym.policies import BatchPolicy
from dmloco_gym.robots.aliengo import CONTROL_DT


@dataclass
class PhaseAlignedExpert:
    """Labels a driver's frames with ``expert`` run on the clock phase the driver appears to follow.

    :param expert: a batched policy reading the ``privileged`` observation (gait clock).
    :param search: how far (cycles) the phase estimate may move from its prediction in one step.
    :param candidates: phases tried per step, evenly spread over ``[-search, search]``.
    """

    expert: BatchPolicy
    search: float = 0.03
    candidates: int = 13
    privileged_obs: bool = True
    history_length: int = 0
    _phase: np.ndarray | None = field(default=None, init=False, repr=False)
    _restart: np.ndarray | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.search) and self.search >= 0) or self.candidates < 1:
            raise ValueError(f"search={self.search} must be >= 0 and candidates={self.candidates} >= 1")

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Forget the phase estimates of the robots in ``mask`` (all if ``None``): on their next
        frame they restart from the env's clock."""
        if mask is None or self._phase is None:
            self._phase = None
        else:
            self._restart = self._restart | np.asarray(mask, dtype=bool)
        self.expert.reset(mask)

    @property
    def phase(self) -> np.ndarray | None:
        """The current global clock phase estimate per robot, in [0, 1)."""
        return self._phase

    def label(self, observation: dict[str, np.ndarray], executed: np.ndarray | None) -> np.ndarray:
        """Expert actions (N, 12) for single-frame ``observation``s, at the phase nearest ``executed``.

        :param executed: the actions (N, 12) the driver takes on these frames; ``None`` labels at the
            predicted phase without searching (e.g. an episode's final frame).
        """
        _, gait = gaits.split_goal(observation["goal"])
        clock = self._clock_phase(observation["privileged"], gait)
        if self._phase is None:
            predicted, self._restart = clock, np.zeros(len(gait), dtype=bool)
        else:
            predicted = np.where(
                self._restart, clock, np.mod(self._phase + gaits.GAIT_FREQUENCY[gait] * CONTROL_DT, 1.0)
            )
            self._restart[:] = False
        shifts = np.linspace(-self.search, self.search, self.candidates) if executed is not None else np.zeros(1)
        trial = np.mod(predicted[:, None] + shifts[None], 1.0)  # (N, K)
        n, k = trial.shape
        actions = np.asarray(self.expert(self._at_phase(observation, trial.ravel(), np.repeat(gait, k))))
        actions = actions.reshape(n, k, -1)
        best = np.zeros(n, dtype=np.int64)
        if executed is not None:
            best = np.argmin(((actions - np.asarray(executed)[:, None]) ** 2).sum(axis=-1), axis=1)
        rows = np.arange(n)
        self._phase = trial[rows, best]
        return actions[rows, best]

    def _clock_phase(self, privileged: np.ndarray, gait: np.ndarray) -> np.ndarray:
        """The env's global clock phase, read from the first foot's phase and its gait offset."""
        sin, cos = privileged[:, PRIVILEGED_SLICES["phase_sin"]], privileged[:, PRIVILEGED_SLICES["phase_cos"]]
        foot = decode_phase(sin[:, 0], cos[:, 0])
        return np.mod(foot - gaits.GAIT_OFFSETS[gait, 0], 1.0)

    def _at_phase(self, observation: dict[str, np.ndarray], phase: np.ndarray, gait: np.ndarray) -> dict:
        """Each robot's frame repeated once per trial phase, its clock features rewritten at ``phase``.

        :param phase: (N x K,) global clock phases, robot-major; ``gait`` the matching gait indices.
        """
        copies = len(phase) // len(observation["goal"])
        out = {key: np.repeat(value, copies, axis=0) for key, value in observation.items()}
        foot_phase = np.mod(phase[:, None] + gaits.GAIT_OFFSETS[gait], 1.0)
        privileged = out["privileged"].copy()
        phase_sin, phase_cos = encode_phase(foot_phase)
        privileged[:, PRIVILEGED_SLICES["phase_sin"]] = phase_sin
        privileged[:, PRIVILEGED_SLICES["phase_cos"]] = phase_cos
        privileged[:, PRIVILEGED_SLICES["desired_contact"]] = gaits.desired_contact(
            foot_phase, gaits.GAIT_DUTY[gait][:, None]
        )
        out["privileged"] = privileged.astype(observation["privileged"].dtype)
        return out
