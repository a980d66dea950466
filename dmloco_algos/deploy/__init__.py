"""Deployment of the diffusion policy: exported artifacts, their runtimes and a 50 Hz real-time controller.

* :func:`~dmloco_algos.deploy.export.export_policy` (``dmloco export``): a policy -> an artifact folder
  (ONNX Runtime, AOTInductor, TensorRT or eager), checked against the eager policy;
* :func:`~dmloco_algos.deploy.runtime.load_artifact`: an artifact folder -> a checked, runnable policy;
* :class:`~dmloco_algos.deploy.realtime.RealTimeController`: a policy against a robot interface at
  50 Hz in wall-clock time, with deadline accounting.

Submodules import torch and onnxruntime; this package's ``__init__`` imports nothing heavy.
"""
