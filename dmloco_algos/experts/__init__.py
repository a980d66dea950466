"""Gait experts: the clock-driven reference controller and the PPO residual trained on top of it."""

from dmloco_algos.experts.reference import ReferenceController, reference_controller
from dmloco_algos.experts.residual import ExpertConfig, ExpertPolicy, load_expert, train_expert

__all__ = ["ExpertConfig", "ExpertPolicy", "ReferenceController", "load_expert", "reference_controller", "train_expert"]
