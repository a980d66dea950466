"""DPPO (Ren et al. 2024): PPO over the denoising steps of a diffusion policy, as an SB3 algorithm.

Two-level MDP: every DDIM step of every env step is an action of the inner MDP, and the env's
reward arrives with the last one. A rollout keeps each env step's whole denoising chain and each
step's log-probability (:mod:`dmloco_algos.dppo.policy`). PPO then draws minibatches over
(env step, denoising step) pairs (DPPO v0.6 and later), one ratio per pair, with:

- advantages from GAE over env steps (bootstrapped with V(final observation) on a time limit,
  not on a fall), multiplied by ``gamma_denoising^(K - k - 1)`` for denoising step k and
  normalized per minibatch;
- a clip range per denoising step, from ``clip_base`` at the first finetuned step to
  ``clip_final`` at the last (exponential in between, rate ``clip_rate``; see :func:`clip_schedule`);
- rewards divided by the running std of a discounted return; critic warm-up iterations; a
  ``target_kl`` early stop; separate Adam optimizers for actor and critic.

Every iteration starts all robots afresh, seeded by ``(seed, iteration)``, and draws its noise and
minibatches from generators seeded the same way: an iteration depends only on the networks,
the optimizers and the reward scale it starts from, so a run resumed from a checkpoint at an
iteration boundary continues exactly as it would have.
"""

from __future__ import annotations

import math
import time
from typing import Any, TypeVar

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from stable_baselines3.common.utils import explained_variance
from stable_baselines3.common.vec_env import VecEnv

from dmloco_algos.dppo.buffer import DenoisingRolloutBuffer, PairBatch, RunningReturnScale, compute_gae
from dmloco_algos.dppo.policy import DenoisingNoise, DiffusionActorCriticPolicy
from dmloco_algos.dppo.stats import EpisodeTally, UpdateStats

SelfDPPO = TypeVar("SelfDPPO", bound="DPPO")

SEED_STRIDE: int = 1_000_003
"""Iteration i's env seed is ``seed + i * SEED_STRIDE`` (robot j adds j)."""


def clip_schedule(steps: int, base: float, final: float, rate: float = 3.0) -> np.ndarray:
    """PPO clip range per finetuned denoising step, (steps,): ``base`` at the first, ``final`` at the last.

    clip(i) = base + (final - base) (e^{rate t} - 1) / (e^rate - 1), t = i / (steps - 1). With one
    finetuned step the range is ``base`` (the reference code divides by zero there); with
    ``rate = 0`` the ramp is linear.
    """
    if steps < 1:
        raise ValueError(f"steps={steps} must be at least 1")
    if steps == 1:
        return np.array([base], dtype=np.float64)
    t = np.arange(steps) / (steps - 1)
    ramp = t if rate == 0 else np.expm1(rate * t) / math.expm1(rate)
    return base + (final - base) * ramp


class DPPO(OnPolicyAlgorithm):
    """Diffusion Policy Policy Optimization, finetuning a pretrained diffusion policy online.

    :param policy: ``"DiffusionActorCriticPolicy"`` or the class.
    :param env: an SB3 ``VecEnv`` of history observations (``SB3VecEnv(VectorFrameHistory(...))``),
        whose ``infos`` carry ``terminal_observation`` and ``TimeLimit.truncated``.
    :param learning_rate: the actor's Adam step size, or an SB3 schedule (the paper: 1e-5).
    :param critic_learning_rate: the critic's Adam step size (1e-3).
    :param n_steps: env steps per robot per iteration; every iteration restarts all robots, so
        this is also the longest training episode.
    :param batch_size: (env step, denoising step) pairs per minibatch.
    :param n_epochs: passes over the sampled pairs per iteration (DPPO: 5).
    :param pair_fraction: share of all pairs drawn (without replacement) in each epoch, in (0, 1]:
        fewer gradient steps per env step on a CPU.
    :param gamma: discount over env steps (the paper: 0.9; the authors' code: 0.999).
    :param gae_lambda: GAE lambda (0.95).
    :param gamma_denoising: advantage weight of denoising step k is ``gamma_denoising^(K - k - 1)`` (0.9).
    :param clip_base: PPO clip range at the first finetuned (noisiest) denoising step (0.001, the
        authors' value for this task).
    :param clip_final: PPO clip range at the last denoising step (0.001: no ramp by default; DPPO's
        gym configs ramp 0.001 -> 0.01).
    :param clip_rate: rate of the exponential ramp between them (3).
    :param target_kl: stop an iteration's epochs once a minibatch's approximate KL exceeds this
        (``None``: never; the authors' config: 1).
    :param max_grad_norm: gradient-norm clip of actor and critic.
    :param n_critic_warmup_itr: first iterations that train only the critic.
    :param critic_batch_size: env steps per critic minibatch.
    :param reward_scaling: divide rewards by the running std of the discounted return.
    :param num_inference_steps: K, DDIM steps.
    :param ft_denoising_steps: finetuned last DDIM steps (default: all K).
    :param noise: sampling noise and log-prob floors (:class:`DenoisingNoise`: eta 1, sampling std
        floor 0.04, log-prob std floor 0.1, noise clamp 3, action clamp 1).
    :param train_threads: PyTorch threads of the update (the simulator idles meanwhile).
    :param recompute_old_log_prob: recompute the old log-probs with the pre-update network after the
        rollout (one more forward per pair; ratios of the first minibatch exactly 1) instead of
        keeping the ones the rollout computed with that same network (equal up to float rounding
        between batch shapes, and free).
    :param seed: seeds env resets, sampling noise and minibatches per iteration.
    :param policy_kwargs: further arguments of the policy (network and scheduler configs).
    """

    policy_aliases = {"DiffusionActorCriticPolicy": DiffusionActorCriticPolicy}
    policy: DiffusionActorCriticPolicy

    def __init__(
        self,
        policy: str | type[DiffusionActorCriticPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1e-5,
        critic_learning_rate: float = 1e-3,
        n_steps: int = 200,
        batch_size: int = 2048,
        n_epochs: int = 5,
        pair_fraction: float = 1.0,
        gamma: float = 0.9,
        gae_lambda: float = 0.95,
        gamma_denoising: float = 0.9,
        clip_base: float = 1e-3,
        clip_final: float = 1e-3,
        clip_rate: float = 3.0,
        target_kl: float | None = 1.0,
        max_grad_norm: float = 1.0,
        n_critic_warmup_itr: int = 1,
        critic_batch_size: int = 1024,
        reward_scaling: bool = True,
        num_inference_steps: int = 5,
        ft_denoising_steps: int = 5,
        noise: DenoisingNoise | None = None,
        train_threads: int = 2,
        recompute_old_log_prob: bool = False,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: torch.device | str = "cpu",
        _init_setup_model: bool = True,
    ) -> None:
        policy_kwargs = {
            **(policy_kwargs or {}),
            "num_inference_steps": num_inference_steps,
            "ft_denoising_steps": ft_denoising_steps,
            "noise": noise or DenoisingNoise(),
            "critic_learning_rate": critic_learning_rate,
        }
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            n_steps=n_steps,
            gamma=gamma,
            gae_lambda=gae_lambda,
            ent_coef=0.0,
            vf_coef=1.0,
            max_grad_norm=max_grad_norm,
            use_sde=False,
            sde_sample_freq=-1,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            monitor_wrapper=False,
            _init_setup_model=False,
            supported_action_spaces=(spaces.Box,),
        )
        self.batch_size = int(batch_size)
        self.n_epochs = int(n_epochs)
        self.pair_fraction = float(pair_fraction)
        self.gamma_denoising = float(gamma_denoising)
        self.clip_base, self.clip_final, self.clip_rate = float(clip_base), float(clip_final), float(clip_rate)
        self.target_kl = target_kl
        self.n_critic_warmup_itr = int(n_critic_warmup_itr)
        self.critic_batch_size = int(critic_batch_size)
        self.reward_scaling = bool(reward_scaling)
        self.train_threads = int(train_threads)
        self.recompute_old_log_prob = bool(recompute_old_log_prob)
        self.iteration = 0
        self._check_arguments()
        if _init_setup_model:
            self._setup_model()

    def _check_arguments(self) -> None:
        checks = {
            "batch_size": self.batch_size >= 1,
            "n_epochs": self.n_epochs >= 1,
            "pair_fraction": 0.0 < self.pair_fraction <= 1.0,
            "gamma": 0.0 <= self.gamma <= 1.0,
            "gae_lambda": 0.0 <= self.gae_lambda <= 1.0,
            "gamma_denoising": 0.0 < self.gamma_denoising <= 1.0,
            "clip_base": self.clip_base > 0,
            "clip_final": self.clip_final > 0,
            "n_steps": self.n_steps >= 1,
            "critic_batch_size": self.critic_batch_size >= 1,
            "train_threads": self.train_threads >= 1,
        }
        bad = [name for name, ok in checks.items() if not ok]
        if bad:
            raise ValueError(", ".join(f"{name}={getattr(self, name)}" for name in bad) + " out of range")

    def _setup_model(self) -> None:
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        self.policy = self.policy_class(
            self.observation_space, self.action_space, self.lr_schedule, **self.policy_kwargs
        )
        self.policy = self.policy.to(self.device)
        p = self.policy
        self.rollout_buffer = DenoisingRolloutBuffer.allocate(
            self.n_steps,
            self.n_envs,
            p.history_length,
            p.state_dim,
            p.goal_dim,
            p.num_inference_steps,
            p.action_horizon,
            p.action_dim,
        )
        if getattr(self, "reward_scale", None) is None:  # DPPO.load brings the saved one
            self.reward_scale = RunningReturnScale(self.n_envs, self.gamma)
        self.clip_ranges = clip_schedule(p.ft_denoising_steps, self.clip_base, self.clip_final, self.clip_rate)

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "policy.actor_optimizer", "policy.critic_optimizer"], []

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "rollout_buffer", "clip_ranges"]

    # ------------------------------------------------------------------ seeding per iteration

    @property
    def base_seed(self) -> int:
        return 0 if self.seed is None else int(self.seed)

    def _iteration_generator(self, stream: int) -> torch.Generator:
        return torch.Generator().manual_seed(hash((self.base_seed, self.iteration, stream)) % (2**63))

    def _iteration_rng(self, stream: int) -> np.random.Generator:
        return np.random.default_rng((self.base_seed, self.iteration, stream))

    # ------------------------------------------------------------------ rollouts

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        rollout_buffer: DenoisingRolloutBuffer,
        n_rollout_steps: int,
    ) -> bool:
        """Restart every robot, then run ``n_rollout_steps`` env steps with finetuning noise."""
        self.policy.set_training_mode(False)
        torch.set_num_threads(1)
        env.seed(self.base_seed + self.iteration * SEED_STRIDE)
        obs = env.reset()
        self.reward_scale.restart()
        generator = self._iteration_generator(0)
        episodes = EpisodeTally(self.n_envs)
        episodes.start(obs)
        buffer = rollout_buffer
        callback.on_rollout_start()
        started = time.perf_counter()
        for t in range(n_rollout_steps):
            sample = self.policy.sample(obs, generator)
            with torch.no_grad():
                value = self.policy.predict_values(obs).numpy()
            next_obs, reward, done, infos = env.step(sample.action.numpy())
            self.num_timesteps += self.n_envs
            callback.update_locals(locals())
            if not callback.on_step():
                return False
            self._update_info_buffer(infos, done)
            truncated = np.array([bool(info.get("TimeLimit.truncated", False)) for info in infos]) & done
            terminated = done & ~truncated
            buffer.state[t], buffer.goal[t] = obs["state"], obs["goal"]
            buffer.latents[t], buffer.log_prob[t] = sample.latents.numpy(), sample.log_prob.numpy()
            buffer.value[t], buffer.terminated[t], buffer.truncated[t] = value, terminated, truncated
            buffer.final_value[t] = self._final_values(infos, truncated)
            buffer.reward[t] = self.reward_scale(reward, done) if self.reward_scaling else reward
            episodes.step(next_obs, reward, terminated, done)
            obs = next_obs
        with torch.no_grad():
            self._last_value = self.policy.predict_values(obs).numpy()
        self._last_obs = obs
        self.rollout_stats = episodes.summary()
        self.logger.record("time/rollout_s", time.perf_counter() - started)
        callback.update_locals(locals())
        callback.on_rollout_end()
        return True

    def _final_values(self, infos: list[dict[str, Any]], truncated: np.ndarray) -> np.ndarray:
        values = np.zeros(len(infos), dtype=np.float32)
        rows = np.flatnonzero(truncated)
        if rows.size:
            final = {key: np.stack([infos[i]["terminal_observation"][key] for i in rows]) for key in ("state", "goal")}
            with torch.no_grad():
                values[rows] = self.policy.predict_values(final).numpy()
        return values

    def dump_logs(self, iteration: int = 0) -> None:
        for key, value in getattr(self, "rollout_stats", {}).items():
            self.logger.record(f"rollout/{key}", value)
        super().dump_logs(iteration)

    # ------------------------------------------------------------------ update

    def train(self) -> None:
        """PPO epochs over (env step, denoising step) pairs, each followed by a critic epoch over env steps."""
        started = time.perf_counter()
        buffer, policy = self.rollout_buffer, self.policy
        torch.set_num_threads(self.train_threads)
        policy.set_training_mode(True)
        self._update_learning_rate(policy.actor_optimizer)
        advantage, returns = compute_gae(
            buffer.reward,
            buffer.value,
            buffer.terminated,
            buffer.truncated,
            buffer.final_value,
            self._last_value,
            self.gamma,
            self.gae_lambda,
        )
        pairs = PairBatch(buffer, policy.first_finetuned_step, advantage)
        rng = self._iteration_rng(1)
        used = max(1, int(round(self.pair_fraction * len(pairs))))
        orders = [rng.permutation(len(pairs))[:used] for _ in range(self.n_epochs)]
        stats = UpdateStats(policy.ft_denoising_steps)
        actor_active = self.iteration >= self.n_critic_warmup_itr
        if actor_active and self.recompute_old_log_prob:
            self._recompute_old_log_prob(pairs, orders[0])
        for order in orders:
            if actor_active:
                actor_active = self._actor_epoch(pairs, order, stats)
            self._critic_epoch(buffer, returns, rng, stats)
        self.iteration += 1
        self._n_updates += 1
        stats.record(self.logger, explained_variance(buffer.value.ravel(), returns.ravel()))
        self.logger.record("train/n_updates", self._n_updates)
        self.logger.record("train/actor_trained", float(self.iteration > self.n_critic_warmup_itr))
        self.logger.record("time/update_s", time.perf_counter() - started)
        self.logger.record("time/pairs_per_s", stats.pairs / max(time.perf_counter() - started, 1e-9))
        policy.set_training_mode(False)
        torch.set_num_threads(1)

    def _minibatches(self, order: np.ndarray):
        for start in range(0, len(order), self.batch_size):
            yield order[start : start + self.batch_size]

    @torch.no_grad()
    def _recompute_old_log_prob(self, pairs: PairBatch, first_order: np.ndarray) -> None:
        """Old log-probs from the pre-update network, in the first epoch's minibatches (then the other pairs).

        The first minibatch then sees bit-identical inputs twice, so its ratios are exactly 1.
        """
        rest = np.setdiff1d(np.arange(len(pairs)), first_order, assume_unique=True)
        for chunk in [*self._minibatches(first_order), *self._minibatches(rest)]:
            mb = pairs.take(chunk)
            frames = self.policy.normalizer.normalize_obs(mb.state, mb.goal)
            pairs.old_log_prob[torch.as_tensor(chunk)] = self.policy.log_prob(frames, mb.k, mb.latent, mb.next_latent)

    def _actor_epoch(self, pairs: PairBatch, order: np.ndarray, stats: UpdateStats) -> bool:
        """One pass over the pairs in ``order``; False once a minibatch's KL passes ``target_kl``."""
        policy = self.policy
        for chunk in self._minibatches(order):
            mb = pairs.take(chunk)
            frames = policy.normalizer.normalize_obs(mb.state, mb.goal)
            log_prob = policy.log_prob(frames, mb.k, mb.latent, mb.next_latent)
            log_ratio = log_prob - mb.old_log_prob
            ratio = log_ratio.exp()
            advantage = (mb.advantage - mb.advantage.mean()) / (mb.advantage.std() + 1e-8)
            advantage = advantage * self.gamma_denoising ** (policy.num_inference_steps - mb.k - 1).float()
            step = mb.k - policy.first_finetuned_step
            clip = torch.as_tensor(self.clip_ranges, dtype=torch.float32)[step]
            policy_loss = torch.max(-advantage * ratio, -advantage * torch.clamp(ratio, 1 - clip, 1 + clip)).mean()
            policy.actor_optimizer.zero_grad()
            policy_loss.backward()
            torch.nn.utils.clip_grad_norm_(policy.actor.parameters(), self.max_grad_norm)
            policy.actor_optimizer.step()
            with torch.no_grad():
                approx_kl = float(((ratio - 1) - log_ratio).mean())
                stats.add_actor(float(policy_loss), approx_kl, ratio, step, clip)
            if self.target_kl is not None and approx_kl > self.target_kl:
                stats.early_stop = True
                return False
        return True

    def _critic_epoch(
        self, buffer: DenoisingRolloutBuffer, returns: np.ndarray, rng: np.random.Generator, stats: UpdateStats
    ) -> None:
        policy = self.policy
        state = buffer.state.reshape(-1, *buffer.state.shape[2:])
        goal = buffer.goal.reshape(-1, *buffer.goal.shape[2:])
        targets = torch.as_tensor(returns.reshape(-1))
        order = rng.permutation(len(targets))
        for start in range(0, len(order), self.critic_batch_size):
            rows = order[start : start + self.critic_batch_size]
            value = policy.predict_values({"state": torch.as_tensor(state[rows]), "goal": torch.as_tensor(goal[rows])})
            value_loss = torch.nn.functional.mse_loss(value, targets[rows])
            policy.critic_optimizer.zero_grad()
            value_loss.backward()
            torch.nn.utils.clip_grad_norm_(policy.critic.parameters(), self.max_grad_norm)
            policy.critic_optimizer.step()
            stats.value_losses.append(value_loss.item())

    def learn(
        self: SelfDPPO,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 1,
        tb_log_name: str = "DPPO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfDPPO:
        """Finetune for ``total_timesteps`` env steps (SB3's loop: rollouts, logs, update)."""
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
