"""Tiny worlds for the DPPO tests: a bandit-like vector env and a small diffusion actor."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from dmloco_algos.diffusion.policy import make_noise_scheduler, scheduler_config

HISTORY, STATE, GOAL, ACTION = 2, 3, 7, 2
TARGET = np.array([0.4, -0.3], dtype=np.float32)
"""The action the toy task rewards; a freshly initialised actor is biased away from it."""
SMALL_UNET: dict[str, Any] = {
    "down_dims": (16, 32),
    "kernel_size": 3,
    "n_groups": 2,
    "step_embed_dim": 8,
    "obs_embed_dim": 8,
    "obs_hidden_dims": (16,),
    "min_length": 1,
}


class TargetActionVecEnv(VecEnv):
    """N robots, episodes of ``length`` steps; reward ``1 - |a - TARGET|^2`` per step.

    Observations are constant histories (``state`` (H, 3), ``goal`` (H, 7): trot forward at 0.5 m/s); an episode ends by
    time limit (``TimeLimit.truncated``), or, with ``fall_below``, by a "fall" when the reward
    drops under that value.
    """

    def __init__(self, num_envs: int = 8, length: int = 6, fall_below: float | None = None) -> None:
        observation_space = spaces.Dict(
            {
                "state": spaces.Box(-1.0, 1.0, (HISTORY, STATE), np.float32),
                "goal": spaces.Box(-1.0, 1.0, (HISTORY, GOAL), np.float32),
            }
        )
        super().__init__(num_envs, observation_space, spaces.Box(-1.0, 1.0, (ACTION,), np.float32))
        self.length, self.fall_below = length, fall_below
        self.steps = np.zeros(num_envs, dtype=int)
        self.rng = np.random.default_rng(0)
        self._actions: np.ndarray | None = None

    def _obs(self) -> dict[str, np.ndarray]:
        state = np.tile(np.array([0.1, 0.2, 0.3], np.float32), (self.num_envs, HISTORY, 1))
        goal = np.tile(np.array([0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], np.float32), (self.num_envs, HISTORY, 1))
        return {"state": state, "goal": goal}

    def reset(self):
        self.steps[:] = 0
        return self._obs()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        reward = (1.0 - ((self._actions - TARGET) ** 2).sum(-1)).astype(np.float32)
        self.steps += 1
        fell = reward < self.fall_below if self.fall_below is not None else np.zeros(self.num_envs, bool)
        timeout = self.steps >= self.length
        done = fell | timeout
        obs = self._obs()
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(done):
            infos[i]["terminal_observation"] = {key: value[i] for key, value in obs.items()}
            infos[i]["TimeLimit.truncated"] = bool(timeout[i] and not fell[i])
        self.steps[done] = 0
        return obs, reward, done, infos

    def seed(self, seed: int | None = None):
        return [seed] * self.num_envs

    def close(self) -> None:
        pass

    def get_attr(self, attr_name, indices=None):
        return [None] * self.num_envs

    def set_attr(self, attr_name, value, indices=None) -> None:
        pass

    def env_method(self, method_name, *args, indices=None, **kwargs):
        return [None] * self.num_envs

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * self.num_envs


def toy_policy_kwargs() -> dict[str, Any]:
    """Policy arguments of a small actor on the standard DDPM-100 schedule."""
    return {"network_config": SMALL_UNET, "scheduler_config": scheduler_config(make_noise_scheduler(100))}


def pretrain_towards(policy, action: np.ndarray, steps: int = 400, seed: int = 0) -> None:
    """Behaviour-clone the policy's actor (and frozen copy) on one constant action: a biased "pretrained" actor."""
    import torch
    from diffusers import DDPMScheduler

    torch.manual_seed(seed)
    scheduler = DDPMScheduler(**policy.scheduler_config)
    env = TargetActionVecEnv(num_envs=64)
    frames = policy.normalized_obs(env.reset())
    target = torch.as_tensor(action, dtype=torch.float32).expand(64, 1, -1)
    optimizer = torch.optim.Adam(policy.actor.parameters(), lr=3e-3)
    for _ in range(steps):
        noise = torch.randn_like(target)
        t = torch.randint(scheduler.config.num_train_timesteps, (64,))
        loss = torch.nn.functional.mse_loss(policy.actor(scheduler.add_noise(target, noise, t), t, frames), noise)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    if policy.frozen is not None:
        policy.frozen.load_state_dict(policy.actor.state_dict())
