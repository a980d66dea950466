"""The diffusion policy: sampling (DDIM-5, DDPM), SB3 predict, the denoising loss, open-loop chunks."""

import numpy as np
import pytest
import torch
from diffusion_helpers import random_history, tensors, tiny_policy

from dmloco_algos.diffusion import (
    DiffusionBatchPolicy,
    DiffusionPolicy,
    ObservationLayout,
    SamplerConfig,
    UnetConfig,
)
from dmloco_algos.diffusion.data import EpisodeArrays, HistoryWindows
from dmloco_gym.policies import as_batch_policy

# ---------------------------------------------------------------------------------- sampling


def test_ddim5_uses_timesteps_80_to_0_and_is_deterministic_with_eta_0():
    policy = tiny_policy()
    assert policy.sampling_scheduler.timesteps.tolist() == [80, 60, 40, 20, 0]
    assert policy.sampler == SamplerConfig("ddim", 5, 0.0)
    obs = tensors(random_history(5))
    with torch.no_grad():
        first = policy.predict_action(obs, deterministic=True)
        second = policy.predict_action(obs, deterministic=True)
        rows = policy.predict_action({key: value[2:4] for key, value in obs.items()}, deterministic=True)
        stochastic = policy.predict_action(obs, generator=torch.Generator().manual_seed(1))
    assert first["action"].shape == first["action_pred"].shape == (5, 1, 12)
    torch.testing.assert_close(first["action"], second["action"], rtol=0, atol=0)
    # the same noise for every row: a row's action does not depend on the batch (up to float rounding)
    torch.testing.assert_close(rows["action"], first["action"][2:4])
    assert not torch.equal(stochastic["action_pred"], first["action_pred"])
    assert first["action"].abs().max() <= 1.0


def test_predict_action_runs_the_denoising_loop_on_the_initial_noise():
    """``_denoise(noise, obs_embedding, generator)`` is the whole sampling loop (the seam the
    sampling module plugs into): predict_action is encode, draw a^K, denoise, unnormalize, clip."""
    policy = tiny_policy()
    obs = tensors(random_history(3))
    with torch.no_grad():
        expected = policy.predict_action(obs, deterministic=True)["action_pred"]
        generator = torch.Generator().manual_seed(policy.sampler.noise_seed)
        embedding = policy.network.encode_obs(policy.normalizer.normalize_obs(obs["state"], obs["goal"]))
        noise = policy.initial_noise(3, generator, shared=True)
        actions = policy.normalizer.action.unnormalize(policy._denoise(noise, embedding, generator))
    torch.testing.assert_close(actions, expected, rtol=0, atol=0)


def test_sb3_predict_on_single_and_batched_histories():
    policy = tiny_policy()
    batch = random_history(3)
    actions, state = policy.predict(batch, deterministic=True)
    assert actions.shape == (3, 12) and state is None
    single, _ = policy.predict({key: value[1] for key, value in batch.items()}, deterministic=True)
    assert single.shape == (12,)
    np.testing.assert_allclose(single, actions[1], atol=1e-5)  # batch-size rounding only
    np.testing.assert_array_equal(policy.predict(batch, deterministic=True)[0], actions)
    assert np.all(np.abs(actions) <= 1.0)


def test_samplers_are_a_configuration_change():
    policy = tiny_policy()
    policy.set_sampler("ddpm", 100)
    assert len(policy.sampling_scheduler.timesteps) == 100 and policy.sampling_scheduler.timesteps[0] == 99
    obs = tensors(random_history(2))
    with torch.no_grad():
        a = policy.predict_action(obs, deterministic=True)["action"]
        b = policy.predict_action(obs, deterministic=True)["action"]
    torch.testing.assert_close(a, b, rtol=0, atol=0)  # DDPM noise comes from the seeded generator too
    policy.set_sampler("ddim", 10)
    assert policy.sampling_scheduler.timesteps.tolist()[:2] == [90, 80]
    with pytest.raises(ValueError, match="eta=0.5 only applies to DDIM"):
        policy.set_sampler("ddpm", 5, eta=0.5)
    with pytest.raises(ValueError, match="exceeds the 100 training timesteps"):
        policy.set_sampler("ddim", 200)


def test_a_network_for_another_history_length_is_refused():
    layout = ObservationLayout(history_length=4)
    other = tiny_policy(history_length=5).network
    with pytest.raises(ValueError, match="observation/action space history_length=4 but the network reads 5"):
        DiffusionPolicy(layout.observation_space(), layout.action_space(), network=other)
    with pytest.raises(ValueError, match="network has sizes"):
        DiffusionPolicy(layout.observation_space(), layout.action_space(), UnetConfig(), network=other)


# ---------------------------------------------------------------------------------- learning


def test_tiny_model_overfits_a_tiny_dataset():
    """150 steps on 16 windows: the denoising loss falls by at least 2x (about 3x is typical)."""
    rng = np.random.default_rng(0)
    episode = EpisodeArrays(
        state=rng.normal(size=(17, 42)).astype(np.float32),
        goal=rng.normal(size=(17, 7)).astype(np.float32),
        action=rng.uniform(-1, 1, size=(16, 12)).astype(np.float32),
    )
    windows = HistoryWindows([episode], 2, 1)
    torch.manual_seed(0)
    policy = DiffusionPolicy.build(
        ObservationLayout(history_length=2), UnetConfig(down_dims=(32, 64, 128), n_groups=4, obs_hidden_dims=(128,))
    )
    policy.normalizer.fit(*windows.real_frames(), windows.actions)
    optimizer = torch.optim.AdamW(policy.network.parameters(), lr=3e-3)
    generator = torch.Generator().manual_seed(0)
    batch = windows.gather(torch.arange(len(windows)).repeat(4))
    losses = []
    for _ in range(150):
        loss = policy.compute_loss(batch, generator)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    first, last = np.mean(losses[:10]), np.mean(losses[-25:])
    assert last < first / 2, (first, last)


# ---------------------------------------------------------------------------------- batched adapter


def test_chunks_play_open_loop_and_rows_resample_after_reset():
    policy = tiny_policy(action_horizon=4)
    calls = []
    predict_action = policy.predict_action

    def counting(obs, *args, **kwargs):
        calls.append(len(obs["state"]))
        return predict_action(obs, *args, **kwargs)

    policy.predict_action = counting
    adapter = DiffusionBatchPolicy(policy)
    obs = random_history(3)
    actions = [adapter(obs) for _ in range(5)]
    assert calls == [3, 3]  # one chunk of 4, then the next chunk
    with torch.no_grad():
        plan = predict_action(tensors(obs), deterministic=True)["action"]
    np.testing.assert_array_equal(np.stack(actions[:4], axis=1), plan.numpy())
    adapter.reset(np.array([False, True, False]))
    adapter(obs)
    assert calls == [3, 3, 1]  # only the reset robot samples again


def test_batched_adapter_is_a_batch_policy():
    adapter = DiffusionBatchPolicy(tiny_policy(history_length=3))
    assert as_batch_policy(adapter) is adapter  # the protocol's attributes are all there
    assert adapter.history_length == 3 and adapter.privileged_obs is False
