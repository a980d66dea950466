"""``AliengoVectorEnv``: N robots in one process, stepped by MuJoCo's threaded rollout."""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from dmloco_gym.envs.aliengo_env import AliengoEnv, index_info
from dmloco_gym.envs.config import AliengoConfig
from dmloco_gym.envs.core import AliengoBatch
from dmloco_gym.envs.spaces import action_space, check_actions, observation_space, validated_goal
from dmloco_gym.robots import aliengo


class AliengoVectorEnv(VectorEnv):
    """A natively vectorized :class:`~dmloco_gym.envs.AliengoEnv`.

    Created by ``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``. All N
    robots are stepped together in C on ``num_threads`` threads and observed with numpy.
    Seeding ``reset(seed=s)`` gives robot ``i`` the seed ``s + i``: the trajectories equal N
    single envs seeded alike.

    :param num_envs: number of robots.
    :param max_episode_steps: time limit in control steps (``truncated`` after it); the
        registration passes 500 (10 s).
    :param autoreset_mode: Gymnasium's ``NEXT_STEP`` (default: the step after an episode ends
        resets that robot and ignores its action) or ``SAME_STEP`` (reset at once; the last
        observation and info are in ``info["final_obs"]`` / ``info["final_info"]``).
    :param num_threads: rollout threads (default: all cores, at most ``num_envs``).
    :param options: environment options, see :class:`~dmloco_gym.envs.config.AliengoConfig`.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": AliengoEnv.metadata["render_fps"]}

    def __init__(
        self,
        num_envs: int = 64,
        max_episode_steps: int | None = 500,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        num_threads: int | None = None,
        render_mode: str | None = None,
        **options: Any,
    ) -> None:
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        if self.autoreset_mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode={self.autoreset_mode} is not supported; use NEXT_STEP or SAME_STEP")
        if max_episode_steps is not None and max_episode_steps < 1:
            raise ValueError(f"max_episode_steps={max_episode_steps} must be positive or None")
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        self.config = AliengoConfig.from_kwargs(**options)
        self.num_envs = num_envs
        self.max_episode_steps = max_episode_steps
        threads = min(num_envs, os.cpu_count() or 1) if num_threads is None else num_threads
        self.batch = AliengoBatch(num_envs, self.config, num_threads=threads)
        self.render_mode = render_mode
        self._renderer = None
        self.single_observation_space = observation_space(self.config.privileged_obs)
        self.single_action_space = action_space()
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._rngs = [seeding.np_random()[0] for _ in range(num_envs)]
        self._needs_reset = np.zeros(num_envs, dtype=bool)
        self._mask = np.ones(num_envs, dtype=bool)

    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None):
        """Reset all robots, or those in ``options["reset_mask"]``. ``seed``: an int (robot ``i``
        gets ``seed + i``) or one seed per robot. ``options["command"]`` is one command for all
        or an (N, 3) array; ``options["gait"]`` one gait or a sequence of N."""
        options = dict(options or {})
        mask = np.asarray(options.pop("reset_mask", self._mask), dtype=bool)
        indices = np.flatnonzero(mask)
        self._seed(seed)
        per_robot = self._per_robot_options(options)
        self.batch.reset(indices, [self._rngs[i] for i in indices], [per_robot[i] for i in indices])
        self._needs_reset[indices] = False
        return self._observation(), self._info(self.batch.info())

    def _per_robot_options(self, options: dict[str, Any]) -> list[dict[str, Any]]:
        """Split per-robot ``command`` (N, 3) and ``gait`` (N,) options; the others apply to all."""
        out = [dict(options) for _ in range(self.num_envs)]
        for key, rows in (("command", 2), ("gait", 1)):
            value = options.get(key)
            if value is None or isinstance(value, str) or np.ndim(value) != rows:
                continue
            if len(value) != self.num_envs:
                raise ValueError(f"got {len(value)} values of {key!r} for {self.num_envs} envs")
            for i, item in enumerate(value):
                out[i][key] = item
        return out

    def _seed(self, seed: int | Sequence[int | None] | None) -> None:
        if seed is None:
            return
        seeds = [seed + i for i in range(self.num_envs)] if isinstance(seed, int) else list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(f"got {len(seeds)} seeds for {self.num_envs} envs")
        self._rngs = [seeding.np_random(s)[0] for s in seeds]

    def step(self, actions: np.ndarray):
        actions = check_actions(actions, (self.num_envs, aliengo.NUM_JOINTS))
        result = self.batch.step(actions)
        reward, terminated = result.reward, result.terminated
        truncated = np.zeros(self.num_envs, dtype=bool)
        if self.max_episode_steps is not None:
            truncated = (self.batch.step_count >= self.max_episode_steps) & ~terminated
        info = self._info({**self.batch.info(), **result.info})

        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            rows = np.flatnonzero(self._needs_reset)
            if rows.size:
                self.batch.reset(rows, [self._rngs[i] for i in rows])
                reward[rows], terminated[rows], truncated[rows] = 0.0, False, False
                info = _overwrite_rows(info, self._info(self.batch.info()), rows)
            self._needs_reset = terminated | truncated
            return self._observation(), reward, terminated, truncated, info

        rows = np.flatnonzero(terminated | truncated)
        if rows.size:
            final_obs = np.empty(self.num_envs, dtype=object)
            final_info = np.empty(self.num_envs, dtype=object)
            observation = self._observation()
            for i in rows:
                final_obs[i] = {key: value[i] for key, value in observation.items()}
                final_info[i] = index_info(info, i)
            self.batch.reset(rows, [self._rngs[i] for i in rows])
            info = _overwrite_rows(info, self._info(self.batch.info()), rows)
            done = terminated | truncated
            info.update(final_obs=final_obs, _final_obs=done, final_info=final_info, _final_info=done)
        return self._observation(), reward, terminated, truncated, info

    def set_goals(self, commands: np.ndarray, gaits: Sequence[str | int], indices: Sequence[int] | None = None) -> None:
        """Change the goals of robots ``indices`` (all by default): commands (K, 3), K gaits."""
        indices = range(self.num_envs) if indices is None else indices
        commands = np.asarray(commands, dtype=np.float64).reshape(-1, 3)
        if len(commands) != len(indices) or len(gaits) != len(indices):
            raise ValueError(f"got {len(commands)} commands and {len(gaits)} gaits for {len(indices)} envs")
        for i, command, gait in zip(indices, commands, gaits):
            self.batch.set_goal(int(i), *validated_goal(command, gait))

    def _observation(self) -> dict[str, np.ndarray]:
        return {key: value.copy() for key, value in self.batch.observation.items()}

    def _info(self, info: dict[str, Any]) -> dict[str, Any]:
        """Gymnasium's vector info layout: each key plus a ``_key`` mask (all robots report)."""
        out: dict[str, Any] = {}
        for key, value in info.items():
            out[key] = self._info(value) if isinstance(value, dict) else value
            out[f"_{key}"] = self._mask
        return out

    def render(self) -> np.ndarray | None:
        """An RGB frame of robot 0 (``render_mode="rgb_array"``)."""
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            from dmloco_gym.rendering import StateRenderer

            self._renderer = StateRenderer()
        return self._renderer.render(self.batch.state[0])

    def close_extras(self, **kwargs: Any) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _overwrite_rows(info: dict[str, Any], fresh: dict[str, Any], rows: np.ndarray) -> dict[str, Any]:
    """``info`` with ``rows`` taken from ``fresh`` (keys only ``fresh`` has are zero elsewhere)."""
    out = dict(info)
    for key, value in fresh.items():
        if key.startswith("_"):
            continue
        if isinstance(value, dict):
            out[key] = _overwrite_rows(info.get(key, {}), value, rows)
        elif key in info:
            merged = np.array(info[key], copy=True)
            merged[rows] = value[rows]
            out[key] = merged
    for key, value in info.items():  # reward terms of a reset robot are 0
        if key.startswith("reward_"):
            out[key] = np.where(np.isin(np.arange(len(value)), rows), 0.0, value)
    return out
