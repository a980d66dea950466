"""The DMLoco diffusion policy: a conditional UNet denoiser with stock diffusers schedulers.

Shapes: B batch, To state horizon, Ds / Dg / Do state / goal / frame size (42 / 7 / 49),
Ta action horizon, Da action size (12).

The policy is assembled from injected parts (Diffusion Policy style): the noise-prediction
network (:class:`~dmloco_algos.diffusion.network.ConditionalUnet1D`), the training noise
scheduler (``DDPMScheduler``: 100 steps, ``squaredcos_cap_v2``, epsilon prediction, clean
sample clipped to [-1, 1]) and a sampling scheduler built from the same betas: DDIM (default,
5 steps: timesteps 80, 60, 40, 20, 0, eta = 0) or DDPM with any number of steps. Changing the
sampler is a configuration change (:meth:`DiffusionPolicy.set_sampler`), not a retraining.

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
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from diffusers import DDIMScheduler, DDPMScheduler
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy

from dmloco_algos.common.assets import ASSETS_DIR
from dmloco_algos.diffusion.checkpoint import (
    FORMAT_VERSION,
    POLICY_KIND,
    ObservationLayout,
    atomic_torch_save,
    check_layout,
    layout_of_spaces,
    read_policy_payload,
)
from dmloco_algos.diffusion.config import PRETRAINED_DATASET, UnetConfig
from dmloco_algos.diffusion.network import ConditionalUnet1D
from dmloco_algos.diffusion.normalizer import PolicyNormalizer

SAMPLERS: tuple[str, ...] = ("ddim", "ddpm")
PRETRAINED_PATH: Path = ASSETS_DIR / "dmloco_pretrained.pt"
"""The shipped pretrained policy (fp16 EMA weights), written by ``dmloco pretrain --ship``."""


@dataclass(frozen=True)
class SamplerConfig:
    """How actions are sampled.

    :param sampler: ``"ddim"`` or ``"ddpm"``.
    :param num_inference_steps: denoising steps, 1 .. num_train_timesteps (DDIM 5 = timesteps 80, 60, 40, 20, 0).
    :param eta: DDIM's noise level (0: deterministic given the initial noise; 1 while finetuning). DDPM: must be 0.
    :param noise_seed: seed of the fixed initial noise used by ``deterministic=True``.
    """

    sampler: str = "ddim"
    num_inference_steps: int = 5
    eta: float = 0.0
    noise_seed: int = 0

    def __post_init__(self) -> None:
        if self.sampler not in SAMPLERS:
            raise ValueError(f"sampler={self.sampler!r} must be one of {SAMPLERS}")
        if self.num_inference_steps < 1:
            raise ValueError(f"num_inference_steps={self.num_inference_steps} must be at least 1")
        if self.sampler == "ddpm" and self.eta != 0.0:
            raise ValueError(f"eta={self.eta} only applies to DDIM; DDPM's noise level is fixed by its schedule")
        if self.eta < 0:
            raise ValueError(f"eta={self.eta} must be >= 0")

    def to_dict(self) -> dict[str, Any]:
        return {
            "sampler": self.sampler,
            "num_inference_steps": int(self.num_inference_steps),
            "eta": float(self.eta),
            "noise_seed": int(self.noise_seed),
        }


def make_noise_scheduler(num_train_timesteps: int = 100, beta_schedule: str = "squaredcos_cap_v2") -> DDPMScheduler:
    """The training scheduler: epsilon prediction, clean sample clipped to [-1, 1] (the action range)."""
    return DDPMScheduler(
        num_train_timesteps=num_train_timesteps,
        beta_schedule=beta_schedule,
        prediction_type="epsilon",
        clip_sample=True,
    )


def scheduler_config(scheduler: DDPMScheduler) -> dict[str, Any]:
    """A scheduler's public config (what a checkpoint stores to rebuild it)."""
    return {key: value for key, value in dict(scheduler.config).items() if not key.startswith("_")}


def make_sampling_scheduler(noise_scheduler: DDPMScheduler, sampler: SamplerConfig) -> DDIMScheduler | DDPMScheduler:
    """A DDIM or DDPM scheduler on the training betas, with its timesteps set for ``sampler``."""
    cls = DDIMScheduler if sampler.sampler == "ddim" else DDPMScheduler
    scheduler = cls.from_config(scheduler_config(noise_scheduler))
    total = noise_scheduler.config.num_train_timesteps
    if sampler.num_inference_steps > total:
        raise ValueError(f"num_inference_steps={sampler.num_inference_steps} exceeds the {total} training timesteps")
    scheduler.set_timesteps(sampler.num_inference_steps)
    return scheduler


class DiffusionPolicy(BasePolicy):
    """Diffusion policy over action sequences, conditioned on the state and goal history.

    :param observation_space: history observation space: ``state`` (To, Ds), ``goal`` (To, Dg)
        (``FrameHistory(env, To).observation_space``; extra keys are ignored).
    :param action_space: ``Box(-1, 1, (Da,))``; sampled actions are clipped to it.
    :param network: the noise predictor; its ``state_horizon``, ``obs_dim`` and ``action_dim``
        must match the spaces.
    :param noise_scheduler: the training ``DDPMScheduler`` (:func:`make_noise_scheduler`).
    :param normalizer: observation and action statistics (fit with :meth:`PolicyNormalizer.fit`
        before training; identity when omitted).
    :param action_horizon: Ta, actions per sample (1 in the paper; 4 to 16 in its ablation).
    :param sampler: sampling scheduler and steps (:class:`SamplerConfig`); see :meth:`set_sampler`.
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Box,
        network: ConditionalUnet1D,
        noise_scheduler: DDPMScheduler,
        normalizer: PolicyNormalizer | None = None,
        action_horizon: int = 1,
        sampler: SamplerConfig | None = None,
    ) -> None:
        super().__init__(observation_space, action_space, squash_output=False)
        self.layout = ObservationLayout(
            **layout_of_spaces(observation_space, action_space), action_horizon=action_horizon
        )
        check_layout(
            self.layout,
            {"state_horizon": network.state_horizon, "action_dim": network.action_dim},
            subject="observation/action space",
            source="the network reads",
        )
        if network.obs_dim != self.layout.obs_dim:
            raise ValueError(f"network obs_dim={network.obs_dim} but state + goal frames have {self.layout.obs_dim}")
        self.network = network
        self.noise_scheduler = noise_scheduler
        self.normalizer = normalizer or PolicyNormalizer(
            self.layout.state_dim, self.layout.goal_dim, self.layout.action_dim
        )
        self.set_sampler(sampler or SamplerConfig())

    @classmethod
    def build(
        cls,
        layout: ObservationLayout,
        unet: UnetConfig | None = None,
        num_train_timesteps: int = 100,
        sampler: SamplerConfig | None = None,
    ) -> DiffusionPolicy:
        """A fresh (untrained) policy for ``layout`` with default parts."""
        network = ConditionalUnet1D(layout.action_dim, layout.obs_dim, layout.state_horizon, unet)
        return cls(
            layout.observation_space(),
            layout.action_space(),
            network,
            make_noise_scheduler(num_train_timesteps),
            action_horizon=layout.action_horizon,
            sampler=sampler,
        )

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
        return torch.randn(shape, generator=generator).expand(batch, -1, -1)

    def conditional_sample(
        self, obs_embedding: torch.Tensor, noise: torch.Tensor, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """Denoise ``noise`` (B, Ta, Da) given the encoded history (B, E); returns normalized actions (B, Ta, Da)."""
        scheduler = self.sampling_scheduler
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
        action_pred = self.normalizer.action.unnormalize(self.conditional_sample(obs_embedding, noise, generator))
        low = torch.as_tensor(self.action_space.low, device=self.device)
        high = torch.as_tensor(self.action_space.high, device=self.device)
        return {"action": torch.clamp(action_pred, low, high), "action_pred": action_pred}

    def _predict(self, observation: dict[str, torch.Tensor], deterministic: bool = False) -> torch.Tensor:
        """SB3: the first action of a sampled chunk, (B, Da)."""
        return self.predict_action(observation, deterministic=deterministic)["action"][:, 0]

    def forward(self, observation: dict[str, torch.Tensor], deterministic: bool = False) -> torch.Tensor:
        return self._predict(observation, deterministic)

    def set_training_mode(self, mode: bool) -> None:
        """SB3 calls this on every ``predict``; switching only when the mode changes saves a walk
        over all modules per action."""
        if self.training != mode:
            self.train(mode)

    def reset(self) -> None:
        """The policy keeps no state between calls (chunk playback lives in :class:`DiffusionBatchPolicy`)."""

    # ------------------------------------------------------------------ checkpoints

    def checkpoint_payload(self, fp16: bool = False, metadata: dict[str, Any] | None = None) -> dict[str, Any]:
        """This policy in the versioned format of :mod:`dmloco_algos.diffusion.checkpoint`.

        :param fp16: store the network weights as float16 (half the size, for shipping).
        :param metadata: free-form facts to store with it (dataset, step, losses).
        """
        dtype = torch.float16 if fp16 else torch.float32
        return {
            "format_version": FORMAT_VERSION,
            "kind": POLICY_KIND,
            "layout": self.layout.to_dict(),
            "network": self.network.config.to_dict(),
            "scheduler": scheduler_config(self.noise_scheduler),
            "sampler": self.sampler.to_dict(),
            "normalizer": {key: value.detach().cpu().clone() for key, value in self.normalizer.state_dict().items()},
            "weights": {
                key: value.detach().cpu().to(dtype).clone() for key, value in self.network.state_dict().items()
            },
            "weights_dtype": "float16" if fp16 else "float32",
            "metadata": dict(metadata or {}),
        }

    def save(self, path: str | Path, fp16: bool = False, metadata: dict[str, Any] | None = None) -> Path:
        """Write the checkpoint atomically (temporary file + ``os.replace``)."""
        return atomic_torch_save(self.checkpoint_payload(fp16=fp16, metadata=metadata), path)

    @classmethod
    def from_payload(cls, payload: dict[str, Any], device: str = "cpu") -> DiffusionPolicy:
        """Rebuild a policy from :meth:`checkpoint_payload` output (weights cast to float32)."""
        layout = ObservationLayout.from_dict(payload["layout"])
        unet = UnetConfig(**payload["network"])
        scheduler = DDPMScheduler(**payload["scheduler"])
        network = ConditionalUnet1D(layout.action_dim, layout.obs_dim, layout.state_horizon, unet)
        network.load_state_dict({key: value.float() for key, value in payload["weights"].items()})
        normalizer = PolicyNormalizer(layout.state_dim, layout.goal_dim, layout.action_dim)
        normalizer.load_state_dict(payload["normalizer"])
        policy = cls(
            layout.observation_space(),
            layout.action_space(),
            network,
            scheduler,
            normalizer,
            action_horizon=layout.action_horizon,
            sampler=SamplerConfig(**payload["sampler"]),
        )
        policy.metadata = dict(payload.get("metadata", {}))
        return policy.to(device).eval()

    @classmethod
    def load(
        cls,
        path: str | Path,
        device: str = "cpu",
        observation_space: spaces.Dict | None = None,
        action_space: spaces.Box | None = None,
        action_horizon: int | None = None,
    ) -> DiffusionPolicy:
        """Load a policy (or a pretraining run's) checkpoint.

        With ``observation_space`` / ``action_space`` (the env's, history-wrapped) and
        ``action_horizon``, a checkpoint made for another layout is refused with an error that
        names the differing field (``checkpoint state_horizon=10 but the env gives 30``).
        """
        payload = read_policy_payload(path)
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


class DiffusionBatchPolicy:
    """A :class:`DiffusionPolicy` for ``dmloco_gym.evaluation`` (the batched-policy protocol).

    Wrap a policy in this before handing it to the evaluation harness (a bare ``DiffusionPolicy``
    is an ``nn.Module`` whose ``forward`` takes tensors, not the env's arrays).

    ``policy(obs) -> actions`` with ``obs`` a dict of (N, To, ...) histories and actions (N, Da).
    With Ta > 1 every robot plays its sampled chunk open-loop, one action per call, and samples
    a new chunk after Ta calls (or after :meth:`reset` for its row), as in the paper's
    action-horizon ablation. (An env that auto-resets a robot mid-chunk, after a fall, finishes
    the old chunk first; the evaluation no longer counts a fallen robot.)

    :param policy: the diffusion policy (put in eval mode).
    :param deterministic: fixed, seeded noise (the evaluation default); else stochastic sampling.
    :param seed: seeds the generator of stochastic sampling (reproducible runs).
    """

    privileged_obs: bool = False

    def __init__(self, policy: DiffusionPolicy, deterministic: bool = True, seed: int = 0) -> None:
        self.policy = policy.eval()
        self.history_length = policy.layout.state_horizon
        self.deterministic = deterministic
        self.generator = torch.Generator().manual_seed(seed)
        self._plan: np.ndarray | None = None
        self._cursor: np.ndarray | None = None

    def __call__(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        horizon = self.policy.layout.action_horizon
        rows = len(observation["state"])
        if self._plan is None or len(self._plan) != rows:
            self._plan = np.zeros((rows, horizon, self.policy.layout.action_dim), dtype=np.float32)
            self._cursor = np.full(rows, horizon)
        stale = np.flatnonzero(self._cursor >= horizon)
        if stale.size:
            history = {key: torch.as_tensor(np.asarray(observation[key])[stale]) for key in ("state", "goal")}
            with torch.inference_mode():
                chunk = self.policy.predict_action(history, self.deterministic, self.generator)["action"]
            self._plan[stale] = chunk.numpy()
            self._cursor[stale] = 0
        action = self._plan[np.arange(rows), self._cursor]
        self._cursor += 1
        return action

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Drop the remaining chunk of the rows in ``mask`` (all rows when None)."""
        if self._cursor is not None:
            self._cursor[slice(None) if mask is None else np.asarray(mask, dtype=bool)] = (
                self.policy.layout.action_horizon
            )


def _load_shipped(path: Path | None, sampler: SamplerConfig, deterministic: bool) -> DiffusionBatchPolicy:
    path = Path(path) if path is not None else PRETRAINED_PATH
    if not path.exists():
        raise FileNotFoundError(
            f"no pretrained diffusion policy at {path}; train and ship one with "
            f"`dmloco pretrain --dataset {PRETRAINED_DATASET} --run-dir runs/pretrain --ship {path}`"
        )
    return DiffusionBatchPolicy(DiffusionPolicy.load(path).set_sampler(sampler), deterministic=deterministic)


def load_pretrained(path: str | Path | None = None) -> DiffusionBatchPolicy:
    """DMLoco's pretrained policy (the shipped checkpoint), DDIM 5 steps, eta = 0, fixed noise."""
    return _load_shipped(path, SamplerConfig("ddim", 5, 0.0), deterministic=True)


def load_diffuseloco(path: str | Path | None = None) -> DiffusionBatchPolicy:
    """The DiffuseLoco baseline: the same offline recipe (data, network, noise schedule, the same
    pretrained checkpoint), sampled as DiffuseLoco does, with DDPM over all 100 steps and fresh
    noise every call (seeded, so runs repeat).

    We use the 1-D conditional UNet backbone here, not the original's causal transformer: the
    comparison isolates the sampler.
    """
    return _load_shipped(path, SamplerConfig("ddpm", 100, 0.0), deterministic=False)
