"""The DMLoco diffusion policy: a conditional UNet denoiser with stock diffusers schedulers.

Shapes: B batch, To history length, Ds / Dg / Do state / goal / frame size (42 / 7 / 49),
Ta action horizon, Da action size (12).

The policy is assembled from parts given by configuration (Diffusion Policy style): the
noise-prediction network (:class:`~dmloco_algos.diffusion.network.ConditionalUnet1D`, built
from a :class:`UnetConfig` or passed in; or DiffuseLoco's causal transformer,
:class:`~dmloco_algos.diffusion.transformer.TransformerDenoiser`, from a ``TransformerConfig``), the training noise scheduler (``DDPMScheduler``: 100
steps, ``squaredcos_cap_v2``, epsilon prediction, clean sample clipped to [-1, 1]) and a
sampling scheduler built from the same betas: DDIM (default, 5 steps: timesteps 80, 60, 40,
20, 0, eta = 0) or DDPM with any number of steps. Changing the sampler is a configuration
change (:meth:`DiffusionPolicy.set_sampler`), not a retraining.

Sampling, as in the paper: start from Gaussian noise a^K (B, Ta, Da) and for each sampling
timestep k predict epsilon(a^k, k, S_t, G_t) and step to a^(k-1) with the scheduler; a^0 is
unnormalized to joint-target actions. The observation history is encoded once per sample and
reused by every denoising step.

Deterministic sampling (``deterministic=True``): the initial noise is drawn from a
``torch.Generator`` seeded with ``noise_seed`` on every call, one (1, Ta, Da) draw shared by
every row of the batch, so the action is a function of the observation alone (the same in any
batch, at any row, up to float rounding: matrix products round differently per batch size).
Identical inputs give bit-identical actions. DDIM with eta = 0 adds no further noise; DDPM's
per-step noise comes from the same seeded generator (reproducible for the same batch, but it
depends on the row).

Action chunks (Ta > 1, the paper's ablation) are executed open-loop by
:class:`DiffusionBatchPolicy`: the whole chunk a_t..a_{t+Ta-1} is played before the policy
samples again; SB3's :meth:`~DiffusionPolicy.predict` returns the first action of a chunk.

Two file formats:

* SB3's (:meth:`DiffusionPolicy.save` / :meth:`DiffusionPolicy.load`): ``{"state_dict", "data"}``
  with ``data = _get_constructor_parameters()``, so ``DiffusionPolicy(**data)`` rebuilds the
  policy (what SB3's ``BasePolicy`` and an ``OnPolicyAlgorithm`` such as DPPO rely on);
* the project's versioned checkpoint (:meth:`DiffusionPolicy.save_checkpoint` /
  :meth:`DiffusionPolicy.load_checkpoint`, :mod:`dmloco_algos.diffusion.checkpoint`): atomic,
  ``weights_only``-safe, refusing another observation layout; ``dmloco pretrain`` writes it and
  the shipped assets, ``dmloco evaluate --policy PATH.pt`` and :func:`~dmloco_algos.diffusion.loading.load_pretrained` read it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeVar

import torch
import torch.nn.functional as F
from diffusers import DDPMScheduler
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.utils import get_device
from torch import nn

from dmloco_algos.diffusion.checkpoint import (
    FORMAT_VERSION,
    POLICY_KIND,
    ObservationLayout,
    atomic_torch_save,
    check_layout,
    layout_of_spaces,
    read_policy_payload,
)
from dmloco_algos.diffusion.config import SAMPLERS, NetworkConfig, SamplerConfig, network_config_from_dict
from dmloco_algos.diffusion.network import ConditionalUnet1D
from dmloco_algos.diffusion.networks import build_network
from dmloco_algos.diffusion.normalizer import PolicyNormalizer
from dmloco_algos.diffusion.sampling import DDIMGrid, sample_chain
from dmloco_algos.diffusion.schedulers import make_noise_scheduler, make_sampling_scheduler, scheduler_config

__all__ = [
    "SAMPLERS",
    "CheckpointedPolicy",
    "DiffusionPolicy",
    "SamplerConfig",
    "cpu_state_copy",
    "load_stored_weights",
    "make_noise_scheduler",
    "stored_weights",
]

PolicyT = TypeVar("PolicyT", bound=nn.Module)
_Self = TypeVar("_Self", bound="CheckpointedPolicy")


class CheckpointedPolicy(BasePolicy):
    """SB3 glue shared by the offline-trained action policies (:class:`DiffusionPolicy`, BeT's).

    A subclass defines ``predict_action(observation, deterministic)`` (a dict with ``action``,
    clipped to the action space, and ``action_pred``, both (B, Ta, Da)), ``checkpoint_payload``,
    ``_get_constructor_parameters``, :meth:`read_payload` and :meth:`from_payload`; this class
    gives SB3's ``predict`` path, the SB3 policy files (:meth:`save` / :meth:`load`),
    :meth:`save_checkpoint` and :meth:`load_checkpoint`. Such a policy keeps no state between
    calls (history windows live in ``FrameHistory``, chunk playback in the batch policy).
    """

    @classmethod
    def read_payload(cls, path: str | Path) -> dict[str, Any]:
        """The policy payload of a checkpoint of this kind, its kind and version checked."""
        raise NotImplementedError

    @classmethod
    def from_payload(cls: type[_Self], payload: dict[str, Any], device: str = "cpu") -> _Self:
        """Rebuild a policy from ``checkpoint_payload`` output, in eval mode."""
        raise NotImplementedError

    def clipped(self, action_pred: torch.Tensor) -> dict[str, torch.Tensor]:
        """``predict_action``'s result: ``action_pred`` and its copy clipped to the action space."""
        low = torch.as_tensor(self.action_space.low, device=self.device)
        high = torch.as_tensor(self.action_space.high, device=self.device)
        return {"action": torch.clamp(action_pred, low, high), "action_pred": action_pred}

    def _predict(self, observation: dict[str, torch.Tensor], deterministic: bool = False) -> torch.Tensor:
        """SB3: the first action of the predicted chunk, (B, Da)."""
        return self.predict_action(observation, deterministic=deterministic)["action"][:, 0]

    def forward(self, observation: dict[str, torch.Tensor], deterministic: bool = False) -> torch.Tensor:
        return self._predict(observation, deterministic)

    def set_training_mode(self, mode: bool) -> None:
        """SB3 calls this on every ``predict``; switching only when the mode changes saves a walk
        over all modules per action."""
        if self.training != mode:
            self.train(mode)

    def reset(self) -> None:
        """The policy keeps no state between calls."""

    def save(self, path: str | Path) -> None:
        """SB3: write ``{"state_dict", "data": constructor parameters}`` (atomically); :meth:`load` reads it.

        For the versioned, ``weights_only``-safe checkpoint that ``dmloco evaluate`` and the
        shipped assets use, see :meth:`save_checkpoint`.
        """
        atomic_torch_save({"state_dict": self.state_dict(), "data": self._get_constructor_parameters()}, path)

    @classmethod
    def load(cls: type[_Self], path: str | Path, device: torch.device | str = "auto") -> _Self:
        """SB3: rebuild a policy written by :meth:`save`, on ``device``.

        A versioned checkpoint (:meth:`save_checkpoint`, the shipped assets) is refused with a
        pointer to ``load_checkpoint``.
        """
        device = get_device(device)
        saved = torch.load(path, map_location=device, weights_only=False)  # the spaces are pickled objects
        if not isinstance(saved, dict) or not {"state_dict", "data"} <= saved.keys():
            versioned = isinstance(saved, dict) and "format_version" in saved
            hint = f" (a versioned checkpoint: use {cls.__name__}.load_checkpoint)" if versioned else ""
            raise ValueError(f"{path} is not an SB3 policy file with 'state_dict' and 'data'{hint}")
        policy = cls(**saved["data"])
        policy.load_state_dict(saved["state_dict"])
        return policy.to(device)

    def save_checkpoint(self, path: str | Path, fp16: bool = False, metadata: dict[str, Any] | None = None) -> Path:
        """Write the versioned checkpoint (``checkpoint_payload``) atomically (temporary file + ``os.replace``)."""
        return atomic_torch_save(self.checkpoint_payload(fp16=fp16, metadata=metadata), path)

    @classmethod
    def load_checkpoint(
        cls: type[_Self],
        path: str | Path,
        device: str = "cpu",
        observation_space: spaces.Dict | None = None,
        action_space: spaces.Box | None = None,
        action_horizon: int | None = None,
    ) -> _Self:
        """Load a versioned policy (or training-run) checkpoint (:meth:`read_payload`), in eval mode.

        With ``observation_space`` / ``action_space`` (the env's, history-wrapped) and
        ``action_horizon``, a checkpoint made for another layout is refused with an error that
        names the differing field (``checkpoint history_length=10 but the env gives 30``).
        """
        payload = cls.read_payload(path)
        layout = ObservationLayout.from_dict(payload["layout"])
        expected: dict[str, int] = {}
        if observation_space is not None or action_space is not None:
            if observation_space is None or action_space is None:
                raise ValueError("pass both observation_space and action_space to check a checkpoint against an env")
            expected.update(layout_of_spaces(observation_space, action_space))
        if action_horizon is not None:
            expected["action_horizon"] = action_horizon
        check_layout(layout, expected)
        return cls.from_payload(payload, device)


class DiffusionPolicy(CheckpointedPolicy):
    """Diffusion policy over action sequences, conditioned on the state and goal history.

    Every constructor argument is plain data (spaces, configs, tensors), so the policy rebuilds
    from :meth:`_get_constructor_parameters` alone: SB3's ``save`` / ``load`` and
    ``BaseAlgorithm.load`` work on it. The network is built here, from ``unet``.

    :param observation_space: history observation space: ``state`` (To, Ds), ``goal`` (To, Dg)
        (``FrameHistory(env, To).observation_space``; extra keys are ignored).
    :param action_space: ``Box(-1, 1, (Da,))``; sampled actions are clipped to it.
    :param unet: sizes of the noise predictor: a :class:`UnetConfig` (the authors' ~5 M parameters when
        None) or a :class:`~dmloco_algos.diffusion.config.TransformerConfig` (DiffuseLoco's causal
        transformer, :mod:`dmloco_algos.diffusion.transformer`); the network is built by ``build_network``.
    :param noise_scheduler_config: the training ``DDPMScheduler``'s config
        (:func:`~dmloco_algos.diffusion.schedulers.scheduler_config`; :func:`make_noise_scheduler`'s when None).
    :param normalizer_statistics: ``PolicyNormalizer.state_dict()`` (fit with :meth:`PolicyNormalizer.fit`
        before training); identity statistics when None.
    :param action_horizon: Ta, actions per sample (1 in the paper; 4 to 16 in its ablation).
    :param sampler: sampling scheduler and steps (:class:`SamplerConfig`); see :meth:`set_sampler`.
    :param metadata: free-form facts carried with the policy's checkpoints (dataset, step, losses).
    :param network: an existing noise predictor to use instead of building one (it must have the
        sizes of ``unet`` and the spaces); for a policy around another set of weights, see :meth:`with_network`.
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Box,
        unet: NetworkConfig | None = None,
        noise_scheduler_config: dict[str, Any] | None = None,
        normalizer_statistics: dict[str, torch.Tensor] | None = None,
        action_horizon: int = 1,
        sampler: SamplerConfig | None = None,
        metadata: dict[str, Any] | None = None,
        network: nn.Module | None = None,
    ) -> None:
        super().__init__(observation_space, action_space, squash_output=False)
        self.layout = ObservationLayout(
            **layout_of_spaces(observation_space, action_space), action_horizon=action_horizon
        )
        layout = self.layout
        if network is None:
            network = build_network(layout.action_dim, layout.obs_dim, layout.history_length, unet)
        elif unet is not None and network.config != unet:
            raise ValueError(f"network has sizes {network.config} but unet={unet}")
        check_layout(
            layout,
            {"history_length": network.history_length, "action_dim": network.action_dim},
            subject="observation/action space",
            source="the network reads",
        )
        if network.obs_dim != layout.obs_dim:
            raise ValueError(f"network obs_dim={network.obs_dim} but state + goal frames have {layout.obs_dim}")
        self.network = network
        self.noise_scheduler = (
            DDPMScheduler(**noise_scheduler_config) if noise_scheduler_config is not None else make_noise_scheduler()
        )
        self.normalizer = PolicyNormalizer(layout.state_dim, layout.goal_dim, layout.action_dim)
        if normalizer_statistics is not None:
            self.normalizer.load_state_dict(normalizer_statistics)
        self.metadata: dict[str, Any] = dict(metadata or {})
        self.set_sampler(sampler or SamplerConfig())

    @classmethod
    def build(
        cls,
        layout: ObservationLayout,
        unet: NetworkConfig | None = None,
        num_train_timesteps: int = 100,
        sampler: SamplerConfig | None = None,
    ) -> DiffusionPolicy:
        """A fresh (untrained) policy for ``layout`` with default parts."""
        return cls(
            layout.observation_space(),
            layout.action_space(),
            unet,
            scheduler_config(make_noise_scheduler(num_train_timesteps)),
            action_horizon=layout.action_horizon,
            sampler=sampler,
        )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        """SB3: the keyword arguments that rebuild this policy (``type(self)(**params)``; the
        weights then come from ``load_state_dict``). Plain data only: spaces, configs, tensors."""
        return {
            "observation_space": self.observation_space,
            "action_space": self.action_space,
            "unet": self.network.config,
            "noise_scheduler_config": scheduler_config(self.noise_scheduler),
            "normalizer_statistics": cpu_state_copy(self.normalizer.state_dict()),
            "action_horizon": self.layout.action_horizon,
            "sampler": self.sampler,
            "metadata": dict(self.metadata),
        }

    def with_network(self, network: ConditionalUnet1D | nn.Module) -> DiffusionPolicy:
        """A policy around ``network`` (e.g. a training run's EMA copy) that shares this one's
        normalizer module, scheduler config and sampler."""
        params = self._get_constructor_parameters()
        del params["normalizer_statistics"]
        policy = type(self)(**params, network=network)
        policy.normalizer = self.normalizer
        return policy

    # ------------------------------------------------------------------ sampling configuration

    def set_sampler(
        self, sampler: SamplerConfig | str, num_inference_steps: int | None = None, eta: float | None = None
    ) -> DiffusionPolicy:
        """Switch the sampling scheduler: ``set_sampler("ddpm", 100)`` or ``set_sampler(SamplerConfig(...))``."""
        if isinstance(sampler, str):
            current = getattr(self, "sampler", SamplerConfig())
            sampler = SamplerConfig(
                sampler=sampler,
                num_inference_steps=num_inference_steps or current.num_inference_steps,
                eta=(0.0 if sampler == "ddpm" else current.eta) if eta is None else eta,
                noise_seed=current.noise_seed,
            )
        self.sampler = sampler
        self.sampling_scheduler = make_sampling_scheduler(self.noise_scheduler, sampler)
        self._ddim_grid = DDIMGrid.from_scheduler(self.sampling_scheduler) if sampler.sampler == "ddim" else None
        self._step_kwargs = {"eta": sampler.eta} if sampler.sampler == "ddim" else {}
        return self

    # ------------------------------------------------------------------ training

    def compute_loss(self, batch: dict[str, torch.Tensor], generator: torch.Generator | None = None) -> torch.Tensor:
        """The denoising loss: MSE between the injected and the predicted noise.

        :param batch: raw ``state`` (B, To, Ds), ``goal`` (B, To, Dg) and ``action`` (B, Ta, Da).
        :param generator: source of the noise and the diffusion steps (the global RNG when None).
        """
        obs = self.normalizer.normalize_obs(batch["state"], batch["goal"])
        action = self.normalizer.action.normalize(batch["action"])
        noise = torch.randn(action.shape, generator=generator, dtype=action.dtype)
        steps = torch.randint(self.noise_scheduler.config.num_train_timesteps, (action.shape[0],), generator=generator)
        noisy = self.noise_scheduler.add_noise(action, noise, steps)
        return F.mse_loss(self.network(noisy, steps, obs), noise)

    # ------------------------------------------------------------------ inference

    def initial_noise(self, batch: int, generator: torch.Generator | None, shared: bool) -> torch.Tensor:
        """a^K (B, Ta, Da): one draw per row, or (``shared``) one draw for the whole batch."""
        shape = (1 if shared else batch, self.layout.action_horizon, self.layout.action_dim)
        device = generator.device if generator is not None else self.device
        return torch.randn(shape, generator=generator, device=device).to(self.device).expand(batch, -1, -1)

    def _denoise(
        self, noise: torch.Tensor, obs_embedding: torch.Tensor, generator: torch.Generator | None
    ) -> torch.Tensor:
        """The sampling loop: a^K = ``noise`` (B, Ta, Da), conditioned on the encoded history
        ``obs_embedding`` (B, E), stepped by the sampling scheduler to a^0; returns normalized
        actions (B, Ta, Da). DDPM's per-step noise (and DDIM's with eta > 0) comes from ``generator``."""
        scheduler = self.sampling_scheduler
        # one step at a time through ``network.denoise``: the arithmetic DPPO's actor runs, so a
        # finetuned policy acts bit for bit as it did in training (``conditioning`` precomputes the
        # FiLM terms for export graphs; it agrees only to rounding, ~1e-7)
        if self._ddim_grid is not None:  # the DDIM chain DPPO finetunes (bit-identical to diffusers' DDIM)
            timesteps = self._ddim_grid.timesteps
            denoise = lambda k, x: self.network.denoise(x, timesteps[k], obs_embedding)  # noqa: E731
            return sample_chain(denoise, noise, self._ddim_grid, eta=self.sampler.eta, generator=generator).action
        action = noise
        for k in scheduler.timesteps:
            epsilon = self.network.denoise(action, k, obs_embedding)
            action = scheduler.step(epsilon, k, action, generator=generator, **self._step_kwargs).prev_sample
        return action

    def predict_action(
        self, obs: dict[str, torch.Tensor], deterministic: bool = False, generator: torch.Generator | None = None
    ) -> dict[str, torch.Tensor]:
        """Sample action chunks for a batch of histories.

        :param obs: ``state`` (B, To, Ds) and ``goal`` (B, To, Dg), raw (as the env gives them).
        :param deterministic: fixed, seeded noise (see the module docstring); ``generator`` is then ignored.
        :param generator: noise source for stochastic sampling (the global RNG when None).
        :return: ``action_pred`` (B, Ta, Da): the denoised sequence in env units; ``action`` (B, Ta, Da):
            the same clipped to the action space, the chunk to execute.
        """
        state = torch.as_tensor(obs["state"], dtype=torch.float32, device=self.device)
        goal = torch.as_tensor(obs["goal"], dtype=torch.float32, device=self.device)
        if deterministic:
            generator = torch.Generator(device=self.device).manual_seed(self.sampler.noise_seed)
        obs_embedding = self.network.encode_obs(self.normalizer.normalize_obs(state, goal))
        noise = self.initial_noise(state.shape[0], generator, shared=deterministic)
        action_pred = self.normalizer.action.unnormalize(self._denoise(noise, obs_embedding, generator))
        return self.clipped(action_pred)

    # ------------------------------------------------------------------ versioned checkpoints

    def checkpoint_payload(self, fp16: bool = False, metadata: dict[str, Any] | None = None) -> dict[str, Any]:
        """This policy in the versioned format of :mod:`dmloco_algos.diffusion.checkpoint`.

        :param fp16: store the network weights as float16 (half the size, for shipping).
        :param metadata: free-form facts to store with it (dataset, step, losses); :attr:`metadata` when None.
        """
        return {
            "format_version": FORMAT_VERSION,
            "kind": POLICY_KIND,
            "layout": self.layout.to_dict(),
            "network": self.network.config.to_dict(),
            "scheduler": scheduler_config(self.noise_scheduler),
            "sampler": self.sampler.to_dict(),
            **stored_weights(self, fp16, metadata),
        }

    @classmethod
    def from_payload(cls, payload: dict[str, Any], device: str = "cpu") -> DiffusionPolicy:
        """Rebuild a policy from :meth:`checkpoint_payload` output (weights cast to float32)."""
        layout = ObservationLayout.from_dict(payload["layout"])
        policy = cls(
            layout.observation_space(),
            layout.action_space(),
            network_config_from_dict(payload["network"]),
            payload["scheduler"],
            payload["normalizer"],
            action_horizon=layout.action_horizon,
            sampler=SamplerConfig(**payload["sampler"]),
            metadata=payload.get("metadata", {}),
        )
        return load_stored_weights(policy, payload, device)

    @classmethod
    def read_payload(cls, path: str | Path) -> dict[str, Any]:
        """The policy payload of a policy or pretraining-run checkpoint, its kind and version checked."""
        return read_policy_payload(path)


def stored_weights(policy: nn.Module, fp16: bool, metadata: dict[str, Any] | None) -> dict[str, Any]:
    """The entries of a versioned checkpoint payload that hold ``policy``'s normalizer, network
    weights (float16 with ``fp16``) and metadata (``policy.metadata`` when ``metadata`` is None);
    :func:`load_stored_weights` reads them back. ``policy`` has ``normalizer``, ``network`` and ``metadata``."""
    return {
        "normalizer": cpu_state_copy(policy.normalizer.state_dict()),
        "weights": cpu_state_copy(policy.network.state_dict(), torch.float16 if fp16 else torch.float32),
        "weights_dtype": "float16" if fp16 else "float32",
        "metadata": dict(policy.metadata if metadata is None else metadata),
    }


def load_stored_weights(policy: PolicyT, payload: dict[str, Any], device: str = "cpu") -> PolicyT:
    """``policy`` (freshly built from ``payload``) with the payload's network weights, cast to
    float32, on ``device``, in eval mode."""
    policy.network.load_state_dict({key: value.float() for key, value in payload["weights"].items()})
    return policy.to(device).eval()


def cpu_state_copy(tensors: dict[str, torch.Tensor], dtype: torch.dtype | None = None) -> dict[str, torch.Tensor]:
    """Detached CPU copies of a state dict (floating tensors cast to ``dtype`` when given)."""
    return {
        key: value.detach().cpu().to(dtype if dtype is not None and value.is_floating_point() else value.dtype).clone()
        for key, value in tensors.items()
    }
