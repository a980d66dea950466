"""Aliengo environments: the single-robot Gymnasium env, the native vector env, the core."""

from dmloco_gym.envs.aliengo_env import AliengoEnv
from dmloco_gym.envs.config import AliengoConfig
from dmloco_gym.envs.vector import AliengoVectorEnv

__all__ = ["AliengoConfig", "AliengoEnv", "AliengoVectorEnv"]
