"""DMLoco-Gym: Gymnasium environments for a Unitree Aliengo quadruped in MuJoCo.

``import dmloco_gym`` registers ``DMLoco-Trot-v0``, ``DMLoco-Bound-v0``, ``DMLoco-Pace-v0``,
``DMLoco-Pronk-v0``, ``DMLoco-MultiGait-v0`` and ``DMLoco-Transition-v0``.
"""

import os

# Offscreen rendering without a display uses EGL; it must be chosen before mujoco is imported.
if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")

from pathlib import Path

DATASETS_DIR = Path(__file__).resolve().parents[1] / "datasets"
"""The repository's ``datasets/`` folder: Minari's default here, unless MINARI_DATASETS_PATH is set."""
if DATASETS_DIR.is_dir():
    os.environ.setdefault("MINARI_DATASETS_PATH", str(DATASETS_DIR))

from dmloco_gym.gaits import FEET, GAIT_TABLE, GAITS, make_goal  # noqa: E402
from dmloco_gym.registration import ENV_IDS, register_envs  # noqa: E402

__version__ = "0.1.0"

register_envs()

__all__ = ["ENV_IDS", "FEET", "GAITS", "GAIT_TABLE", "make_goal", "__version__"]
