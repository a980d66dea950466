"""The evaluation harness, the policy registry and the dmloco command (tiny budgets)."""

import json

import numpy as np
import pytest

from dmloco_algos.cli import main
from dmloco_algos.registry import load_policy
from dmloco_gym.evaluation import Rollouts, episode_metrics, evaluate_transition, evaluate_velocity, fall_times
from dmloco_gym.metrics import contact_schedule
from dmloco_gym.policies import as_batch_policy
from dmloco_gym.robots.kinematics import leg_fk, leg_ik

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


def test_plain_callable_and_unknown_policy():
    policy = as_batch_policy(lambda obs: np.zeros((len(obs["state"]), 12)))
    assert policy.history_length == 0 and not policy.privileged_obs
    result = evaluate_velocity(policy, gaits=["trot"], episodes=1)
    assert result["per_gait"]["trot"]["gait_accuracy"] == 0.0  # standing follows no gait
    with pytest.raises(ValueError, match="unknown policy 'nope'"):
        load_policy("nope")


def test_cli_evaluate_writes_json_on_one_torch_thread(tmp_path, capsys):
    torch = pytest.importorskip("torch")
    threads = torch.get_num_threads()
    out = tmp_path / "eval.json"
    try:
        torch.set_num_threads(2)
        assert main(["evaluate", "--policy", "reference", "--gait", "trot", "--episodes", "2", "--json", str(out)]) == 0
        assert torch.get_num_threads() == 1  # the policy shares the CPU with the simulator
    finally:
        torch.set_num_threads(threads)
    data = json.loads(out.read_text())
    assert KEYS <= set(data["per_gait"]["trot"]) and KEYS <= set(data["total"])
    trot = data["per_gait"]["trot"]
    assert len(trot["fall_times_s"]) == sum(trot["falls"].values())
    assert "| trot |" in capsys.readouterr().out


def test_cli_evaluate_random_initial_phase_changes_the_episodes(tmp_path, capsys):
    results = {}
    for flag in ([], ["--random-initial-phase"]):
        out = tmp_path / f"eval{len(flag)}.json"
        args = ["evaluate", "--policy", "reference", "--gait", "pace", "--episodes", "2", "--json", str(out)]
        assert main(args + flag) == 0
        results[bool(flag)] = json.loads(out.read_text())
    assert results[False]["initial_phase"] == 0.0 and results[True]["initial_phase"] == "random"
    assert results[False]["per_gait"] != results[True]["per_gait"]
    assert main(["evaluate", "--task", "transition", "--random-initial-phase"]) == 2
    assert "--random-initial-phase applies to --task velocity" in capsys.readouterr().err


def test_cli_demo_writes_video_and_diagram(tmp_path):
    video, diagram = tmp_path / "demo.gif", tmp_path / "gait.png"
    assert (
        main(["demo", "--task", "bound", "--seconds", "0.2", "--video", str(video), "--gait-diagram", str(diagram)])
        == 0
    )
    assert video.stat().st_size > 0 and diagram.read_bytes()[:4] == b"\x89PNG"


def test_cli_reports_bad_gait(capsys):
    assert main(["evaluate", "--gait", "gallop", "--episodes", "1"]) == 2
    assert "unknown gait 'gallop'" in capsys.readouterr().err


def test_leg_ik_inverts_fk():
    rng = np.random.default_rng(0)
    from dmloco_gym.robots.aliengo import DEFAULT_POSE

    joints = DEFAULT_POSE.reshape(4, 3) + rng.uniform(-0.3, 0.3, (64, 4, 3))
    np.testing.assert_allclose(leg_ik(leg_fk(joints)), joints, atol=1e-9)
