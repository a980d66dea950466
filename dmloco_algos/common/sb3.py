"""Stable-Baselines3 adapter for the native vector env."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvStepReturn


class SB3VecEnv(VecEnv):
    """Expose a Gymnasium ``VectorEnv`` running in ``SAME_STEP`` autoreset mode as an SB3 ``VecEnv``.

    ``infos[i]`` carries ``terminal_observation`` and ``TimeLimit.truncated`` when robot ``i``'s
    episode ended (so PPO bootstraps through time limits but not through falls), and
    ``termination_reason``.

    :param env: e.g. ``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point",
        autoreset_mode="SameStep")``, optionally wrapped (history wrappers included).
    """

    def __init__(self, env: VectorEnv) -> None:
        mode = env.metadata.get("autoreset_mode")
        if mode != AutoresetMode.SAME_STEP:
            raise ValueError(f"SB3VecEnv needs autoreset_mode=SAME_STEP, the env has {mode}")
        self.env = env
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
        self._actions: np.ndarray | None = None
        self._seeds: list[int | None] = [None] * env.num_envs

    def reset(self):
        seed = self._seeds if any(s is not None for s in self._seeds) else None
        observation, _ = self.env.reset(seed=seed)
        self._seeds = [None] * self.num_envs
        return observation

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        observation, reward, terminated, truncated, info = self.env.step(self._actions)
        done = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(done):
            infos[i]["terminal_observation"] = info["final_obs"][i]
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            infos[i]["termination_reason"] = _final_reason(info["final_info"], i)
        return observation, reward.astype(np.float32), done, infos

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        self._seeds = [None if seed is None else seed + i for i in range(self.num_envs)]
        return self._seeds

    def close(self) -> None:
        self.env.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.env.unwrapped, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self.env.unwrapped, attr_name, value)

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any) -> list[Any]:
        return [getattr(self.env.unwrapped, method_name)(*args, **kwargs)]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._get_indices(indices))


def _final_reason(final_info: dict[str, Any], i: int) -> str:
    """Robot ``i``'s termination reason from Gymnasium's batched ``final_info`` ("" when it has none)."""
    reasons, present = final_info.get("termination_reason"), final_info.get("_termination_reason")
    if reasons is None or (present is not None and not present[i]):
        return ""
    return str(reasons[i])
