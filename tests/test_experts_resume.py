"""Expert runs resume exactly and refuse what they would not apply.

A run is killed with a real SIGKILL (mid-rollout, or while it commits a checkpoint), resumed, and
compared with the uninterrupted run: same number of updates, bit-identical weights, optimizer and
reward statistics. A resume with changed hyperparameters is refused, and nothing is recorded.
"""

import json
import os
import signal
import subprocess
import sys
import textwrap
from dataclasses import asdict

import pytest
import torch

from dmloco_algos.cli import main
from dmloco_algos.experts.config import ExpertConfig
from dmloco_algos.experts.resume import CHECKPOINTS, LATEST_MODEL, MODEL, STATE, VECNORMALIZE, read_state
from dmloco_algos.experts.shipping import reward_stats
from dmloco_algos.experts.training import train_expert

TINY = ExpertConfig(
    gait="trot", timesteps=320, num_envs=4, n_steps=8, batch_size=16, n_epochs=2, checkpoint_every=64, seed=3
)
"""10 rollouts of 4 robots x 8 steps; checkpoints at the starts of rollouts 2, 4, 6, 8 and at the end."""

KILLED_RUN = textwrap.dedent(
    """
    import json, os, signal, sys
    import dmloco_gym  # registers the envs
    import dmloco_algos.experts.resume as resume
    from dmloco_algos.common.sb3 import SB3VecEnv
    import importlib
    from dmloco_algos.experts.training import train_expert

    run_dir, where, count, config = sys.argv[1], sys.argv[2], int(sys.argv[3]), json.loads(sys.argv[4])
    module, name = sys.argv[5].split(":")
    config_class = getattr(importlib.import_module(module), name)
    calls = [0]

    def killing(original):
        def wrapped(*args, **kwargs):
            calls[0] += 1
            if calls[0] == count:
                os.kill(os.getpid(), signal.SIGKILL)
            return original(*args, **kwargs)
        return wrapped

    if where == "step":  # the count-th env step
        SB3VecEnv.step_wait = killing(SB3VecEnv.step_wait)
    else:  # the count-th commit of a checkpoint: its files are written, state.json is not
        resume._write_durable_json = killing(resume._write_durable_json)
    train_expert(config_class(**config), run_dir, progress=False)
    """
)


def kill_run(run_dir, where, count, config=TINY):
    """Run ``train_expert`` in a subprocess that SIGKILLs itself at the ``count``-th step or commit."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    result = subprocess.run(
        [
            sys.executable,
            "-c",
            KILLED_RUN,
            *(str(run_dir), where, str(count), json.dumps(asdict(config))),
            f"{type(config).__module__}:{type(config).__qualname__}",
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == -signal.SIGKILL, result.stderr[-2000:]


def model_state(run_dir):
    """Weights, optimizer state and update count of the committed model."""
    from stable_baselines3 import PPO

    state = read_state(run_dir)
    model = PPO.load(run_dir / state["checkpoint"] / MODEL, device="cpu")
    return model.policy.state_dict(), model.policy.optimizer.state_dict(), model._n_updates, model.num_timesteps


@pytest.fixture(scope="module")
def whole_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("whole")
    train_expert(TINY, run_dir, progress=False)
    return run_dir


def assert_same_run(a, b):
    weights_a, optimizer_a, updates_a, steps_a = model_state(a)
    weights_b, optimizer_b, updates_b, steps_b = model_state(b)
    assert (updates_b, steps_b) == (updates_a, steps_a) == (10 * TINY.n_epochs, TINY.timesteps)
    for key, value in weights_a.items():
        assert torch.equal(value, weights_b[key]), key
    for slot, values in optimizer_a["state"].items():
        for name, value in values.items():
            assert torch.equal(torch.as_tensor(value), torch.as_tensor(optimizer_b["state"][slot][name])), (slot, name)
    stats = [reward_stats(run / read_state(run)["checkpoint"] / VECNORMALIZE) for run in (a, b)]
    assert stats[0] == stats[1]


def whole_and_resumed(config, tmp_path):
    """Train ``config`` whole, and again killed mid-rollout 4 and resumed; assert both are the same run.
    Returns the whole run's directory."""
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    train_expert(config, whole, progress=False)
    kill_run(killed, "step", 4 * config.n_steps + 3, config)
    assert read_state(killed)["timesteps"] == 128
    train_expert(config, killed, resume=True, progress=False)
    assert_same_run(whole, killed)
    return whole


@pytest.mark.parametrize(
    ("where", "count", "committed"),
    [
        ("step", 4 * TINY.n_steps + 3, 128),  # mid-rollout 4, just after the checkpoint at 128
        ("commit", 2, 64),  # while committing the checkpoint at 128: the one at 64 survives
    ],
)
def test_resume_after_sigkill_repeats_the_uninterrupted_run(whole_run, tmp_path, where, count, committed):
    run_dir = tmp_path / "killed"
    kill_run(run_dir, where, count)
    assert read_state(run_dir)["timesteps"] == committed
    train_expert(TINY, run_dir, resume=True, progress=False)
    assert_same_run(whole_run, run_dir)


def test_a_run_keeps_one_committed_checkpoint_linked_as_checkpoint_zip(whole_run):
    state = read_state(whole_run)
    checkpoints = list((whole_run / CHECKPOINTS).iterdir())
    assert [path.name for path in checkpoints] == [state["checkpoint"].split("/")[1]]
    assert os.path.samefile(whole_run / LATEST_MODEL, whole_run / state["checkpoint"] / MODEL)
    assert state["config"] == asdict(TINY) and state["timesteps"] == TINY.timesteps


@pytest.mark.parametrize(
    ("flag", "value", "field"),
    [("--learning-rate", "0.001", "learning_rate"), ("--n-epochs", "3", "n_epochs"), ("--gamma", "0.9", "gamma")],
)
def test_resume_refuses_changed_hyperparameters_and_records_nothing(whole_run, flag, value, field, capsys):
    before = (whole_run / STATE).read_text()
    args = ["train-expert", "--gait", "trot", "--run-dir", str(whole_run), "--resume", "--no-progress"]
    sizes = ["--num-envs", "4", "--n-steps", "8", "--batch-size", "16", "--n-epochs", "2", "--seed", "3"]
    if flag == "--n-epochs":
        sizes = sizes[:6] + sizes[8:]
    assert main([*args, *sizes, "--timesteps", "640", "--checkpoint-every", "64", flag, value]) == 2
    err = capsys.readouterr().err
    assert f"{field}={float(value) if '.' in value else int(value)!r} ({flag}; run: {getattr(TINY, field)!r})" in err
    assert "start a new run directory" in err
    assert (whole_run / STATE).read_text() == before, "a refused resume records nothing"


def test_resume_of_an_older_run_layout_is_refused_with_how_to_go_on(tmp_path, capsys):
    run_dir = tmp_path / "old"
    run_dir.mkdir()
    (run_dir / STATE).write_text(json.dumps({"config": asdict(TINY), "timesteps": 64, "wall_time_s": 1.0}))
    assert main(["train-expert", "--gait", "trot", "--run-dir", str(run_dir), "--resume", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "older dmloco train-expert" in err and "Start a new run directory" in err
