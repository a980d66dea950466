"""Sampling ablation (the paper's sampling table): DDPM-100, DDPM-5 and DDIM-5 from one checkpoint.

    python examples/ablation_sampling.py              # the shipped checkpoint, 100 episodes per gait
    python examples/ablation_sampling.py --smoke      # pretrain a tiny policy on the sample data first

For each sampler, on the same pretrained weights:

* stability: the velocity protocol's success rate (``dmloco_gym.evaluation.evaluate_velocity``,
  ``--episodes`` per gait, domain randomization on), and its tracking MSE;
* time per action: one observation through SB3's ``predict``, eager PyTorch fp32, one CPU thread
  (the paper timed PyTorch fp32 on an RTX 4080 laptop GPU; compare the ratios, not the seconds).

Every action is sampled from fresh noise (seeded, so a run repeats), with eta = 0 for DDIM, as
in sampling from the model; ``--fixed-noise`` uses the deterministic policy instead. DDPM with 5
steps uses diffusers' DDPM step over the strided timesteps 80, 60, 40, 20, 0.

Writes ``OUT.md`` (next to the paper's numbers) and ``OUT.json``; a ``--smoke`` run writes under
``runs/smoke/`` and is a check that the script works, not a result.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import torch

from dmloco_algos.diffusion import PRETRAINED_PATH, DiffusionBatchPolicy, DiffusionPolicy, SamplerConfig
from dmloco_algos.diffusion.experiments import machine, parse_args, smoke_config, success_and_tracking, time_per_action
from dmloco_algos.diffusion.pretrain import pretrain
from dmloco_gym.evaluation import evaluate_velocity

SAMPLERS: tuple[tuple[str, str, int], ...] = (
    ("DDPM-100/100", "ddpm", 100),
    ("DDPM-100/5", "ddpm", 5),
    ("DDIM-100/5", "ddim", 5),
)
"""(name as in the paper: training steps / sampling steps, scheduler, sampling steps)."""
PAPER: dict[str, tuple[float, float]] = {
    "DDPM-100/100": (98.75, 0.53),
    "DDPM-100/5": (0.0, 0.026),
    "DDIM-100/5": (99.00, 0.028),
}
"""The paper's stability (%) and seconds per action (PyTorch fp32, RTX 4080 laptop)."""


@dataclass
class Args:
    checkpoint: str = str(PRETRAINED_PATH)
    """the pretrained policy (a policy or a pretraining-run checkpoint)"""
    smoke: bool = False
    """pretrain a tiny policy on the sample dataset and evaluate 1 trot episode: the script runs, nothing more"""
    episodes: int = 100
    """episodes per gait (the paper: 100)"""
    gaits: str = "trot,bound,pace,pronk"
    """comma-separated gaits"""
    seed: int = 0
    """evaluation seed (and the sampling noise's)"""
    fixed_noise: bool = False
    """sample with the deterministic policy (the same seeded initial noise at every action)"""
    timing_calls: int = 20
    """predict calls per timing window"""
    timing_repeats: int = 3
    """timing windows (the fastest one's median call is reported)"""
    out: str = ""
    """output path without suffix (default examples/results/ablation_sampling, runs/smoke/... with --smoke)"""


def main() -> None:
    args = parse_args(Args, __doc__)
    torch.set_num_threads(1)
    # derived settings, once
    gaits = ("trot",) if args.smoke else tuple(args.gaits.split(","))
    episodes = 1 if args.smoke else args.episodes
    out = Path(args.out or ("runs/smoke/ablation_sampling" if args.smoke else "examples/results/ablation_sampling"))
    checkpoint = smoke_checkpoint() if args.smoke else Path(args.checkpoint)
    policy = DiffusionPolicy.load_checkpoint(checkpoint)

    rows = []
    for name, sampler, steps in SAMPLERS:
        policy.set_sampler(SamplerConfig(sampler, steps, 0.0))
        adapter = DiffusionBatchPolicy(policy, deterministic=args.fixed_noise, seed=args.seed)
        result = evaluate_velocity(adapter, gaits=gaits, episodes=episodes, seed=args.seed)
        success, tracking = success_and_tracking(result)
        timing = time_per_action(policy, args.timing_calls, args.timing_repeats)
        rows.append(
            {
                "sampling": name,
                "success_pct": success,
                "tracking_mse": tracking,
                "s_per_action": timing["best_s"],
                "s_per_action_median": timing["median_s"],
                "paper_success_pct": PAPER[name][0],
                "paper_s_per_action": PAPER[name][1],
            }
        )
        print(f"{name}: success {success:.1f} %, tracking {tracking:.3f}, {timing['best_s']:.4f} s per action")

    out.parent.mkdir(parents=True, exist_ok=True)
    meta = {
        "checkpoint": str(checkpoint),
        "gaits": gaits,
        "episodes_per_gait": episodes,
        "seed": args.seed,
        "smoke": args.smoke,
        "machine": machine(),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "args": asdict(args),
    }
    out.with_suffix(".json").write_text(json.dumps({"rows": rows, **meta}, indent=2) + "\n")
    out.with_suffix(".md").write_text(markdown(rows, meta))
    print(f"wrote {out.with_suffix('.md')}")


def smoke_checkpoint() -> Path:
    """A tiny policy pretrained on the sample dataset (history length 30), in a temporary directory."""
    run_dir = Path(tempfile.mkdtemp(prefix="dmloco_smoke_"))
    return pretrain(smoke_config(), run_dir, progress=False)


def markdown(rows: list[dict], meta: dict) -> str:
    lines = [
        "# Sampling ablation",
        "",
        f"Checkpoint `{meta['checkpoint']}`; velocity protocol, {meta['episodes_per_gait']} episodes per gait "
        f"({', '.join(meta['gaits'])}), seed {meta['seed']}. Ours: eager PyTorch fp32 on one CPU thread "
        f"({meta['machine']}, 1-min load average {meta['load_average_1min']} while running); the paper: "
        "PyTorch fp32 on an RTX 4080 laptop GPU.",
        "",
    ]
    if meta["smoke"]:
        lines += ["**Smoke run** (tiny network, a few steps on the 4-episode sample dataset): not a result.", ""]
    lines += [
        "| sampling | success % | tracking MSE (m²/s²) | s per action | paper success % | paper s per action |",
        "|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row['sampling']} | {row['success_pct']:.2f} | {row['tracking_mse']:.3f} | {row['s_per_action']:.4f} "
            f"| {row['paper_success_pct']:.2f} | {row['paper_s_per_action']:.3f} |"
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
