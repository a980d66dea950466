"""The contact-phase gait measure tells the four gaits apart; tracking errors are right."""

import numpy as np
import pytest

from dmloco_gym.gaits import GAITS
from dmloco_gym.metrics import WINDOW, contact_schedule, gait_accuracy, recognise_gait, tracking_errors


@pytest.mark.parametrize("gait", GAITS)
def test_recorded_contact_sequences_are_recognised(gait):
    rng = np.random.default_rng(GAITS.index(gait))
    for phase in rng.uniform(size=5):
        contacts = contact_schedule(gait, 300, phase=phase)
        flipped = contacts ^ (rng.uniform(size=contacts.shape) < 0.08)  # sensor noise
        for sequence in (contacts, flipped):
            accuracies = [float(gait_accuracy(sequence, GAITS.index(other))) for other in GAITS]
            assert accuracies[GAITS.index(gait)] > 0.9
            assert max(a for g, a in zip(GAITS, accuracies) if g != gait) < 0.1


def test_standing_or_a_dragged_foot_follows_no_gait():
    assert gait_accuracy(np.ones((100, 4), dtype=bool), GAITS.index("pronk")) == 0.0
    trot = contact_schedule("trot", 100)
    trot[:, 2] = True  # RL never lifts
    assert (recognise_gait(trot) == -1).all()


def test_gait_accuracy_batched_and_per_step_commands():
    contacts = np.stack([contact_schedule("trot", 120), contact_schedule("pace", 120)], axis=1)
    gait = np.tile([GAITS.index("trot"), GAITS.index("trot")], (120, 1))
    np.testing.assert_allclose(gait_accuracy(contacts, gait), [1.0, 0.0])
    with pytest.raises(ValueError, match=f"at least {WINDOW} steps"):
        recognise_gait(np.ones((WINDOW - 1, 4)))


def test_tracking_errors():
    planar, yaw = tracking_errors(
        np.array([[1.0, 0.5, 0.0]]), np.array([[0.0, 0.0, 0.2]]), np.array([[0.5, 0.0, -0.1]])
    )
    np.testing.assert_allclose(planar, [0.5])
    np.testing.assert_allclose(yaw, [0.09])
