"""Aliengo environments: the single-robot Gymnasium env, the native vector env and their simulation core.

Modules: ``config`` (every env option, validated), ``observation`` (the observation layout, read by
policies and experts too), ``spaces``, ``termination`` (why an episode ends), ``core`` (N robots
stepped together), ``aliengo_env`` and ``vector`` (the Gymnasium faces of the core).
"""

from dmloco_gym.envs.aliengo_env import AliengoEnv
from dmloco_gym.envs.config import AliengoConfig
from dmloco_gym.envs.vector import AliengoVectorEnv

__all__ = ["AliengoConfig", "AliengoEnv", "AliengoVectorEnv"]
