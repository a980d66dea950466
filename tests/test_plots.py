"""Gait diagrams: the contact plot and the policy rollout that feeds it (tiny budgets)."""

import numpy as np

from dmloco_algos.registry import load_policy
from dmloco_gym.plots import plot_contact_diagram, plot_policy_gait


def test_contact_diagram_is_written_as_png(tmp_path):
    contacts = np.zeros((20, 4), dtype=bool)
    contacts[::2] = True
    path = plot_contact_diagram(contacts, tmp_path / "sub" / "gait.png", commanded=contacts)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_policy_gait_rolls_out_the_policy_and_draws_it(tmp_path):
    calls = []
    reference = load_policy("reference")

    def policy(observation):
        calls.append(observation["state"].shape)
        return reference(observation)

    path = plot_policy_gait(policy, "bound", tmp_path / "bound.png", seconds=0.2)
    assert path.is_file() and path.stat().st_size > 0
    assert len(calls) == 10 and all(shape[0] == 1 for shape in calls)
