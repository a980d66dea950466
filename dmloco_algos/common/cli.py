"""``dmloco demo`` and ``dmloco evaluate``: run any policy in the env layer's live loop or protocols."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from dmloco_gym.gaits import GAITS
from dmloco_gym.registration import TASK_NAMES, env_id

TASK_IDS: dict[str, str] = {name: env_id(name) for name in (*GAITS, *TASK_NAMES)}
"""``dmloco demo --task`` choices -> registered env ids."""


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``demo`` and ``evaluate``."""
    demo = subparsers.add_parser("demo", help="run a policy in simulation with live metrics (and a video)")
    demo.add_argument("--task", default="trot", choices=sorted(TASK_IDS), help="gait or task to run")
    demo.add_argument("--policy", default="expert-trot", help="policy name, SB3 .zip or diffusion-policy .pt path")
    demo.add_argument("--command", nargs=3, type=float, metavar=("VX", "VY", "WZ"), help="velocity command")
    demo.add_argument("--seconds", type=float, default=10.0, help="simulated time")
    demo.add_argument("--seed", type=int, default=1, help="episode seed")
    demo.add_argument("--video", type=Path, help="write an .mp4 or .gif of the run")
    demo.add_argument("--gait-diagram", type=Path, help="write the foot-contact diagram as PNG")
    demo.add_argument("--realtime", action="store_true", help="pace the simulation at wall-clock speed")
    demo.add_argument("--no-randomize", action="store_true", help="the nominal robot")
    demo.set_defaults(run=run_demo)

    evaluate = subparsers.add_parser("evaluate", help="the paper's velocity or transition protocol")
    evaluate.add_argument("--policy", default="reference", help="policy name, SB3 .zip or diffusion-policy .pt path")
    evaluate.add_argument(
        "--task",
        default="velocity",
        choices=("velocity", "transition", "language"),
        help="language: the velocity protocol driven by corpus instructions (a policy with an encoder: dmloco-lang)",
    )
    evaluate.add_argument(
        "--split", default="test", choices=("train", "val", "test"), help="instruction split (language task)"
    )
    evaluate.add_argument("--gait", action="append", help="gait(s) to evaluate (velocity task; default all)")
    evaluate.add_argument("--episodes", type=int, default=100, help="episodes per gait (per pair and speed)")
    evaluate.add_argument("--seed", type=int, default=0)
    evaluate.add_argument("--json", type=Path, help="write the results here")
    evaluate.add_argument("--no-randomize", action="store_true", help="evaluate on the nominal robot")
    evaluate.add_argument(
        "--random-initial-phase",
        action="store_true",
        help="velocity task: start each episode's gait clock at a random phase (the env before phase 0 was the default)",
    )
    evaluate.set_defaults(run=run_evaluate)


def run_demo(args: argparse.Namespace) -> int:
    """Run one episode of ``args.task`` with ``args.policy`` and print metrics while it runs."""
    import dmloco_gym  # noqa: F401  (registers the envs)
    from dmloco_algos.registry import load_policy
    from dmloco_gym.live import drive, make_live_env, save_outputs

    policy = load_policy(args.policy)
    env = make_live_env(
        TASK_IDS[args.task], policy, args.seconds, render=bool(args.video), randomize=not args.no_randomize
    )
    options = {"command": tuple(args.command)} if args.command else None
    title = f"dmloco demo: {args.task} with {args.policy}"
    record = drive(env, policy, title, args.seed, options, realtime=args.realtime, render=bool(args.video))
    env.close()
    for line in save_outputs(record, args.video, args.gait_diagram, f"{args.task}, {args.policy}"):
        print(line)
    return 0


def run_evaluate(args: argparse.Namespace) -> int:
    """Run an evaluation protocol, print the table and optionally write JSON."""
    from tqdm import tqdm

    from dmloco_algos.registry import load_policy
    from dmloco_gym.evaluation import evaluate_language, evaluate_transition, evaluate_velocity, format_table
    from dmloco_gym.gaits import GAITS, gait_index
    from dmloco_gym.language import load_corpus
    from dmloco_gym.registration import EPISODE_STEPS
    from dmloco_gym.tasks import TRANSITION_PAIRS, TRANSITION_SPEEDS

    if args.episodes < 1:
        raise SystemExit(f"--episodes={args.episodes} must be at least 1")
    if args.random_initial_phase and args.task != "velocity":
        raise ValueError(f"--random-initial-phase applies to --task velocity, not {args.task!r}")
    policy = load_policy(args.policy)
    if args.task == "velocity":
        gaits = args.gait or list(GAITS)
        for gait in gaits:
            gait_index(gait)
        total = len(gaits) * _batches(args.episodes) * EPISODE_STEPS
        with tqdm(total=total, desc="evaluate velocity", unit="step") as bar:
            env_options = {"initial_phase": None} if args.random_initial_phase else None
            result = evaluate_velocity(
                policy, gaits, args.episodes, args.seed, not args.no_randomize, bar.update, env_options
            )
            result["initial_phase"] = "random" if args.random_initial_phase else 0.0
    elif args.task == "language":
        encoder = getattr(policy, "encoder", None)
        if encoder is None:
            raise ValueError(
                f"--task language needs a policy with a language encoder (dmloco-lang); {args.policy!r} has none"
            )
        instructions = load_corpus()[args.split]
        total = len(GAITS) * _batches(args.episodes) * EPISODE_STEPS
        with tqdm(total=total, desc=f"evaluate language ({args.split} split)", unit="step") as bar:
            result = evaluate_language(
                policy, encoder, instructions, args.episodes, args.seed, not args.no_randomize, bar.update
            )
        result["split"] = args.split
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
