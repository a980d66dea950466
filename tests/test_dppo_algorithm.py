"""DPPO: GAE, the clip schedule, the ratios, save/load and resume, and learning on a toy task."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from dppo_toys import TARGET, TargetActionVecEnv, pretrain_towards, toy_policy_kwargs

from dmloco_algos.dppo import buffer as dppo_buffer
from dmloco_algos.dppo.buffer import compute_gae
from dmloco_algos.dppo.dppo import DPPO, UpdateStats, clip_schedule


def _model(env=None, **kwargs) -> DPPO:
    settings = dict(
        n_steps=6,
        batch_size=16,
        n_epochs=2,
        n_critic_warmup_itr=0,
        seed=0,
        train_threads=1,
        policy_kwargs=toy_policy_kwargs(),
    )
    settings.update(kwargs)
    return DPPO("DiffusionActorCriticPolicy", env or TargetActionVecEnv(), **settings)


# ---------------------------------------------------------------- advantages


def test_gae_bootstraps_a_truncation_but_not_a_termination():
    reward = np.array([[1.0, 1.0]], dtype=np.float32).T.repeat(2, 1)[:1]  # one step, two robots
    value = np.array([[0.5, 0.5]], dtype=np.float32)
    terminated = np.array([[True, False]])
    truncated = np.array([[False, True]])
    final_value = np.array([[7.0, 7.0]], dtype=np.float32)
    last = np.array([100.0, 100.0], dtype=np.float32)
    advantage, returns = compute_gae(reward, value, terminated, truncated, final_value, last, 0.9, 0.95)
    np.testing.assert_allclose(advantage[0], [1.0 - 0.5, 1.0 + 0.9 * 7.0 - 0.5])
    np.testing.assert_allclose(returns, advantage + value)


def test_gae_does_not_cross_episodes_and_bootstraps_the_rollout_end():
    gamma, lam = 0.9, 0.95
    reward = np.ones((3, 1), dtype=np.float32)
    value = np.array([[1.0], [2.0], [3.0]], dtype=np.float32)
    terminated = np.array([[False], [True], [False]])
    truncated = np.zeros((3, 1), dtype=bool)
    advantage, _ = compute_gae(
        reward, value, terminated, truncated, np.zeros((3, 1), np.float32), np.array([4.0], np.float32), gamma, lam
    )
    a2 = 1 + gamma * 4.0 - 3.0  # last step: bootstrapped from the value after the rollout
    a1 = 1 - 2.0  # a fall: no bootstrap, and step 2 (a new episode) does not flow back
    a0 = (1 + gamma * 2.0 - 1.0) + gamma * lam * a1
    np.testing.assert_allclose(advantage[:, 0], [a0, a1, a2], rtol=1e-6)


# ---------------------------------------------------------------- clip schedule


def test_clip_schedule_runs_from_base_to_final():
    clips = clip_schedule(5, 1e-3, 1e-2, 3.0)
    assert clips[0] == pytest.approx(1e-3) and clips[-1] == pytest.approx(1e-2)
    assert np.all(np.diff(clips) > 0)
    assert clips[2] < (1e-3 + 1e-2) / 2  # exponential: slow start
    np.testing.assert_allclose(clip_schedule(3, 0.1, 0.3, 0.0), [0.1, 0.2, 0.3])


def test_clip_schedule_with_one_step_has_no_division_by_zero():
    assert clip_schedule(1, 1e-3, 1e-2).tolist() == [1e-3]


# ---------------------------------------------------------------- ratios


def _first_ratios(model: DPPO, monkeypatch) -> torch.Tensor:
    seen = []
    original = UpdateStats.add_actor

    def spy(self, loss, kl, ratio, step, clip):
        seen.append(ratio.detach().clone())
        return original(self, loss, kl, ratio, step, clip)

    monkeypatch.setattr(UpdateStats, "add_actor", spy)
    model.learn(model.n_steps * model.n_envs)
    return seen[0]


def test_ratios_are_exactly_one_on_the_first_minibatch_when_recomputed(monkeypatch):
    ratio = _first_ratios(_model(recompute_old_log_prob=True), monkeypatch)
    assert torch.equal(ratio, torch.ones_like(ratio))


def test_rollout_log_probs_give_ratios_of_one_up_to_rounding(monkeypatch):
    ratio = _first_ratios(_model(), monkeypatch)
    assert float((ratio - 1).abs().max()) < 1e-4


# ---------------------------------------------------------------- save, load, resume


def _deterministic_actions(model: DPPO) -> np.ndarray:
    obs = TargetActionVecEnv().reset()
    return model.predict(obs, deterministic=True)[0]


def test_save_load_gives_identical_actions_and_identical_next_updates(tmp_path):
    model = _model()
    model.learn(2 * model.n_steps * model.n_envs)
    model.save(tmp_path / "dppo.zip")
    loaded = DPPO.load(tmp_path / "dppo.zip", env=TargetActionVecEnv(), device="cpu")
    assert loaded.iteration == model.iteration == 2
    np.testing.assert_array_equal(_deterministic_actions(model), _deterministic_actions(loaded))
    assert loaded.reward_scale.state_dict() == model.reward_scale.state_dict()
    for m in (model, loaded):
        m.learn(m.n_steps * m.n_envs, reset_num_timesteps=False)
    for (name, a), b in zip(model.policy.state_dict().items(), loaded.policy.state_dict().values()):
        assert torch.equal(a, b), name
    np.testing.assert_array_equal(_deterministic_actions(model), _deterministic_actions(loaded))


def test_load_rebuilds_the_policy_from_its_constructor_parameters(tmp_path):
    model = _model()
    model.save(tmp_path / "dppo.zip")
    loaded = DPPO.load(tmp_path / "dppo.zip", device="cpu")
    assert loaded.policy.network_config == model.policy.network_config
    assert loaded.policy.ft_denoising_steps == 5 and loaded.policy.frozen is None
    np.testing.assert_array_equal(_deterministic_actions(model), _deterministic_actions(loaded))


def test_frozen_early_steps_run_the_frozen_network_only():
    model = _model(ft_denoising_steps=2)
    policy = model.policy
    assert policy.first_finetuned_step == 3 and policy.frozen is not None
    assert not any(p.requires_grad for p in policy.frozen.parameters())
    calls = {"actor": [], "frozen": []}
    for name, steps in calls.items():
        network = getattr(policy, name)

        def counted(sample, timestep, embedding, _network=network, _steps=steps):
            _steps.append(int(timestep))
            return type(_network).denoise(_network, sample, timestep, embedding)

        network.denoise = counted
    policy.sample(TargetActionVecEnv().reset())
    assert calls == {"frozen": [80, 60, 40], "actor": [20, 0]}  # each step runs one network, once
    del policy.actor.denoise, policy.frozen.denoise
    model.learn(model.n_steps * model.n_envs)  # trains without touching the frozen steps


def test_bad_arguments_name_the_value():
    with pytest.raises(ValueError, match="pair_fraction=0.0"):
        _model(pair_fraction=0.0)
    with pytest.raises(ValueError, match="ft_denoising_steps=6"):
        _model(ft_denoising_steps=6)


# ---------------------------------------------------------------- learning


def test_a_tiny_finetune_moves_a_biased_pretrained_actor_to_the_reward():
    """Pretrained on an action 0.3 off TARGET in each dimension, 15 DPPO iterations must cut the
    deterministic (eta = 0) action's distance to TARGET to under a third, and raise the return."""
    torch.manual_seed(0)
    model = _model(
        TargetActionVecEnv(num_envs=16, length=4),
        n_steps=4,
        batch_size=64,
        n_epochs=4,
        learning_rate=1e-3,
        clip_base=0.1,
        clip_final=0.1,
        target_kl=None,
        gamma=0.0,
    )
    pretrain_towards(model.policy, TARGET + np.array([-0.3, 0.3]))
    before = np.abs(_deterministic_actions(model)[0] - TARGET).sum()
    assert before > 0.4  # biased
    model.learn(4 * 16)
    first_return = model.rollout_stats["return"]
    model.learn(14 * 4 * 16, reset_num_timesteps=False)
    after = np.abs(_deterministic_actions(model)[0] - TARGET).sum()
    assert after < before / 3, (before, after)
    assert model.rollout_stats["return"] > first_return + 0.3


def test_reward_scale_divides_by_the_return_std():
    scale = dppo_buffer.RunningReturnScale(num_envs=2, gamma=0.0)
    for _ in range(200):
        scaled = scale(np.array([2.0, 4.0]), np.array([False, False]))
    assert scale.var == pytest.approx(1.0, rel=0.05)
    np.testing.assert_allclose(scaled, [2.0, 4.0], rtol=0.05)
