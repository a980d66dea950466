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
from dmloco_algos.dppo.stats import EndedEpisode, EpisodeTally
from dmloco_gym.gaits import GAITS, make_goal
from dmloco_gym.tasks import TransitionMixTask, transition_cells, velocity_cells


def _ended(first: int, second: int, speed: float, fell: bool, lateral: float = 0.0, turn: float = 0.0):
    return EndedEpisode(first, second, speed, lateral, turn, fell)


def test_fall_rates_are_the_smoothed_decayed_counts_and_weights_are_floored():
    curriculum = FailureCurriculum((0.1, 1.0), floor=0.05, decay=0.5)
    curriculum.update(
        [_ended(0, 1, 0.95, True), _ended(0, 1, 0.9, True), _ended(2, 3, 0.2, False), _ended(1, 1, 0.5, True)]
        + [_ended(0, -1, 0.5, True)]
    )
    fast = curriculum.cell(0, 1, 0.95)
    slow = curriculum.cell(2, 3, 0.2)
    assert fast == transition_cells(3).index((0, 1, 2)) and slow == transition_cells(3).index((2, 3, 0))
    assert curriculum.episodes.sum() == 3  # no switch and same gait are not transitions
    assert curriculum.fall_rates[fast] == pytest.approx(3 / 4) and curriculum.fall_rates[slow] == pytest.approx(1 / 3)
    curriculum.update([_ended(2, 3, 0.2, False)] * 10)
    assert curriculum.episodes[slow] == pytest.approx(0.5 + 10) and curriculum.falls[fast] == pytest.approx(1.0)
    assert curriculum.fall_rates[slow] == pytest.approx(1 / 12.5)
    curriculum.update([_ended(2, 3, 0.2, False)] * 1000)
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


def _obs(gaits, speeds, lateral=(0.0, 0.0)):
    goals = np.stack([make_goal(s, vy, 0.0, GAITS[g]) for g, s, vy in zip(gaits, speeds, lateral)])
    return {"goal": goals[:, None, :]}


def test_the_tally_records_each_episodes_first_and_second_gait_speed_and_fall():
    tally = EpisodeTally(2)
    tally.start(_obs([0, 1], [0.9, 0.3], lateral=(0.0, -0.4)))
    none = np.zeros(2, dtype=bool)
    tally.step(_obs([2, 1], [0.9, 0.3], lateral=(0.0, -0.4)), np.ones(2), none, none)
    tally.step(_obs([3, 1], [0.9, 0.3], lateral=(0.0, -0.4)), np.ones(2), none, none)
    tally.step(_obs([1, 0], [0.5, 0.7]), np.ones(2), np.array([True, False]), np.array([True, True]))
    assert tally.transitions == [
        (0, 2, pytest.approx(0.9), 0.0, 0.0, True),
        (1, -1, pytest.approx(0.3), pytest.approx(-0.4), 0.0, False),
    ]
    assert tally.first.tolist() == [1, 0] and tally.second.tolist() == [-1, -1]


def test_velocity_cells_count_only_episodes_that_never_switched_and_are_not_purely_forward():
    curriculum = FailureCurriculum((0.1, 1.0), floor=0.05, decay=0.5, lateral_bins=4)
    pace, left = GAITS.index("pace"), 3  # vy in (0.3, 0.6]: the top of the four bins of (-0.6, 0.6)
    curriculum.update(
        [_ended(pace, -1, 0.2, True, lateral=0.5), _ended(pace, -1, -0.7, False, lateral=0.45, turn=0.1)]
        + [_ended(pace, -1, 0.5, True), _ended(pace, 1, 0.5, True, lateral=0.5), _ended(0, -1, 0.3, False, turn=-0.2)]
    )
    hard = velocity_cells(4).index((pace, left))
    assert curriculum.velocity_cell(_ended(pace, -1, 0.2, True, lateral=0.5)) == hard
    assert curriculum.velocity.episodes.sum() == 3  # the purely forward and the switched episodes are not velocity ones
    assert curriculum.velocity.episodes[hard] == 2 and curriculum.velocity.fall_rates[hard] == pytest.approx(2 / 4)
    assert curriculum.velocity.episodes[velocity_cells(4).index((0, 2))] == 1  # vy = 0 is in the third bin
    task = TransitionMixTask(velocity_share=1.0, lateral_bins=4)
    curriculum.steer(task)
    assert len(task.velocity_weights) == 16 and max(task.velocity_weights) == task.velocity_weights[hard]
    again = FailureCurriculum.from_state_dict(json.loads(json.dumps(curriculum.state_dict())))
    assert np.array_equal(again.velocity.weights, curriculum.velocity.weights)
    with pytest.raises(ValueError, match="lateral bins"):
        curriculum.steer(TransitionMixTask(lateral_bins=3))
    old_run = {
        key: value for key, value in curriculum.state_dict().items() if not key.startswith(("lateral", "velocity"))
    }
    assert FailureCurriculum.from_state_dict(old_run).velocity is None  # a run checkpointed before velocity cells


TINY = {**FINETUNE_TINY, "velocity_share": 0.0, "first_switch": (0.02, 0.04), "curriculum": True}
"""The finetune tests' tiny run, every episode a transition that switches within its 4 steps."""


@pytest.mark.parametrize(
    "tiny, counted",
    [(TINY, "episodes"), ({**TINY, "velocity_share": 0.5, "curriculum_lateral_bins": 4}, "velocity_episodes")],
    ids=["transition-cells", "velocity-cells"],
)
def test_a_curriculum_run_resumes_exactly_and_checkpoints_its_counts(tmp_path, tiny, counted):
    straight = finetune(FinetuneConfig(timesteps=24, **tiny), tmp_path / "straight", progress=False)
    finetune(FinetuneConfig(timesteps=16, **tiny), tmp_path / "killed", progress=False)
    resumed = finetune(FinetuneConfig(timesteps=24, **tiny), tmp_path / "killed", resume=True, progress=False)
    a, b = (DiffusionPolicy.load_checkpoint(p).network.state_dict() for p in (straight, resumed))
    assert all(torch.equal(a[key], b[key]) for key in a)
    counts = [json.loads((tmp_path / run / CURRICULUM).read_text()) for run in ("straight", "killed")]
    assert counts[0] == counts[1] and sum(counts[0][counted]) > 0


def test_the_config_refuses_negative_lateral_bins():
    with pytest.raises(ValueError, match="curriculum_lateral_bins=-1"):
        FinetuneConfig(curriculum_lateral_bins=-1)


def test_the_finetune_config_gives_the_task_its_velocity_horizon():
    from dmloco_algos.dppo.config import FinetuneConfig
    from dmloco_algos.dppo.finetune import make_training_task

    assert make_training_task(FinetuneConfig(velocity_horizon=2.0)).velocity_horizon == 2.0
    assert make_training_task(FinetuneConfig()).velocity_horizon is None


def test_instruction_share_draws_velocity_goals_from_the_corpus_training_split():
    from dmloco_algos.dppo.config import FinetuneConfig
    from dmloco_algos.dppo.finetune import instruction_goals, make_training_task

    task = make_training_task(FinetuneConfig(instruction_share=0.5))
    assert task.goal_pool_share == 0.5 and len(task.goal_pool) == len(instruction_goals("train")) > 0
    assert make_training_task(FinetuneConfig()).goal_pool == ()


@pytest.mark.parametrize(
    ("field", "value"), [("instruction_share", 1.5), ("instruction_share", -0.1), ("velocity_horizon", 0.0)]
)
def test_the_config_refuses_a_bad_share_or_horizon_by_its_flag_name(field, value):
    with pytest.raises(ValueError, match=f"{field}={value}"):
        FinetuneConfig(**{field: value})
