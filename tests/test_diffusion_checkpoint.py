"""The versioned checkpoint: round trips, fp16 shipping, layout refusal, version 1 upgrade, the named loaders."""

import numpy as np
import pytest
import torch
from diffusion_helpers import as_version_1, random_history, tiny_policy

from dmloco_algos.diffusion import (
    PRETRAINED_PATH,
    DiffusionPolicy,
    ObservationLayout,
    SamplerConfig,
    load_diffuseloco,
    load_pretrained,
    load_pretrained_ddpm100,
)
from dmloco_algos.diffusion import checkpoint as checkpoint_module
from dmloco_algos.diffusion import loading as loading_module


def test_save_and_load_give_identical_actions(tmp_path):
    policy = tiny_policy()
    policy.normalizer.state.set_statistics(torch.full((42,), 0.5), torch.full((42,), 2.0))
    obs = random_history(4)
    expected, _ = policy.predict(obs, deterministic=True)
    path = policy.save_checkpoint(tmp_path / "policy.pt", metadata={"note": "test"})
    assert not list(tmp_path.glob("*.tmp"))  # the temporary file was renamed away
    loaded = DiffusionPolicy.load_checkpoint(path)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], expected)
    assert loaded.metadata == {"note": "test"}
    torch.testing.assert_close(loaded.normalizer.state.center, policy.normalizer.state.center)

    shipped = DiffusionPolicy.load_checkpoint(policy.save_checkpoint(tmp_path / "fp16.pt", fp16=True))
    payload = torch.load(tmp_path / "fp16.pt", weights_only=True)
    assert payload["weights_dtype"] == "float16" and payload["format_version"] == checkpoint_module.FORMAT_VERSION
    assert all(value.dtype == torch.float16 for value in payload["weights"].values())
    np.testing.assert_allclose(shipped.predict(obs, deterministic=True)[0], expected, atol=0.05)


def test_checkpoints_for_another_layout_are_refused_naming_the_field(tmp_path):
    path = tiny_policy(history_length=4).save_checkpoint(tmp_path / "policy.pt")
    env_like = ObservationLayout(history_length=30)
    with pytest.raises(ValueError, match="checkpoint history_length=4 but the env gives 30; .*--state-horizon 30"):
        DiffusionPolicy.load_checkpoint(
            path, observation_space=env_like.observation_space(), action_space=env_like.action_space()
        )
    other_action = ObservationLayout(history_length=4, action_dim=10)
    with pytest.raises(ValueError, match="checkpoint action_dim=12 but the env gives 10"):
        DiffusionPolicy.load_checkpoint(
            path, observation_space=other_action.observation_space(), action_space=other_action.action_space()
        )
    with pytest.raises(ValueError, match="checkpoint action_horizon=1 but the env gives 4"):
        DiffusionPolicy.load_checkpoint(path, action_horizon=4)
    matching = ObservationLayout(history_length=4)
    DiffusionPolicy.load_checkpoint(
        path, observation_space=matching.observation_space(), action_space=matching.action_space()
    )

    payload = torch.load(path, weights_only=True)
    payload["format_version"] = checkpoint_module.FORMAT_VERSION + 1
    torch.save(payload, tmp_path / "future.pt")
    with pytest.raises(ValueError, match=f"format_version={checkpoint_module.FORMAT_VERSION + 1} but this code reads"):
        DiffusionPolicy.load_checkpoint(tmp_path / "future.pt")


def test_version_1_checkpoints_are_upgraded_and_act_the_same(tmp_path):
    policy = tiny_policy(history_length=3)
    obs = random_history(4, history_length=3)
    torch.save(as_version_1(policy.checkpoint_payload()), tmp_path / "v1.pt")
    loaded = DiffusionPolicy.load_checkpoint(tmp_path / "v1.pt")
    assert loaded.layout.history_length == 3
    np.testing.assert_array_equal(
        loaded.predict(obs, deterministic=True)[0], policy.predict(obs, deterministic=True)[0]
    )
    with pytest.raises(ValueError, match="checkpoint history_length=3 but the env gives 30"):
        env_like = ObservationLayout(history_length=30)
        DiffusionPolicy.load_checkpoint(
            tmp_path / "v1.pt", observation_space=env_like.observation_space(), action_space=env_like.action_space()
        )
    # a run checkpoint nests a policy payload and the config: both are upgraded, the input is not changed
    run_v1 = as_version_1(
        {
            "format_version": 2,
            "kind": "dmloco-pretrain-run",
            "policy": policy.checkpoint_payload(),
            "config": {"history_length": 3, "seed": 0},
        }
    )
    upgraded = checkpoint_module.upgrade_payload(run_v1)
    assert upgraded["format_version"] == upgraded["policy"]["format_version"] == checkpoint_module.FORMAT_VERSION
    assert upgraded["config"] == {"history_length": 3, "seed": 0}
    assert upgraded["policy"]["layout"]["history_length"] == 3 and "state_horizon" not in upgraded["policy"]["layout"]
    assert run_v1["format_version"] == 1 and "state_horizon" in run_v1["config"]


def test_the_shipped_policy_is_a_version_1_file_that_loads():
    payload = torch.load(PRETRAINED_PATH, weights_only=True)
    assert payload["format_version"] == 1 and payload["layout"]["state_horizon"] == 30
    policy = DiffusionPolicy.load_checkpoint(PRETRAINED_PATH)
    assert policy.layout == ObservationLayout(history_length=30)


def test_named_loaders_pick_their_samplers_and_name_the_missing_command(tmp_path, monkeypatch):
    monkeypatch.setattr(loading_module, "PRETRAINED_PATH", tmp_path / "absent.pt")
    monkeypatch.setattr(loading_module, "DIFFUSELOCO_PATH", tmp_path / "absent_transformer.pt")
    for loader in (load_pretrained, load_pretrained_ddpm100):
        with pytest.raises(FileNotFoundError, match="dmloco pretrain --dataset"):
            loader()
    with pytest.raises(FileNotFoundError, match="dmloco pretrain --model transformer"):
        load_diffuseloco()
    path = tiny_policy().save_checkpoint(tmp_path / "policy.pt")
    dmloco, ddpm100 = load_pretrained(path), load_pretrained_ddpm100(path)
    assert dmloco.policy.sampler == SamplerConfig("ddim", 5, 0.0) and dmloco.deterministic
    assert ddpm100.policy.sampler == SamplerConfig("ddpm", 100, 0.0) and not ddpm100.deterministic
    assert dmloco.history_length == 4 and dmloco.privileged_obs is False
    from dmloco_algos.registry import load_policy

    by_path = load_policy(str(path))  # `dmloco evaluate --policy runs/.../checkpoint.pt`
    assert by_path.policy.sampler == SamplerConfig("ddim", 5, 0.0) and by_path.deterministic
