"""DMLoco-Gym: Gymnasium environments for a Unitree Aliengo quadruped in MuJoCo.

``import dmloco_gym`` registers ``DMLoco-Trot-v0``, ``DMLoco-Bound-v0``, ``DMLoco-Pace-v0``,
``DMLoco-Pronk-v0``, ``DMLoco-MultiGait-v0`` and ``DMLoco-Transition-v0``. It sets two
environment variables only where the user has not set them: ``MUJOCO_GL=egl`` without a display
(offscreen rendering; it must be chosen before mujoco is imported) and
``MINARI_DATASETS_PATH`` to the checkout's ``datasets/`` folder when there is one (a folder with a
``dmloco/`` namespace: an installed package's ``site-packages/datasets`` is someone else's).
"""

import os
from pathlib import Path

DATASETS_DIR = Path(__file__).resolve().parents[1] / "datasets"
"""The repository's ``datasets/`` folder: Minari's default here, unless MINARI_DATASETS_PATH is set."""


def _default_environment() -> None:
    """Give ``MUJOCO_GL`` and ``MINARI_DATASETS_PATH`` defaults; a value the user set is kept."""
    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("MUJOCO_GL", "egl")
    if (DATASETS_DIR / "dmloco").is_dir():
        os.environ.setdefault("MINARI_DATASETS_PATH", str(DATASETS_DIR))


_default_environment()

from dmloco_gym.gaits import FEET, GAIT_TABLE, GAITS, make_goal, split_goal  # noqa: E402
from dmloco_gym.registration import ENV_IDS, env_id, register_envs  # noqa: E402

__version__ = "0.1.0"

register_envs()

__all__ = ["ENV_IDS", "FEET", "GAITS", "GAIT_TABLE", "env_id", "make_goal", "split_goal", "__version__"]
