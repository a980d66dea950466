"""Figures people would rather see than read: gait (contact) diagrams."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from dmloco_gym.gaits import FEET
from dmloco_gym.robots.aliengo import CONTROL_DT


def plot_contact_diagram(
    contacts: np.ndarray, path: str | Path, title: str = "", dt: float = CONTROL_DT, commanded: np.ndarray | None = None
) -> Path:
    """Save a gait diagram: one row per foot, a dark bar while the foot is on the ground.

    :param contacts: (T, 4) foot contacts in FEET order.
    :param commanded: optional (T, 4) desired contacts drawn as a light band behind the bars.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    contacts = np.asarray(contacts, dtype=bool)
    steps = contacts.shape[0]
    fig, ax = plt.subplots(figsize=(9, 2.4), dpi=120)
    for row in range(len(FEET)):
        y = len(FEET) - 1 - row
        if commanded is not None:
            ax.broken_barh(_runs(np.asarray(commanded)[:, row] > 0.5, dt), (y - 0.45, 0.9), color="#d8e4f0")
        ax.broken_barh(_runs(contacts[:, row], dt), (y - 0.3, 0.6), color="#1f3b5a")
    ax.set_yticks(range(len(FEET)), list(reversed(FEET)))
    ax.set_xlim(0, steps * dt)
    ax.set_xlabel("time (s)")
    ax.set_title(title or "foot contacts")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_policy_gait(
    policy: Callable[[dict[str, np.ndarray]], np.ndarray],
    gait: str,
    path: str | Path,
    title: str = "",
    speed: float = 0.5,
    seconds: float = 3.0,
    seed: int = 0,
) -> Path:
    """Run ``policy`` for one episode of the ``gait`` task at ``speed`` m/s forward and save its gait diagram.

    The episode stops early at a fall, so a short diagram shows one. The commanded contacts are drawn
    behind the measured ones.

    :param policy: a batch policy: a dict of (1, ...) observations -> (1, 12) actions.
    :param gait: the gait task (``DMLoco-<Gait>-v0``, privileged observations).
    """
    import gymnasium as gym

    from dmloco_gym.registration import env_id

    env = gym.make(env_id(gait), privileged_obs=True)
    observation, _ = env.reset(seed=seed, options={"command": (speed, 0.0, 0.0)})
    contacts, desired = [], []
    for _ in range(round(seconds / CONTROL_DT)):
        action = policy({key: value[None] for key, value in observation.items()})[0]
        observation, _, terminated, _, info = env.step(action)
        contacts.append(info["foot_contact"])
        desired.append(info["desired_contact"])
        if terminated:
            break
    env.close()
    title = title or f"{gait}, {speed:g} m/s forward"
    return plot_contact_diagram(np.array(contacts), path, title=title, commanded=np.array(desired))


def _runs(mask: np.ndarray, dt: float) -> list[tuple[float, float]]:
    """(start, width) in seconds of each run of True in ``mask``."""
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(padded[1:] != padded[:-1])
    return [(start * dt, (stop - start) * dt) for start, stop in zip(edges[::2], edges[1::2])]
