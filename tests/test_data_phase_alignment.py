"""Phase-aligned expert labels: they follow a driver stepping to another clock than the env's."""

import gymnasium as gym
import numpy as np

from dmloco_algos.data.phase_alignment import PhaseAlignedExpert
from dmloco_algos.experts.reference import ReferenceController
from dmloco_gym.envs.observation import PRIVILEGED_SLICES as P
from dmloco_gym.gaits import desired_contact


class _ShiftedClockDriver:
    """The reference controller stepping to the env's gait clock shifted by ``shift`` cycles."""

    privileged_obs = True
    history_length = 0

    def __init__(self, shift):
        self.shift, self.controller = shift, ReferenceController()

    def __call__(self, observation):
        privileged = observation["privileged"].copy()
        sin, cos = privileged[:, P["phase_sin"]], privileged[:, P["phase_cos"]]
        foot_phase = np.mod(np.arctan2(sin, cos) / (2 * np.pi) + self.shift, 1.0)
        privileged[:, P["phase_sin"]], privileged[:, P["phase_cos"]] = (
            np.sin(2 * np.pi * foot_phase),
            np.cos(2 * np.pi * foot_phase),
        )
        privileged[:, P["desired_contact"]] = desired_contact(foot_phase)
        return self.controller({**observation, "privileged": privileged})

    def reset(self, mask=None):
        pass


def test_phase_aligned_labels_follow_a_driver_that_steps_to_another_clock():
    env = gym.make_vec("DMLoco-Trot-v0", num_envs=4, vectorization_mode="vector_entry_point", privileged_obs=True)
    observation, info = env.reset(seed=0)
    driver, expert = _ShiftedClockDriver(0.2), ReferenceController()
    labeller = PhaseAlignedExpert(expert)
    labeller.reset()
    aligned, on_env_clock = [], []
    for step in range(40):
        action = driver(observation)
        label = labeller.label(observation, action)
        if step >= 20:  # the estimate moves at most 0.03 cycles per step: 0.2 takes 7 steps
            aligned.append(np.mean((label - action) ** 2))
            on_env_clock.append(np.mean((expert(observation) - action) ** 2))
        observation, _, _, _, info = env.step(action)
    assert np.mean(aligned) < 0.05 * np.mean(on_env_clock)
    lead = np.mod(labeller.phase - info["gait_phase"][:, 0] + 0.5, 1.0) - 0.5  # estimate minus env clock
    np.testing.assert_allclose(lead, 0.2 - 0.06, atol=0.02)  # labelled at the frame before the last step
    labeller.reset(np.array([True, False, False, False]))  # robot 0 restarts from the env's clock
    labeller.label(observation, driver(observation))
    lead = np.mod(labeller.phase - info["gait_phase"][:, 0] + 0.5, 1.0) - 0.5
    assert abs(lead[0]) <= 0.03 + 1e-6 and np.all(np.abs(lead[1:] - 0.2) < 0.02)
