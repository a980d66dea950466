"""The causal-transformer denoiser (DiffuseLoco) as a DiffusionPolicy network option."""

import numpy as np
import pytest
import torch
from diffusion_helpers import TINY, random_history, tensors, tiny_pretrain_config

from dmloco_algos.diffusion import DiffusionPolicy, ObservationLayout
from dmloco_algos.diffusion.batch_policy import DiffusionBatchPolicy
from dmloco_algos.diffusion.config import SamplerConfig, TransformerConfig, network_config_from_dict
from dmloco_algos.diffusion.network import ConditionalUnet1D
from dmloco_algos.diffusion.networks import build_network
from dmloco_algos.diffusion.pretrain import pretrain
from dmloco_algos.diffusion.transformer import TransformerDenoiser
from dmloco_algos.registry import load_policy

TINY_TRANSFORMER = TransformerConfig(n_layers=2, n_heads=2, embed_dim=32, attn_dropout=0.0)


def tiny_transformer_policy(history_length: int = 4, action_horizon: int = 8, seed: int = 0) -> DiffusionPolicy:
    torch.manual_seed(seed)
    layout = ObservationLayout(history_length=history_length, action_horizon=action_horizon)
    return DiffusionPolicy.build(layout, TINY_TRANSFORMER, sampler=SamplerConfig("ddpm", 10)).eval()


def test_the_factory_builds_the_network_a_config_names():
    assert isinstance(build_network(12, 49, 4, TINY_TRANSFORMER), TransformerDenoiser)
    assert isinstance(build_network(12, 49, 4, TINY), ConditionalUnet1D)
    assert isinstance(build_network(12, 49, 4), ConditionalUnet1D)
    assert network_config_from_dict(TINY_TRANSFORMER.to_dict()) == TINY_TRANSFORMER
    assert network_config_from_dict(TINY.to_dict()) == TINY  # UNet dicts carry no kind, as before kinds existed
    assert "kind" not in TINY.to_dict()
    with pytest.raises(ValueError, match="network kind='mlp'"):
        network_config_from_dict({"kind": "mlp"})


def test_the_denoiser_is_causal_over_the_action_chunk():
    network = TransformerDenoiser(12, 49, 4, TINY_TRANSFORMER).eval()
    sample = torch.randn(3, 8, 12)
    later = sample.clone()
    later[:, 5:] = torch.randn(3, 3, 12)
    obs, steps = torch.randn(3, 4, 49), torch.tensor([3, 50, 99])
    with torch.no_grad():
        a, b = network(sample, steps, obs), network(later, steps, obs)
    assert torch.allclose(a[:, :5], b[:, :5], atol=1e-6) and not torch.allclose(a[:, 5:], b[:, 5:])


def test_precomputed_conditioning_matches_the_per_step_call():
    network = TransformerDenoiser(12, 49, 4, TINY_TRANSFORMER).eval()
    sample, obs = torch.randn(5, 8, 12), torch.randn(5, 4, 49)
    timesteps = torch.tensor([90, 50, 10])
    with torch.no_grad():
        tokens = network.encode_obs(obs)
        memory = network.conditioning(timesteps, tokens)
        for k, step in enumerate(timesteps):
            assert torch.allclose(
                network.denoise_conditioned(sample, memory[k]), network.denoise(sample, step, tokens), atol=1e-6
            )


def test_the_transformer_denoiser_overfits_a_tiny_dataset():
    policy = tiny_transformer_policy().train()
    generator = torch.Generator().manual_seed(0)
    batch = {
        "state": torch.randn(8, 4, 42, generator=generator),
        "goal": torch.randn(8, 4, 7, generator=generator),
        "action": torch.rand(8, 8, 12, generator=generator) * 1.6 - 0.8,
    }
    optimizer = torch.optim.Adam(policy.network.parameters(), lr=2e-3)
    losses = []
    for _ in range(250):
        loss = policy.compute_loss(batch, torch.Generator().manual_seed(len(losses) % 16))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert np.mean(losses[-16:]) < 0.25 * np.mean(losses[:16])


def test_save_load_and_checkpoints_give_identical_actions(tmp_path):
    policy = tiny_transformer_policy(seed=2)
    history = tensors(random_history(6))
    policy.save(tmp_path / "sb3.pt")
    policy.save_checkpoint(tmp_path / "policy.pt")
    with torch.no_grad():
        expected = policy.predict_action(history, deterministic=True)["action"]
        for loaded in (
            DiffusionPolicy.load(tmp_path / "sb3.pt", device="cpu"),
            DiffusionPolicy.load_checkpoint(tmp_path / "policy.pt"),
        ):
            assert isinstance(loaded.network, TransformerDenoiser)
            assert loaded.network.config == TINY_TRANSFORMER
            assert torch.equal(loaded.eval().predict_action(history, deterministic=True)["action"], expected)


def test_layout_checks_refuse_a_mismatched_checkpoint(tmp_path):
    tiny_transformer_policy(history_length=4, action_horizon=8).save_checkpoint(tmp_path / "policy.pt")
    other = ObservationLayout(history_length=6)
    with pytest.raises(ValueError, match="checkpoint history_length=4 but the env gives 6"):
        DiffusionPolicy.load_checkpoint(
            tmp_path / "policy.pt", observation_space=other.observation_space(), action_space=other.action_space()
        )
    with pytest.raises(ValueError, match="checkpoint action_horizon=8 but the env gives 4"):
        DiffusionPolicy.load_checkpoint(tmp_path / "policy.pt", action_horizon=4)


def test_receding_horizon_plays_action_steps_of_each_chunk():
    policy = tiny_transformer_policy()
    calls = []
    predict = policy.predict_action
    policy.predict_action = lambda *args, **kwargs: calls.append(1) or predict(*args, **kwargs)
    runner = DiffusionBatchPolicy(policy, deterministic=True, action_steps=3)
    for _ in range(7):
        runner(random_history(2))
    assert len(calls) == 3  # steps 0, 3, 6
    with pytest.raises(ValueError, match="action_steps=9 must be in"):
        DiffusionBatchPolicy(policy, action_steps=9)


def test_pretrain_trains_a_transformer_and_evaluation_samples_it_as_diffuseloco(tmp_path):
    config = tiny_pretrain_config(
        model="transformer", transformer=TINY_TRANSFORMER, action_horizon=8, action_steps=4, steps=4
    )
    path = pretrain(config, tmp_path / "run", progress=False)
    loaded = load_policy(str(path))
    assert isinstance(loaded.policy.network, TransformerDenoiser)
    assert loaded.action_steps == 4 and not loaded.deterministic
    assert loaded.policy.sampler == SamplerConfig("ddpm", 10, 0.0)
    with pytest.raises(ValueError, match="has a transformer network, not the --model unet"):
        pretrain(tiny_pretrain_config(init_from=str(path), action_horizon=8), tmp_path / "again", progress=False)
