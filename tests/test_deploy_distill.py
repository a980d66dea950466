"""``dmloco distill``: histories rebuilt from the stored frames, teacher labels, exact resume, the student's format."""

import json

import numpy as np
import pytest
import torch
from diffusion_helpers import tiny_policy

from dmloco_algos.deploy.distill import (
    LabelledFrames,
    collect_round,
    distill,
    make_env,
    make_student,
    read_progress,
    round_seeds,
)
from dmloco_algos.deploy.distill_config import DistillConfig
from dmloco_algos.diffusion import DiffusionPolicy
from dmloco_gym.evaluation import episode_seed

HISTORY = 4


def tiny_config(**overrides) -> DistillConfig:
    values = dict(
        teacher="(tiny)",
        down_dims=(8,),
        obs_hidden_dims=(16,),
        rounds=2,
        num_envs=3,
        steps_per_round=12,
        episode_steps=5,
        grad_steps=3,
        batch_size=8,
        teacher_share=0.34,
        randomize=False,
        init_encoders=False,
    )
    return DistillConfig(**{**values, **overrides})


@pytest.fixture(scope="module")
def teacher() -> DiffusionPolicy:
    return tiny_policy(history_length=HISTORY)


def test_rebuilt_histories_equal_the_wrappers(teacher):
    """Every history rebuilt from the frames and episode starts is the one the env's history wrapper gave."""
    config = tiny_config()
    env = make_env(config, HISTORY)
    obs, _ = env.reset(seed=round_seeds(config, 0))
    seen, frames = [], {"state": [], "goal": [], "action": [], "start": []}
    start = np.zeros(config.num_envs, dtype=np.int64)
    rng = np.random.default_rng(0)
    for t in range(config.steps_per_round):
        seen.append({key: obs[key].copy() for key in ("state", "goal")})
        for key in ("state", "goal"):
            frames[key].append(obs[key][:, -1].copy())
        frames["action"].append(np.zeros((config.num_envs, 12), np.float32))
        frames["start"].append(start.copy())
        obs, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, (config.num_envs, 12)).astype(np.float32))
        start[terminated | truncated] = t + 1
    env.close()
    labels = LabelledFrames(HISTORY)
    labels.add({key: np.stack(value) for key, value in frames.items()})
    assert start.max() > 0, "no episode restarted: the test would not cover the zero-filling"
    steps, robots = np.meshgrid(np.arange(config.steps_per_round), np.arange(config.num_envs), indexing="ij")
    rebuilt = labels.histories(steps.ravel(), robots.ravel())
    for key in ("state", "goal"):
        expected = np.stack([s[key] for s in seen]).reshape(-1, HISTORY, seen[0][key].shape[-1])
        np.testing.assert_array_equal(rebuilt[key], expected)


def test_labels_are_the_teachers_deterministic_actions(teacher):
    config = tiny_config()
    env = make_env(config, HISTORY)
    student = make_student(teacher, config)
    frames, stats = collect_round(env, teacher, student, config, round_index=1)
    env.close()
    labels = LabelledFrames(HISTORY)
    labels.add(frames)
    batch = labels.histories(np.arange(config.steps_per_round), np.zeros(config.steps_per_round, dtype=np.int64))
    with torch.inference_mode():
        expected = teacher.predict_action(
            {key: torch.as_tensor(batch[key]) for key in ("state", "goal")}, deterministic=True
        )["action"]
    np.testing.assert_allclose(batch["action"], expected.numpy(), atol=1e-5)
    assert stats["student_robots"] == 2  # round(0.34 * 3) = 1 robot for the teacher
    assert stats["episodes"] >= 2 and np.isfinite(stats["action_gap"])


def test_round_seeds_avoid_evaluation_seeds():
    seeds = round_seeds(DistillConfig(), 0)
    assert min(seeds) > episode_seed(149, 9, 9_999)


def test_student_keeps_the_teachers_layout_schedule_and_sampler(teacher):
    student = make_student(teacher, tiny_config())
    assert student.network.config.down_dims == (8,)
    assert student.layout == teacher.layout
    assert student.sampler == teacher.sampler
    assert torch.equal(student.normalizer.state.center, teacher.normalizer.state.center)


def test_student_encoders_start_from_the_teachers(teacher):
    student = make_student(
        teacher, tiny_config(init_encoders=True, obs_hidden_dims=teacher.network.config.obs_hidden_dims)
    )
    for name in ("obs_encoder", "step_encoder"):
        for x, y in zip(getattr(student.network, name).parameters(), getattr(teacher.network, name).parameters()):
            assert torch.equal(x, y)
    with pytest.raises(RuntimeError, match="size mismatch"):
        make_student(teacher, tiny_config(init_encoders=True, obs_hidden_dims=(5,)))


def test_resume_continues_exactly(tmp_path, teacher):
    whole = distill(tiny_config(), tmp_path / "whole", progress=False, teacher=teacher)
    distill(tiny_config(rounds=1), tmp_path / "split", progress=False, teacher=teacher)
    split = distill(tiny_config(rounds=2), tmp_path / "split", resume=True, progress=False, teacher=teacher)
    a, b = DiffusionPolicy.load_checkpoint(whole), DiffusionPolicy.load_checkpoint(split)
    for (name, x), (_, y) in zip(a.network.state_dict().items(), b.network.state_dict().items()):
        assert torch.equal(x, y), name
    log = read_progress(tmp_path / "split")
    assert [entry["round"] for entry in log] == [1, 2]
    assert log[0]["student_robots"] == 0  # round 0: the teacher drives every robot
    assert log[0]["fall_rate"] is None  # no student robots: null, not NaN (strict JSON)
    assert a.metadata["distill_rounds"] == 2 and a.metadata["labels"] == 2 * 12 * 3
    summary = json.loads((tmp_path / "split" / "summary.json").read_text())
    assert summary["wall_time_s"] == log[-1]["wall_time_s"]  # what ship records in the manifest


def test_resume_refuses_another_config(tmp_path, teacher):
    distill(tiny_config(rounds=1), tmp_path / "run", progress=False, teacher=teacher)
    with pytest.raises(ValueError, match="batch_size"):
        distill(tiny_config(rounds=2, batch_size=4), tmp_path / "run", resume=True, progress=False, teacher=teacher)


@pytest.mark.parametrize("field, value", [("rounds", 0), ("teacher_share", 1.5), ("learning_rate", 0.0)])
def test_bad_config_is_refused_by_name(field, value):
    with pytest.raises(ValueError, match=field):
        DistillConfig(**{field: value})


def test_shipped_student_is_the_named_policy_dmloco_fast():
    from dmloco_algos.common.manifest import verify_artifact
    from dmloco_algos.diffusion.batch_policy import DiffusionBatchPolicy
    from dmloco_algos.registry import load_policy

    policy = load_policy("dmloco-fast")
    assert isinstance(policy, DiffusionBatchPolicy)
    assert policy.policy.network.config.down_dims == (128,)
    assert policy.policy.sampler.num_inference_steps == 5 and policy.policy.sampler.eta == 0.0
    assert verify_artifact("dmloco-fast")["command"].startswith("dmloco distill --rounds 24")
