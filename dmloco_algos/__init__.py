"""DMLoco algorithms, one subpackage per pipeline stage.

- :mod:`dmloco_algos.experts`: the reference controller and the PPO-residual gait experts;
- :mod:`dmloco_algos.data`: dataset collection (clean, DART, DAgger, phase alignment) and Minari I/O;
- :mod:`dmloco_algos.diffusion`: the diffusion policy, its sampler and offline pretraining;
- :mod:`dmloco_algos.language`: the instruction encoder and the language-conditioned policy;
- :mod:`dmloco_algos.dppo`: online finetuning of the diffusion policy (DPPO);
- :mod:`dmloco_algos.common`: pieces the stages share (SB3 adapters, manifests, CLI helpers).

Named policies (``reference``, ``expert-<gait>``, ``dmloco-pretrained``, ``diffuseloco``,
``dmloco-lang``) are loaded by :func:`dmloco_algos.registry.load_policy`; the ``dmloco``
command is :func:`dmloco_algos.cli.main`.
"""

from dmloco_algos.registry import load_policy, register_policy

__all__ = ["load_policy", "register_policy"]
