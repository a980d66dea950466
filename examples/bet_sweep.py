"""BeT's sizes chosen on the validation split: bin count, window and GPT size, one factor at a time.

    python examples/bet_sweep.py --steps 1000                      # 5 short runs, one CPU thread each, in turn
    python examples/bet_sweep.py --steps 1000 --dataset dmloco/aliengo-multigait-expert-v0

Each setting trains ``--steps`` optimizer steps (the same seed, split and schedule shape) into
``runs/bet_sweep/<name>`` and is scored by its validation action MSE (the most likely bin plus its
offset, against the demonstrated action, normalized units) at the end. A finished setting is read
back, not retrained, so a killed sweep continues where it stopped. Writes
``examples/results/bet_sweep.md`` and ``.json``.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

from dmloco_gym.io import atomic_write_text

SETTINGS: dict[str, dict[str, int]] = {
    "default (K 32, window 10, 4 layers, E 96)": {},
    "K 16": {"n_bins": 16},
    "K 64": {"n_bins": 64},
    "window 5": {"history_length": 5},
    "6 layers, 6 heads, E 120": {"n_layers": 6, "n_heads": 6, "embed_dim": 120},
}
"""Setting name -> its changes from the default :class:`~dmloco_algos.bet.config.BetTrainConfig`."""


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dataset", default="dmloco/aliengo-multigait-expert-v0", help="Minari dataset id")
    parser.add_argument("--steps", type=int, default=1000, help="optimizer steps per setting")
    parser.add_argument("--runs", type=Path, default=Path("runs/bet_sweep"), help="one run directory per setting")
    parser.add_argument(
        "--out", type=Path, default=Path("examples/results/bet_sweep"), help="writes OUT.md and OUT.json"
    )
    return parser.parse_args()


def slug(name: str) -> str:
    """A folder name for a setting."""
    return "".join(c if c.isalnum() else "_" for c in name).strip("_").lower()


def run_setting(name: str, changes: dict[str, int], args: argparse.Namespace) -> dict:
    """Train (or read back) one setting; returns its summary."""
    from dmloco_algos.bet.config import BetTrainConfig
    from dmloco_algos.bet.train import read_summary, train_bet

    config = replace(
        BetTrainConfig(dataset=args.dataset, steps=args.steps, val_every=args.steps, checkpoint_every=args.steps),
        warmup_steps=min(500, args.steps // 10),
        **changes,
    )
    run_dir = args.runs / slug(name)
    done = (run_dir / "summary.json").exists() and read_summary(run_dir).get("step") == args.steps
    if not done:
        train_bet(config, run_dir, resume=(run_dir / "checkpoint.pt").exists(), progress=True)
    summary = read_summary(run_dir)
    return {
        "setting": name,
        "changes": changes,
        "val_action_mse": summary["val_action_mse"],
        "wall_time_s": summary["wall_time_s"],
    }


def main() -> None:
    args = parse_args()
    rows = [run_setting(name, changes, args) for name, changes in SETTINGS.items()]
    best = min(rows, key=lambda row: row["val_action_mse"])
    lines = [
        "# BeT sweep on the validation split",
        "",
        f"`python examples/bet_sweep.py --steps {args.steps} --dataset {args.dataset}`: {args.steps} steps per setting.",
        "",
        "| setting | val action MSE | wall time |",
        "|---|---|---|",
        *[f"| {r['setting']} | {r['val_action_mse']:.4f} | {r['wall_time_s'] / 60:.0f} min |" for r in rows],
        "",
        f"Lowest validation action MSE: {best['setting']}.",
    ]
    atomic_write_text(args.out.with_suffix(".md"), "\n".join(lines) + "\n")
    atomic_write_text(
        args.out.with_suffix(".json"),
        json.dumps({"steps": args.steps, "dataset": args.dataset, "rows": rows}, indent=2),
    )
    print("\n".join(lines))


if __name__ == "__main__":
    main()
