"""Gait experts: the residual's composition with the reference controller."""

import numpy as np

from dmloco_algos.experts.residual import compose_action


def test_compose_action_bounds_the_residual():
    reference = np.array([[0.9, -0.2]])
    np.testing.assert_allclose(compose_action(reference, np.array([[1.0, 5.0]]), 0.5), [[1.0, 0.3]])
