"""The evaluation harness: metric rules, the protocols, any callable as a policy (tiny budgets)."""

import numpy as np
import pytest

from dmloco_algos.registry import load_policy
from dmloco_gym.evaluation import (
    EvaluationGoals,
    Rollouts,
    episode_metrics,
    evaluate_language,
    evaluate_transition,
    evaluate_velocity,
    fall_times,
)
from dmloco_gym.gaits import GAITS, make_goal
from dmloco_gym.metrics import contact_schedule
from dmloco_gym.policies import as_batch_policy

KEYS = {"success_rate", "tracking_mse", "yaw_mse", "gait_accuracy", "episodes"}


def _records(contacts, fall_at=None, speed_error=0.1):
    steps, n = contacts.shape[0], 1
    alive = np.ones((steps, n), dtype=bool)
    if fall_at is not None:
        alive[fall_at:] = False
    command = np.zeros((steps, n, 3))
    velocity = np.zeros((steps, n, 3))
    velocity[..., 0] = speed_error
    return Rollouts(
        contacts[:, None],
        velocity,
        np.zeros((steps, n, 3)),
        command,
        np.zeros((steps, n), dtype=int),
        alive,
        np.array([fall_at is not None]),
        np.array([""], dtype=object),
    )


def test_episode_metrics_success_rules():
    trot = contact_schedule("trot", 500)
    ok = episode_metrics(_records(trot))
    assert ok["success"][0] and ok["gait_accuracy"][0] == 1.0
    assert ok["tracking_mse"][0] == pytest.approx(0.01)
    fell = episode_metrics(_records(trot, fall_at=300))
    assert not fell["success"][0]
    wrong_gait = episode_metrics(_records(contact_schedule("pace", 500)))
    assert not wrong_gait["success"][0] and wrong_gait["gait_accuracy"][0] == 0.0


def test_fall_times_count_the_steps_before_the_fall():
    trot = contact_schedule("trot", 500)
    assert fall_times(_records(trot, fall_at=24)).tolist() == pytest.approx([0.5])  # fell on the 25th step
    assert fall_times(_records(trot)).size == 0


def test_velocity_protocol_shape_and_reproducibility():
    first = evaluate_velocity(load_policy("reference"), gaits=["trot", "pronk"], episodes=2, seed=4)
    again = evaluate_velocity(load_policy("reference"), gaits=["trot", "pronk"], episodes=2, seed=4)
    assert set(first["per_gait"]) == {"trot", "pronk"}
    for metrics in list(first["per_gait"].values()) + [first["total"]]:
        assert KEYS <= set(metrics)
    assert first["total"]["episodes"] == 4
    assert first == again


def test_transition_protocol_runs():
    result = evaluate_transition(load_policy("reference"), pairs=[("trot", "bound")], speeds=[0.5], episodes=2)
    assert set(result["per_transition"]) == {"trot->bound@0.5"} and KEYS <= set(result["total"])


def test_transition_protocol_records_falls_and_fall_times():
    standing = as_batch_policy(lambda obs: np.zeros((len(obs["state"]), 12)))
    crouching = as_batch_policy(lambda obs: np.full((len(obs["state"]), 12), -1.0))
    for policy in (standing, crouching):
        result = evaluate_transition(policy, pairs=[("trot", "bound")], speeds=[0.5], episodes=2, switch_time=0.5)
        entry = result["per_transition"]["trot->bound@0.5"]
        assert result["switch_time_s"] == 0.5
        assert sum(entry["falls"].values()) == len(entry["fall_times_s"])
        assert all(0.0 < t <= 10.0 for t in entry["fall_times_s"])
    assert len(entry["fall_times_s"]) == 2  # every crouching robot falls, each with its time


def test_plain_callable_policy():
    policy = as_batch_policy(lambda obs: np.zeros((len(obs["state"]), 12)))
    assert policy.history_length == 0 and not policy.privileged_obs
    result = evaluate_velocity(policy, gaits=["trot"], episodes=1)
    assert result["per_gait"]["trot"]["gait_accuracy"] == 0.0  # standing follows no gait


def test_evaluation_goals_rows_keep_commands_and_shown_goals_together():
    goals = EvaluationGoals(np.arange(12.0).reshape(4, 3), np.arange(4), np.eye(4, 7, dtype=np.float32))
    part = goals.rows(1, 3)
    np.testing.assert_array_equal(part.commands, [[3, 4, 5], [6, 7, 8]])
    np.testing.assert_array_equal(part.gaits, [1, 2])
    assert part.shown.shape == (2, 7) and EvaluationGoals(goals.commands, goals.gaits).rows(0, 2).shown is None


class _Instruction:
    def __init__(self, text: str, gait: str) -> None:
        self.text, self.gait, self.vx, self.vy, self.wz = text, gait, 0.3, 0.0, 0.0


class _ConstantEncoder:
    """Decodes every text to pace: the decoded gait accuracy counts how often that is right."""

    def interpret(self, text: str):
        raise NotImplementedError

    def encode(self, texts):
        return np.stack([make_goal(0.3, 0.0, 0.0, "pace") for _ in texts])


def test_language_protocol_scores_the_decoded_gait():
    instructions = [_Instruction("trot on", "trot"), _Instruction("pace on", "pace")]
    result = evaluate_language(load_policy("reference"), _ConstantEncoder(), instructions, episodes=1)
    assert set(result["per_gait"]) == {"trot", "pace"} and result["total"]["episodes"] == 2
    assert result["per_gait"]["trot"]["decoded_gait_accuracy"] == 0.0
    assert result["per_gait"]["pace"]["decoded_gait_accuracy"] == 1.0
    assert set(GAITS) >= set(result["per_gait"])


def test_language_goals_cycle_a_gaits_instructions_and_show_their_decoding():
    from dmloco_gym.evaluation import language_goals

    instructions = [_Instruction("trot on", "trot"), _Instruction("trot more", "trot"), _Instruction("pace on", "pace")]
    chosen, goals = language_goals(_ConstantEncoder(), instructions, "trot", episodes=3)
    assert [item.text for item in chosen] == ["trot on", "trot more", "trot on"]
    assert goals.gaits.tolist() == [GAITS.index("trot")] * 3 and goals.shown.shape[0] == 3
    assert language_goals(_ConstantEncoder(), instructions, "bound", episodes=3) == ([], None)
