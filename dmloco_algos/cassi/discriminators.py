"""CASSI's two discriminators over windows of motion features.

* :class:`StyleDiscriminator` - AMP's least-squares discriminator (Peng et al. 2021): expert
  windows are pushed to +1, the policy's to -1, with a gradient penalty on expert windows. Its
  style reward ``max(0, 1 - (D - 1)^2 / 4)`` lies in [0, 1].
* :class:`SkillEnsemble` - M classifiers of the latent skill from the same windows, trained with
  cross-entropy on the policy's own windows. The skill reward is the members' mean probability of
  the episode's skill (in [0, 1]); their disagreement (the std of that probability across members)
  is CASSI's exploration bonus.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn


def mlp(inputs: int, hidden: Sequence[int], outputs: int) -> nn.Sequential:
    """ReLU MLP ``inputs -> hidden... -> outputs``."""
    layers: list[nn.Module] = []
    for size in hidden:
        layers += [nn.Linear(inputs, size), nn.ReLU()]
        inputs = size
    return nn.Sequential(*layers, nn.Linear(inputs, outputs))


def style_reward(score: torch.Tensor) -> torch.Tensor:
    """AMP's style reward of discriminator scores: ``max(0, 1 - (D - 1)^2 / 4)``, in [0, 1]."""
    return torch.clamp(1.0 - 0.25 * torch.square(score - 1.0), min=0.0)


def gradient_penalty(discriminator: nn.Module, windows: torch.Tensor) -> torch.Tensor:
    """``mean ||dD/dx||^2`` over ``windows`` (AMP penalizes it on the expert's samples)."""
    windows = windows.detach().requires_grad_(True)
    (gradient,) = torch.autograd.grad(discriminator(windows).sum(), windows, create_graph=True)
    return torch.square(gradient).sum(dim=-1).mean()


class StyleDiscriminator(nn.Module):
    """Least-squares discriminator of expert (+1) against policy (-1) motion windows.

    :param inputs: size of a flattened window.
    :param hidden: hidden layer sizes.
    """

    def __init__(self, inputs: int, hidden: Sequence[int]) -> None:
        super().__init__()
        self.net = mlp(inputs, hidden, 1)

    def forward(self, windows: torch.Tensor) -> torch.Tensor:
        """(B,) scores."""
        return self.net(windows).squeeze(-1)

    def loss(self, expert: torch.Tensor, policy: torch.Tensor, penalty: float) -> dict[str, torch.Tensor]:
        """``E[(D(expert) - 1)^2] + E[(D(policy) + 1)^2] + penalty * E_expert ||grad D||^2`` and its parts."""
        expert_term = torch.square(self(expert) - 1.0).mean()
        policy_term = torch.square(self(policy) + 1.0).mean()
        grad_term = gradient_penalty(self, expert)
        return {
            "loss": expert_term + policy_term + penalty * grad_term,
            "expert": expert_term,
            "policy": policy_term,
            "gradient_penalty": grad_term,
        }

    @torch.no_grad()
    def reward(self, windows: torch.Tensor) -> torch.Tensor:
        """(B,) style rewards in [0, 1]."""
        return style_reward(self(windows))


class SkillEnsemble(nn.Module):
    """``members`` classifiers of the latent skill (of ``skills``) from a motion window.

    :param inputs: size of a flattened window.
    :param hidden: hidden layer sizes of each member.
    :param skills: K.
    :param members: M.
    """

    def __init__(self, inputs: int, hidden: Sequence[int], skills: int, members: int) -> None:
        super().__init__()
        self.members = nn.ModuleList(mlp(inputs, hidden, skills) for _ in range(members))

    def forward(self, windows: torch.Tensor) -> torch.Tensor:
        """(M, B, K) logits."""
        return torch.stack([member(windows) for member in self.members])

    def loss(self, windows: Sequence[torch.Tensor], skills: Sequence[torch.Tensor]) -> torch.Tensor:
        """Sum over members of the cross-entropy on each member's own minibatch (``windows[m]``, ``skills[m]``)."""
        return sum(nn.functional.cross_entropy(member(x), z) for member, x, z in zip(self.members, windows, skills))

    @torch.no_grad()
    def rewards(self, windows: torch.Tensor, skills: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B,) skill reward (mean probability of ``skills`` over members) and (B,) disagreement (its std)."""
        probabilities = torch.softmax(self(windows), dim=-1)  # (M, B, K)
        chosen = probabilities.gather(-1, skills.view(1, -1, 1).expand(len(self.members), -1, 1)).squeeze(-1)
        spread = chosen.std(dim=0, unbiased=False) if len(self.members) > 1 else torch.zeros_like(chosen[0])
        return chosen.mean(dim=0), spread

    @torch.no_grad()
    def predict(self, windows: torch.Tensor) -> torch.Tensor:
        """(B,) the skill the ensemble finds most likely."""
        return torch.softmax(self(windows), dim=-1).mean(dim=0).argmax(dim=-1)
