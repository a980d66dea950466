"""BetPolicy: overfits a tiny dataset, acts identically after save / load, refuses another layout; training resumes exactly."""

import json

import numpy as np
import pytest
import torch
from bet_helpers import TINY_BET, tiny_bet_policy, toy_windows
from diffusion_helpers import SAMPLE, random_history, tensors

from dmloco_algos.bet import BetPolicy, BetTrainConfig, BetWindows
from dmloco_algos.bet.train import train_bet
from dmloco_algos.diffusion import ObservationLayout
from dmloco_algos.diffusion.data import EpisodeArrays
from dmloco_algos.registry import load_policy


def test_bet_overfits_a_tiny_dataset():
    torch.manual_seed(0)
    batch = toy_windows(count=4)
    policy = tiny_bet_policy()
    policy.normalizer.fit(batch["state"].reshape(-1, 42), batch["goal"].reshape(-1, 7), batch["action"][:, 0])
    policy.bins.centers.copy_(policy.normalizer.action.normalize(batch["action"][:, 0]))  # one bin per toy action
    optimizer = torch.optim.Adam(policy.network.parameters(), lr=3e-3)
    policy.train()
    for _ in range(150):
        loss = policy.compute_loss(batch, focal_gamma=2.0, offset_loss_scale=10.0)
        optimizer.zero_grad()
        loss.total.backward()
        optimizer.step()
    policy.eval()
    with torch.no_grad():
        action = policy.predict_action(batch, deterministic=True)["action"][:, 0]
    assert loss.total.item() < 0.05
    assert torch.allclose(action, batch["action"][:, 0], atol=0.05)


def test_deterministic_takes_the_most_likely_bin_and_sampling_follows_the_softmax():
    policy = tiny_bet_policy()
    history = tensors(random_history(64, history_length=3))
    with torch.no_grad():
        logits, offsets = policy.network(policy.normalizer.normalize_obs(history["state"], history["goal"]))
        best = logits[:, -1].argmax(-1)
        expected = policy.bins.centers[best] + offsets[:, -1][torch.arange(64), best]
        action = policy.predict_action(history, deterministic=True)["action_pred"][:, 0]
        sampled = policy.predict_action(history, generator=torch.Generator().manual_seed(0))["action_pred"][:, 0]
    assert torch.equal(action, expected)
    assert not torch.equal(sampled, action)  # 4 bins: some rows draw another one


def test_save_load_and_checkpoints_give_identical_actions(tmp_path):
    policy = tiny_bet_policy(seed=3)
    history = tensors(random_history(16, history_length=3))
    policy.save(tmp_path / "sb3.pt")
    policy.save_checkpoint(tmp_path / "policy.pt")
    with torch.no_grad():
        expected = policy.predict_action(history, deterministic=True)["action"]
        for loaded in (
            BetPolicy.load(tmp_path / "sb3.pt", device="cpu"),
            BetPolicy.load_checkpoint(tmp_path / "policy.pt"),
        ):
            assert torch.equal(loaded.eval().predict_action(history, deterministic=True)["action"], expected)
    sb3_action, _ = BetPolicy.load(tmp_path / "sb3.pt", device="cpu").predict(random_history(2, 3), deterministic=True)
    assert sb3_action.shape == (2, 12)


def test_layout_checks_refuse_a_mismatched_checkpoint(tmp_path):
    tiny_bet_policy(history_length=3).save_checkpoint(tmp_path / "policy.pt")
    other = ObservationLayout(history_length=5)
    with pytest.raises(ValueError, match="checkpoint history_length=3 but the env gives 5"):
        BetPolicy.load_checkpoint(
            tmp_path / "policy.pt", observation_space=other.observation_space(), action_space=other.action_space()
        )
    torch.save({"format_version": 2, "kind": "dmloco-diffusion-policy"}, tmp_path / "diffusion.pt")
    with pytest.raises(ValueError, match="not a BeT policy"):
        BetPolicy.load_checkpoint(tmp_path / "diffusion.pt")
    with pytest.raises(ValueError, match="bin_centers of shape"):
        BetPolicy(other.observation_space(), other.action_space(), TINY_BET, torch.zeros(3, 12))


def test_windows_give_every_frame_its_action_and_mask_the_frames_before_the_episode():
    episode = EpisodeArrays(
        state=np.zeros((6, 42), np.float32),
        goal=np.zeros((6, 7), np.float32),
        action=np.arange(5, dtype=np.float32)[:, None].repeat(12, 1),
    )
    windows = BetWindows([episode], history_length=3)
    batch = windows.gather(torch.tensor([0, 1, 4]))
    assert batch["action_mask"].tolist() == [[False, False, True], [False, True, True], [True, True, True]]
    assert batch["action_sequence"][..., 0].tolist() == [[0, 0, 0], [0, 0, 1], [2, 3, 4]]
    assert torch.equal(batch["action_sequence"][:, -1], batch["action"][:, 0])


def _tiny_train_config(**overrides) -> BetTrainConfig:
    values = dict(
        dataset=SAMPLE,
        history_length=3,
        n_bins=4,
        n_layers=1,
        n_heads=2,
        embed_dim=16,
        steps=8,
        batch_size=16,
        warmup_steps=2,
        val_every=4,
        checkpoint_every=4,
        log_every=2,
        kmeans_iterations=5,
    )
    return BetTrainConfig(**{**values, **overrides})


def test_training_resumes_bit_for_bit_and_the_file_loads_for_evaluation(tmp_path):
    config = _tiny_train_config()
    whole = train_bet(config, tmp_path / "whole", progress=False)
    train_bet(config, tmp_path / "killed", progress=False, halt_at_step=6)  # checkpoint of step 4 survives
    resumed = train_bet(config, tmp_path / "killed", resume=True, progress=False)
    a, b = BetPolicy.load_checkpoint(whole), BetPolicy.load_checkpoint(resumed)
    for key, value in a.state_dict().items():
        assert torch.equal(value, b.state_dict()[key]), key
    summary = json.loads((tmp_path / "whole" / "summary.json").read_text())
    assert summary["step"] == 8 and summary["val_action_mse"] is not None
    assert (tmp_path / "whole" / "tb").is_dir()
    batch_policy = load_policy(str(whole))
    assert batch_policy.history_length == 3 and not batch_policy.deterministic
    with pytest.raises(ValueError, match="resume: .* was trained with n_bins=4, not 6"):
        train_bet(_tiny_train_config(n_bins=6), tmp_path / "whole", resume=True, progress=False)


def test_the_named_policy_bet_loads_the_shipped_file_or_names_the_command_that_makes_it(tmp_path, monkeypatch):
    from dmloco_algos.bet import policy as policy_module

    monkeypatch.setattr(policy_module, "BET_PATH", tmp_path / "absent.pt")
    with pytest.raises(FileNotFoundError, match="dmloco pretrain-bet .*--ship"):
        load_policy("bet")
    path = tiny_bet_policy().save_checkpoint(tmp_path / "bet.pt")
    monkeypatch.setattr(policy_module, "BET_PATH", path)
    assert load_policy("bet").history_length == 3
