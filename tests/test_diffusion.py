"""Diffusion policy: network shapes, sampling, normalizers, data windows, checkpoints, pretraining, evaluation.

Tiny networks and budgets throughout (the whole file runs in well under a minute on a busy CPU).
"""

import argparse
import dataclasses
import json
import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from dmloco_algos.diffusion import (
    ConditionalUnet1D,
    DiffusionBatchPolicy,
    DiffusionPolicy,
    ObservationLayout,
    PolicyNormalizer,
    PretrainConfig,
    SamplerConfig,
    UnetConfig,
    count_parameters,
    load_diffuseloco,
    load_pretrained,
)
from dmloco_algos.diffusion import checkpoint as checkpoint_module
from dmloco_algos.diffusion import policy as policy_module
from dmloco_algos.diffusion.data import EpisodeArrays, HistoryWindows, split_episodes
from dmloco_algos.diffusion.experiments import SMOKE_UNET as TINY
from dmloco_algos.diffusion.network import SameConv1d
from dmloco_algos.diffusion.normalizer import AffineNormalizer
from dmloco_algos.diffusion.pretrain import pretrain, read_summary, ship
from dmloco_gym.evaluation import evaluate_velocity
from dmloco_gym.wrappers import HistoryBuffer

SAMPLE = "dmloco/aliengo-sample-v0"


def tiny_policy(state_horizon: int = 4, action_horizon: int = 1, seed: int = 0) -> DiffusionPolicy:
    torch.manual_seed(seed)
    layout = ObservationLayout(state_horizon=state_horizon, action_horizon=action_horizon)
    return DiffusionPolicy.build(layout, TINY).eval()


def random_history(batch: int, state_horizon: int = 4, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "state": rng.normal(size=(batch, state_horizon, 42)).astype(np.float32),
        "goal": rng.normal(size=(batch, state_horizon, 7)).astype(np.float32),
    }


def tiny_pretrain_config(**overrides) -> PretrainConfig:
    values = dict(
        dataset=SAMPLE,
        state_horizon=4,
        steps=12,
        batch_size=32,
        warmup_steps=2,
        val_every=4,
        val_batches=1,
        checkpoint_every=4,
        log_every=2,
        val_fraction=0.25,
        unet=TINY,
    )
    values.update(overrides)
    return PretrainConfig(**values)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A tiny policy pretrained on the committed sample dataset."""
    run_dir = tmp_path_factory.mktemp("pretrain")
    pretrain(tiny_pretrain_config(steps=20), run_dir, progress=False)
    return run_dir


# ---------------------------------------------------------------------------------- network


@pytest.mark.parametrize("config", [TINY, UnetConfig()], ids=["tiny", "full"])
@pytest.mark.parametrize("action_horizon", [1, 2, 3, 4, 16])
def test_unet_predicts_noise_of_the_action_shape(config, action_horizon):
    network = ConditionalUnet1D(12, 49, 30, config)
    sample = torch.randn(3, action_horizon, 12)
    out = network(sample, torch.tensor([0, 50, 99]), torch.randn(3, 30, 49))
    assert out.shape == (3, action_horizon, 12)
    assert torch.isfinite(out).all()
    out.square().mean().backward()  # gradients reach the encoder at every horizon
    assert network.obs_encoder.mlp[0].weight.grad.abs().sum() > 0


def test_full_size_network_is_the_authors_size():
    parameters = count_parameters(ConditionalUnet1D(12, 49, 30))
    assert 4.5e6 < parameters < 6e6, parameters


@pytest.mark.parametrize("length", range(1, 7))
def test_trimmed_convolution_equals_the_plain_one(length):
    conv = SameConv1d(8, 16, 5)
    x = torch.randn(2, 8, length)
    expected = F.conv1d(x, conv.weight, conv.bias, padding=2)
    with torch.no_grad():  # cached trimmed weights
        torch.testing.assert_close(conv(x), expected)
        conv.weight.add_(1.0)  # the cache follows the weights
        torch.testing.assert_close(conv(x), F.conv1d(x, conv.weight, conv.bias, padding=2))
    torch.testing.assert_close(conv(x), F.conv1d(x, conv.weight, conv.bias, padding=2))  # autograd path


def test_unet_config_rejects_bad_group_count():
    with pytest.raises(ValueError, match="n_groups=8 must divide"):
        UnetConfig(down_dims=(12, 24))


# ---------------------------------------------------------------------------------- sampling


def test_ddim5_uses_timesteps_80_to_0_and_is_deterministic_with_eta_0():
    policy = tiny_policy()
    assert policy.sampling_scheduler.timesteps.tolist() == [80, 60, 40, 20, 0]
    assert policy.sampler == SamplerConfig("ddim", 5, 0.0)
    obs = {key: torch.as_tensor(value) for key, value in random_history(5).items()}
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
    obs = {key: torch.as_tensor(value) for key, value in random_history(2).items()}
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


# ---------------------------------------------------------------------------------- normalizers


def test_normalizers_round_trip_and_survive_zero_variance():
    rng = np.random.default_rng(0)
    state = torch.as_tensor(rng.normal(3.0, 2.0, size=(500, 42)), dtype=torch.float32)
    state[:, 5] = 0.7  # a joint that never moves
    goal = torch.zeros(500, 7)
    goal[:, 3] = 1.0  # single-gait data: constant one-hot columns
    action = torch.as_tensor(rng.uniform(-0.4, 0.9, size=(500, 12)), dtype=torch.float32)
    action[:, 0] = 0.2
    normalizer = PolicyNormalizer(42, 7, 12).fit(state, goal, action)

    for module, data in ((normalizer.state, state), (normalizer.goal, goal), (normalizer.action, action)):
        y = module.normalize(data)
        assert torch.isfinite(y).all()
        torch.testing.assert_close(module.unnormalize(y), data, atol=1e-5, rtol=1e-5)
    assert normalizer.state.spread[5] == 1.0 and normalizer.goal.spread[3] == 1.0
    torch.testing.assert_close(normalizer.state.normalize(state)[:, 6].std(unbiased=False), torch.tensor(1.0))
    scaled = normalizer.action.normalize(action)
    torch.testing.assert_close(scaled[:, 1:].min(0).values, -torch.ones(11))
    torch.testing.assert_close(scaled[:, 1:].max(0).values, torch.ones(11))
    # a zero-filled history frame stays finite
    assert torch.isfinite(normalizer.normalize_obs(torch.zeros(1, 3, 42), torch.zeros(1, 3, 7))).all()
    # statistics are buffers: they travel in the state dict
    copy = PolicyNormalizer(42, 7, 12)
    copy.load_state_dict(normalizer.state_dict())
    torch.testing.assert_close(copy.action.center, normalizer.action.center)
    with pytest.raises(ValueError, match=r"need data of shape \(N, 12\)"):
        AffineNormalizer(12).fit_range(torch.zeros(5, 3))


# ---------------------------------------------------------------------------------- data


def test_windows_show_what_frame_history_shows():
    steps, horizon, chunk = 6, 3, 2
    frames = np.arange(steps + 1, dtype=np.float32)[:, None] + 1.0
    episode = EpisodeArrays(
        state=np.repeat(frames, 42, 1),
        goal=np.repeat(frames, 7, 1) * 10,
        action=np.repeat(np.arange(steps, dtype=np.float32)[:, None], 12, 1),
    )
    windows = HistoryWindows([episode], horizon, chunk)
    assert len(windows) == steps - chunk + 1
    batch = windows.gather(torch.arange(len(windows)))
    buffer = HistoryBuffer(1, horizon, {"state": 42, "goal": 7})
    for t in range(len(windows)):
        seen = buffer.push({"state": episode.state[t][None], "goal": episode.goal[t][None]})
        np.testing.assert_array_equal(batch["state"][t].numpy(), seen["state"][0])
        np.testing.assert_array_equal(batch["goal"][t].numpy(), seen["goal"][0])
        np.testing.assert_array_equal(batch["action"][t, :, 0].numpy(), [t, t + 1])  # a_t .. a_{t+Ta-1}
    assert batch["state"][0, :2].abs().sum() == 0  # zero frames before o_0


def test_validation_split_is_by_episode():
    train, val = split_episodes(40, 0.05, seed=0)
    assert len(val) == 2 and not set(train) & set(val) and len(train) + len(val) == 40
    assert split_episodes(4, 0.05, seed=0)[1] and split_episodes(4, 0.0, seed=0)[1] == []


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
        ObservationLayout(state_horizon=2), UnetConfig(down_dims=(32, 64, 128), n_groups=4, obs_hidden_dims=(128,))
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


# ---------------------------------------------------------------------------------- checkpoints


def test_save_and_load_give_identical_actions(tmp_path):
    policy = tiny_policy()
    policy.normalizer.state.set_statistics(torch.full((42,), 0.5), torch.full((42,), 2.0))
    obs = random_history(4)
    expected, _ = policy.predict(obs, deterministic=True)
    path = policy.save(tmp_path / "policy.pt", metadata={"note": "test"})
    assert not list(tmp_path.glob("*.tmp"))  # the temporary file was renamed away
    loaded = DiffusionPolicy.load(path)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], expected)
    assert loaded.metadata == {"note": "test"}
    torch.testing.assert_close(loaded.normalizer.state.center, policy.normalizer.state.center)

    shipped = DiffusionPolicy.load(policy.save(tmp_path / "fp16.pt", fp16=True))
    payload = torch.load(tmp_path / "fp16.pt", weights_only=True)
    assert payload["weights_dtype"] == "float16" and payload["format_version"] == checkpoint_module.FORMAT_VERSION
    assert all(value.dtype == torch.float16 for value in payload["weights"].values())
    np.testing.assert_allclose(shipped.predict(obs, deterministic=True)[0], expected, atol=0.05)


def test_checkpoints_for_another_layout_are_refused_naming_the_field(tmp_path):
    path = tiny_policy(state_horizon=4).save(tmp_path / "policy.pt")
    env_like = ObservationLayout(state_horizon=30)
    with pytest.raises(ValueError, match="checkpoint state_horizon=4 but the env gives 30"):
        DiffusionPolicy.load(path, observation_space=env_like.observation_space(), action_space=env_like.action_space())
    other_action = ObservationLayout(state_horizon=4, action_dim=10)
    with pytest.raises(ValueError, match="checkpoint action_dim=12 but the env gives 10"):
        DiffusionPolicy.load(
            path, observation_space=other_action.observation_space(), action_space=other_action.action_space()
        )
    with pytest.raises(ValueError, match="checkpoint action_horizon=1 but the env gives 4"):
        DiffusionPolicy.load(path, action_horizon=4)
    matching = ObservationLayout(state_horizon=4)
    DiffusionPolicy.load(path, observation_space=matching.observation_space(), action_space=matching.action_space())

    payload = torch.load(path, weights_only=True)
    payload["format_version"] = checkpoint_module.FORMAT_VERSION + 1
    torch.save(payload, tmp_path / "future.pt")
    with pytest.raises(ValueError, match=f"format_version={checkpoint_module.FORMAT_VERSION + 1} but this code reads"):
        DiffusionPolicy.load(tmp_path / "future.pt")


def test_named_loaders_pick_their_samplers_and_name_the_missing_command(tmp_path, monkeypatch):
    monkeypatch.setattr(policy_module, "PRETRAINED_PATH", tmp_path / "absent.pt")
    for loader in (load_pretrained, load_diffuseloco):
        with pytest.raises(FileNotFoundError, match="dmloco pretrain"):
            loader()
    path = tiny_policy().save(tmp_path / "policy.pt")
    dmloco, diffuseloco = load_pretrained(path), load_diffuseloco(path)
    assert dmloco.policy.sampler == SamplerConfig("ddim", 5, 0.0) and dmloco.deterministic
    assert diffuseloco.policy.sampler == SamplerConfig("ddpm", 100, 0.0) and not diffuseloco.deterministic
    assert dmloco.history_length == 4 and dmloco.privileged_obs is False
    from dmloco_algos.registry import load_policy

    by_path = load_policy(str(path))  # `dmloco evaluate --policy runs/.../checkpoint.pt`
    assert by_path.policy.sampler == SamplerConfig("ddim", 5, 0.0) and by_path.deterministic


# ---------------------------------------------------------------------------------- pretraining


def test_pretrain_writes_checkpoint_summary_and_tensorboard(tiny_run):
    summary = read_summary(tiny_run)
    assert summary["step"] == 20 and math.isfinite(summary["train_loss"]) and math.isfinite(summary["val_loss"])
    assert summary["wall_time_s"] > 0 and summary["peak_memory_mb"] > 0
    assert summary["train_episodes"] == 3 and summary["val_episodes"] == 1  # split by episodes
    assert list((tiny_run / "tb").rglob("events.out.tfevents.*"))
    policy = DiffusionPolicy.load(tiny_run / "policy.pt")
    assert policy.layout.state_horizon == 4 and policy.metadata["dataset"] == SAMPLE
    run_policy = DiffusionPolicy.load(tiny_run / "checkpoint.pt")  # the run checkpoint holds the same EMA policy
    obs = random_history(2)
    np.testing.assert_array_equal(
        run_policy.predict(obs, deterministic=True)[0], policy.predict(obs, deterministic=True)[0]
    )


def test_resume_after_a_kill_repeats_the_uninterrupted_run(tmp_path):
    """On one thread, with every draw from the checkpointed generator, the match is exact."""
    config = tiny_pretrain_config()
    pretrain(config, tmp_path / "whole", progress=False)
    pretrain(config, tmp_path / "killed", progress=False, halt_at_step=6)  # last checkpoint: step 4
    saved = torch.load(tmp_path / "killed" / "checkpoint.pt", weights_only=True)
    assert saved["step"] == 4
    with pytest.raises(ValueError, match="trained with batch_size=32, not 16"):
        pretrain(tiny_pretrain_config(batch_size=16), tmp_path / "killed", resume=True, progress=False)
    pretrain(config, tmp_path / "killed", resume=True, progress=False)

    whole, resumed = read_summary(tmp_path / "whole"), read_summary(tmp_path / "killed")
    assert resumed["step"] == whole["step"] == 12
    assert resumed["history"] == whole["history"]  # same losses at every log point
    a = torch.load(tmp_path / "whole" / "checkpoint.pt", weights_only=True)
    b = torch.load(tmp_path / "killed" / "checkpoint.pt", weights_only=True)
    for part in ("model", "ema"):
        weights_a = a[part] if part == "model" else a[part]["weights"]
        weights_b = b[part] if part == "model" else b[part]["weights"]
        assert all(torch.equal(weights_a[key], weights_b[key]) for key in weights_a), part
    assert a["lr_scheduler"]["last_epoch"] == b["lr_scheduler"]["last_epoch"] == 12
    with pytest.raises(FileNotFoundError, match="without --resume"):
        pretrain(config, tmp_path / "nothing", resume=True, progress=False)


def test_init_from_starts_at_the_checkpoint_and_refuses_another_layout(tiny_run, tmp_path):
    source = DiffusionPolicy.load(tiny_run / "policy.pt")
    # learning rate 0: the finetuned network is the one it started from, normalizer included
    config = tiny_pretrain_config(
        steps=2, learning_rate=0.0, init_from=str(tiny_run / "checkpoint.pt"), dataset=f"{SAMPLE},{SAMPLE}"
    )
    path = pretrain(config, tmp_path / "finetune", progress=False)
    finetuned = DiffusionPolicy.load(path)
    for key, value in source.network.state_dict().items():
        torch.testing.assert_close(finetuned.network.state_dict()[key], value)
    for key, value in source.normalizer.state_dict().items():
        assert torch.equal(finetuned.normalizer.state_dict()[key], value), key
    assert read_summary(tmp_path / "finetune")["train_episodes"] > read_summary(tiny_run)["train_episodes"]  # pooled
    with pytest.raises(ValueError, match="state_horizon=4 but the data gives 5"):
        pretrain(tiny_pretrain_config(state_horizon=5, init_from=str(path)), tmp_path / "other", progress=False)
    with pytest.raises(ValueError, match="unet kernel_size"):
        other_network = dataclasses.replace(TINY, kernel_size=3)
        pretrain(tiny_pretrain_config(init_from=str(path), unet=other_network), tmp_path / "other", progress=False)


def test_cli_pretrains_and_ships(tmp_path):
    from dmloco_algos.diffusion.cli import register

    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    ship_path = tmp_path / "shipped.pt"
    args = parser.parse_args(
        [
            "pretrain",
            "--dataset",
            SAMPLE,
            "--run-dir",
            str(tmp_path / "run"),
            "--steps",
            "2",
            "--batch-size",
            "4",
            "--state-horizon",
            "2",
            "--no-progress",
            "--ship",
            str(ship_path),
        ]
    )
    assert args.action_horizon == 1 and args.seed == 0
    assert args.run(args) == 0
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["step"] == 2
    shipped = DiffusionPolicy.load(ship_path)
    assert shipped.layout.state_horizon == 2 and count_parameters(shipped.network) > 4e6  # the default network
    assert ship(tmp_path / "run", tmp_path / "again.pt").exists()


# ---------------------------------------------------------------------------------- evaluation


def test_batched_adapter_runs_in_evaluate_velocity(tiny_run):
    policy = load_pretrained(tiny_run / "policy.pt")
    result = evaluate_velocity(policy, gaits=("trot",), episodes=1, seed=0)
    assert result["total"]["episodes"] == 1
    assert 0.0 <= result["total"]["success_rate"] <= 1.0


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
        plan = predict_action({key: torch.as_tensor(value) for key, value in obs.items()}, deterministic=True)["action"]
    np.testing.assert_array_equal(np.stack(actions[:4], axis=1), plan.numpy())
    adapter.reset(np.array([False, True, False]))
    adapter(obs)
    assert calls == [3, 3, 1]  # only the reset robot samples again
