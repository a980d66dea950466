"""Gait (foot-contact) diagrams of any named policies, one per gait.

    python examples/gait_diagrams.py --policy wtw cassi
    python examples/gait_diagrams.py --policy bet diffuseloco --speed 1.0

For each policy and gait: one episode of that gait's task at ``--speed`` m/s forward (3 s, seed 0,
randomization on, stopping early at a fall), drawn with the commanded contacts behind the measured
ones. Writes ``examples/results/gait_diagrams/<policy>_<gait>.png``. The shipped experts' diagrams
come from ``examples/evaluate_experts.py``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

import dmloco_gym  # noqa: F401
from dmloco_algos.registry import load_policy
from dmloco_gym.gaits import GAITS
from dmloco_gym.plots import plot_policy_gait


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", nargs="+", required=True, help="registered policy names or checkpoint files")
    parser.add_argument("--gaits", nargs="+", default=list(GAITS), choices=GAITS)
    parser.add_argument("--speed", type=float, default=0.5, help="forward command, m/s")
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--out", default="examples/results/gait_diagrams")
    args = parser.parse_args()
    torch.set_num_threads(1)
    for name in args.policy:
        policy = load_policy(name)
        label = Path(name).stem if Path(name).suffix else name
        for gait in args.gaits:
            path = Path(args.out) / f"{label}_{gait}.png"
            title = f"{label}, {gait} commanded, {args.speed:g} m/s forward"
            plot_policy_gait(policy, gait, path, title=title, speed=args.speed, seconds=args.seconds)
            print(path, flush=True)


if __name__ == "__main__":
    main()
