"""DMLoco-lang's language protocol with each instruction's true goal shown to the policy: an oracle decoder.

    python examples/language_oracle.py --seed 0     # ~7 min on one core; examples/results/dmloco_lang_oracle.json
    python examples/language_oracle.py --seed 1     # examples/results/dmloco_lang_oracle_seed1.json

These are the episodes of ``dmloco evaluate --policy dmloco-lang --task language --episodes 100 --seed N`` (the
test split, randomization on, the shipped ``dmloco``). The env commands each instruction's true goal, as there,
but the policy is shown that same goal instead of the encoder's decoding. The gap to the encoder's figure is
what decoding costs; what is left against the velocity protocol is what the instructions' commands cost.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from dmloco_algos.diffusion.experiments import parse_args
from dmloco_algos.registry import load_policy
from dmloco_gym.evaluation import MAX_BATCH, evaluate_language
from dmloco_gym.gaits import GAITS, make_goal
from dmloco_gym.io import atomic_write_json
from dmloco_gym.language.io import load_corpus
from dmloco_gym.registration import EPISODE_STEPS


@dataclass
class Args:
    seed: int = 0
    """the evaluation seed (0 and 1 are the README's)"""
    episodes: int = 100
    """episodes per gait"""
    policy: str = "dmloco"
    """the goal-conditioned policy DMLoco-lang drives"""
    split: str = "test"
    """the instruction split"""


@dataclass
class OracleEncoder:
    """A :class:`~dmloco_gym.wrappers.GoalEncoder` that decodes every instruction of ``instructions`` exactly."""

    instructions: Sequence

    def __post_init__(self) -> None:
        self.goals = {i.text: make_goal(i.vx, i.vy, i.wz, i.gait) for i in self.instructions}

    def encode(self, texts: Sequence[str]) -> np.ndarray:
        return np.stack([self.goals[text] for text in texts])

    def interpret(self, text: str):
        raise NotImplementedError("the oracle only encodes corpus instructions")


def main() -> None:
    args = parse_args(Args, __doc__)
    torch.set_num_threads(1)
    instructions = load_corpus()[args.split]
    batches = -(-args.episodes // MAX_BATCH)  # the robots of a gait are simulated together, MAX_BATCH at a time
    with tqdm(total=len(GAITS) * batches * EPISODE_STEPS, desc="language protocol, oracle goals") as bar:
        result = evaluate_language(
            load_policy(args.policy),
            OracleEncoder(instructions),
            instructions,
            args.episodes,
            args.seed,
            True,
            bar.update,
        )
    result.update(split=args.split, policy=args.policy, decoder="oracle (the instruction's true goal)")
    suffix = "" if args.seed == 0 else f"_seed{args.seed}"
    path = atomic_write_json(Path(f"examples/results/dmloco_lang_oracle{suffix}.json"), result)
    total = result["total"]
    print(f"success {100 * total['success_rate']:.2f} %, tracking MSE {total['tracking_mse']:.3f}; wrote {path}")


if __name__ == "__main__":
    main()
