"""DMLoco algorithms: gait experts, the diffusion policy, DPPO finetuning, language goals.

Importing the package registers its named policies with ``dmloco_gym.policies`` (``expert-trot``,
``expert-bound``, ``expert-pace``, ``expert-pronk``, ``dmloco-pretrained``, ``diffuseloco``,
``dmloco-lang``), for ``dmloco evaluate``.
"""

from functools import partial

from dmloco_algos.experts import ExpertConfig, ExpertPolicy, load_expert, train_expert
from dmloco_gym.gaits import GAITS
from dmloco_gym.policies import register_policy

for _gait in GAITS:
    register_policy(f"expert-{_gait}", partial(load_expert, _gait))
register_policy("dmloco-pretrained", "dmloco_algos.diffusion.policy:load_pretrained")
register_policy("diffuseloco", "dmloco_algos.diffusion.policy:load_diffuseloco")
register_policy("dmloco-lang", "dmloco_algos.language_policy:load_dmloco_lang")

__all__ = ["ExpertConfig", "ExpertPolicy", "load_expert", "train_expert"]
