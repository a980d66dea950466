"""A reference gait controller: foot trajectories from the gait clock through leg inverse kinematics.

For every foot, the gait clock gives a phase. In stance the foot sweeps backwards under its
hip at the commanded foot velocity; in swing it lifts along a half sine and is placed ahead by
the Raibert heuristic (plus a feedback term on the measured base velocity). Attitude feedback
lowers or raises feet to keep the trunk level. Leg inverse kinematics turns foot positions into
joint targets, which are expressed as env actions.

It needs the env's privileged observation (gait clock, base velocity), so make its env with
``privileged_obs=True``. It is the demo's controller, the baseline of the evaluation harness,
and the trajectory generator under the learned residual of the gait experts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dmloco_gym import gaits
from dmloco_gym.envs.config import ActionConfig
from dmloco_gym.envs.observation import ANG_VEL_SCALE, decode_phase
from dmloco_gym.envs.observation import PRIVILEGED_SLICES as P
from dmloco_gym.envs.observation import STATE_SLICES as S
from dmloco_gym.gait_targets import nominal_foot_velocity, stance_progress, swing_profile, swing_progress
from dmloco_gym.robots import aliengo
from dmloco_gym.robots.kinematics import NOMINAL_FOOT_XY, leg_ik, leg_jacobian


@dataclass
class ReferenceController:
    """Clock-driven foot trajectories + Raibert placement + leg IK, for N robots at once.

    :param stance_depth: foot depth below the hips that is commanded in stance, metres (deeper
        than the trunk actually sits: the soft PD gains sag under the robot's weight).
    :param velocity_gain: Raibert feedback on the planar base-velocity error, seconds.
    :param stride_gain: commanded stride over the ideal no-slip stride (makes up for slip and
        the soft PD's lag).
    :param attitude_gain: metres of foot height per unit of projected-gravity tilt.
    :param attitude_damping: metres of foot height per (rad/s x m) of roll/pitch rate.
    :param push_depth: extra stance depth at mid-stance for the flight gaits (bound, pronk).
    :param kp: the PD stiffness the env uses: stance legs get a feed-forward target offset
        ``J^T f / kp`` that carries the robot's weight.
    :param action: must match the env's action mapping.
    """

    stance_depth: float = 0.34
    velocity_gain: float = 0.1
    stride_gain: float = 1.0
    attitude_gain: float = 3.0
    attitude_damping: float = 0.05
    push_depth: float = 0.0
    kp: float = aliengo.KP
    action: ActionConfig = ActionConfig()
    privileged_obs: bool = True
    history_length: int = 0

    def __post_init__(self) -> None:
        self._flight = np.array([name in ("bound", "pronk") for name in gaits.GAITS])
        self._scales = self.action.scales()
        model = aliengo.build_model(visual=False)
        self._weight = float(model.body_subtreemass[model.body(aliengo.BASE_BODY).id] * 9.81)

    def __call__(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """Actions (N, 12) for a batch of observations with ``state``, ``goal``, ``privileged``."""
        feet, load = self._plan(observation)
        joints = leg_ik(feet)
        # weight compensation: the joint torque that presses a stance foot down with `load` N
        torque = np.einsum(
            "nfji,nfj->nfi", leg_jacobian(joints), np.stack([np.zeros_like(load), np.zeros_like(load), -load], axis=-1)
        )
        targets = (joints + torque / self.kp).reshape(-1, aliengo.NUM_JOINTS)
        return np.clip((targets - aliengo.DEFAULT_POSE) / self._scales, -1.0, 1.0)

    def _plan(self, observation: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Foot targets (N, 4, 3) and the vertical load each foot should carry (N, 4), N."""
        state, goal, privileged = (
            np.atleast_2d(observation[k]).astype(np.float64) for k in ("state", "goal", "privileged")
        )
        command, gait = gaits.split_goal(goal)
        duty, frequency = gaits.GAIT_DUTY[gait][:, None], gaits.GAIT_FREQUENCY[gait][:, None]
        phase = decode_phase(privileged[:, P["phase_sin"]], privileged[:, P["phase_cos"]])
        base_vel = privileged[:, P["base_lin_vel"]]
        gravity = state[:, S["projected_gravity"]]

        nominal = np.zeros((len(state), 4, 3))
        nominal[:, :, :2] = NOMINAL_FOOT_XY
        # the stride sweeps the commanded foot velocity (v_xy + wz x r) over the stance time
        stance_time = duty / frequency
        stride = self.stride_gain * nominal_foot_velocity(command) * stance_time[..., None]
        feedback = self.velocity_gain * (base_vel[:, None, :2] - command[:, None, :2])

        in_stance = phase < duty
        stance = stance_progress(phase, duty)
        swing = swing_progress(phase, duty)
        # stance: from +stride/2 to -stride/2; swing: back to +stride/2 (+ feedback), smoothly
        stance_offset = (0.5 - stance)[..., None] * stride
        blend = (0.5 - 0.5 * np.cos(np.pi * swing))[..., None]
        swing_offset = (blend - 0.5) * stride + blend * feedback
        offset = np.where(in_stance[..., None], stance_offset, swing_offset)

        height = swing_profile(phase, duty, gaits.GAIT_SWING_HEIGHT[gait][:, None])
        push = self.push_depth * self._flight[gait][:, None] * np.sin(np.pi * stance) * in_stance
        # level the trunk (PD on roll and pitch): extend the legs on the side that drops
        rate = state[:, S["base_ang_vel"]] / ANG_VEL_SCALE
        tilt = -(gravity[:, None, 0] * nominal[:, :, 0] + gravity[:, None, 1] * nominal[:, :, 1])
        tilt_rate = rate[:, None, 1] * nominal[:, :, 0] - rate[:, None, 0] * nominal[:, :, 1]
        correction = (self.attitude_damping * tilt_rate - self.attitude_gain * tilt) * in_stance
        depth = self.stance_depth + push - height + correction

        targets = nominal.copy()
        targets[:, :, :2] += offset
        targets[:, :, 2] = -depth
        # stance feet share the weight so that its cycle average equals m g
        load = self._weight / (4 * duty) * gaits.desired_contact(phase, duty)
        return targets, load

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Stateless: nothing to reset."""


def reference_controller() -> ReferenceController:
    """The reference controller with default gains (what ``dmloco demo`` runs)."""
    return ReferenceController()
