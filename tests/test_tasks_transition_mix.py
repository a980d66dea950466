"""The finetuning task's goal schedules: every ordered gait pair, switch times and speeds in their windows."""

from __future__ import annotations

import numpy as np
import pytest

from dmloco_gym.gaits import COMMAND_RANGES
from dmloco_gym.robots.aliengo import CONTROL_DT
from dmloco_gym.tasks import TransitionMixTask, make_task


def _schedules(task: TransitionMixTask, n: int = 2000):
    rng = np.random.default_rng(0)
    return [task.sample(rng) for _ in range(n)]


def test_transition_episodes_cover_every_ordered_pair_at_speeds_in_range():
    task = TransitionMixTask()
    schedules = _schedules(task)
    transitions = [s for s in schedules if s.changes]
    assert abs(1 - len(transitions) / len(schedules) - task.velocity_share) < 0.03
    pairs = {(s.gait, s.changes[0].gait) for s in transitions}
    assert pairs == {(a, b) for a in range(4) for b in range(4) if a != b}
    speeds = np.array([s.command[0] for s in transitions])
    assert speeds.min() >= 0.1 and speeds.max() <= 1.0 and speeds.std() > 0.2
    assert all(s.command[1:] == (0.0, 0.0) and all(c.command == s.command for c in s.changes) for s in transitions)


def test_switch_times_fall_in_their_windows_and_never_repeat_the_gait():
    task = TransitionMixTask(first_switch=(2.0, 3.0), second_gap=(1.0, 2.0), second_switch_share=0.5)
    transitions = [s for s in _schedules(task) if s.changes]
    first = np.array([s.changes[0].step for s in transitions]) * CONTROL_DT
    assert first.min() >= 2.0 - 1e-9 and first.max() <= 3.0 + 1e-9
    doubles = [s for s in transitions if len(s.changes) == 2]
    assert abs(len(doubles) / len(transitions) - 0.5) < 0.05
    gaps = np.array([(s.changes[1].step - s.changes[0].step) * CONTROL_DT for s in doubles])
    assert gaps.min() >= 1.0 - 1e-9 and gaps.max() <= 2.0 + 1e-9
    assert all(s.changes[1].gait != s.changes[0].gait for s in doubles)


def test_velocity_episodes_draw_the_protocol_commands():
    task = TransitionMixTask(velocity_share=1.0)
    commands = np.array([s.command for s in _schedules(task, 500)])
    for axis, (low, high) in enumerate(COMMAND_RANGES):
        assert commands[:, axis].min() >= low and commands[:, axis].max() <= high


def test_bad_windows_are_refused_by_name():
    with pytest.raises(ValueError, match="velocity_share=1.5"):
        TransitionMixTask(velocity_share=1.5)
    with pytest.raises(ValueError, match="first_switch=\\(3.0, 2.0\\)"):
        TransitionMixTask(first_switch=(3.0, 2.0))
    assert isinstance(make_task("transition-mix"), TransitionMixTask)


def test_cell_weights_draw_only_the_weighted_cells_and_their_speed_bin():
    from dmloco_gym.gaits import gait_index
    from dmloco_gym.tasks import transition_cells

    cells = transition_cells(3)
    weights = [0.0] * len(cells)
    weights[cells.index((gait_index("trot"), gait_index("bound"), 2))] = 1.0
    task = TransitionMixTask(velocity_share=0.0, cell_weights=weights)
    for schedule in _schedules(task, 200):
        assert schedule.gait == gait_index("trot") and schedule.changes[0].gait == gait_index("bound")
        assert 0.7 - 1e-9 <= schedule.command[0] <= 1.0


def test_cell_weights_are_checked():
    with pytest.raises(ValueError, match="one per transition cell"):
        TransitionMixTask(cell_weights=[1.0, 2.0])
    with pytest.raises(ValueError, match="non-negative"):
        TransitionMixTask(cell_weights=[-1.0] + [1.0] * 35)


def test_velocity_weights_draw_only_the_weighted_gait_and_lateral_bin():
    from dmloco_gym.gaits import gait_index
    from dmloco_gym.tasks import velocity_cells

    cells = velocity_cells(4)
    weights = [0.0] * len(cells)
    weights[cells.index((gait_index("pace"), 3))] = 1.0
    task = TransitionMixTask(velocity_share=1.0, velocity_weights=weights, lateral_bins=4)
    schedules = _schedules(task, 200)
    for schedule in schedules:
        assert schedule.gait == gait_index("pace") and not schedule.changes
        assert 0.3 - 1e-9 <= schedule.command[1] <= 0.6
    forward = np.array([s.command[0] for s in schedules])
    assert forward.min() < -0.5 and forward.max() > 0.5  # vx still spans the protocol's range
    with pytest.raises(ValueError, match="one per velocity cell"):
        TransitionMixTask(velocity_weights=[1.0] * 12, lateral_bins=4)
    with pytest.raises(ValueError, match="lateral_bins=0"):
        TransitionMixTask(lateral_bins=0)


def test_velocity_horizon_shortens_only_the_velocity_episodes():
    task = TransitionMixTask(velocity_share=0.5, velocity_horizon=2.0)
    schedules = _schedules(task, 400)
    velocity = [s for s in schedules if not s.changes]
    assert velocity and all(s.horizon == round(2.0 / CONTROL_DT) for s in velocity)
    assert all(s.horizon is None for s in schedules if s.changes)
    assert all(s.horizon is None for s in _schedules(TransitionMixTask(velocity_share=1.0), 50))


@pytest.mark.parametrize("horizon", [0.0, -1.0, float("nan"), float("inf")])
def test_a_velocity_horizon_that_is_not_a_positive_time_is_refused_by_name(horizon):
    with pytest.raises(ValueError, match=f"velocity_horizon={horizon}"):
        TransitionMixTask(velocity_horizon=horizon)


def _short_velocity_task() -> TransitionMixTask:
    return TransitionMixTask(velocity_share=1.0, velocity_horizon=5 * CONTROL_DT)


def test_a_single_env_truncates_an_episode_at_its_own_horizon():
    import gymnasium as gym

    from dmloco_gym.registration import env_id

    env = gym.make(env_id("multigait"), task=_short_velocity_task(), randomize=False)
    env.reset(seed=0)
    ends = [env.step(np.zeros(12))[2:4] for _ in range(5)]
    assert ends == [(False, False)] * 4 + [(False, True)]


def test_a_vector_env_truncates_each_robot_at_its_own_horizon_and_bootstraps_it():
    import gymnasium as gym

    from dmloco_gym.registration import env_id

    env = gym.make_vec(
        env_id("multigait"),
        num_envs=2,
        vectorization_mode="vector_entry_point",
        autoreset_mode="SameStep",
        max_episode_steps=250,
        task=_short_velocity_task(),
        randomize=False,
        num_threads=1,
    )
    env.reset(seed=0)
    for _ in range(4):
        _, _, terminated, truncated, info = env.step(np.zeros((2, 12)))
        assert not (terminated | truncated).any()
    _, _, terminated, truncated, info = env.step(np.zeros((2, 12)))
    assert truncated.all() and not terminated.any()
    assert all(obs is not None for obs in info["final_obs"])  # the value of the last observation is bootstrapped
    assert (env.unwrapped.batch.step_count == 0).all()  # and both robots started over


def test_a_goal_pool_gives_its_share_of_the_velocity_episodes_their_goals():
    pool = [((-1.0, 0.0, 0.0), "bound"), ((0.0, 0.6, 0.0), "pace")]
    task = TransitionMixTask(velocity_share=1.0, goal_pool=pool, goal_pool_share=0.5)
    goals = [(s.command, s.gait) for s in _schedules(task, 1000)]
    from_pool = [g for g in goals if g in {((-1.0, 0.0, 0.0), 1), ((0.0, 0.6, 0.0), 2)}]
    assert abs(len(from_pool) / len(goals) - 0.5) < 0.05
    assert {g for g in from_pool} == {((-1.0, 0.0, 0.0), 1), ((0.0, 0.6, 0.0), 2)}


def test_a_goal_pool_share_without_a_pool_or_a_bad_pool_goal_is_refused_by_name():
    with pytest.raises(ValueError, match="goal_pool_share=0.5 needs a non-empty goal_pool"):
        TransitionMixTask(goal_pool_share=0.5)
    with pytest.raises(ValueError, match="walk"):
        TransitionMixTask(goal_pool=[((0.5, 0.0, 0.0), "walk")], goal_pool_share=0.5)


def test_without_a_goal_pool_share_the_schedules_are_drawn_as_before():
    pool = [((-1.0, 0.0, 0.0), "bound")]
    plain, pooled = TransitionMixTask(), TransitionMixTask(goal_pool=pool, goal_pool_share=0.0)
    assert _schedules(plain, 200) == _schedules(pooled, 200)
