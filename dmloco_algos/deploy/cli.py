"""``dmloco export`` (a diffusion policy -> a checked, self-contained artifact folder),
``dmloco evaluate-latency`` (what inference latency costs on the velocity protocol) and
``dmloco distill`` (a diffusion policy distilled into a smaller one that exports faster).

Registered by ``dmloco_algos.cli``. ``dmloco evaluate --policy DIR``, ``dmloco demo --policy DIR``
and ``dmloco run --policy DIR`` then run the exported model.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dmloco_algos.common.arguments import positive_int, seed
from dmloco_algos.common.config_cli import add_config_arguments, config_flags, config_from_args

DEFAULT_DISTILL_RUN = Path("runs/distill")

EXPORT_BACKENDS: tuple[str, ...] = ("onnx", "inductor", "tensorrt", "eager")
"""``--backend`` choices (kept here so that registering the command imports no torch)."""


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``export``."""
    parser = subparsers.add_parser("export", help="export a diffusion policy for deployment (ONNX Runtime, ...)")
    parser.add_argument("--policy", default="dmloco-pretrained", help="diffusion policy name or .pt checkpoint")
    parser.add_argument("--backend", default="onnx", choices=EXPORT_BACKENDS, help="runtime to export for")
    parser.add_argument("--out", type=Path, required=True, help="artifact folder to write (replaced if it is one)")
    parser.add_argument(
        "--probe-steps", type=positive_int, default=96, help="control steps of the recorded probe rollout"
    )
    parser.add_argument("--seed", type=seed, default=0, help="seed of the probe rollout")
    parser.set_defaults(run=run_export)

    latency = subparsers.add_parser(
        "evaluate-latency", help="velocity protocol with each action applied at t + inference latency, vs ideal"
    )
    latency.add_argument("--policy", required=True, help="policy name, .pt checkpoint or exported-policy folder")
    latency.add_argument(
        "--latency-ms", type=float, help="latency to simulate (default: the policy's p99 at batch 1 on this machine)"
    )
    latency.add_argument("--episodes", type=positive_int, default=100, help="episodes per gait")
    latency.add_argument("--seed", type=seed, default=0, help="seed of the evaluation episodes")
    latency.add_argument("--gait", action="append", help="gait(s) to evaluate (default all)")
    latency.add_argument("--json", type=Path, help="write both results here")
    latency.set_defaults(run=run_evaluate_latency)

    from dmloco_algos.deploy.distill_config import DistillConfig

    distill = subparsers.add_parser(
        "distill", help="DAgger-distil a diffusion policy into a smaller, faster one (checkpointed, resumable)"
    )
    distill.add_argument("--run-dir", type=Path, default=DEFAULT_DISTILL_RUN, help="checkpoints, labels, progress log")
    distill.add_argument("--resume", action="store_true", help="continue from the run's last round, exactly")
    distill.add_argument("--ship", type=Path, help="also write the student in float16 here")
    distill.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_config_arguments(distill, DistillConfig)
    distill.set_defaults(run=run_distill)


def export_command(args: argparse.Namespace) -> str:
    """The command line that (re)makes this artifact."""
    return f"dmloco export --policy {args.policy} --backend {args.backend} --out {args.out}"


def run_export(args: argparse.Namespace) -> int:
    """Export, check parity on the probes, print where and how close; a backend that cannot run here is skipped."""
    from dmloco_algos.deploy.export import BackendUnavailable, export_policy, load_diffusion_policy

    if args.probe_steps < 2:
        raise ValueError(f"--probe-steps={args.probe_steps} must be at least 2")
    try:
        from dmloco_algos.deploy.backends import backend

        backend(args.backend).check_available()
    except BackendUnavailable as reason:
        print(f"dmloco export: {reason}; nothing written", file=sys.stderr)
        return 0
    policy, source = load_diffusion_policy(args.policy)
    out = export_policy(
        policy, args.out, args.backend, source, args.probe_steps, args.seed, command=export_command(args)
    )
    from dmloco_algos.deploy.artifact import read_spec

    parity = read_spec(out).parity
    print(
        f"exported {args.policy} ({args.backend}) to {out}: max |delta action| vs eager "
        f"{max(parity['max_abs_diff_batched'], parity['max_abs_diff_batch1']):.2g} on {parity['probes']} "
        f"recorded histories ({parity['reset_probes']} zero-filled after a reset), tolerance {parity['tolerance']:g}"
    )
    return 0


def run_distill(args: argparse.Namespace) -> int:
    """Distil (or resume), then ship the student if asked."""
    from dmloco_algos.deploy.distill import distill, ship
    from dmloco_algos.deploy.distill_config import DistillConfig

    config = config_from_args(DistillConfig, args)
    policy = distill(config, args.run_dir, resume=args.resume, progress=not args.no_progress)
    print(f"student: {policy}")
    if args.ship:
        from dmloco_algos.diffusion.cli import run_command_line

        command = run_command_line("distill", config_flags(config), args.run_dir, args.ship)
        print(f"shipped: {ship(args.run_dir, args.ship, command)}")
    return 0


def measured_p99_latency(policy, calls: int = 200) -> float:
    """p99 wall time (s) of one batch-1 policy call on a zero-filled history, after a warm-up."""
    import time

    import numpy as np

    from dmloco_gym.envs.observation import GOAL_SIZE, STATE_SIZE

    history = policy.history_length
    observation = {
        "state": np.zeros((1, history, STATE_SIZE), np.float32),
        "goal": np.zeros((1, history, GOAL_SIZE), np.float32),
    }
    times = []
    for i in range(calls + 20):
        policy.reset(None)
        started = time.perf_counter()
        policy(observation)
        if i >= 20:
            times.append(time.perf_counter() - started)
    return float(np.percentile(times, 99))


def run_evaluate_latency(args: argparse.Namespace) -> int:
    """Evaluate ideal (zero latency) and delayed, print both totals and the difference in success."""
    import json

    from dmloco_algos.deploy.realtime import evaluate_with_latency
    from dmloco_algos.registry import load_policy
    from dmloco_gym.evaluation import format_table

    if args.episodes < 1:
        raise ValueError(f"--episodes={args.episodes} must be at least 1")
    policy = load_policy(args.policy)
    latency = args.latency_ms / 1e3 if args.latency_ms is not None else measured_p99_latency(policy)
    gaits = tuple(args.gait) if args.gait else None
    results = {}
    for name, seconds in (("ideal", 0.0), ("delayed", latency)):
        results[name] = evaluate_with_latency(policy, seconds, args.episodes, args.seed, gaits)
        print(f"{name}: action delay {results[name]['action_delay_s'] * 1e3:.0f} ms")
        print(format_table(results[name]))
    ideal, delayed = (results[k]["total"]["success_rate"] for k in ("ideal", "delayed"))
    print(
        f"latency {latency * 1e3:.2f} ms (applied as {results['delayed']['action_delay_s'] * 1e3:.0f} ms): "
        f"success {100 * ideal:.1f} % ideal vs {100 * delayed:.1f} % delayed"
    )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        results.update(policy=args.policy, episodes=args.episodes, latency_s=latency)
        args.json.write_text(json.dumps(results, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0
