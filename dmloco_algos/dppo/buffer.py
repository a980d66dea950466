"""Rollout storage of DPPO: env steps with their whole denoising chains, and GAE over env steps.

Shapes: T rollout steps, N robots, H history length, K DDIM steps, Ta action horizon, Da action size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass
class DenoisingRolloutBuffer:
    """What one DPPO iteration collects, allocated up front.

    :param state: (T, N, H, Ds) and ``goal`` (T, N, H, Dg): the observation histories.
    :param latents: (T, N, K + 1, Ta, Da): every denoising chain (noise first, action last).
    :param log_prob: (T, N, K): each denoising step's log-probability at sampling time.
    :param reward: (T, N) scaled rewards; ``value`` (T, N): V(s_t) at sampling time.
    :param terminated: (T, N) a real failure (a fall) ended the episode at this step.
    :param truncated: (T, N) the time limit ended it; ``final_value`` (T, N) is then V(last observation).
    """

    state: np.ndarray
    goal: np.ndarray
    latents: np.ndarray
    log_prob: np.ndarray
    reward: np.ndarray
    value: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    final_value: np.ndarray

    @classmethod
    def allocate(
        cls, steps: int, envs: int, history: int, state_dim: int, goal_dim: int, k: int, horizon: int, action_dim: int
    ) -> DenoisingRolloutBuffer:
        """Zeroed storage for ``steps`` x ``envs`` env steps."""

        def zeros(*shape: int, dtype: type = np.float32) -> np.ndarray:
            return np.zeros((steps, envs, *shape), dtype=dtype)

        return cls(
            state=zeros(history, state_dim),
            goal=zeros(history, goal_dim),
            latents=zeros(k + 1, horizon, action_dim),
            log_prob=zeros(k),
            reward=zeros(),
            value=zeros(),
            terminated=zeros(dtype=bool),
            truncated=zeros(dtype=bool),
            final_value=zeros(),
        )

    @property
    def num_steps(self) -> int:
        return self.reward.shape[0]

    @property
    def num_envs(self) -> int:
        return self.reward.shape[1]


def compute_gae(
    reward: np.ndarray,
    value: np.ndarray,
    terminated: np.ndarray,
    truncated: np.ndarray,
    final_value: np.ndarray,
    last_value: np.ndarray,
    gamma: float,
    gae_lambda: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Generalized advantage estimation over env steps, (T, N) advantages and returns.

    An episode that ends at step t is bootstrapped with ``final_value[t]`` = V(its last
    observation) when the time limit ended it (``truncated``) and with 0 after a real
    termination (a fall); the recursion does not cross from one episode into the next. The
    rollout's last step bootstraps from ``last_value`` = V(the observation after it).
    """
    steps = reward.shape[0]
    advantage = np.zeros_like(reward, dtype=np.float64)
    running = np.zeros(reward.shape[1], dtype=np.float64)
    for t in reversed(range(steps)):
        done = terminated[t] | truncated[t]
        following = last_value if t == steps - 1 else value[t + 1]
        next_value = np.where(done, np.where(truncated[t] & ~terminated[t], final_value[t], 0.0), following)
        delta = reward[t] + gamma * next_value - value[t]
        running = delta + gamma * gae_lambda * np.where(done, 0.0, running)
        advantage[t] = running
    advantage = advantage.astype(np.float32)
    return advantage, advantage + value


class RunningReturnScale:
    """Divides rewards by the running std of a discounted return (DPPO's reward scaling).

    :param num_envs: robots; each keeps its own discounted return, reset when its episode ends.
    :param gamma: the return's discount.
    :param epsilon: added to the variance.
    """

    def __init__(self, num_envs: int, gamma: float, epsilon: float = 1e-8) -> None:
        self.gamma = float(gamma)
        self.epsilon = float(epsilon)
        self.returns = np.zeros(num_envs, dtype=np.float64)
        self.mean, self.var, self.count = 0.0, 1.0, 1e-4

    def __call__(self, reward: np.ndarray, done: np.ndarray) -> np.ndarray:
        """Scale one step of rewards (N,) and update the statistics; ``done`` (N,) ends returns."""
        self.returns = self.returns * self.gamma + reward
        self._update(self.returns)
        self.returns[done] = 0.0
        return (reward / np.sqrt(self.var + self.epsilon)).astype(np.float32)

    def restart(self) -> None:
        """Every robot's episode restarts (the iteration's reset)."""
        self.returns[:] = 0.0

    def _update(self, batch: np.ndarray) -> None:
        batch_mean, batch_var, n = float(batch.mean()), float(batch.var()), batch.size
        delta = batch_mean - self.mean
        total = self.count + n
        self.mean += delta * n / total
        self.var = (self.var * self.count + batch_var * n + delta**2 * self.count * n / total) / total
        self.count = total

    def state_dict(self) -> dict[str, float]:
        return {"mean": self.mean, "var": self.var, "count": self.count}

    def load_state_dict(self, state: dict[str, float]) -> None:
        self.mean, self.var, self.count = float(state["mean"]), float(state["var"]), float(state["count"])


class PairBatch:
    """The (env step, denoising step) pairs of a rollout, indexable as minibatches of tensors.

    Pairs are numbered ``(t * N + n) * K' + i`` for env step t, robot n, finetuned step i.
    """

    def __init__(self, buffer: DenoisingRolloutBuffer, first_step: int, advantage: np.ndarray) -> None:
        k_total = buffer.log_prob.shape[-1]
        self.first_step = first_step
        self.steps = k_total - first_step
        rows = buffer.num_steps * buffer.num_envs
        self.state = torch.as_tensor(buffer.state.reshape(rows, *buffer.state.shape[2:]))
        self.goal = torch.as_tensor(buffer.goal.reshape(rows, *buffer.goal.shape[2:]))
        self.latents = torch.as_tensor(buffer.latents.reshape(rows, *buffer.latents.shape[2:]))
        self.old_log_prob = torch.as_tensor(buffer.log_prob.reshape(rows, k_total)[:, first_step:].reshape(-1))
        """(pairs,) log-probs of the sampling network, in pair order."""
        self.advantage = torch.as_tensor(advantage.reshape(rows))

    def __len__(self) -> int:
        return len(self.advantage) * self.steps

    def take(self, pairs: np.ndarray) -> PairMinibatch:
        index = torch.as_tensor(pairs)
        row, k = index // self.steps, index % self.steps + self.first_step
        return PairMinibatch(
            state=self.state[row],
            goal=self.goal[row],
            k=k,
            latent=self.latents[row, k],
            next_latent=self.latents[row, k + 1],
            old_log_prob=self.old_log_prob[index],
            advantage=self.advantage[row],
        )


class PairMinibatch:
    """One minibatch of pairs: histories (B, H, D), grid index k (B,), x_k and x_{k+1} (B, Ta, Da), old log-prob and advantage (B,)."""

    def __init__(self, **tensors: torch.Tensor) -> None:
        for name, value in tensors.items():
            setattr(self, name, value)

    state: torch.Tensor
    goal: torch.Tensor
    k: torch.Tensor
    latent: torch.Tensor
    next_latent: torch.Tensor
    old_log_prob: torch.Tensor
    advantage: torch.Tensor
