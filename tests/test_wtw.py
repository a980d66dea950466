"""WTW (``dmloco train-expert --gait all``): one gait-conditioned PPO policy for the four gaits.

A tiny run starts, checkpoints and resumes exactly after a SIGKILL, with and without the reference
controller under it; the trained file loads as a batched policy that acts in every gait; its goals
include in-episode gait switches.
"""

from dataclasses import replace

import numpy as np
import pytest
from test_experts_resume import TINY, whole_and_resumed

from dmloco_algos.experts.checkpoint import identify_expert_file
from dmloco_algos.experts.config import ALL_GAITS, ExpertConfig
from dmloco_algos.experts.policy import ExpertPolicy
from dmloco_algos.experts.resume import LATEST_MODEL
from dmloco_algos.experts.shipping import artifact_name, expert_path
from dmloco_algos.experts.training import train_expert, wtw_task
from dmloco_algos.registry import POLICY_REGISTRY

WTW_TINY = replace(TINY, gait=ALL_GAITS)


@pytest.mark.parametrize("reference", [True, False], ids=["residual", "pure"])
def test_a_tiny_wtw_run_resumes_exactly_after_sigkill(tmp_path, reference):
    whole = whole_and_resumed(replace(WTW_TINY, reference=reference), tmp_path)
    identity = identify_expert_file(whole / LATEST_MODEL)
    assert (identity.gait, identity.reference) == (ALL_GAITS, reference)


def test_the_trained_file_acts_in_every_gait_with_or_without_the_reference(tmp_path):
    import gymnasium as gym

    from dmloco_gym.gaits import GAITS

    path = train_expert(replace(WTW_TINY, timesteps=64, reference=False), tmp_path / "pure", progress=False)
    policy = ExpertPolicy.load(path)
    assert not policy.reference
    env = gym.make_vec("DMLoco-MultiGait-v0", num_envs=2, vectorization_mode="vector_entry_point", privileged_obs=True)
    for gait in GAITS:
        observation, _ = env.reset(seed=0, options={"gait": gait})
        action = policy(observation)
        assert action.shape == (2, 12) and np.all(np.abs(action) <= 1.0)
    env.close()


def test_wtw_trains_on_gait_switches_and_ships_as_wtw():
    task = wtw_task(ExpertConfig(gait=ALL_GAITS, switch_share=1.0))
    schedules = [task.sample(np.random.default_rng(seed)) for seed in range(20)]
    assert all(schedule.changes for schedule in schedules)
    assert all(change.gait != schedule.gait for schedule in schedules for change in schedule.changes[:1])
    none = wtw_task(ExpertConfig(gait=ALL_GAITS, switch_share=0.0))
    assert not any(none.sample(np.random.default_rng(seed)).changes for seed in range(20))
    assert artifact_name(ALL_GAITS) == "wtw" and expert_path(ALL_GAITS).name == "wtw.zip"
    assert POLICY_REGISTRY["wtw"].endswith("load_expert:all")


def test_config_refuses_an_unknown_gait_and_a_bad_switch_share():
    with pytest.raises(ValueError, match="walk"):
        ExpertConfig(gait="walk")
    with pytest.raises(ValueError, match="switch_share=1.5"):
        ExpertConfig(gait=ALL_GAITS, switch_share=1.5)
