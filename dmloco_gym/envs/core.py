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
from functools import cached_property
from typing import Any

import mujoco
import numpy as np
from mujoco import rollout

from dmloco_gym import gaits
from dmloco_gym.math import projected_gravity, world_to_yaw_frame, yaw_from_quat
from dmloco_gym.randomization import MAX_DELAY_STEPS, DomainRandomization, apply_to_model
from dmloco_gym.rewards import compute_rewards, resolve_scales
from dmloco_gym.robots import aliengo
from dmloco_gym.robots.kinematics import NOMINAL_FOOT_XY
from dmloco_gym.tasks import EpisodeGoals, Task

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS
"""Physics state layout: time, qpos (19), qvel (18)."""
CONTROL_SPEC = int(mujoco.mjtState.mjSTATE_CTRL)

# Observation scales (legged_gym / the authors' code).
ANG_VEL_SCALE: float = 0.25
JOINT_VEL_SCALE: float = 0.05

STATE_SIZE: int = 3 + 3 + 12 + 12 + 12
"""``state``: base angular velocity x0.25 (3), projected gravity (3), joint position - default
(12), joint velocity x0.05 (12), last action (12)."""
PRIVILEGED_SLICES: dict[str, slice] = {
    "base_lin_vel": slice(0, 3),
    "base_height": slice(3, 4),
    "foot_contact": slice(4, 8),
    "foot_force": slice(8, 12),
    "phase_sin": slice(12, 16),
    "phase_cos": slice(16, 20),
    "desired_contact": slice(20, 24),
}
"""Where each quantity sits in the ``privileged`` observation."""
PRIVILEGED_SIZE: int = 24
"""``privileged``: base linear velocity in the base frame (3, m/s), base height (1, m), foot
contacts (4, 0/1), foot normal forces / 100 N (4), sin and cos of the foot phases (8), desired
contacts (4)."""

# Uniform observation noise at obs_noise = 1 (on the scaled state, legged_gym's levels).
STATE_NOISE: np.ndarray = np.concatenate(
    [
        np.full(3, 0.2 * ANG_VEL_SCALE),
        np.full(3, 0.05),
        np.full(12, 0.01),
        np.full(12, 1.5 * JOINT_VEL_SCALE),
        np.zeros(12),
    ]
)

OBS_BOUND: float = 100.0
"""``state`` and ``privileged`` entries are clipped to +-OBS_BOUND (reached only in a crash)."""

FALL_TILT: float = 1.0
"""A fall: trunk tilted more than this many radians from upright."""
FALL_HEIGHT: float = 0.2
"""A fall: base lower than this many metres."""
MAX_JOINT_SPEED: float = 100.0
"""A joint faster than this (rad/s) means the simulation diverged."""
FOOT_CONTACT_FORCE: float = 1.0
"""A foot is in contact when its normal force exceeds this many newtons."""

TERMINATION_REASONS: tuple[str, ...] = (
    "",
    "fall: trunk, hip or thigh touched the ground",
    "fall: trunk tilted past 1.0 rad",
    "fall: base below 0.2 m",
    "diverged: non-finite simulation state",
    "diverged: MuJoCo reset an unstable simulation",
)
"""``info["termination_reason"]`` values; the empty string means none."""
_REASON_ARRAY = np.array(TERMINATION_REASONS, dtype=object)


@dataclass(frozen=True)
class ActionConfig:
    """How an action becomes PD joint targets.

    ``target = DEFAULT_POSE + action_scale * action``, with the hip abduction joints' scale
    multiplied by ``hip_scale``. Actions are clipped to ``[-1, 1]``.
    """

    action_scale: float = 1.0
    hip_scale: float = 0.5

    def scales(self) -> np.ndarray:
        per_leg = np.array([self.hip_scale, 1.0, 1.0]) * self.action_scale
        return np.tile(per_leg, 4)


class StepQuantities:
    """Physical quantities of one control step for all robots, computed on first use.

    Reward terms, terminations, observations and info read these; a term that is switched off
    never triggers the computation of what only it needs.
    """

    def __init__(
        self,
        batch: AliengoBatch,
        state: np.ndarray,
        sensordata: np.ndarray,
        action: np.ndarray,
        previous_action: np.ndarray,
    ) -> None:
        self.num_envs = state.shape[0]
        self.state, self.sensordata = state, sensordata
        self.action, self.previous_action = action, previous_action
        self.command = batch.command
        self.gait = batch.gait
        self.foot_phase = batch.foot_phase()
        self.duty = batch.duty
        self.swing_height_max = batch.swing_height
        self.gait_frequency = batch.frequency
        self.soft_joint_limits = batch.soft_joint_limits
        self.fallen = np.zeros(self.num_envs, dtype=bool)  # set by the batch after termination checks
        self._slices = aliengo.SENSOR_SLICES

    def _sensor(self, name: str) -> np.ndarray:
        return self.sensordata[:, self._slices[name]]

    @cached_property
    def qpos(self) -> np.ndarray:
        return self.state[:, 1 : 1 + 19]

    @cached_property
    def qvel(self) -> np.ndarray:
        return self.state[:, 20 : 20 + 18]

    @cached_property
    def base_lin_vel(self) -> np.ndarray:
        """Base linear velocity in the base frame, m/s (N, 3)."""
        return self._sensor("base_linvel")

    @cached_property
    def base_ang_vel(self) -> np.ndarray:
        """Base angular velocity in the base frame, rad/s (N, 3)."""
        return self._sensor("base_gyro")

    @cached_property
    def projected_gravity(self) -> np.ndarray:
        """Unit gravity direction in the base frame (N, 3); (0, 0, -1) when level."""
        return projected_gravity(self.qpos[:, 3:7])

    @cached_property
    def base_height(self) -> np.ndarray:
        return self.qpos[:, 2]

    @cached_property
    def joint_pos(self) -> np.ndarray:
        return self.qpos[:, 7:]

    @cached_property
    def joint_vel(self) -> np.ndarray:
        return self.qvel[:, 6:]

    @cached_property
    def torques(self) -> np.ndarray:
        start = self._slices[f"{aliengo.JOINT_NAMES[0]}_torque"].start
        return self.sensordata[:, start : start + aliengo.NUM_JOINTS]

    @cached_property
    def foot_contact_data(self) -> np.ndarray:
        """(N, 4, 4): found, world force x, y, z per foot."""
        start = self._slices[f"{gaits.FEET[0]}_contact"].start
        return self.sensordata[:, start : start + 16].reshape(-1, 4, 4)

    @cached_property
    def foot_force(self) -> np.ndarray:
        """Normal (vertical) ground force on each foot, N (N, 4)."""
        return np.abs(self.foot_contact_data[:, :, 3])

    @cached_property
    def foot_contact(self) -> np.ndarray:
        """Whether each foot presses on the ground (N, 4) bool."""
        return self.foot_force > FOOT_CONTACT_FORCE

    @cached_property
    def foot_pos_world(self) -> np.ndarray:
        start = self._slices[f"{gaits.FEET[0]}_pos"].start
        return self.sensordata[:, start : start + 12].reshape(-1, 4, 3)

    @cached_property
    def foot_vel_world(self) -> np.ndarray:
        start = self._slices[f"{gaits.FEET[0]}_vel"].start
        return self.sensordata[:, start : start + 12].reshape(-1, 4, 3)

    @cached_property
    def foot_pos_heading(self) -> np.ndarray:
        """Foot positions relative to the base, in the heading (yaw-only) frame (N, 4, 3)."""
        relative = self.foot_pos_world - self.qpos[:, None, :3]
        return world_to_yaw_frame(yaw_from_quat(self.qpos[:, 3:7]), relative)

    @cached_property
    def ground_contacts(self) -> np.ndarray:
        """(N, len(FALL_BODIES)) bool: trunk, hips, thighs touching the ground."""
        start = self._slices[f"{aliengo.FALL_BODIES[0]}_ground"].start
        return self.sensordata[:, start : start + len(aliengo.FALL_BODIES)] > 0.5

    @cached_property
    def calf_contacts(self) -> np.ndarray:
        start = self._slices[f"{aliengo.COLLISION_BODIES[0]}_ground"].start
        return self.sensordata[:, start : start + len(aliengo.COLLISION_BODIES)] > 0.5

    @cached_property
    def desired_contact(self) -> np.ndarray:
        """The gait's smoothed stance indicator per foot (N, 4) in [0, 1]."""
        return gaits.desired_contact(self.foot_phase, self.duty[:, None])

    @cached_property
    def raibert_targets(self) -> np.ndarray:
        """Raibert-heuristic planar foot targets in the heading frame (N, 4, 2)."""
        return raibert_targets(self.command, self.foot_phase, self.gait_frequency)

    @cached_property
    def swing_height_targets(self) -> np.ndarray:
        """Foot height profile: a half sine over the swing, up to the gait's swing height (N, 4)."""
        return swing_profile(self.foot_phase, self.duty[:, None], self.swing_height_max[:, None]) + FOOT_RADIUS


FOOT_RADIUS: float = 0.0265
"""Radius of the foot spheres, metres: the height of a foot centre standing on the ground."""


def swing_profile(foot_phase: np.ndarray, duty: np.ndarray, height: np.ndarray) -> np.ndarray:
    """Swing height above the ground: 0 in stance, a half sine of ``height`` over the swing."""
    phase = np.mod(foot_phase, 1.0)
    progress = np.clip((phase - duty) / (1.0 - duty), 0.0, 1.0)
    return np.where(phase >= duty, height * np.sin(np.pi * progress), 0.0)


def raibert_targets(command: np.ndarray, foot_phase: np.ndarray, frequency: np.ndarray) -> np.ndarray:
    """Planar foot targets (N, 4, 2): nominal stance shifted along the commanded foot velocity.

    ``offset = (|1 - 2 phase| - 0.5) * v_foot / (2 f)``: half a stride ahead at touch-down, half
    behind at lift-off (Walk-These-Ways), where ``v_foot = v_xy + wz x r_nominal``.
    """
    shift = (np.abs(1.0 - 2.0 * np.mod(foot_phase, 1.0)) - 0.5) * (0.5 / frequency[:, None])
    vx = command[:, None, 0] - command[:, None, 2] * NOMINAL_FOOT_XY[None, :, 1]
    vy = command[:, None, 1] + command[:, None, 2] * NOMINAL_FOOT_XY[None, :, 0]
    targets = np.broadcast_to(NOMINAL_FOOT_XY, (command.shape[0], 4, 2)).copy()
    targets[:, :, 0] += shift * vx
    targets[:, :, 1] += shift * vy
    return targets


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
    :param task: draws each episode's goals.
    :param reward: reward preset, ``"tracking"`` (the paper's finetuning reward) or ``"gait"``.
    :param reward_scales: overrides of the preset's scales; 0 removes a term.
    :param randomization: per-episode ranges, or ``None`` for the nominal robot.
    :param kp: nominal PD stiffness.
    :param kd: nominal PD damping.
    :param action: action-to-target mapping.
    :param privileged_obs: add the ``privileged`` key to observations.
    :param num_threads: rollout threads; 0 steps on the calling thread.
    :param initial_phase: gait clock phase at reset, in [0, 1); ``None`` draws it U(0, 1).
    """

    def __init__(
        self,
        num_envs: int,
        task: Task,
        reward: str = "tracking",
        reward_scales: Mapping[str, float] | None = None,
        randomization: DomainRandomization | None = None,
        kp: float = aliengo.KP,
        kd: float = aliengo.KD,
        action: ActionConfig = ActionConfig(),
        privileged_obs: bool = False,
        num_threads: int = 0,
        initial_phase: float | None = 0.0,
    ) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs={num_envs} must be at least 1")
        if initial_phase is not None and not (np.isfinite(initial_phase) and 0.0 <= initial_phase < 1.0):
            raise ValueError(f"initial_phase={initial_phase} must be in [0, 1) or None (random)")
        self.initial_phase = initial_phase
        for name, gain in (("kp", kp), ("kd", kd)):
            if not (np.isfinite(gain) and gain >= 0):
                raise ValueError(f"{name}={gain} must be a finite, non-negative gain")
        self.num_envs = num_envs
        self.task = task
        self.scales = resolve_scales(reward, reward_scales)
        self.randomization = randomization or DomainRandomization.nominal()
        self.kp, self.kd = kp, kd
        self.action_scales = action.scales()
        self.privileged_obs = privileged_obs

        self.nominal_model = aliengo.build_model(visual=False)
        self.models = [aliengo.build_model(visual=False) for _ in range(num_envs)]
        self._pool = rollout.Rollout(nthread=num_threads)
        self._datas = [mujoco.MjData(self.nominal_model) for _ in range(max(num_threads, 1))]
        nstate = mujoco.mj_stateSize(self.nominal_model, STATE_SPEC)
        self.state = np.zeros((num_envs, nstate))
        self.sensordata = np.zeros((num_envs, self.nominal_model.nsensordata))
        self._out_state = np.zeros((num_envs, aliengo.DECIMATION, nstate))
        self._out_sensor = np.zeros((num_envs, aliengo.DECIMATION, self.nominal_model.nsensordata))
        limits = self.nominal_model.jnt_range[1:]
        middle, half = limits.mean(axis=1), 0.5 * (limits[:, 1] - limits[:, 0])
        # thigh joints are unlimited in the model; give them a wide soft range
        half = np.where(half > 0, half, np.pi)
        self.soft_joint_limits = (middle - 0.9 * half, middle + 0.9 * half)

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
        self.randomization_values: dict[str, np.ndarray] = {
            key: np.zeros((n, 3) if key == "com_offset" else n) for key in self.randomization.as_dict()
        }
        self.termination_reason = np.zeros(n, dtype=np.int64)
        self._gait_tables()
        self.quantities: StepQuantities | None = None
        self._observation: dict[str, np.ndarray] | None = None

    def _gait_tables(self) -> None:
        table = [gaits.GAIT_TABLE[name] for name in gaits.GAITS]
        self._offsets = np.array([g.offsets for g in table])
        self._frequency = np.array([g.frequency for g in table])
        self._duty = np.array([g.duty for g in table])
        self._swing = np.array([g.swing_height for g in table])

    # -- gait clock -------------------------------------------------------------------------
    @property
    def frequency(self) -> np.ndarray:
        return self._frequency[self.gait]

    @property
    def duty(self) -> np.ndarray:
        return self._duty[self.gait]

    @property
    def swing_height(self) -> np.ndarray:
        return self._swing[self.gait]

    def foot_phase(self) -> np.ndarray:
        """Phase of each foot in [0, 1) (N, 4): the gait clock plus the gait's offsets."""
        return np.mod(self.phase[:, None] + self._offsets[self.gait], 1.0)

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

        :param options: reset options for all of them, or one mapping per robot.
        """
        per_robot = options if isinstance(options, (list, tuple)) else [options] * len(indices)
        for i, rng, robot_options in zip(indices, rngs, per_robot):
            self._reset_one(int(i), rng, dict(robot_options or {}))
        self._refresh_observation(np.asarray(indices, dtype=np.int64))

    def _reset_one(self, i: int, rng: np.random.Generator, options: dict[str, Any]) -> None:
        values = self.randomization.sample(rng)
        apply_to_model(self.models[i], self.nominal_model, values, self.kp, self.kd)
        for key, value in values.items():
            self.randomization_values[key][i] = value
        goals: EpisodeGoals = self.task.sample(rng, options)
        self.set_goal(i, goals.command, goals.gait)
        self._pending[i] = list(goals.changes)
        self._next_change[i] = goals.changes[0].step if goals.changes else np.iinfo(np.int64).max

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

        q = StepQuantities(self, self.state, self.sensordata, action, previous_action)
        self.termination_reason = self._termination_reasons(q)
        terminated = self.termination_reason > 0
        q.fallen = terminated
        diverged = self.termination_reason >= 4
        if diverged.any():
            self._sanitize(q, diverged)
        reward, terms = compute_rewards(q, self.scales)
        self.quantities = q
        self._apply_goal_changes()
        self._refresh_observation(None)
        return StepResult(self._observation, reward, terminated, terms)

    def _termination_reasons(self, q: StepQuantities) -> np.ndarray:
        reasons = np.zeros(self.num_envs, dtype=np.int64)
        expected_time = self.step_count * aliengo.CONTROL_DT
        finite = np.isfinite(self.state).all(axis=1) & np.isfinite(self.sensordata).all(axis=1)
        unstable = (np.abs(self.state[:, 0] - expected_time) > 1e-6) | (
            np.abs(np.nan_to_num(q.joint_vel, nan=0.0)).max(axis=1) > MAX_JOINT_SPEED
        )
        with np.errstate(invalid="ignore"):
            reasons[q.base_height < FALL_HEIGHT] = 3
            reasons[q.projected_gravity[:, 2] > -np.cos(FALL_TILT)] = 2
            reasons[q.ground_contacts.any(axis=1)] = 1
        reasons[unstable] = 5
        reasons[~finite] = 4
        return reasons

    def _sanitize(self, q: StepQuantities, rows: np.ndarray) -> None:
        """Replace a diverged robot's numbers by its reset state so nothing non-finite escapes."""
        safe = np.concatenate([[0.0], aliengo.default_qpos(), np.zeros(self.nominal_model.nv)])
        self.state[rows] = safe
        self.sensordata[rows] = 0.0
        q.__init__(self, self.state, self.sensordata, q.action, q.previous_action)
        q.fallen = self.termination_reason > 0

    # -- observation ------------------------------------------------------------------------
    def _refresh_observation(self, rows: np.ndarray | None) -> None:
        """Recompute the observation of ``rows`` (all robots when ``None``)."""
        if rows is None:
            q = self.quantities
        else:
            q = StepQuantities(self, self.state, self.sensordata, self.action, self.action)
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
        goal = np.zeros((self.num_envs, gaits.GOAL_SIZE))
        goal[:, :3] = self.command
        goal[np.arange(self.num_envs), 3 + self.gait] = 1.0
        observation = {"state": _bounded(state), "goal": goal.astype(np.float32)}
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
        angle = 2 * np.pi * q.foot_phase
        return np.concatenate(
            [
                q.base_lin_vel,
                q.base_height[:, None],
                q.foot_contact.astype(np.float64),
                q.foot_force / 100.0,
                np.sin(angle),
                np.cos(angle),
                q.desired_contact,
            ],
            axis=1,
        )

    @property
    def observation(self) -> dict[str, np.ndarray]:
        """The latest observation of every robot."""
        return self._observation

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
            "termination_reason": _REASON_ARRAY[self.termination_reason],
            "randomization": {key: value.copy() for key, value in self.randomization_values.items()},
        }


def _bounded(values: np.ndarray) -> np.ndarray:
    return np.clip(values, -OBS_BOUND, OBS_BOUND).astype(np.float32)


def _delay_index(delay_steps: int) -> np.ndarray:
    """For each of the 4 physics steps, which stored target (0 = newest) a lag selects."""
    substeps = np.arange(aliengo.DECIMATION)
    return np.maximum(0, np.ceil((delay_steps - substeps) / aliengo.DECIMATION)).astype(np.int64)
