"""Observation history for the single and the vector envs (the diffusion policy sees 30 frames)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper
from gymnasium.vector.utils import batch_space

from dmloco_gym.gaits import split_goal

HISTORY_KEYS: tuple[str, ...] = ("state", "goal")
DEFAULT_HISTORY_LENGTH: int = 30
"""Frames the diffusion policy sees (the paper's state horizon)."""


class HistoryBuffer:
    """The last ``history_length`` frames of some observation keys for N envs, newest last.

    A reset row is zero-filled before its first frame is written.
    """

    def __init__(self, num_envs: int, history_length: int, sizes: dict[str, int]) -> None:
        if history_length < 1:
            raise ValueError(f"history_length={history_length} must be at least 1")
        self.history_length = history_length
        self.frames = {key: np.zeros((num_envs, history_length, size), dtype=np.float32) for key, size in sizes.items()}

    def clear(self, rows: np.ndarray | slice = slice(None)) -> None:
        for frames in self.frames.values():
            frames[rows] = 0.0

    def push(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Append one batched frame and return the stacked history (copies)."""
        out = dict(observation)
        for key, frames in self.frames.items():
            frames[:, :-1] = frames[:, 1:]
            frames[:, -1] = observation[key]
            out[key] = frames.copy()
        return out


def history_space(space: spaces.Dict, history_length: int, keys: Sequence[str] = HISTORY_KEYS) -> spaces.Dict:
    """``space`` with each key in ``keys`` turned into (history_length, size)."""
    out = dict(space.spaces)
    for key in keys:
        box = space[key]
        out[key] = spaces.Box(
            np.repeat(np.minimum(box.low, 0)[None], history_length, 0),
            np.repeat(np.maximum(box.high, 0)[None], history_length, 0),
            dtype=box.dtype,
        )
    return spaces.Dict(out)


def _sizes(space: spaces.Dict, keys: Sequence[str]) -> dict[str, int]:
    missing = [key for key in keys if key not in space.spaces]
    if missing:
        raise ValueError(f"observation has no key(s) {missing}; it has {list(space.spaces)}")
    return {key: int(np.prod(space[key].shape)) for key in keys}


class FrameHistory(gym.ObservationWrapper):
    """Single env: ``state`` and ``goal`` become (H, size) stacks of the last H frames.

    :param env: an env with a Dict observation space.
    :param history_length: H, the number of frames (default 30).
    :param keys: the keys to stack; other keys pass through.
    """

    def __init__(
        self, env: gym.Env, history_length: int = DEFAULT_HISTORY_LENGTH, keys: Sequence[str] = HISTORY_KEYS
    ) -> None:
        super().__init__(env)
        self.keys = tuple(keys)
        self.buffer = HistoryBuffer(1, history_length, _sizes(env.observation_space, self.keys))
        self.observation_space = history_space(env.observation_space, history_length, self.keys)

    def reset(self, **kwargs: Any):
        self.buffer.clear()
        return super().reset(**kwargs)

    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        batched = self.buffer.push({key: observation[key][None] for key in self.keys})
        return {**observation, **{key: batched[key][0] for key in self.keys}}


class VectorFrameHistory(VectorWrapper):
    """Vector env: the same history per robot, cleared when that robot's episode restarts
    (works with the ``NEXT_STEP`` and ``SAME_STEP`` autoreset modes)."""

    def __init__(
        self, env: VectorEnv, history_length: int = DEFAULT_HISTORY_LENGTH, keys: Sequence[str] = HISTORY_KEYS
    ) -> None:
        super().__init__(env)
        self.keys = tuple(keys)
        self.buffer = HistoryBuffer(env.num_envs, history_length, _sizes(env.single_observation_space, self.keys))
        self.single_observation_space = history_space(env.single_observation_space, history_length, self.keys)
        self.observation_space = batch_space(self.single_observation_space, env.num_envs)
        self._autoreset = env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        self._restarting = np.zeros(env.num_envs, dtype=bool)

    def reset(self, *, seed: Any = None, options: dict[str, Any] | None = None):
        observation, info = self.env.reset(seed=seed, options=options)
        mask = (options or {}).get("reset_mask")
        self.buffer.clear(slice(None) if mask is None else np.asarray(mask, dtype=bool))
        self._restarting[:] = False
        return self.buffer.push(observation), info

    def step(self, actions: np.ndarray):
        observation, reward, terminated, truncated, info = self.env.step(actions)
        done = terminated | truncated
        if self._autoreset == AutoresetMode.SAME_STEP:
            if done.any():
                info = dict(info)
                info["final_obs"] = self._stack_final(info["final_obs"], done)
            self.buffer.clear(done)
        else:
            self.buffer.clear(self._restarting)
            self._restarting = done
        return self.buffer.push(observation), reward, terminated, truncated, info

    def _stack_final(self, final_obs: np.ndarray, done: np.ndarray) -> np.ndarray:
        """Each finished robot's last observation with its history (before it is cleared)."""
        stacked = np.empty_like(final_obs)
        for i in np.flatnonzero(done):
            frame = dict(final_obs[i])
            for key in self.keys:
                frame[key] = np.concatenate([self.buffer.frames[key][i, 1:], frame[key][None]], axis=0)
            stacked[i] = frame
        return stacked


class DecodedGoal(Protocol):
    """One interpreted instruction: its goal (GOAL_SIZE,), whether it was recognized and why, its gait."""

    goal: np.ndarray
    recognized: bool
    reason: str
    gait: str


class GoalEncoder(Protocol):
    """What the language wrappers and the language protocol need of a text-to-goal encoder.

    ``interpret(text)`` decodes one instruction; ``encode(texts)`` returns goals (len(texts), GOAL_SIZE).
    """

    def interpret(self, text: str) -> DecodedGoal: ...

    def encode(self, texts: Sequence[str]) -> np.ndarray: ...


class LanguageGoalWrapper(gym.Wrapper):
    """Drive a single env from text: the decoded instruction becomes the env's goal.

    ``reset(options={"instruction": text})`` or :meth:`set_instruction` (mid-episode) decode the
    text with ``encoder.interpret`` and command the env with the result. Text without a
    locomotion meaning decodes to the encoder's stop goal (``info["language"]["recognized"]``
    is False and ``reason`` says why); the robot is never sent off in a random gait.

    :param env: an Aliengo env (single).
    :param encoder: any :class:`GoalEncoder`, e.g. the pretrained language encoder.
    """

    def __init__(self, env: gym.Env, encoder: GoalEncoder) -> None:
        super().__init__(env)
        self.encoder = encoder
        self.instruction: str | None = None
        self.decoded: DecodedGoal | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        options = dict(options or {})
        instruction = options.pop("instruction", self.instruction)
        if instruction is not None:  # the goal is a reset option, so every wrapper below sees it
            command, gait = split_goal(self._decode(instruction))
            options.update(command=tuple(command), gait=int(gait))
        observation, info = self.env.reset(seed=seed, options=options)
        return observation, self._info(info)

    def step(self, action: np.ndarray):
        observation, reward, terminated, truncated, info = self.env.step(action)
        return observation, reward, terminated, truncated, self._info(info)

    def set_instruction(self, text: str) -> DecodedGoal:
        """Decode ``text`` and make it the goal from the next step on; returns the decoded goal."""
        command, gait = split_goal(self._decode(text))
        self.env.unwrapped.set_goal(command, int(gait))
        return self.decoded

    def _decode(self, text: str) -> np.ndarray:
        self.decoded = self.encoder.interpret(text)
        self.instruction = text
        return np.asarray(self.decoded.goal, dtype=np.float64)

    def _info(self, info: dict[str, Any]) -> dict[str, Any]:
        if self.decoded is not None:
            info = {
                **info,
                "language": {
                    "instruction": self.instruction,
                    "recognized": bool(self.decoded.recognized),
                    "reason": self.decoded.reason,
                    "gait": self.decoded.gait,
                },
            }
        return info


class VectorGoalOverride(VectorWrapper):
    """Show the policy goals other than the ones the env is commanded with.

    For language evaluation: the env tracks the instruction's true goal (so the metrics do), the
    policy sees the goal the encoder decoded from the text. Apply it *under* the history wrapper.
    """

    def __init__(self, env: VectorEnv) -> None:
        super().__init__(env)
        self.goals: np.ndarray | None = None

    def set_goals(self, goals: np.ndarray) -> None:
        """(N, 7) goals to show from now on (``None`` shows the env's own)."""
        self.goals = None if goals is None else np.asarray(goals, dtype=np.float32)

    def _override(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        if self.goals is None:
            return observation
        return {**observation, "goal": self.goals.copy()}

    def reset(self, **kwargs: Any):
        observation, info = self.env.reset(**kwargs)
        return self._override(observation), info

    def step(self, actions: np.ndarray):
        observation, *rest = self.env.step(actions)
        return (self._override(observation), *rest)
