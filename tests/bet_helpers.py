"""Tiny BeT policies and data shared by the ``test_bet_*`` files."""

import torch

from dmloco_algos.bet import BetConfig, BetPolicy
from dmloco_algos.diffusion import ObservationLayout

TINY_BET = BetConfig(n_bins=4, n_layers=1, n_heads=2, embed_dim=16, dropout=0.0)

__all__ = ["TINY_BET", "toy_windows", "tiny_bet_policy"]


def tiny_bet_policy(history_length: int = 3, seed: int = 0, config: BetConfig = TINY_BET) -> BetPolicy:
    torch.manual_seed(seed)
    layout = ObservationLayout(history_length=history_length)
    centers = torch.linspace(-0.8, 0.8, config.n_bins)[:, None].repeat(1, layout.action_dim)
    return BetPolicy(layout.observation_space(), layout.action_space(), config, centers).eval()


def toy_windows(count: int = 4, history_length: int = 3, seed: int = 0) -> dict[str, torch.Tensor]:
    """``count`` windows, each with its own observation and its own action at every frame."""
    generator = torch.Generator().manual_seed(seed)
    state = torch.randn(count, 1, 42, generator=generator).expand(-1, history_length, -1).clone()
    goal = torch.randn(count, 1, 7, generator=generator).expand(-1, history_length, -1).clone()
    action = (torch.rand(count, 1, 12, generator=generator) * 1.6 - 0.8).expand(-1, history_length, -1).clone()
    mask = torch.ones(count, history_length, dtype=torch.bool)
    return {"state": state, "goal": goal, "action": action[:, -1:], "action_sequence": action, "action_mask": mask}
