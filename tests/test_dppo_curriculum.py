"""The failure curriculum: per-cell fall rates from the rollouts, the task's weights, exact resume."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from test_dppo_finetune import TINY as FINETUNE_TINY

from dmloco_algos.diffusion.policy import DiffusionPolicy
from dmloco_algos.dppo.config import FinetuneConfig
from dmloco_algos.dppo.curriculum import FailureCurriculum
from dmloco_algos.dppo.finetune import CURRICULUM, finetune
from dmloco_algos.dppo.stats import EpisodeTally
from dmloco_gym.gaits import GAITS, make_goal
from dmloco_gym.tasks import TransitionMixTask, transition_cells


def test_fall_rates_are_the_smoothed_decayed_counts_and_weights_are_floored():
    curriculum = FailureCurriculum((0.1, 1.0), floor=0.05, decay=0.5)
    curriculum.update(
        [(0, 1, 0.95, True), (0, 1, 0.9, True), (2, 3, 0.2, False), (1, 1, 0.5, True), (0, -1, 0.5, True)]
    )
    fast = curriculum.cell(0, 1, 0.95)
    slow = curriculum.cell(2, 3, 0.2)
    assert fast == transition_cells(3).index((0, 1, 2)) and slow == transition_cells(3).index((2, 3, 0))
    assert curriculum.episodes.sum() == 3  # no switch and same gait are not transitions
    assert curriculum.fall_rates[fast] == pytest.approx(3 / 4) and curriculum.fall_rates[slow] == pytest.approx(1 / 3)
    curriculum.update([(2, 3, 0.2, False)] * 10)
    assert curriculum.episodes[slow] == pytest.approx(0.5 + 10) and curriculum.falls[fast] == pytest.approx(1.0)
    assert curriculum.fall_rates[slow] == pytest.approx(1 / 12.5)
    curriculum.update([(2, 3, 0.2, False)] * 1000)
    assert curriculum.weights[slow] == 0.05
    again = FailureCurriculum.from_state_dict(json.loads(json.dumps(curriculum.state_dict())))
    assert np.array_equal(again.weights, curriculum.weights)


def test_steer_sets_the_task_weights_and_refuses_other_cells():
    curriculum = FailureCurriculum((0.1, 1.0))
    task = TransitionMixTask(speed_range=(0.1, 1.0))
    curriculum.steer(task)
    assert len(task.cell_weights) == 36
    with pytest.raises(ValueError, match="not the curriculum's"):
        curriculum.steer(TransitionMixTask(speed_range=(0.3, 1.0)))
    with pytest.raises(ValueError, match="floor"):
        FailureCurriculum((0.1, 1.0), floor=0.0)


def test_the_configs_speed_bins_shape_both_the_task_and_the_curriculum(tmp_path):
    from dmloco_algos.dppo.finetune import _curriculum, make_training_task

    config = FinetuneConfig(curriculum=True, curriculum_speed_bins=5)
    task, curriculum = make_training_task(config), _curriculum(config, tmp_path, resume=False)
    curriculum.steer(task)
    assert task.speed_bins == curriculum.speed_bins == 5 and len(task.cell_weights) == 12 * 5
    assert curriculum.cell(0, 1, 0.95) == transition_cells(5).index((0, 1, 4))
    assert curriculum.cell(0, 1, 0.75) == transition_cells(5).index((0, 1, 3))  # 0.64-0.82 m/s
    with pytest.raises(ValueError, match="curriculum_speed_bins=0"):
        FinetuneConfig(curriculum_speed_bins=0)


def _obs(gaits, speeds):
    goals = np.stack([make_goal(s, 0.0, 0.0, GAITS[g]) for g, s in zip(gaits, speeds)])
    return {"goal": goals[:, None, :]}


def test_the_tally_records_each_episodes_first_and_second_gait_speed_and_fall():
    tally = EpisodeTally(2)
    tally.start(_obs([0, 1], [0.9, 0.3]))
    none = np.zeros(2, dtype=bool)
    tally.step(_obs([2, 1], [0.9, 0.3]), np.ones(2), none, none)
    tally.step(_obs([3, 1], [0.9, 0.3]), np.ones(2), none, none)
    tally.step(_obs([1, 0], [0.5, 0.7]), np.ones(2), np.array([True, False]), np.array([True, True]))
    assert tally.transitions == [(0, 2, pytest.approx(0.9), True), (1, -1, pytest.approx(0.3), False)]
    assert tally.first.tolist() == [1, 0] and tally.second.tolist() == [-1, -1]


TINY = {**FINETUNE_TINY, "velocity_share": 0.0, "first_switch": (0.02, 0.04), "curriculum": True}
"""The finetune tests' tiny run, every episode a transition that switches within its 4 steps."""


def test_a_curriculum_run_resumes_exactly_and_checkpoints_its_counts(tmp_path):
    straight = finetune(FinetuneConfig(timesteps=24, **TINY), tmp_path / "straight", progress=False)
    finetune(FinetuneConfig(timesteps=16, **TINY), tmp_path / "killed", progress=False)
    resumed = finetune(FinetuneConfig(timesteps=24, **TINY), tmp_path / "killed", resume=True, progress=False)
    a, b = (DiffusionPolicy.load_checkpoint(p).network.state_dict() for p in (straight, resumed))
    assert all(torch.equal(a[key], b[key]) for key in a)
    counts = [json.loads((tmp_path / run / CURRICULUM).read_text()) for run in ("straight", "killed")]
    assert counts[0] == counts[1] and sum(counts[0]["episodes"]) > 0
