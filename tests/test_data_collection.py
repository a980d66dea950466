"""Collection: the filter, DART noise, DAgger driving, env options, and the shared rollout loop."""

import minari
import numpy as np
import pytest

from dmloco_algos.data.collection import LabellingExecutor, collect, collect_gait, record_episodes
from dmloco_algos.data.minari_io import write_dataset
from dmloco_algos.data.spec import CollectionSpec
from dmloco_algos.experts.reference import ReferenceController
from dmloco_gym.evaluation import rollout


def _spec(steps, **fields):
    """A spec for ``record_episodes`` (its episode count and seed are the caller's)."""
    return CollectionSpec(1, steps=steps, **fields)


def test_collection_keeps_only_complete_on_gait_episodes(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    policy = ReferenceController()
    episodes, keep = record_episodes(policy, "DMLoco-Bound-v0", 6, 0, _spec(120, keep_gait_accuracy=0.0))
    fell = np.array([e.terminations.any() for e in episodes])
    np.testing.assert_array_equal(keep, ~fell)

    def fold(obs):
        return np.tile([0.0, 1.0, 1.0], (len(obs["state"]), 4))

    with pytest.raises(RuntimeError, match="passed the filter"):
        collect_gait(fold, "trot", CollectionSpec(2, steps=60, max_attempts=1))

    spec = CollectionSpec(
        2, steps=60, keep_gait_accuracy=0.0, names={"pronk": "dmloco/t-pronk-v0", "multigait": "dmloco/t-all-v0"}
    )
    out = collect({"pronk": policy}, spec)
    assert set(out) == {"dmloco/t-pronk-v0", "dmloco/t-all-v0"}
    loaded = minari.load_dataset("dmloco/t-all-v0")
    assert loaded.total_episodes == 2 and loaded.total_steps == 120
    assert all(not e.terminations.any() and e.truncations[-1] for e in loaded.iterate_episodes())


def test_dart_collection_executes_noisy_actions_and_keeps_the_expert_label(tmp_path, monkeypatch):
    from dmloco_algos.diffusion.data import load_episodes

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    policy = ReferenceController()
    clean, _ = record_episodes(policy, "DMLoco-Trot-v0", 2, 0, _spec(40))
    noisy, _ = record_episodes(policy, "DMLoco-Trot-v0", 2, 0, _spec(40, action_noise=0.1))
    for episode in clean:  # without noise the label is what was executed
        np.testing.assert_array_equal(episode.infos["expert_action"][:-1], episode.actions)
    for episode in noisy:
        labels = episode.infos["expert_action"]
        assert labels.shape == (41, 12)
        assert 0.05 < np.std(episode.actions - labels[:-1]) < 0.15
        assert np.all(np.abs(episode.actions) <= 1.0)
    with pytest.raises(ValueError, match="action_noise"):
        record_episodes(policy, "DMLoco-Trot-v0", 1, 0, _spec(2, action_noise=float("nan")))
    write_dataset("dmloco/t-dart-v0", noisy, "DMLoco-Trot-v0", "test", "test")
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
    driven, keep = record_episodes(expert, "DMLoco-Trot-v0", 2, 0, _spec(60, driver=_CollapsingDriver()))
    assert keep.all()  # falls are what DAgger needs: nothing is filtered out
    for episode in driven:
        steps = len(episode.actions)
        assert 1 < steps < 60 and episode.terminations[-1] and not episode.terminations[:-1].any()
        assert not episode.truncations.any()
        assert episode.observations["state"].shape == (steps + 1, 42)  # single frames, not the driver's history
        assert episode.infos["expert_action"].shape == (steps + 1, 12)
        np.testing.assert_array_equal(episode.actions, 1.0)
        assert not np.allclose(episode.infos["expert_action"][:-1], episode.actions)
    write_dataset("dmloco/t-dagger-v0", driven, "DMLoco-Trot-v0", "test", "test")
    loaded = load_episodes("dmloco/t-dagger-v0")
    np.testing.assert_allclose(loaded[0].action, driven[0].infos["expert_action"][:-1], atol=1e-6)


def test_env_options_reach_the_collection_env():
    def first_labels(phase):
        spec = _spec(30, env_options={"initial_phase": phase})
        episodes, _ = record_episodes(ReferenceController(), "DMLoco-Pace-v0", 2, 0, spec)
        return np.stack([episode.infos["expert_action"][0] for episode in episodes])

    np.testing.assert_array_equal(first_labels(0.0), first_labels(0.0))
    assert not np.allclose(first_labels(0.0), first_labels(0.5), atol=0.05)  # the clock-driven labels moved


def test_clean_collection_records_the_evaluation_loops_episodes():
    """record_episodes runs on the evaluation's rollout loop: same seeds, same robots, same steps."""
    policy = ReferenceController()
    episodes, _ = record_episodes(policy, "DMLoco-Trot-v0", 3, 7, _spec(30))
    records = rollout(policy, "DMLoco-Trot-v0", 3, 7, steps=30)
    for i, episode in enumerate(episodes):
        assert episode.seed == 7 + i
        np.testing.assert_array_equal(episode.infos["base_lin_vel"][1:], records.base_lin_vel[:, i])
        np.testing.assert_array_equal(episode.infos["foot_contact"][1:], records.contacts[:, i])


def test_the_executor_acts_for_the_expert_or_the_driver_and_resets_whole_batches():
    expert, driver = ReferenceController(), _CollapsingDriver()
    clean = LabellingExecutor(expert, _spec(10), seed=0)
    assert clean.privileged_obs and clean.history_length == 0
    driven = LabellingExecutor(expert, _spec(10, driver=driver), seed=0)
    assert driven.privileged_obs and driven.history_length == 5  # the env serves both readers
    with pytest.raises(ValueError, match="mask=None"):
        driven.reset(np.array([True, False]))
