"""The simulation core shared by the single and the vectorized Aliengo environments.

:class:`AliengoBatch` holds N robots (N = 1 for :class:`~dmloco_gym.envs.AliengoEnv`) and
steps them together with :mod:`mujoco.rollout`: 4 physics steps of 5 ms per 50 Hz control
step, PD position actuators inside MuJoCo, the threads of a persistent rollout pool. Every
observation, reward and termination is computed from the rollout's state and sensor arrays
with numpy, for all robots at once. Because both envs run this same code, a vector env with
seed ``s`` reproduces single envs seeded ``s, s + 1, ...`` exactly.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from mujoco import rollout

from dmloco_gym.envs.config import AliengoConfig
from dmloco_gym.envs.observation import (
    ANG_VEL_SCALE,
    FOOT_FORCE_SCALE,
    JOINT_VEL_SCALE,
    OBS_BOUND,
    STATE_NOISE,
    STATE_SIZE,
    encode_phase,
)
from dmloco_gym.envs.termination import TerminationReason, diverged, reason_messages, termination_reasons
from dmloco_gym.gaits import GAIT_FREQUENCY, make_goals
from dmloco_gym.quantities import GaitClock, StepQuantities
from dmloco_gym.randomization import MAX_DELAY_STEPS, apply_to_model, check_against_model
from dmloco_gym.rewards import compute_rewards, resolve_scales
from dmloco_gym.robots import aliengo
from dmloco_gym.tasks import GoalSchedule

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS
"""Physics state layout: time, qpos (19), qvel (18)."""
CONTROL_SPEC = int(mujoco.mjtState.mjSTATE_CTRL)
SOFT_LIMIT_FRACTION: float = 0.9
"""``joint_limits`` penalises joint positions past this fraction of each joint's range."""


@dataclass
class StepResult:
    """What one batched step returns."""

    observation: dict[str, np.ndarray]
    reward: np.ndarray
    terminated: np.ndarray
    info: dict[str, Any]


class AliengoBatch:
    """N Aliengo robots simulated and observed together.

    :param num_envs: number of robots.
    :param config: the env options (goal schedule, reward, randomization, gains, action mapping,
        observation keys, initial gait phase), validated by :class:`AliengoConfig`.
    :param num_threads: rollout threads; 0 steps on the calling thread.
    """

    def __init__(self, num_envs: int, config: AliengoConfig, num_threads: int = 0) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs={num_envs} must be at least 1")
        self.num_envs = num_envs
        self.config = config
        self.task = config.task_object
        self.initial_phase = config.initial_phase
        self.scales = resolve_scales(config.reward, config.reward_scales)
        self.randomization = config.episode_randomization
        self.kp, self.kd = config.kp, config.kd
        self.action_scales = config.action.scales()
        self.privileged_obs = config.privileged_obs

        self.nominal_model = aliengo.build_model(visual=False)
        for ranges in (config.randomization, self.randomization):
            if ranges is not None:
                check_against_model(ranges, self.nominal_model)
        self.models = [aliengo.build_model(visual=False) for _ in range(num_envs)]
        self._pool = rollout.Rollout(nthread=num_threads)
        self._datas = [mujoco.MjData(self.nominal_model) for _ in range(max(num_threads, 1))]
        nstate = mujoco.mj_stateSize(self.nominal_model, STATE_SPEC)
        self.state = np.zeros((num_envs, nstate))
        self.sensordata = np.zeros((num_envs, self.nominal_model.nsensordata))
        self._out_state = np.zeros((num_envs, aliengo.DECIMATION, nstate))
        self._out_sensor = np.zeros((num_envs, aliengo.DECIMATION, self.nominal_model.nsensordata))
        self.soft_joint_limits = _soft_joint_limits(self.nominal_model)

        n = num_envs
        self.command = np.zeros((n, 3))
        self.gait = np.zeros(n, dtype=np.int64)
        self.phase = np.zeros(n)
        self.step_count = np.zeros(n, dtype=np.int64)
        self.action = np.zeros((n, aliengo.NUM_JOINTS))
        self._targets = np.tile(aliengo.DEFAULT_POSE, (n, 3, 1))  # newest first
        self._delay_index = np.zeros((n, aliengo.DECIMATION), dtype=np.int64)
        self._obs_history = np.zeros((n, 1, STATE_SIZE))
        self._obs_delay = np.zeros(n, dtype=np.int64)
        self._obs_noise = np.zeros(n)
        self._noise_rngs: list[np.random.Generator | None] = [None] * n
        self._pending: list[list] = [[] for _ in range(n)]
        self._next_change = np.full(n, np.iinfo(np.int64).max)
        self.horizon = np.full(n, np.iinfo(np.int64).max)
        """(N,) each episode's own time limit in control steps (:attr:`GoalSchedule.horizon`; int64 max: none)."""
        self.randomization_values: dict[str, np.ndarray] = {
            key: np.zeros((n, 3) if key == "com_offset" else n) for key in self.randomization.as_dict()
        }
        self.termination_reason = np.zeros(n, dtype=np.int64)
        self.quantities: StepQuantities | None = None
        self._observation: dict[str, np.ndarray] | None = None

    # -- gait clock -------------------------------------------------------------------------
    @property
    def frequency(self) -> np.ndarray:
        """(N,) step frequency of each robot's commanded gait, Hz."""
        return GAIT_FREQUENCY[self.gait]

    def clock(self) -> GaitClock:
        """Each robot's goal and gait clock now."""
        return GaitClock.at(self.command.copy(), self.gait.copy(), self.phase)

    def _quantities(self, previous_action: np.ndarray) -> StepQuantities:
        """What the current state, sensors and goals measure (``self.action`` is the step's action)."""
        return StepQuantities(
            self.state, self.sensordata, self.action, previous_action, self.clock(), self.soft_joint_limits
        )

    # -- goals ------------------------------------------------------------------------------
    def set_goal(self, index: int, command: Sequence[float], gait: int) -> None:
        """Change robot ``index``'s goal now (validated by the caller)."""
        self.command[index] = command
        self.gait[index] = gait

    def _apply_goal_changes(self) -> None:
        due = np.flatnonzero(self.step_count >= self._next_change)
        for i in due:
            change = self._pending[i].pop(0)
            self.set_goal(i, change.command, change.gait)
            self._next_change[i] = self._pending[i][0].step if self._pending[i] else np.iinfo(np.int64).max

    # -- reset ------------------------------------------------------------------------------
    def reset(
        self,
        indices: Sequence[int],
        rngs: Sequence[np.random.Generator],
        options: Mapping[str, Any] | Sequence[Mapping[str, Any]] | None = None,
    ) -> None:
        """Start new episodes for robots ``indices``, each drawing from its own generator.

        :param options: reset options for all of them, or one mapping per robot; every robot's
            options are checked by the task (unknown keys, bad values raise) before any is reset.
        """
        per_robot = options if isinstance(options, (list, tuple)) else [options] * len(indices)
        for robot_options in per_robot:
            self.task.check_options(robot_options)
        for i, rng, robot_options in zip(indices, rngs, per_robot):
            self._reset_one(int(i), rng, dict(robot_options or {}))
        self._refresh_observation(np.asarray(indices, dtype=np.int64))

    def _reset_one(self, i: int, rng: np.random.Generator, options: dict[str, Any]) -> None:
        values = self.randomization.sample(rng)
        apply_to_model(self.models[i], self.nominal_model, values, self.kp, self.kd)
        for key, value in values.items():
            self.randomization_values[key][i] = value
        goals: GoalSchedule = self.task.sample(rng, options)
        self.set_goal(i, goals.command, goals.gait)
        self._pending[i] = list(goals.changes)
        self._next_change[i] = goals.changes[0].step if goals.changes else np.iinfo(np.int64).max
        self.horizon[i] = np.iinfo(np.int64).max if goals.horizon is None else goals.horizon

        qpos = aliengo.default_qpos()
        qpos[7:] += rng.uniform(-0.05, 0.05, size=aliengo.NUM_JOINTS)
        qvel = np.zeros(self.nominal_model.nv)
        qvel[:3] = rng.uniform(-0.1, 0.1, size=3)
        self.state[i] = np.concatenate([[0.0], qpos, qvel])
        drawn_phase = rng.uniform()  # drawn either way, so a seed gives the same episode otherwise
        self.phase[i] = drawn_phase if self.initial_phase is None else self.initial_phase
        self.step_count[i] = 0
        self.action[i] = 0.0
        self._targets[i] = aliengo.DEFAULT_POSE
        delay_steps = int(round(values["action_delay"] / aliengo.SIM_DT))
        self._delay_index[i] = _delay_index(min(delay_steps, MAX_DELAY_STEPS))
        self._obs_noise[i] = values["obs_noise"]
        self._obs_delay[i] = int(values["obs_delay"])
        self.termination_reason[i] = 0
        self._noise_rngs[i] = rng
        # a first forward pass gives the sensors at the initial state
        data = self._datas[0]
        mujoco.mj_setState(self.models[i], data, self.state[i], STATE_SPEC)
        mujoco.mj_forward(self.models[i], data)
        self.sensordata[i] = data.sensordata

    # -- step -------------------------------------------------------------------------------
    def step(self, action: np.ndarray) -> StepResult:
        """Advance every robot by one control step."""
        action = np.clip(action, -1.0, 1.0)
        previous_action = self.action.copy()
        self.action = action
        self._targets = np.roll(self._targets, 1, axis=1)
        self._targets[:, 0] = aliengo.DEFAULT_POSE + self.action_scales * action
        control = self._targets[np.arange(self.num_envs)[:, None], self._delay_index]
        self._pool.rollout(
            self.models,
            self._datas,
            self.state,
            np.ascontiguousarray(control),
            skip_checks=True,
            nstep=aliengo.DECIMATION,
            control_spec=CONTROL_SPEC,
            state=self._out_state,
            sensordata=self._out_sensor,
        )
        self.state = self._out_state[:, -1].copy()
        self.sensordata = self._out_sensor[:, -1].copy()
        self.step_count += 1
        self.phase = np.mod(self.phase + self.frequency * aliengo.CONTROL_DT, 1.0)

        q = self._quantities(previous_action)
        self.termination_reason = termination_reasons(q, self.step_count)
        with np.errstate(over="ignore", invalid="ignore"):  # a diverged robot's terms: measured again below
            reward, terms = self._rewards(q)
        overflow = ~_finite_rows(reward, terms) & ~diverged(self.termination_reason)
        self.termination_reason[overflow] = TerminationReason.NON_FINITE  # a finite state, an infinite reward
        broken = diverged(self.termination_reason)
        if broken.any():
            q, reward, terms = self._sanitize(broken, previous_action)
        terminated = self.termination_reason > TerminationReason.NONE
        self.quantities = q
        self._apply_goal_changes()
        self._refresh_observation(None)
        return StepResult(self._observation, reward, terminated, terms)

    def _rewards(self, q: StepQuantities) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The step's reward (N,) and terms; robots with a termination reason count as fallen."""
        q.fallen = self.termination_reason > TerminationReason.NONE
        return compute_rewards(q, self.scales)

    def _sanitize(
        self, rows: np.ndarray, previous_action: np.ndarray
    ) -> tuple[StepQuantities, np.ndarray, dict[str, np.ndarray]]:
        """Overwrite diverged robots' state and sensors with the reset state, in place, and measure
        the step again: fresh quantities, reward and terms.

        Everything the step reports (observation, reward, terms, info) is then read from the safe
        state of ``rows``, so nothing non-finite escapes a diverged simulation; the other robots'
        values are recomputed from unchanged arrays and stay bit-identical.
        """
        safe = np.concatenate([[0.0], aliengo.default_qpos(), np.zeros(self.nominal_model.nv)])
        self.state[rows] = safe
        self.sensordata[rows] = 0.0
        q = self._quantities(previous_action)
        reward, terms = self._rewards(q)
        return q, reward, terms

    # -- observation ------------------------------------------------------------------------
    def _refresh_observation(self, rows: np.ndarray | None) -> None:
        """Recompute the observation of ``rows`` (all robots when ``None``)."""
        if rows is None:
            q = self.quantities
        else:
            q = self._quantities(self.action)
        state = np.concatenate(
            [
                q.base_ang_vel * ANG_VEL_SCALE,
                q.projected_gravity,
                q.joint_pos - aliengo.DEFAULT_POSE,
                q.joint_vel * JOINT_VEL_SCALE,
                self.action,
            ],
            axis=1,
        )
        state = self._corrupt(state, rows)
        observation = {"state": _bounded(state), "goal": make_goals(self.command, self.gait)}
        if self.privileged_obs:
            observation["privileged"] = _bounded(self._privileged(q))
        if rows is None or self._observation is None:
            self._observation = observation
        else:
            for key, value in observation.items():
                self._observation[key][rows] = value[rows]
        self._info_quantities = q

    def _corrupt(self, state: np.ndarray, rows: np.ndarray | None) -> np.ndarray:
        """Observation noise and lag, per robot (no-ops at their defaults).

        ``rows`` are robots that were just reset: only they draw noise and their lag buffer is
        filled with the first frame; the other robots' buffers are left untouched.
        """
        targets = np.arange(self.num_envs) if rows is None else rows
        noisy = targets[self._obs_noise[targets] > 0]
        if noisy.size:
            state = state.copy()
            for i in noisy:
                state[i] += self._noise_rngs[i].uniform(-1.0, 1.0, STATE_SIZE) * STATE_NOISE * self._obs_noise[i]
        depth = int(self._obs_delay.max()) + 1
        if depth == 1:
            return state
        if self._obs_history.shape[1] < depth:
            grown = np.repeat(self._obs_history[:, :1], depth, axis=1)
            grown[:, : self._obs_history.shape[1]] = self._obs_history
            self._obs_history = grown
        if rows is None:
            self._obs_history = np.roll(self._obs_history, 1, axis=1)
            self._obs_history[:, 0] = state
        else:
            self._obs_history[rows] = state[rows, None]
        return self._obs_history[np.arange(self.num_envs), self._obs_delay]

    def _privileged(self, q: StepQuantities) -> np.ndarray:
        phase_sin, phase_cos = encode_phase(q.foot_phase)
        return np.concatenate(
            [
                q.base_lin_vel,
                q.base_height[:, None],
                q.foot_contact.astype(np.float64),
                q.foot_force / FOOT_FORCE_SCALE,
                phase_sin,
                phase_cos,
                q.desired_contact,
            ],
            axis=1,
        )

    @property
    def observation(self) -> dict[str, np.ndarray]:
        """The latest observation of every robot."""
        return self._observation

    def past_horizon(self) -> np.ndarray:
        """(N,) bool: the robots whose episode reached its own time limit (:attr:`horizon`)."""
        return self.step_count >= self.horizon

    def info(self) -> dict[str, Any]:
        """Per-robot quantities of the latest step (batched arrays), reward terms excluded."""
        q = self._info_quantities
        return {
            "command": self.command.copy(),
            "gait": self.gait.copy(),
            "base_lin_vel": q.base_lin_vel.copy(),
            "base_ang_vel": q.base_ang_vel.copy(),
            "base_height": q.base_height.copy(),
            "foot_contact": q.foot_contact.copy(),
            "foot_force": q.foot_force.copy(),
            "gait_phase": q.foot_phase.copy(),
            "desired_contact": q.desired_contact.copy(),
            "step": self.step_count.copy(),
            "termination_reason": reason_messages(self.termination_reason),
            "randomization": {key: value.copy() for key, value in self.randomization_values.items()},
        }


def _soft_joint_limits(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) joint positions (12,), rad: SOFT_LIMIT_FRACTION of each joint's range about its middle."""
    limits = model.jnt_range[1:]
    middle, half = limits.mean(axis=1), 0.5 * (limits[:, 1] - limits[:, 0])
    # thigh joints are unlimited in the model; give them a wide soft range
    half = np.where(half > 0, half, np.pi)
    return middle - SOFT_LIMIT_FRACTION * half, middle + SOFT_LIMIT_FRACTION * half


def _finite_rows(reward: np.ndarray, terms: Mapping[str, np.ndarray]) -> np.ndarray:
    """(N,) bool: robots whose reward and every reward term are finite."""
    finite = np.isfinite(reward)
    for values in terms.values():
        finite &= np.isfinite(values)
    return finite


def _bounded(values: np.ndarray) -> np.ndarray:
    return np.clip(values, -OBS_BOUND, OBS_BOUND).astype(np.float32)


def _delay_index(delay_steps: int) -> np.ndarray:
    """For each of the 4 physics steps, which stored target (0 = newest) a lag selects."""
    substeps = np.arange(aliengo.DECIMATION)
    return np.maximum(0, np.ceil((delay_steps - substeps) / aliengo.DECIMATION)).astype(np.int64)
