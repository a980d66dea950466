"""``dmloco demo`` and ``dmloco evaluate``: run any policy in the env layer's live loop or protocols."""

from __future__ import annotations

import argparse
from pathlib import Path

from dmloco_algos.common.arguments import (
    check_live_outputs,
    check_output,
    positive_int,
    positive_seconds,
    seed,
)
from dmloco_gym.gaits import GAITS
from dmloco_gym.registration import TASK_NAMES, env_id

TASK_IDS: dict[str, str] = {name: env_id(name) for name in (*GAITS, *TASK_NAMES)}
"""``dmloco demo --task`` choices -> registered env ids."""
DEFAULT_SPLIT: str = "test"
"""The instruction split ``dmloco evaluate --task language`` uses without ``--split``."""


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``demo`` and ``evaluate``."""
    demo = subparsers.add_parser("demo", help="run a policy in simulation with live metrics (and a video)")
    demo.add_argument("--task", default="trot", choices=sorted(TASK_IDS), help="gait or task to run")
    demo.add_argument("--policy", default="expert-trot", help="policy name, SB3 .zip or diffusion-policy .pt path")
    demo.add_argument(
        "--command",
        nargs=3,
        type=float,
        metavar=("VX", "VY", "WZ"),
        help="velocity command (a gait or multigait task; the transition task sets its own speed)",
    )
    demo.add_argument("--seconds", type=positive_seconds, default=10.0, help="simulated time, s")
    demo.add_argument("--seed", type=seed, default=1, help="episode seed")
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
        "--split",
        choices=("train", "val", "test"),
        help=f"instruction split (--task language only; default: {DEFAULT_SPLIT})",
    )
    evaluate.add_argument("--gait", action="append", help="gait(s) to evaluate (--task velocity only; default all)")
    evaluate.add_argument("--episodes", type=positive_int, default=100, help="episodes per gait (per pair and speed)")
    evaluate.add_argument("--seed", type=seed, default=0, help="protocol seed (episode seeds derive from it)")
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

    if args.command and args.task == "transition":
        raise ValueError(
            f"--command {' '.join(map(str, args.command))} with --task transition: the transition task runs its "
            "own forward speed and gait switch; give --command with a gait or --task multigait"
        )
    check_live_outputs(args.video, args.gait_diagram)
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
    from dmloco_gym.io import atomic_write_json
    from dmloco_gym.language import load_corpus
    from dmloco_gym.registration import EPISODE_STEPS
    from dmloco_gym.tasks import TRANSITION_PAIRS, TRANSITION_SPEEDS

    refused = evaluate_refusals(args)
    if refused:
        raise ValueError("; ".join(refused))
    check_output(args.json, "--json")
    gaits = args.gait or list(GAITS)
    for gait in gaits:
        gait_index(gait)
    policy = load_policy(args.policy)
    if args.task == "velocity":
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
        split = args.split or DEFAULT_SPLIT
        instructions = load_corpus()[split]
        total = len(GAITS) * _batches(args.episodes) * EPISODE_STEPS
        with tqdm(total=total, desc=f"evaluate language ({split} split)", unit="step") as bar:
            result = evaluate_language(
                policy, encoder, instructions, args.episodes, args.seed, not args.no_randomize, bar.update
            )
        result["split"] = split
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
        print(f"wrote {atomic_write_json(args.json, result)}")
    return 0


def evaluate_refusals(args: argparse.Namespace) -> list[str]:
    """The ``dmloco evaluate`` flags that ``args.task`` would ignore, one sentence each (empty: none)."""
    out = []
    if args.random_initial_phase and args.task != "velocity":
        out.append(f"--random-initial-phase applies to --task velocity, not {args.task!r}")
    if args.gait and args.task != "velocity":
        out.append(
            f"--gait {' '.join(args.gait)} applies to --task velocity; --task {args.task} runs "
            + ("its fixed gait pairs" if args.task == "transition" else "every gait")
        )
    if args.split is not None and args.task != "language":
        out.append(f"--split {args.split} applies to --task language, not {args.task!r}")
    return out


def _batches(episodes: int) -> int:
    from dmloco_gym.evaluation import MAX_BATCH

    return -(-episodes // MAX_BATCH)
