"""Leg kinematics of the Aliengo."""

import numpy as np

from dmloco_gym.robots.kinematics import leg_fk, leg_ik


def test_leg_ik_inverts_fk():
    rng = np.random.default_rng(0)
    from dmloco_gym.robots.aliengo import DEFAULT_POSE

    joints = DEFAULT_POSE.reshape(4, 3) + rng.uniform(-0.3, 0.3, (64, 4, 3))
    np.testing.assert_allclose(leg_ik(leg_fk(joints)), joints, atol=1e-9)
