"""``AliengoVectorEnv``: N robots in one process, stepped by MuJoCo's threaded rollout."""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from dmloco_gym.envs.aliengo_env import AliengoEnv, warn_no_render_mode
from dmloco_gym.envs.config import AliengoConfig
from dmloco_gym.envs.core import AliengoBatch
from dmloco_gym.envs.spaces import action_space, as_seed, check_actions, observation_space, validated_goal
from dmloco_gym.robots import aliengo


class AliengoVectorEnv(VectorEnv):
    """A natively vectorized :class:`~dmloco_gym.envs.AliengoEnv`.

    Created by ``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``. All N
    robots are stepped together in C on ``num_threads`` threads and observed with numpy.
    Seeding ``reset(seed=s)`` gives robot ``i`` the seed ``s + i``: the trajectories equal N
    single envs seeded alike.

    :param num_envs: number of robots.
    :param max_episode_steps: time limit in control steps (``truncated`` after it); the
        registration passes 500 (10 s). A task's episode may also end sooner at its own
        :attr:`~dmloco_gym.tasks.GoalSchedule.horizon`.
    :param autoreset_mode: Gymnasium's ``NEXT_STEP`` (default: the step after an episode ends
        resets that robot and ignores its action) or ``SAME_STEP`` (reset at once; the last
        observations are in ``info["final_obs"]``, an object array of per-robot dicts, and the
        last infos in ``info["final_info"]``, a batched dict whose ``_key`` masks mark the robots
        that ended, as in Gymnasium's ``SyncVectorEnv``).
    :param num_threads: rollout threads (default: all cores, at most ``num_envs``).
    :param render_mode: ``None`` or ``"rgb_array"`` (frames of robot 0).
    :param options: environment options, see :class:`~dmloco_gym.envs.config.AliengoConfig`.

    Every ``info`` key ``k`` comes with its own ``info["_k"]`` mask (a fresh array): all True
    after a step, the reset robots after a partial reset; a robot reset in a step has no reward
    terms (``info["_reward_<name>"]`` False, the value 0), as a Gymnasium autoreset reports.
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
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode={render_mode!r} is not one of {self.metadata['render_modes']} (or None)")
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

    @property
    def dt(self) -> float:
        """Seconds of simulated time per :meth:`step` (0.02: 50 Hz control)."""
        return aliengo.CONTROL_DT

    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None):
        """Reset all robots, or those in ``options["reset_mask"]`` (a bool array (N,) with a True).

        ``seed``: an int (robot ``i`` gets ``seed + i``) or one seed per robot; only the robots
        being reset are reseeded. ``options["command"]`` is one command for all or an (N, 3)
        array; ``options["gait"]`` one gait or a sequence of N. The returned info masks are the
        reset robots.
        """
        options = dict(options or {})
        mask = self._reset_mask(options.pop("reset_mask", None))
        indices = np.flatnonzero(mask)
        seeds = self._seeds(seed)
        per_robot = self._per_robot_options(options)
        for i in indices:
            if seeds[i] is not None:
                self._rngs[i] = seeding.np_random(seeds[i])[0]
        self.batch.reset(indices, [self._rngs[i] for i in indices], [per_robot[i] for i in indices])
        self._needs_reset[indices] = False
        return self._observation(), self._info(self.batch.info(), mask)

    def _reset_mask(self, mask: Any) -> np.ndarray:
        """The robots to reset: all for ``None``, else ``mask`` checked as Gymnasium's ``SyncVectorEnv`` does."""
        if mask is None:
            return np.ones(self.num_envs, dtype=bool)
        if not isinstance(mask, np.ndarray):
            raise TypeError(f"options['reset_mask'] must be a numpy array, got {type(mask).__name__}")
        if mask.shape != (self.num_envs,):
            raise ValueError(f"options['reset_mask'] must have shape ({self.num_envs},), got {mask.shape}")
        if mask.dtype != np.bool_:
            raise TypeError(f"options['reset_mask'] must have dtype bool, got {mask.dtype}")
        if not mask.any():
            raise ValueError(f"options['reset_mask'] must have at least one True value, got {mask}")
        return mask.copy()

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

    def _seeds(self, seed: Any) -> list[int | None]:
        """One seed (or ``None``: keep the generator) per robot from ``reset``'s ``seed``."""
        if seed is None or isinstance(seed, (int, np.integer)):
            first = as_seed(seed)
            return [None if first is None else first + i for i in range(self.num_envs)]
        if isinstance(seed, (str, bytes)) or not isinstance(seed, (Sequence, np.ndarray)):
            raise TypeError(f"seed={seed!r} must be an int, one seed per robot, or None")
        seeds = [as_seed(s, f"seed[{i}]") for i, s in enumerate(seed)]
        if len(seeds) != self.num_envs:
            raise ValueError(f"got {len(seeds)} seeds for {self.num_envs} envs")
        return seeds

    def step(self, actions: np.ndarray):
        actions = check_actions(actions, (self.num_envs, aliengo.NUM_JOINTS))
        result = self.batch.step(actions)
        reward, terminated = result.reward, result.terminated
        truncated = self.batch.past_horizon()
        if self.max_episode_steps is not None:
            truncated |= self.batch.step_count >= self.max_episode_steps
        truncated &= ~terminated
        raw_info = {**self.batch.info(), **result.info}
        info = self._info(raw_info)

        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            rows = np.flatnonzero(self._needs_reset)
            if rows.size:
                self.batch.reset(rows, [self._rngs[i] for i in rows])
                reward[rows], terminated[rows], truncated[rows] = 0.0, False, False
                info = _overwrite_rows(info, self._info(self.batch.info()), rows)
            self._needs_reset = terminated | truncated
            return self._observation(), reward, terminated, truncated, info

        done = terminated | truncated
        rows = np.flatnonzero(done)
        if rows.size:
            observation = self._observation()
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in rows:
                final_obs[i] = {key: value[i] for key, value in observation.items()}
            final_info = self._info(raw_info, done)
            self.batch.reset(rows, [self._rngs[i] for i in rows])
            info = _overwrite_rows(info, self._info(self.batch.info()), rows)
            info.update(final_obs=final_obs, _final_obs=done.copy(), final_info=final_info, _final_info=done.copy())
        return self._observation(), reward, terminated, truncated, info

    def set_goals(self, commands: np.ndarray, gaits: Sequence[str | int], indices: Sequence[int] | None = None) -> None:
        """Change the goals of robots ``indices`` (all by default): commands (K, 3), K gaits.

        Every row is validated before any goal changes: a bad one raises and changes nothing.
        """
        indices = list(range(self.num_envs)) if indices is None else [self._robot_index(i) for i in indices]
        commands = np.asarray(commands, dtype=np.float64)
        if commands.ndim == 1 and commands.size == 3:
            commands = commands[None]
        if commands.shape != (len(indices), 3) or len(gaits) != len(indices):
            raise ValueError(
                f"got commands of shape {commands.shape} and {len(gaits)} gaits for {len(indices)} envs; "
                f"expected ({len(indices)}, 3) and {len(indices)}"
            )
        goals = [validated_goal(command, gait) for command, gait in zip(commands, gaits)]
        for i, goal in zip(indices, goals):
            self.batch.set_goal(i, *goal)

    def _robot_index(self, index: Any) -> int:
        """``index`` checked as one of the robots 0..N-1."""
        if isinstance(index, (bool, np.bool_)) or not isinstance(index, (int, np.integer)):
            raise TypeError(f"robot index {index!r} must be an integer")
        if not 0 <= index < self.num_envs:
            raise ValueError(f"robot index {index} is outside 0..{self.num_envs - 1}")
        return int(index)

    def _observation(self) -> dict[str, np.ndarray]:
        return {key: value.copy() for key, value in self.batch.observation.items()}

    def _info(self, info: dict[str, Any], mask: np.ndarray | None = None) -> dict[str, Any]:
        """Gymnasium's vector info layout: each key plus its own ``_key`` mask (a copy of ``mask``,
        all robots by default)."""
        mask = np.ones(self.num_envs, dtype=bool) if mask is None else mask
        out: dict[str, Any] = {}
        for key, value in info.items():
            out[key] = self._info(value, mask) if isinstance(value, dict) else value
            out[f"_{key}"] = mask.copy()
        return out

    def render(self) -> np.ndarray | None:
        """An RGB frame of robot 0 (``render_mode="rgb_array"``); without a render mode, a warning and ``None``."""
        if self.render_mode is None:
            warn_no_render_mode(self.spec, "make_vec")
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
    """``info`` with ``rows`` taken from ``fresh``; reward terms of ``rows`` are 0 and masked out
    (a reset robot reports none)."""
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
            mask = np.array(info[f"_{key}"], dtype=bool, copy=True)
            mask[rows] = False
            out[f"_{key}"] = mask
    return out
