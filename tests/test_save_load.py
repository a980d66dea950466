"""SB3's policy contract: ``save(path)`` / ``load(path, device)`` and rebuilding from ``_get_constructor_parameters``.

What ``BasePolicy.save`` / ``load`` and an ``OnPolicyAlgorithm`` (DPPO) rely on: the constructor
parameters alone rebuild the policy, and its state dict then gives the same actions, bit for bit.
Parametrized over the policies that follow the contract.
"""

import inspect

import numpy as np
import pytest
import torch
from diffusion_helpers import random_history, tiny_policy
from stable_baselines3.common.policies import BaseModel
from torch import nn

from dmloco_algos.diffusion import DiffusionPolicy, SamplerConfig


def diffusion_policy(action_horizon: int) -> DiffusionPolicy:
    """A tiny policy with non-default parts everywhere a round trip could lose them."""
    policy = tiny_policy(history_length=3, action_horizon=action_horizon, seed=1)
    policy.normalizer.state.set_statistics(torch.linspace(-1, 1, 42), torch.linspace(0.5, 2, 42))
    policy.normalizer.action.set_statistics(torch.full((12,), 0.1), torch.full((12,), 0.4))
    policy.set_sampler(SamplerConfig("ddim", 10, 0.0, noise_seed=7))
    policy.metadata = {"note": "round trip"}
    return policy


POLICIES = {
    "diffusion-Ta1": lambda: diffusion_policy(1),
    "diffusion-Ta4": lambda: diffusion_policy(4),
}


@pytest.fixture(params=sorted(POLICIES))
def policy(request):
    return POLICIES[request.param]()


def deterministic_actions(policy) -> np.ndarray:
    history_length = policy.observation_space["state"].shape[0]
    return policy.predict(random_history(5, history_length=history_length), deterministic=True)[0]


def assert_same_policy(rebuilt, policy) -> None:
    assert type(rebuilt) is type(policy)
    np.testing.assert_array_equal(deterministic_actions(rebuilt), deterministic_actions(policy))
    assert rebuilt.sampler == policy.sampler and rebuilt.layout == policy.layout
    assert rebuilt.metadata == policy.metadata
    for key, value in policy.state_dict().items():
        assert torch.equal(rebuilt.state_dict()[key], value), key


def test_signatures_are_sb3s():
    for name in ("save", "load"):
        ours = list(inspect.signature(getattr(DiffusionPolicy, name)).parameters.values())
        sb3 = list(inspect.signature(getattr(BaseModel, name)).parameters.values())
        assert [(p.name, p.default) for p in ours] == [(p.name, p.default) for p in sb3], name


def test_save_then_load_gives_identical_deterministic_actions(policy, tmp_path):
    path = tmp_path / "policy.pth"
    assert policy.save(path) is None
    assert not list(tmp_path.glob("*.tmp"))  # written atomically
    saved = torch.load(path, weights_only=False)
    assert set(saved) == {"state_dict", "data"}
    assert_same_policy(DiffusionPolicy.load(path), policy)
    assert_same_policy(DiffusionPolicy.load(path, device="cpu"), policy)


def test_files_are_interchangeable_with_sb3s_own_save_and_load(policy, tmp_path):
    BaseModel.save(policy, str(tmp_path / "sb3.pth"))  # SB3's writer, our reader
    assert_same_policy(DiffusionPolicy.load(tmp_path / "sb3.pth"), policy)
    policy.save(tmp_path / "ours.pth")  # our writer, SB3's reader
    assert_same_policy(BaseModel.load.__func__(DiffusionPolicy, str(tmp_path / "ours.pth")), policy)


def test_constructor_parameters_rebuild_the_policy(policy):
    """What ``BaseAlgorithm`` does: build from the constructor parameters, then load the state dict."""
    params = policy._get_constructor_parameters()
    assert not [name for name, value in params.items() if isinstance(value, nn.Module)]  # plain data only
    rebuilt = type(policy)(**params)
    rebuilt.load_state_dict(policy.state_dict())
    assert_same_policy(rebuilt.eval(), policy)
    # the parameters alone carry the normalizer: no state dict needed for it
    fresh = type(policy)(**params)
    for key, value in policy.normalizer.state_dict().items():
        assert torch.equal(fresh.normalizer.state_dict()[key], value), key
    # and they are a copy: changing the rebuilt policy leaves the original alone
    fresh.normalizer.state.center.add_(1.0)
    assert not torch.equal(fresh.normalizer.state.center, policy.normalizer.state.center)


def test_with_network_shares_the_normalizer(policy):
    twin = policy.with_network(tiny_policy(history_length=3, action_horizon=policy.layout.action_horizon).network)
    assert twin.normalizer is policy.normalizer and twin.sampler == policy.sampler
    assert not torch.equal(
        next(iter(twin.network.state_dict().values())), next(iter(policy.network.state_dict().values()))
    )


def test_the_two_formats_refuse_each_other_by_name(tmp_path):
    policy = tiny_policy()
    policy.save(tmp_path / "sb3.pth")
    policy.save_checkpoint(tmp_path / "versioned.pt")
    with pytest.raises(ValueError, match="a versioned checkpoint: use DiffusionPolicy.load_checkpoint"):
        DiffusionPolicy.load(tmp_path / "versioned.pt")
    with pytest.raises(ValueError, match="DiffusionPolicy.save loads with DiffusionPolicy.load"):
        DiffusionPolicy.load_checkpoint(tmp_path / "sb3.pth")
