"""Offscreen rendering of a robot state, and video writing.

Without a display, ``import dmloco_gym`` selects ``MUJOCO_GL=egl`` (unless already set).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import mujoco
import numpy as np

from dmloco_gym.robots import aliengo


class StateRenderer:
    """Renders the Aliengo scene at a given physics state with a camera that follows the trunk.

    :param width: image width, pixels.
    :param height: image height, pixels.
    """

    def __init__(self, width: int = 640, height: int = 480) -> None:
        self.model = aliengo.build_model(visual=True)
        self.data = mujoco.MjData(self.model)
        self._renderer = mujoco.Renderer(self.model, height=height, width=width)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance, self.camera.azimuth, self.camera.elevation = 1.8, 135.0, -20.0

    def render(self, state: np.ndarray) -> np.ndarray:
        """An RGB image (height, width, 3) uint8 of the scene at ``state`` (mjSTATE_FULLPHYSICS)."""
        mujoco.mj_setState(self.model, self.data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        mujoco.mj_forward(self.model, self.data)
        self.camera.lookat[:] = self.data.qpos[:3]
        self.camera.lookat[2] = 0.3
        self._renderer.update_scene(self.data, self.camera)
        return self._renderer.render().copy()

    def close(self) -> None:
        self._renderer.close()


def write_video(frames: Iterable[np.ndarray], path: str | Path, fps: int = 50) -> Path:
    """Write RGB frames to ``path`` (``.mp4`` through imageio-ffmpeg, ``.gif`` through Pillow)."""
    import imageio.v2 as imageio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames = list(frames)
    if not frames:
        raise ValueError(f"no frames to write to {path}")
    if path.suffix == ".gif":
        imageio.mimsave(path, frames, duration=1000 / fps, loop=0)
    else:
        imageio.mimsave(path, frames, fps=fps, macro_block_size=1)
    return path
