"""CASSI: bounded style reward, the gradient penalty's formula, skill sampling, the skill-to-gait map,
and a tiny run that resumes exactly after a SIGKILL."""

from dataclasses import replace

import numpy as np
import pytest
import torch
from test_experts_resume import TINY, whole_and_resumed

from dmloco_algos.cassi.config import CassiConfig
from dmloco_algos.cassi.discriminators import SkillEnsemble, StyleDiscriminator, gradient_penalty, style_reward
from dmloco_algos.cassi.motions import FEATURE_SIZE, ExpertMotions, episode_windows
from dmloco_algos.cassi.policy import CassiPolicy, skill_map
from dmloco_algos.cassi.wrapper import cassi_observation
from dmloco_algos.experts.checkpoint import identify_expert_file
from dmloco_algos.experts.resume import LATEST_MODEL
from dmloco_algos.experts.training import make_training_env, train_expert
from dmloco_algos.registry import load_policy
from dmloco_gym.gaits import GAITS, make_goals

SAMPLE = "dmloco/aliengo-sample-v0"
CASSI_TINY = CassiConfig(
    **{
        name: getattr(TINY, name)
        for name in ("timesteps", "num_envs", "n_steps", "batch_size", "n_epochs", "checkpoint_every", "seed")
    },
    dataset=SAMPLE,
    disc_hidden=[16],
    disc_batch_size=8,
)


def test_style_reward_is_bounded_and_one_exactly_on_expert_scores():
    scores = torch.linspace(-20, 20, 401)
    reward = style_reward(scores)
    assert reward.min() >= 0.0 and reward.max() <= 1.0
    assert style_reward(torch.tensor([1.0])).item() == 1.0
    assert style_reward(torch.tensor([-1.0])).item() == 0.0  # a score of "policy" earns nothing


def test_gradient_penalty_matches_its_formula():
    torch.manual_seed(0)
    linear = torch.nn.Linear(6, 1)
    windows = torch.randn(32, 6)
    # D(x) = w.x + b: dD/dx = w for every window, so the penalty is |w|^2
    assert torch.allclose(gradient_penalty(linear, windows), torch.square(linear.weight).sum())
    style = StyleDiscriminator(6, [8])
    parts = style.loss(windows, torch.randn(32, 6), penalty=5.0)
    expected = parts["expert"] + parts["policy"] + 5.0 * parts["gradient_penalty"]
    assert torch.allclose(parts["loss"], expected)
    x = windows.clone().requires_grad_(True)
    (grad,) = torch.autograd.grad(style(x).sum(), x)
    assert torch.allclose(parts["gradient_penalty"], torch.square(grad).sum(dim=-1).mean())


def test_skill_rewards_are_probabilities_and_disagreement_their_spread():
    torch.manual_seed(0)
    ensemble = SkillEnsemble(10, [8], skills=4, members=3)
    windows, skills = torch.randn(5, 10), torch.tensor([0, 1, 2, 3, 0])
    reward, spread = ensemble.rewards(windows, skills)
    probabilities = torch.softmax(ensemble(windows), dim=-1)[:, torch.arange(5), skills]
    assert torch.allclose(reward, probabilities.mean(0)) and torch.allclose(
        spread, probabilities.std(0, unbiased=False)
    )
    assert reward.min() >= 0 and reward.max() <= 1


def test_windows_of_an_episode_are_its_consecutive_feature_frames():
    states = np.arange(10 * 42, dtype=np.float32).reshape(10, 42)
    windows = episode_windows(states, 3)
    assert windows.shape == (8, 3 * FEATURE_SIZE)
    assert np.array_equal(windows[2].reshape(3, FEATURE_SIZE), states[2:5, :FEATURE_SIZE])
    motions = ExpertMotions(SAMPLE, 8)
    assert len(motions) > 0 and abs(float(motions.normalize(motions.windows).mean())) < 1e-3


def test_the_observation_hides_the_gait_and_the_skill_map_picks_each_gaits_best_skill():
    observation = {
        "state": np.zeros((2, 42), np.float32),
        "goal": make_goals(np.array([[0.5, 0, 0], [1.0, 0, 0]]), np.array([1, 3])),
        "privileged": np.arange(48, dtype=np.float32).reshape(2, 24),
    }
    shown = cassi_observation(observation, np.array([2, 0]), 4)
    assert set(shown) == {"state", "command", "privileged", "skill"}
    assert np.array_equal(shown["skill"], np.eye(4)[[2, 0]]) and shown["privileged"].shape == (2, 12)
    shares = np.array([[0.1, 0.8, 0.0, 0.0], [0.9, 0.0, 0.0, 0.0], [0.0, 0.1, 0.7, 0.0], [0.3, 0.0, 0.0, 0.2]])
    mapping = skill_map(shares)
    assert {g: mapping["gaits"][g]["skill"] for g in GAITS} == {"trot": 1, "bound": 0, "pace": 2, "pronk": 3}
    assert not mapping["gaits"]["pronk"]["emerged"] and not mapping["all_emerged"]

    class Recorder:
        def predict(self, obs, deterministic):
            self.skill = obs["skill"].argmax(axis=1)
            return np.zeros((len(obs["skill"]), 12)), None

    model = Recorder()
    CassiPolicy(model, {g: mapping["gaits"][g]["skill"] for g in GAITS}, 4)(observation)
    assert model.skill.tolist() == [0, 3]  # bound -> skill 0, pronk -> skill 3


def test_skills_are_drawn_per_episode_and_redrawn_when_one_ends():
    venv = make_training_env(CASSI_TINY)
    cassi = venv.venv  # under VecMonitor
    observation = venv.reset()
    assert observation["skill"].shape == (4, CASSI_TINY.skills)
    first = cassi.skills.copy()
    done_seen = False
    for _ in range(300):
        observation, _, done, infos = venv.step(np.random.default_rng(0).uniform(-1, 1, (4, 12)))
        assert np.array_equal(observation["skill"].argmax(1), cassi.skills)
        assert all(0.0 <= info["reward_style"] <= 1.0 for info in infos)
        if done.any():
            done_seen = True
            assert all(0 <= info["skill"] < CASSI_TINY.skills for info in infos)
            break
    assert done_seen and cassi.last_update  # a rollout's worth of steps trained the discriminators
    ended = np.flatnonzero(done)
    assert np.array_equal(cassi.skills[~done], first[~done])  # running episodes keep their skill
    assert len(ended) >= 1
    venv.close()


def test_a_tiny_cassi_run_resumes_exactly_after_sigkill_and_loads_with_its_map(tmp_path):
    whole = whole_and_resumed(CASSI_TINY, tmp_path)
    assert identify_expert_file(whole / LATEST_MODEL).method == "cassi"
    logged = _tensorboard_tags(whole / "tb")
    assert {"cassi/style_loss", "cassi/gradient_penalty", "cassi/skill_loss", "reward/style", "reward/skill"} <= logged
    with pytest.raises(ValueError, match=r"resume: .*skills=6 \(--skills; run: 4\)"):
        train_expert(replace(CASSI_TINY, skills=6, timesteps=640), whole, resume=True, progress=False)
    with pytest.raises(FileNotFoundError, match="dmloco ship-cassi"):
        load_policy(str(whole / LATEST_MODEL))
    from dmloco_algos.cassi.shipping import map_run

    mapping = map_run(whole, episodes=2)
    assert set(mapping["gaits"]) == set(GAITS) and len(mapping["skills"]) == CASSI_TINY.skills
    policy = load_policy(str(whole / LATEST_MODEL))
    env_observation = {
        "state": np.zeros((2, 42), np.float32),
        "goal": make_goals(np.zeros((2, 3)), np.array([0, 2])),
        "privileged": np.zeros((2, 24), np.float32),
    }
    assert policy(env_observation).shape == (2, 12)


def test_config_refuses_what_cassi_cannot_do():
    with pytest.raises(ValueError, match="reference=True"):
        CassiConfig(reference=True)
    with pytest.raises(ValueError, match="gait='trot'"):
        CassiConfig(gait="trot")
    with pytest.raises(ValueError, match="skills=1"):
        CassiConfig(skills=1)


def _tensorboard_tags(folder):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    tags = set()
    for events in folder.rglob("events.out.tfevents.*"):
        accumulator = EventAccumulator(str(events))
        accumulator.Reload()
        tags |= set(accumulator.Tags()["scalars"])
    return tags
