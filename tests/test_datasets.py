"""Minari datasets: the committed sample round-trips; collection filters; bad data is named."""

import json

import gymnasium as gym
import minari
import numpy as np
import pytest

from dmloco_algos.data import collection as datasets
from dmloco_algos.data.collection import SAMPLE_DATASET as SAMPLE_ID
from dmloco_algos.data.phase_alignment import PhaseAlignedExpert
from dmloco_algos.experts.reference import ReferenceController
from dmloco_gym.envs.core import PRIVILEGED_SLICES as P
from dmloco_gym.gaits import desired_contact


def test_committed_sample_loads_offline_with_metadata_and_infos():
    dataset = datasets.load(SAMPLE_ID)
    assert dataset.total_episodes == 4
    episode = next(dataset.iterate_episodes())
    steps = len(episode.actions)
    assert episode.observations["state"].shape == (steps + 1, 42)
    assert episode.observations["goal"].shape == (steps + 1, 7)
    for key in ("gait", "command", "foot_contact", "base_lin_vel", "randomization"):
        assert key in episode.infos
    assert set(episode.infos["randomization"]) >= {"kp_factor", "friction", "added_mass"}
    # the goal the policy saw is the command and gait in the infos
    np.testing.assert_allclose(episode.observations["goal"][:, :3], episode.infos["command"], atol=1e-6)
    metadata = dataset.storage.metadata
    assert metadata["author"] and metadata["description"] and metadata["code_permalink"]
    env = dataset.recover_environment()
    assert env.spec.id == "DMLoco-MultiGait-v0"
    assert set(env.observation_space.spaces) == {"state", "goal"}
    assert dataset.recover_environment(eval_env=True).spec.id == "DMLoco-MultiGait-v0"


def test_collection_keeps_only_complete_on_gait_episodes(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    policy = ReferenceController()
    episodes, keep = datasets.record_episodes(policy, "DMLoco-Bound-v0", 6, seed=0, steps=120, keep_gait_accuracy=0.0)
    fell = np.array([e.terminations.any() for e in episodes])
    np.testing.assert_array_equal(keep, ~fell)

    def fold(obs):
        return np.tile([0.0, 1.0, 1.0], (len(obs["state"]), 4))

    with pytest.raises(RuntimeError, match="passed the filter"):
        datasets.collect_gait(fold, "trot", 2, steps=60, max_attempts=1)

    out = datasets.collect(
        {"pronk": policy},
        2,
        steps=60,
        keep_gait_accuracy=0.0,
        names={"pronk": "dmloco/t-pronk-v0", "multigait": "dmloco/t-all-v0"},
    )
    assert set(out) == {"dmloco/t-pronk-v0", "dmloco/t-all-v0"}
    loaded = minari.load_dataset("dmloco/t-all-v0")
    assert loaded.total_episodes == 2 and loaded.total_steps == 120
    assert all(not e.terminations.any() and e.truncations[-1] for e in loaded.iterate_episodes())


def test_dart_collection_executes_noisy_actions_and_keeps_the_expert_label(tmp_path, monkeypatch):
    from dmloco_algos.diffusion.data import load_episodes

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    policy = ReferenceController()
    clean, _ = datasets.record_episodes(policy, "DMLoco-Trot-v0", 2, seed=0, steps=40)
    noisy, _ = datasets.record_episodes(policy, "DMLoco-Trot-v0", 2, seed=0, steps=40, action_noise=0.1)
    for episode in clean:  # without noise the label is what was executed
        np.testing.assert_array_equal(episode.infos["expert_action"][:-1], episode.actions)
    for episode in noisy:
        labels = episode.infos["expert_action"]
        assert labels.shape == (41, 12)
        assert 0.05 < np.std(episode.actions - labels[:-1]) < 0.15
        assert np.all(np.abs(episode.actions) <= 1.0)
    with pytest.raises(ValueError, match="action_noise"):
        datasets.record_episodes(policy, "DMLoco-Trot-v0", 1, seed=0, steps=2, action_noise=float("nan"))
    datasets.write_dataset("dmloco/t-dart-v0", noisy, "DMLoco-Trot-v0", "test", "test")
    episodes = load_episodes("dmloco/t-dart-v0")
    np.testing.assert_allclose(episodes[0].action, noisy[0].infos["expert_action"][:-1], atol=1e-6)


class _CollapsingDriver:
    """A history policy that makes the robot fall within a few steps (and checks what it is shown)."""

    privileged_obs = False
    history_length = 5

    def __call__(self, observation):
        assert observation["state"].shape[1:] == (5, 42) and "privileged" not in observation
        return np.ones((len(observation["state"]), 12), dtype=np.float32)

    def reset(self, mask=None):
        pass


def test_driven_collection_executes_the_driver_labels_with_the_expert_and_cuts_at_the_fall(tmp_path, monkeypatch):
    from dmloco_algos.diffusion.data import load_episodes

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    expert = ReferenceController()
    driven, keep = datasets.record_episodes(expert, "DMLoco-Trot-v0", 2, seed=0, steps=60, driver=_CollapsingDriver())
    assert keep.all()  # falls are what DAgger needs: nothing is filtered out
    for episode in driven:
        steps = len(episode.actions)
        assert 1 < steps < 60 and episode.terminations[-1] and not episode.terminations[:-1].any()
        assert not episode.truncations.any()
        assert episode.observations["state"].shape == (steps + 1, 42)  # single frames, not the driver's history
        assert episode.infos["expert_action"].shape == (steps + 1, 12)
        np.testing.assert_array_equal(episode.actions, 1.0)
        assert not np.allclose(episode.infos["expert_action"][:-1], episode.actions)
    datasets.write_dataset("dmloco/t-dagger-v0", driven, "DMLoco-Trot-v0", "test", "test")
    loaded = load_episodes("dmloco/t-dagger-v0")
    np.testing.assert_allclose(loaded[0].action, driven[0].infos["expert_action"][:-1], atol=1e-6)


class _ShiftedClockDriver:
    """The reference controller stepping to the env's gait clock shifted by ``shift`` cycles."""

    privileged_obs = True
    history_length = 0

    def __init__(self, shift):
        self.shift, self.controller = shift, ReferenceController()

    def __call__(self, observation):
        privileged = observation["privileged"].copy()
        sin, cos = privileged[:, P["phase_sin"]], privileged[:, P["phase_cos"]]
        foot_phase = np.mod(np.arctan2(sin, cos) / (2 * np.pi) + self.shift, 1.0)
        privileged[:, P["phase_sin"]], privileged[:, P["phase_cos"]] = (
            np.sin(2 * np.pi * foot_phase),
            np.cos(2 * np.pi * foot_phase),
        )
        privileged[:, P["desired_contact"]] = desired_contact(foot_phase)
        return self.controller({**observation, "privileged": privileged})

    def reset(self, mask=None):
        pass


def test_phase_aligned_labels_follow_a_driver_that_steps_to_another_clock():
    env = gym.make_vec("DMLoco-Trot-v0", num_envs=4, vectorization_mode="vector_entry_point", privileged_obs=True)
    observation, info = env.reset(seed=0)
    driver, expert = _ShiftedClockDriver(0.2), ReferenceController()
    labeller = PhaseAlignedExpert(expert)
    labeller.reset()
    aligned, on_env_clock = [], []
    for step in range(40):
        action = driver(observation)
        label = labeller.label(observation, action)
        if step >= 20:  # the estimate moves at most 0.03 cycles per step: 0.2 takes 7 steps
            aligned.append(np.mean((label - action) ** 2))
            on_env_clock.append(np.mean((expert(observation) - action) ** 2))
        observation, _, _, _, info = env.step(action)
    assert np.mean(aligned) < 0.05 * np.mean(on_env_clock)
    lead = np.mod(labeller.phase - info["gait_phase"][:, 0] + 0.5, 1.0) - 0.5  # estimate minus env clock
    np.testing.assert_allclose(lead, 0.2 - 0.06, atol=0.02)  # labelled at the frame before the last step
    labeller.reset(np.array([True, False, False, False]))  # robot 0 restarts from the env's clock
    labeller.label(observation, driver(observation))
    lead = np.mod(labeller.phase - info["gait_phase"][:, 0] + 0.5, 1.0) - 0.5
    assert abs(lead[0]) <= 0.03 + 1e-6 and np.all(np.abs(lead[1:] - 0.2) < 0.02)


def test_env_options_reach_the_collection_env():
    def first_labels(phase):
        episodes, _ = datasets.record_episodes(
            ReferenceController(), "DMLoco-Pace-v0", 2, seed=0, steps=30, env_options={"initial_phase": phase}
        )
        return np.stack([episode.infos["expert_action"][0] for episode in episodes])

    np.testing.assert_array_equal(first_labels(0.0), first_labels(0.0))
    assert not np.allclose(first_labels(0.0), first_labels(0.5), atol=0.05)  # the clock-driven labels moved


def test_missing_and_corrupt_datasets_name_file_and_command(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    with pytest.raises(FileNotFoundError, match="dmloco collect"):
        datasets.load("dmloco/aliengo-multigait-expert-v0")
    datasets.collect(
        {"trot": ReferenceController()},
        1,
        steps=40,
        keep_gait_accuracy=0.0,
        per_gait=False,
        names={"multigait": "dmloco/broken-v0"},
    )
    data_file = next((tmp_path / "dmloco" / "broken-v0").rglob("main_data.hdf5"))
    data_file.write_bytes(b"not hdf5")
    with pytest.raises(OSError, match="main_data.hdf5"):
        datasets.load("dmloco/broken-v0")
    meta = next((tmp_path / "dmloco" / "broken-v0").rglob("metadata.json"))
    assert json.loads(meta.read_text())  # metadata intact; the error is about the data file
