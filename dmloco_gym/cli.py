"""The ``dmloco`` command.

Subcommands come from :data:`COMMAND_MODULES`: each module has ``register(subparsers)`` that adds
its parsers with ``set_defaults(run=function)``. ``dmloco_gym`` provides ``demo`` and
``evaluate``; ``dmloco_algos`` adds training, data collection and language commands.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

COMMAND_MODULES: tuple[str, ...] = ("dmloco_gym.cli", "dmloco_algos.commands")

TASK_IDS: dict[str, str] = {
    "trot": "DMLoco-Trot-v0",
    "bound": "DMLoco-Bound-v0",
    "pace": "DMLoco-Pace-v0",
    "pronk": "DMLoco-Pronk-v0",
    "multigait": "DMLoco-MultiGait-v0",
    "transition": "DMLoco-Transition-v0",
}


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``demo`` and ``evaluate``."""
    demo = subparsers.add_parser("demo", help="run a policy in simulation with live metrics (and a video)")
    demo.add_argument("--task", default="trot", choices=sorted(TASK_IDS), help="gait or task to run")
    demo.add_argument("--policy", default="reference", help="policy name or SB3 .zip path")
    demo.add_argument("--command", nargs=3, type=float, metavar=("VX", "VY", "WZ"), help="velocity command")
    demo.add_argument("--seconds", type=float, default=10.0, help="simulated time")
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--video", type=Path, help="write an .mp4 or .gif of the run")
    demo.add_argument("--gait-diagram", type=Path, help="write the foot-contact diagram as PNG")
    demo.add_argument("--realtime", action="store_true", help="pace the simulation at wall-clock speed")
    demo.add_argument("--no-randomize", action="store_true", help="the nominal robot")
    demo.set_defaults(run=run_demo)

    evaluate = subparsers.add_parser("evaluate", help="the paper's velocity or transition protocol")
    evaluate.add_argument("--policy", default="reference", help="policy name or SB3 .zip path")
    evaluate.add_argument("--task", default="velocity", choices=("velocity", "transition"))
    evaluate.add_argument("--gait", action="append", help="gait(s) to evaluate (velocity task; default all)")
    evaluate.add_argument("--episodes", type=int, default=100, help="episodes per gait (per pair and speed)")
    evaluate.add_argument("--seed", type=int, default=0)
    evaluate.add_argument("--json", type=Path, help="write the results here")
    evaluate.add_argument("--no-randomize", action="store_true", help="evaluate on the nominal robot")
    evaluate.set_defaults(run=run_evaluate)


def run_demo(args: argparse.Namespace) -> int:
    """Run one episode of ``args.task`` with ``args.policy`` and print metrics while it runs."""
    import gymnasium as gym
    from rich.console import Console
    from rich.live import Live
    from rich.table import Table

    import dmloco_gym  # noqa: F401  (registers the envs)
    from dmloco_gym.gaits import GAITS
    from dmloco_gym.metrics import WINDOW, recognise_gait
    from dmloco_gym.policies import load_policy
    from dmloco_gym.wrappers import FrameHistory

    policy = load_policy(args.policy)
    render = "rgb_array" if args.video else None
    env = gym.make(
        TASK_IDS[args.task],
        privileged_obs=bool(policy.privileged_obs),
        randomize=not args.no_randomize,
        render_mode=render,
        max_episode_steps=int(round(args.seconds * 50)),
    )
    if policy.history_length:
        env = FrameHistory(env, policy.history_length)
    options = {"command": tuple(args.command)} if args.command else None
    observation, info = env.reset(seed=args.seed, options=options)
    policy.reset(None)
    frames, contacts, desired, errors = [], [], [], []
    console = Console()

    def table(step: int, info: dict) -> Table:
        grid = Table(title=f"dmloco demo: {args.task} with {args.policy}", show_header=False)
        recent = np.array(contacts[-WINDOW:])
        seen = recognise_gait(recent)[-1] if len(recent) >= WINDOW else -1
        grid.add_row("time", f"{step * 0.02:5.2f} s")
        grid.add_row("command (vx, vy, wz)", np.array2string(info["command"], precision=2))
        grid.add_row(
            "base velocity", np.array2string(np.r_[info["base_lin_vel"][:2], info["base_ang_vel"][2]], precision=2)
        )
        grid.add_row("commanded gait", GAITS[info["gait"]])
        grid.add_row("recognised gait", GAITS[seen] if seen >= 0 else "-")
        grid.add_row("contacts FL FR RL RR", " ".join("█" if c else "·" for c in info["foot_contact"]))
        grid.add_row("base height", f"{info['base_height']:.3f} m")
        grid.add_row("planar MSE so far", f"{np.mean(errors) if errors else 0.0:.3f} m²/s²")
        return grid

    step, reason = 0, "time limit"
    with Live(table(0, info), console=console, refresh_per_second=8) as live:
        while True:
            batched = {key: value[None] for key, value in observation.items()}
            observation, reward, terminated, truncated, info = env.step(policy(batched)[0])
            step += 1
            contacts.append(info["foot_contact"])
            desired.append(info["desired_contact"])
            errors.append(float(np.sum((info["base_lin_vel"][:2] - info["command"][:2]) ** 2)))
            if render:
                frames.append(env.render())
            if step % 5 == 0:
                live.update(table(step, info))
            if args.realtime:
                time.sleep(0.02)
            if terminated or truncated:
                reason = info["termination_reason"] if terminated else "time limit"
                live.update(table(step, info))
                break
    env.close()
    console.print(f"episode ended after {step * 0.02:.2f} s: {reason}")
    if args.video:
        from dmloco_gym.rendering import write_video

        console.print(f"video: {write_video(frames, args.video)}")
    if args.gait_diagram:
        from dmloco_gym.plots import plot_contact_diagram

        path = plot_contact_diagram(
            np.array(contacts), args.gait_diagram, commanded=np.array(desired), title=f"{args.task}, {args.policy}"
        )
        console.print(f"gait diagram: {path}")
    return 0


def run_evaluate(args: argparse.Namespace) -> int:
    """Run an evaluation protocol, print the table and optionally write JSON."""
    from tqdm import tqdm

    from dmloco_gym.evaluation import evaluate_transition, evaluate_velocity, format_table
    from dmloco_gym.gaits import GAITS, gait_index
    from dmloco_gym.policies import load_policy
    from dmloco_gym.registration import EPISODE_STEPS
    from dmloco_gym.tasks import TRANSITION_PAIRS, TRANSITION_SPEEDS

    if args.episodes < 1:
        raise SystemExit(f"--episodes={args.episodes} must be at least 1")
    policy = load_policy(args.policy)
    if args.task == "velocity":
        gaits = args.gait or list(GAITS)
        for gait in gaits:
            gait_index(gait)
        total = len(gaits) * _batches(args.episodes) * EPISODE_STEPS
        with tqdm(total=total, desc="evaluate velocity", unit="step") as bar:
            result = evaluate_velocity(policy, gaits, args.episodes, args.seed, not args.no_randomize, bar.update)
    else:
        total = len(TRANSITION_PAIRS) * len(TRANSITION_SPEEDS) * _batches(args.episodes) * EPISODE_STEPS
        with tqdm(total=total, desc="evaluate transition", unit="step") as bar:
            result = evaluate_transition(
                policy, episodes=args.episodes, seed=args.seed, randomize=not args.no_randomize, progress=bar.update
            )
    result["policy"] = args.policy
    result["episodes"] = args.episodes
    print(format_table(result))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


def _batches(episodes: int) -> int:
    from dmloco_gym.evaluation import MAX_BATCH

    return -(-episodes // MAX_BATCH)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="dmloco", description="DMLoco-Gym: environments, experts, diffusion policies")
    subparsers = parser.add_subparsers(dest="command_name", required=True)
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as error:
            if error.name != name:
                raise
            continue
        module.register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``dmloco`` console script."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except ValueError as error:
        print(f"dmloco: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
