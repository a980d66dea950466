"""Evaluate the shipped gait experts and write their table, JSON and gait diagrams.

    python examples/evaluate_experts.py                # the shipped experts, 100 episodes per gait
    python examples/evaluate_experts.py --ship         # first copy runs/experts/<gait> into the package

Writes ``examples/results/expert_<gait>.json``, ``examples/results/expert_<gait>_gait.png`` (3 s at
0.5 m/s forward) and ``examples/results/experts.md`` (the table next to the issue's bars), and
records each evaluation in the artifact manifest (``dmloco_algos/assets/manifest.json``, entry
``expert-<gait>``). With ``--seed N`` other than 0 the JSON and table are ``expert_<gait>_seedN.json``
and ``experts_seedN.md``, and the manifest keeps its seed-0 evaluation.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

import dmloco_gym  # noqa: F401
from dmloco_algos.common.manifest import artifact_entry, update_artifact
from dmloco_algos.experts.policy import load_expert
from dmloco_algos.experts.shipping import artifact_name, ship_expert
from dmloco_gym.evaluation import evaluate_velocity
from dmloco_gym.gaits import GAITS
from dmloco_gym.plots import plot_policy_gait

BARS = {"trot": (0.98, 0.14), "bound": (0.98, 0.11), "pace": (0.98, 0.16), "pronk": (0.98, 0.27)}
"""Issue bars: success rate and tracking MSE (gait accuracy >= 0.90 for all)."""


@dataclass
class Args:
    gaits: list[str] = field(default_factory=lambda: list(GAITS))
    """gaits to evaluate"""
    episodes: int = 100
    """episodes per gait (velocity protocol, randomization on)"""
    seed: int = 0
    """evaluation seed"""
    ship: bool = False
    """copy runs/experts/<gait>/checkpoint.zip into the package first"""
    runs: str = "runs/experts"
    """where the training runs are"""
    out: str = "examples/results"
    """where the JSON, PNG and Markdown go"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--gaits", nargs="+", default=list(GAITS), choices=GAITS)
    parser.add_argument("--episodes", type=int, default=Args.episodes)
    parser.add_argument("--seed", type=int, default=Args.seed)
    parser.add_argument("--ship", action="store_true")
    parser.add_argument("--runs", default=Args.runs)
    parser.add_argument("--out", default=Args.out)
    args = Args(**vars(parser.parse_args()))
    torch.set_num_threads(1)
    out = Path(args.out)
    suffix = f"_seed{args.seed}" if args.seed else ""
    rows = [
        "| gait | success % (bar) | tracking MSE m²/s² (bar) | yaw MSE | gait accuracy (bar 0.90) | steps | wall time |",
        "|---|---|---|---|---|---|---|",
    ]
    for gait in args.gaits:
        if args.ship:
            ship_expert(gait, Path(args.runs) / gait)
        policy = load_expert(gait)
        result = evaluate_velocity(policy, gaits=[gait], episodes=args.episodes, seed=args.seed)
        result.update(policy=f"expert-{gait}", episodes=args.episodes, args=asdict(args))
        (out / f"expert_{gait}{suffix}.json").write_text(json.dumps(result, indent=2) + "\n")
        if not args.seed:
            plot_policy_gait(policy, gait, out / f"expert_{gait}_gait.png", title=f"expert-{gait}, 0.5 m/s forward")
            _record(gait, result)
        m, entry = result["per_gait"][gait], artifact_entry(artifact_name(gait))
        success_bar, mse_bar = BARS[gait]
        rows.append(
            f"| {gait} | {100 * m['success_rate']:.0f} (≥ {100 * success_bar:.0f}) | {m['tracking_mse']:.3f} (≤ {mse_bar}) | "
            f"{m['yaw_mse']:.3f} | {m['gait_accuracy']:.3f} | {entry['steps'] / 1e6:.1f} M | {entry['wall_time_s'] / 60:.0f} min |"
        )
        print(rows[-1], flush=True)
    (out / f"experts{suffix}.md").write_text(
        f"Gait experts, velocity protocol, {args.episodes} episodes per gait, randomization on, seed {args.seed}\n"
        f"(`python examples/evaluate_experts.py`):\n\n" + "\n".join(rows) + "\n"
    )


def _record(gait: str, result: dict) -> None:
    evaluation = {"seed": result["seed"], "episodes": result["episodes"], **result["per_gait"][gait]}
    update_artifact(artifact_name(gait), evaluation=evaluation)


if __name__ == "__main__":
    main()
