"""What one control step measured, for all robots: the input of rewards, terminations and observations.

:class:`StepQuantities` reads the physics state and the sensor arrays of the rollout (layouts in
:mod:`dmloco_gym.robots.aliengo`) and a :class:`GaitClock` (the goals and gait clock of the step);
every quantity is computed on first use, so a reward term switched off never triggers the
computation of what only it needs.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from dmloco_gym import gaits
from dmloco_gym.gait_targets import raibert_targets, swing_profile
from dmloco_gym.math import projected_gravity, world_to_yaw_frame, yaw_from_quat
from dmloco_gym.robots import aliengo


@dataclass(frozen=True)
class GaitClock:
    """Each robot's goal and gait clock at one control step.

    :param command: (N, 3) commanded ``(vx, vy, wz)``, m/s, m/s, rad/s.
    :param gait: (N,) commanded gait indices into :data:`~dmloco_gym.gaits.GAITS`.
    :param foot_phase: (N, 4) foot phases in [0, 1) (clock plus the gait's offsets).
    :param duty: (N,) stance fraction of the commanded gait.
    :param frequency: (N,) step frequency of the commanded gait, Hz.
    :param swing_height: (N,) apex swing height of the commanded gait, metres.
    """

    command: np.ndarray
    gait: np.ndarray
    foot_phase: np.ndarray
    duty: np.ndarray
    frequency: np.ndarray
    swing_height: np.ndarray

    @classmethod
    def at(cls, command: np.ndarray, gait: np.ndarray, clock_phase: np.ndarray) -> GaitClock:
        """The clock of robots commanded ``command`` (N, 3) and ``gait`` (N,) at global phases ``clock_phase`` (N,)."""
        return cls(
            command=command,
            gait=gait,
            foot_phase=np.mod(clock_phase[:, None] + gaits.GAIT_OFFSETS[gait], 1.0),
            duty=gaits.GAIT_DUTY[gait],
            frequency=gaits.GAIT_FREQUENCY[gait],
            swing_height=gaits.GAIT_SWING_HEIGHT[gait],
        )


class StepQuantities:
    """Physical quantities of one control step for all robots, computed on first use.

    :param state: (N, 1 + nq + nv) physics states (mjSTATE_FULLPHYSICS: time, qpos, qvel).
    :param sensordata: (N, nsensordata) sensor values, laid out as ``aliengo.SENSOR_SLICES``.
    :param action: (N, 12) the step's actions; ``previous_action`` (N, 12) the step before's.
    :param clock: the goals and gait clock of the step.
    :param soft_joint_limits: (low, high) joint positions (12,) each, rad, past which
        ``joint_limits`` penalises.
    """

    def __init__(
        self,
        state: np.ndarray,
        sensordata: np.ndarray,
        action: np.ndarray,
        previous_action: np.ndarray,
        clock: GaitClock,
        soft_joint_limits: tuple[np.ndarray, np.ndarray],
    ) -> None:
        self.num_envs = state.shape[0]
        self.state, self.sensordata = state, sensordata
        self.action, self.previous_action = action, previous_action
        self.clock = clock
        self.command = clock.command
        self.gait = clock.gait
        self.foot_phase = clock.foot_phase
        self.duty = clock.duty
        self.swing_height_max = clock.swing_height
        self.gait_frequency = clock.frequency
        self.soft_joint_limits = soft_joint_limits
        self.fallen = np.zeros(self.num_envs, dtype=bool)  # set by the simulator after termination checks
        self._slices = aliengo.SENSOR_SLICES

    def _sensor(self, name: str) -> np.ndarray:
        return self.sensordata[:, self._slices[name]]

    def _sensor_block(self, first: str, size: int) -> np.ndarray:
        """``size`` consecutive sensor values starting at sensor ``first``."""
        start = self._slices[first].start
        return self.sensordata[:, start : start + size]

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
        """Base height above the ground, m (N,)."""
        return self.qpos[:, 2]

    @cached_property
    def joint_pos(self) -> np.ndarray:
        """Joint positions, rad (N, 12)."""
        return self.qpos[:, 7:]

    @cached_property
    def joint_vel(self) -> np.ndarray:
        """Joint velocities, rad/s (N, 12)."""
        return self.qvel[:, 6:]

    @cached_property
    def torques(self) -> np.ndarray:
        """Actuator torques, N m (N, 12)."""
        return self._sensor_block(f"{aliengo.JOINT_NAMES[0]}_torque", aliengo.NUM_JOINTS)

    @cached_property
    def foot_contact_data(self) -> np.ndarray:
        """(N, 4, 4): found, world force x, y, z per foot."""
        return self._sensor_block(f"{gaits.FEET[0]}_contact", 16).reshape(-1, 4, 4)

    @cached_property
    def foot_force(self) -> np.ndarray:
        """Normal (vertical) ground force on each foot, N (N, 4)."""
        return np.abs(self.foot_contact_data[:, :, 3])

    @cached_property
    def foot_contact(self) -> np.ndarray:
        """Whether each foot presses on the ground (N, 4) bool."""
        return self.foot_force > aliengo.FOOT_CONTACT_FORCE

    @cached_property
    def foot_pos_world(self) -> np.ndarray:
        """Foot positions in the world frame, m (N, 4, 3)."""
        return self._sensor_block(f"{gaits.FEET[0]}_pos", 12).reshape(-1, 4, 3)

    @cached_property
    def foot_vel_world(self) -> np.ndarray:
        """Foot velocities in the world frame, m/s (N, 4, 3)."""
        return self._sensor_block(f"{gaits.FEET[0]}_vel", 12).reshape(-1, 4, 3)

    @cached_property
    def foot_pos_heading(self) -> np.ndarray:
        """Foot positions relative to the base, in the heading (yaw-only) frame (N, 4, 3)."""
        relative = self.foot_pos_world - self.qpos[:, None, :3]
        return world_to_yaw_frame(yaw_from_quat(self.qpos[:, 3:7]), relative)

    @cached_property
    def ground_contacts(self) -> np.ndarray:
        """(N, len(FALL_BODIES)) bool: trunk, hips, thighs touching the ground."""
        return self._sensor_block(f"{aliengo.FALL_BODIES[0]}_ground", len(aliengo.FALL_BODIES)) > 0.5

    @cached_property
    def calf_contacts(self) -> np.ndarray:
        """(N, len(COLLISION_BODIES)) bool: calves touching the ground."""
        return self._sensor_block(f"{aliengo.COLLISION_BODIES[0]}_ground", len(aliengo.COLLISION_BODIES)) > 0.5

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
        """Foot-centre height targets, m (N, 4): the swing profile above a foot standing on the ground."""
        return swing_profile(self.foot_phase, self.duty[:, None], self.swing_height_max[:, None]) + aliengo.FOOT_RADIUS
