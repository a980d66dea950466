"""A policy driving one robot while the console shows what happens (``dmloco demo`` / ``dmloco run``)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from dmloco_gym.gaits import GAITS
from dmloco_gym.metrics import WINDOW, recognise_gait
from dmloco_gym.policies import BatchPolicy
from dmloco_gym.robots.aliengo import CONTROL_DT
from dmloco_gym.wrappers import FrameHistory


def make_live_env(env_id: str, policy: BatchPolicy, seconds: float, render: bool, randomize: bool = True) -> gym.Env:
    """A single env with what ``policy`` needs (privileged keys, history) and a time limit."""
    env = gym.make(
        env_id,
        privileged_obs=bool(policy.privileged_obs),
        randomize=randomize,
        render_mode="rgb_array" if render else None,
        max_episode_steps=max(1, int(round(seconds / CONTROL_DT))),
    )
    if policy.history_length:
        env = FrameHistory(env, policy.history_length)
    return env


@dataclass
class LiveRecord:
    """What a live run keeps: contacts, desired contacts, planar errors, frames, the end reason."""

    contacts: list[np.ndarray] = field(default_factory=list)
    desired: list[np.ndarray] = field(default_factory=list)
    errors: list[float] = field(default_factory=list)
    frames: list[np.ndarray] = field(default_factory=list)
    steps: int = 0
    reason: str = "time limit"

    def add(self, info: dict[str, Any]) -> None:
        self.steps += 1
        self.contacts.append(info["foot_contact"])
        self.desired.append(info["desired_contact"])
        self.errors.append(float(np.sum((info["base_lin_vel"][:2] - info["command"][:2]) ** 2)))


def status_table(title: str, record: LiveRecord, info: dict[str, Any], extra: dict[str, str] | None = None):
    """A rich table of the robot's state: time, command, velocity, gait seen vs commanded, contacts."""
    from rich.table import Table

    grid = Table(title=title, show_header=False)
    recent = np.array(record.contacts[-WINDOW:])
    seen = recognise_gait(recent)[-1] if len(recent) >= WINDOW else -1
    velocity = np.r_[info["base_lin_vel"][:2], info["base_ang_vel"][2]]
    for key, value in (extra or {}).items():
        grid.add_row(key, value)
    grid.add_row("time", f"{record.steps * CONTROL_DT:5.2f} s")
    grid.add_row("command (vx, vy, wz)", np.array2string(np.asarray(info["command"]), precision=2))
    grid.add_row("base velocity", np.array2string(velocity, precision=2))
    grid.add_row("commanded gait", GAITS[info["gait"]])
    grid.add_row("recognised gait", GAITS[seen] if seen >= 0 else "-")
    grid.add_row("contacts FL FR RL RR", " ".join("█" if c else "·" for c in info["foot_contact"]))
    grid.add_row("base height", f"{info['base_height']:.3f} m")
    grid.add_row("planar MSE so far", f"{np.mean(record.errors) if record.errors else 0.0:.3f} m²/s²")
    return grid


def drive(
    env: gym.Env,
    policy: BatchPolicy,
    title: str,
    seed: int,
    options: dict[str, Any] | None = None,
    realtime: bool = False,
    render: bool = False,
    before_step: Callable[[gym.Env], dict[str, str] | None] | None = None,
) -> LiveRecord:
    """Run one episode, refreshing a console table; ``before_step`` may change the goal and returns
    extra rows for the table."""
    from rich.console import Console
    from rich.live import Live

    observation, info = env.reset(seed=seed, options=options)
    policy.reset(None)
    record = LiveRecord()
    extra: dict[str, str] | None = None
    with Live(status_table(title, record, info), console=Console(), refresh_per_second=8) as live:
        while True:
            started = time.perf_counter()
            if before_step is not None:
                extra = before_step(env) or extra
            batched = {key: value[None] for key, value in observation.items()}
            observation, _, terminated, truncated, info = env.step(policy(batched)[0])
            record.add(info)
            if render:
                record.frames.append(env.render())
            if record.steps % 5 == 0 or terminated or truncated:
                live.update(status_table(title, record, info, extra))
            if realtime:
                time.sleep(max(0.0, CONTROL_DT - (time.perf_counter() - started)))
            if terminated or truncated:
                record.reason = info["termination_reason"] if terminated else "time limit"
                return record


def save_outputs(record: LiveRecord, video: Path | None, gait_diagram: Path | None, title: str) -> list[str]:
    """Write the video and the gait diagram that were asked for; returns lines to print."""
    lines = [f"episode ended after {record.steps * CONTROL_DT:.2f} s: {record.reason}"]
    if video:
        from dmloco_gym.rendering import write_video

        lines.append(f"video: {write_video(record.frames, video)}")
    if gait_diagram:
        from dmloco_gym.plots import plot_contact_diagram

        path = plot_contact_diagram(
            np.array(record.contacts), gait_diagram, commanded=np.array(record.desired), title=title
        )
        lines.append(f"gait diagram: {path}")
    return lines
