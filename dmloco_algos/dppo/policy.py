"""The actor-critic that DPPO finetunes: a diffusion actor over DDIM denoising steps, and an MLP critic.

Shapes: B batch, H history length, Do = Ds + Dg frame size, K DDIM steps, Ta action horizon,
Da action size. Latents are in the normalized action space.

The actor is the pretrained denoiser. The last ``ft_denoising_steps`` of the K DDIM steps run a
trainable copy; the earlier steps (if any) run a frozen copy of the pretrained network, which is
then the only network those steps ever see, in rollouts and at evaluation alike. With all K
steps finetuned (the default) no frozen network exists at all: nothing would run it.

Each denoising step is an action of DPPO's inner MDP with Gaussian density
N(mean_theta(x_k, k, s), std_k^2) (:mod:`dmloco_algos.diffusion.sampling`): rollouts sample it
with eta = 1 and the std floored at ``min_sampling_std``; log-probabilities floor the std at
``min_logprob_std``. At evaluation the same networks and grid run with eta = 0 from fixed noise.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from diffusers import DDIMScheduler, DDPMScheduler
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from torch import nn

from dmloco_algos.diffusion.config import UnetConfig
from dmloco_algos.diffusion.network import ConditionalUnet1D
from dmloco_algos.diffusion.normalizer import PolicyNormalizer
from dmloco_algos.diffusion.sampling import DDIMGrid, DenoisingChain, chain_log_prob, sample_chain


@dataclass(frozen=True)
class DenoisingNoise:
    """How much noise finetuning rollouts inject, and the std floor of the log-probabilities.

    :param eta: DDIM noise level while finetuning (1: the DDPM-like variance).
    :param min_sampling_std: floor of each denoising step's std when sampling (the paper: 0.04).
    :param min_logprob_std: floor of the std in the log-probabilities (DPPO: 0.1).
    :param noise_clip: the standard-normal draws are clamped to +-this.
    :param final_clip: the clean action (the last latent) is clamped to +-this.
    """

    eta: float = 1.0
    min_sampling_std: float = 0.04
    min_logprob_std: float = 0.1
    noise_clip: float = 3.0
    final_clip: float = 1.0

    def __post_init__(self) -> None:
        for name in ("eta", "min_sampling_std", "min_logprob_std", "noise_clip", "final_clip"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{name}={value} must be a finite number >= 0")
        if self.min_logprob_std <= 0:
            raise ValueError(f"min_logprob_std={self.min_logprob_std} must be > 0 (the log-density divides by it)")


@dataclass
class ActorSample:
    """What one rollout step keeps.

    :param action: (B, Da) the env action (first of the chunk, in env units, clipped to the space).
    :param latents: (B, K + 1, Ta, Da) the denoising chain.
    :param log_prob: (B, K) each step's log-probability under the sampling network.
    """

    action: torch.Tensor
    latents: torch.Tensor
    log_prob: torch.Tensor


def mlp(sizes: Sequence[int], activation: type[nn.Module] = nn.Mish) -> nn.Sequential:
    """Linear layers of ``sizes`` with ``activation`` between them (none after the last)."""
    layers: list[nn.Module] = []
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(n_in, n_out))
        if i < len(sizes) - 2:
            layers.append(activation())
    return nn.Sequential(*layers)


class DiffusionActorCriticPolicy(BasePolicy):
    """SB3 policy of :class:`~dmloco_algos.dppo.DPPO`: diffusion actor, MLP critic V(history).

    Built by SB3's ``_setup_model`` from the spaces and keyword arguments (so ``DPPO.load`` can
    rebuild it); the pretrained weights are copied in by :meth:`load_pretrained`.

    :param observation_space: the history space: ``state`` (H, Ds), ``goal`` (H, Dg).
    :param action_space: ``Box(-1, 1, (Da,))``.
    :param lr_schedule: actor learning rate as a function of the remaining progress (SB3).
    :param network_config: the denoiser's :class:`~dmloco_algos.diffusion.config.UnetConfig` as a dict.
    :param scheduler_config: the training ``DDPMScheduler``'s config (its betas define the DDIM grid).
    :param action_horizon: Ta, actions per sample (the first is executed).
    :param num_inference_steps: K, DDIM steps (5: timesteps 80, 60, 40, 20, 0).
    :param ft_denoising_steps: how many of the last DDIM steps are finetuned (1 .. K).
    :param noise: finetuning noise and log-prob floors (:class:`DenoisingNoise`).
    :param critic_hidden: hidden sizes of the critic MLP.
    :param critic_learning_rate: the critic's Adam step size.
    :param noise_seed: seed of the fixed initial noise of deterministic actions.
    :param use_sde: SB3's flag; must be False.
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Box,
        lr_schedule: Callable[[float], float],
        network_config: dict[str, Any] | None = None,
        scheduler_config: dict[str, Any] | None = None,
        action_horizon: int = 1,
        num_inference_steps: int = 5,
        ft_denoising_steps: int = 5,
        noise: DenoisingNoise | None = None,
        critic_hidden: Sequence[int] = (256, 256),
        critic_learning_rate: float = 1e-3,
        noise_seed: int = 0,
        use_sde: bool = False,
    ) -> None:
        super().__init__(observation_space, action_space, squash_output=False)
        if use_sde:
            raise ValueError("use_sde=True has no meaning for a diffusion actor")
        if not 1 <= ft_denoising_steps <= num_inference_steps:
            raise ValueError(
                f"ft_denoising_steps={ft_denoising_steps} must be in 1..num_inference_steps={num_inference_steps}"
            )
        self.history_length, self.state_dim = observation_space["state"].shape
        self.goal_dim = observation_space["goal"].shape[1]
        self.action_dim = int(action_space.shape[0])
        self.action_horizon = int(action_horizon)
        self.network_config = dict(network_config or UnetConfig().to_dict())
        self.scheduler_config = dict(scheduler_config or {})
        self.num_inference_steps = int(num_inference_steps)
        self.ft_denoising_steps = int(ft_denoising_steps)
        self.noise = noise or DenoisingNoise()
        self.critic_hidden = tuple(int(h) for h in critic_hidden)
        self.critic_learning_rate = float(critic_learning_rate)
        self.noise_seed = int(noise_seed)

        obs_dim = self.state_dim + self.goal_dim
        unet = UnetConfig(**self.network_config)
        self.actor = ConditionalUnet1D(self.action_dim, obs_dim, self.history_length, unet)
        self.frozen = (
            ConditionalUnet1D(self.action_dim, obs_dim, self.history_length, unet).requires_grad_(False)
            if self.ft_denoising_steps < self.num_inference_steps
            else None
        )
        self.normalizer = PolicyNormalizer(self.state_dim, self.goal_dim, self.action_dim)
        self.critic = mlp([self.history_length * obs_dim, *self.critic_hidden, 1])
        scheduler = DDIMScheduler.from_config(DDPMScheduler(**self.scheduler_config).config)
        scheduler.set_timesteps(self.num_inference_steps)
        self.grid = DDIMGrid.from_scheduler(scheduler)
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=lr_schedule(1.0))
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=self.critic_learning_rate)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            network_config=self.network_config,
            scheduler_config=self.scheduler_config,
            action_horizon=self.action_horizon,
            num_inference_steps=self.num_inference_steps,
            ft_denoising_steps=self.ft_denoising_steps,
            noise=self.noise,
            critic_hidden=self.critic_hidden,
            critic_learning_rate=self.critic_learning_rate,
            noise_seed=self.noise_seed,
        )
        return data

    # ------------------------------------------------------------------ construction from stage 1

    def load_pretrained(self, network: ConditionalUnet1D, normalizer: PolicyNormalizer) -> None:
        """Copy the pretrained denoiser into the trainable (and the frozen) network, and its normalizer."""
        state = copy.deepcopy(network.state_dict())
        self.actor.load_state_dict(state)
        if self.frozen is not None:
            self.frozen.load_state_dict(state)
        self.normalizer.load_state_dict(normalizer.state_dict())

    @property
    def first_finetuned_step(self) -> int:
        """Grid index of the first step the trainable network runs (K - ft_denoising_steps)."""
        return self.num_inference_steps - self.ft_denoising_steps

    # ------------------------------------------------------------------ pieces

    def normalized_obs(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """Raw ``state`` (B, H, Ds) and ``goal`` (B, H, Dg) -> normalized frames (B, H, Do)."""
        state = torch.as_tensor(obs["state"], dtype=torch.float32, device=self.device)
        goal = torch.as_tensor(obs["goal"], dtype=torch.float32, device=self.device)
        return self.normalizer.normalize_obs(state, goal)

    def predict_values(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """V(history), (B,)."""
        return self.critic(self.normalized_obs(obs).flatten(1)).squeeze(-1)

    def _denoiser(self, frames: torch.Tensor) -> Callable[[int, torch.Tensor], torch.Tensor]:
        """epsilon(k, x_k) for one batch of normalized histories, each network's encoding computed once."""
        embeddings: dict[int, torch.Tensor] = {}

        def network_for(k: int) -> ConditionalUnet1D:
            return self.actor if k >= self.first_finetuned_step or self.frozen is None else self.frozen

        def denoise(k: int, x: torch.Tensor) -> torch.Tensor:
            network = network_for(k)
            key = id(network)
            if key not in embeddings:
                embeddings[key] = network.encode_obs(frames)
            return network.denoise(x, self.grid.timesteps[k], embeddings[key])

        return denoise

    def _env_action(self, clean: torch.Tensor) -> torch.Tensor:
        """Normalized clean chunk (B, Ta, Da) -> its first action in env units, clipped to the space, (B, Da)."""
        action = self.normalizer.action.unnormalize(clean[:, 0])
        low = torch.as_tensor(self.action_space.low, device=self.device)
        high = torch.as_tensor(self.action_space.high, device=self.device)
        return torch.clamp(action, low, high)

    # ------------------------------------------------------------------ rollouts and evaluation

    @torch.no_grad()
    def sample(self, obs: dict[str, torch.Tensor], generator: torch.Generator | None = None) -> ActorSample:
        """A finetuning action: DDIM with eta > 0, std floored, every latent and log-prob kept."""
        frames = self.normalized_obs(obs)
        batch = frames.shape[0]
        noise = torch.randn((batch, self.action_horizon, self.action_dim), generator=generator)
        denoise = self._denoiser(frames)
        epsilons: list[torch.Tensor] = []

        def recording(k: int, x: torch.Tensor) -> torch.Tensor:
            epsilons.append(denoise(k, x))
            return epsilons[-1]

        n = self.noise
        chain = sample_chain(
            recording, noise, self.grid, n.eta, n.min_sampling_std, n.noise_clip, n.final_clip, generator
        )
        log_prob = torch.stack(
            [
                chain_log_prob(
                    self.grid, k, chain.latents[:, k], chain.latents[:, k + 1], epsilons[k], n.eta, n.min_logprob_std
                )
                for k in range(self.num_inference_steps)
            ],
            dim=1,
        )
        return ActorSample(self._env_action(chain.action), chain.latents, log_prob)

    @torch.no_grad()
    def deterministic_chain(self, obs: dict[str, torch.Tensor]) -> DenoisingChain:
        """The evaluation chain: eta = 0 from the fixed seeded noise, the same networks per step as finetuning."""
        frames = self.normalized_obs(obs)
        generator = torch.Generator(device=self.device).manual_seed(self.noise_seed)
        noise = torch.randn((1, self.action_horizon, self.action_dim), generator=generator)
        noise = noise.expand(frames.shape[0], -1, -1)
        return sample_chain(self._denoiser(frames), noise, self.grid, eta=0.0)

    def _predict(self, observation: dict[str, torch.Tensor], deterministic: bool = False) -> torch.Tensor:
        """SB3: deterministic (evaluation) or finetuning-noise actions, (B, Da)."""
        if deterministic:
            return self._env_action(self.deterministic_chain(observation).action)
        return self.sample(observation).action

    def forward(self, observation: dict[str, torch.Tensor], deterministic: bool = False) -> torch.Tensor:
        return self._predict(observation, deterministic)

    # ------------------------------------------------------------------ training

    def log_prob(
        self, frames: torch.Tensor, k: torch.Tensor, latent: torch.Tensor, next_latent: torch.Tensor
    ) -> torch.Tensor:
        """Log-probabilities (B,) of denoising transitions under the trainable network.

        :param frames: (B, H, Do) normalized histories; ``k`` (B,) grid indices (finetuned steps only);
            ``latent`` / ``next_latent`` (B, Ta, Da): x_k and the latent the rollout drew from it.
        """
        if bool((k < self.first_finetuned_step).any()):
            raise ValueError(f"log_prob of a frozen step: indices {k.tolist()} below {self.first_finetuned_step}")
        epsilon = self.actor.denoise(latent, self.grid.timesteps[k], self.actor.encode_obs(frames))
        n = self.noise
        return chain_log_prob(self.grid, k, latent, next_latent, epsilon, n.eta, n.min_logprob_std)
