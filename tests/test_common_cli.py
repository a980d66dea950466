"""The ``dmloco demo`` / ``dmloco evaluate`` commands and the policy registry (tiny budgets)."""

import json

import pytest

from dmloco_algos.cli import main
from dmloco_algos.registry import load_policy

KEYS = {"success_rate", "tracking_mse", "yaw_mse", "gait_accuracy", "episodes"}


def test_unknown_policy():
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
