"""``dmloco`` subcommands of the algorithms package: experts, datasets, pretraining, language."""

from __future__ import annotations

import argparse
from dataclasses import fields
from pathlib import Path

from dmloco_algos.datasets import SAMPLE_DATASET as SAMPLE_ID
from dmloco_gym.gaits import GAITS


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``train-expert``, ``ship-expert``, ``collect``, ``pretrain`` and ``run``."""
    from dmloco_algos.diffusion import cli as diffusion_cli
    from dmloco_algos.experts import ExpertConfig

    diffusion_cli.register(subparsers)

    train = subparsers.add_parser("train-expert", help="train a gait expert with PPO (checkpointed, resumable)")
    train.add_argument("--gait", required=True, choices=GAITS)
    train.add_argument("--run-dir", type=Path, help="where checkpoints and logs go (default runs/experts/GAIT)")
    train.add_argument("--resume", action="store_true", help="continue from the run's last checkpoint")
    train.add_argument("--no-progress", action="store_true", help="no progress bar")
    for f in fields(ExpertConfig):
        if f.name in ("gait", "net_arch", "reward_scales"):
            continue
        default = ExpertConfig.__dataclass_fields__[f.name].default
        train.add_argument(f"--{f.name.replace('_', '-')}", type=type(default), default=default)
    train.add_argument(
        "--reward-scale",
        action="append",
        default=[],
        metavar="TERM=SCALE",
        help="override a gait-reward scale, e.g. contact_schedule_force=-1.0 (repeatable)",
    )
    train.set_defaults(run=run_train_expert)

    ship = subparsers.add_parser("ship-expert", help="copy a trained run into the package with its manifest entry")
    ship.add_argument("--gait", required=True, choices=GAITS)
    ship.add_argument("--run-dir", type=Path)
    ship.add_argument("--evaluation", type=Path, help="evaluation JSON to record in the manifest")
    ship.set_defaults(run=run_ship_expert)

    collect = subparsers.add_parser("collect", help="build the Minari expert datasets under datasets/")
    collect.add_argument("--gait", action="append", choices=GAITS, help="gaits to collect (default all four)")
    collect.add_argument("--episodes-per-gait", type=int, default=75, help="kept episodes per gait (75 x 4 = 300)")
    collect.add_argument("--policy", default="expert", help="'expert' (expert-<gait> for each gait) or a policy name")
    collect.add_argument("--seed", type=int, default=0)
    collect.add_argument(
        "--sample", action="store_true", help=f"the small committed test dataset {SAMPLE_ID}: 1 episode of 2 s per gait"
    )
    collect.add_argument(
        "--action-noise",
        type=float,
        default=0.0,
        metavar="SIGMA",
        help="execute expert action + N(0, SIGMA^2), keep the expert's label in infos (DART); writes only "
        "dmloco/aliengo-multigait-dart-v0",
    )
    collect.add_argument(
        "--driver",
        metavar="POLICY",
        help="a policy (name or .pt path) that acts while the experts label (DAgger); writes only "
        "dmloco/aliengo-multigait-dagger-v0",
    )
    collect.add_argument(
        "--no-align-phase",
        action="store_true",
        help="with --driver: label on the env's gait clock instead of the driver's phase (the labels then "
        "disagree with the driver; see the README's DAgger section)",
    )
    collect.add_argument(
        "--random-initial-phase",
        action="store_true",
        help="start each episode's gait clock at a random phase (initial_phase=None), as before phase 0 was the default",
    )
    collect.add_argument(
        "--dataset-id",
        metavar="ID",
        help="write the combined dataset under this id instead (e.g. a second DART set at another noise level)",
    )
    collect.set_defaults(run=run_collect)

    run = subparsers.add_parser("run", help="drive the robot from English instructions")
    run.add_argument("--policy", default="dmloco-lang", help="policy name, SB3 .zip or diffusion-policy .pt path")
    run.add_argument("--instruction", default="trot forward at 0.5 m/s", help="what the robot should do")
    run.add_argument(
        "--interactive", action="store_true", help="read new instructions from standard input while it runs"
    )
    run.add_argument("--seconds", type=float, default=10.0, help="simulated time (interactive: until end of input)")
    run.add_argument("--seed", type=int, default=0)
    run.add_argument("--video", type=Path, help="write an .mp4 or .gif of the run")
    run.add_argument("--gait-diagram", type=Path, help="write the foot-contact diagram as PNG")
    run.set_defaults(run=run_language)


def run_train_expert(args: argparse.Namespace) -> int:
    from dmloco_algos.experts import ExpertConfig, train_expert

    values = {f.name: getattr(args, f.name) for f in fields(ExpertConfig) if hasattr(args, f.name)}
    config = ExpertConfig(**values, reward_scales=_parse_scales(args.reward_scale))
    run_dir = args.run_dir or Path("runs/experts") / args.gait
    path = train_expert(config, run_dir, resume=args.resume, progress=not args.no_progress)
    print(f"checkpoint: {path}")
    return 0


def _parse_scales(items: list[str]) -> dict[str, float]:
    scales = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"--reward-scale {item!r} must look like TERM=SCALE")
        scales[name.strip()] = float(value)
    return scales


def run_ship_expert(args: argparse.Namespace) -> int:
    import json

    from dmloco_algos.experts import ship_expert

    evaluation = json.loads(args.evaluation.read_text()) if args.evaluation else None
    path = ship_expert(args.gait, args.run_dir or Path("runs/experts") / args.gait, evaluation)
    print(f"shipped {path}")
    return 0


def run_collect(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from dmloco_algos.datasets import DAGGER_DATASET, DART_DATASET, collect
    from dmloco_gym.policies import load_policy

    gaits = args.gait or list(GAITS)
    policies = {gait: load_policy(f"expert-{gait}" if args.policy == "expert" else args.policy) for gait in gaits}
    algorithm = (
        "DMLoco-Gym gait experts (PPO residual on the reference controller)" if args.policy == "expert" else args.policy
    )
    kwargs = {}
    if args.action_noise:
        kwargs = dict(names={"multigait": DART_DATASET}, per_gait=False, action_noise=args.action_noise)
    if args.driver:
        kwargs.update(
            names={"multigait": DAGGER_DATASET},
            per_gait=False,
            driver=load_policy(args.driver),
            driver_name=args.driver,
            align_phase=not args.no_align_phase,
        )
        if not args.no_align_phase:
            algorithm += ", re-phased to the driver's gait phase"
    if args.sample:  # short episodes, no quality filter: a fixture for tests, not training data
        kwargs = dict(names={"multigait": SAMPLE_ID}, steps=100, keep_gait_accuracy=0.0, per_gait=False)
    if args.dataset_id:
        from minari.dataset.minari_dataset import parse_dataset_id

        parse_dataset_id(args.dataset_id)  # a malformed id fails now, not after the collection
        kwargs.update(names={"multigait": args.dataset_id}, per_gait=False)
    if args.random_initial_phase:
        kwargs["env_options"] = {"initial_phase": None}
    episodes = 1 if args.sample else args.episodes_per_gait
    with tqdm(desc="collect", unit="episode") as bar:
        datasets = collect(policies, episodes, args.seed, algorithm, progress=bar.update, **kwargs)
    for name, dataset in datasets.items():
        print(f"{name}: {dataset.total_episodes} episodes, {dataset.total_steps} steps")
    return 0


def run_language(args: argparse.Namespace) -> int:
    """``dmloco run``: the decoded instruction is the goal; ``--interactive`` reads more from stdin."""
    import queue
    import sys
    import threading

    from dmloco_algos.language import LanguageGoalEncoder
    from dmloco_gym.live import drive, make_live_env, save_outputs
    from dmloco_gym.policies import load_policy
    from dmloco_gym.wrappers import LanguageGoalWrapper

    policy = load_policy(args.policy)
    encoder = getattr(policy, "encoder", None) or LanguageGoalEncoder.pretrained()
    seconds = 3600.0 if args.interactive else args.seconds
    env = LanguageGoalWrapper(make_live_env("DMLoco-MultiGait-v0", policy, seconds, render=bool(args.video)), encoder)
    instructions: queue.Queue[str | None] = queue.Queue()
    if args.interactive:

        def read_stdin() -> None:
            for line in sys.stdin:
                if line.strip():
                    instructions.put(line.strip())
            instructions.put(None)

        threading.Thread(target=read_stdin, daemon=True).start()
        print("type an instruction and press Enter (end of input stops the robot)")

    def describe() -> dict[str, str]:
        decoded = env.decoded
        status = "understood" if decoded.recognized else f"not understood ({decoded.reason}): stopping"
        return {"instruction": env.instruction, "decoded": f"{decoded.gait}, {status}"}

    def before_step(_env) -> dict[str, str] | None:
        try:
            text = instructions.get_nowait()
        except queue.Empty:
            return None
        if text is None:
            raise KeyboardInterrupt
        env.set_instruction(text)
        return describe()

    first = {"instruction": args.instruction}
    try:
        record = drive(
            env,
            policy,
            f"dmloco run with {args.policy}",
            args.seed,
            first,
            realtime=args.interactive,
            render=bool(args.video),
            before_step=lambda e: before_step(e) or describe(),
        )
    except KeyboardInterrupt:
        print("input ended: stopped")
        return 0
    finally:
        env.close()
    for line in save_outputs(record, args.video, args.gait_diagram, f"language run, {args.policy}"):
        print(line)
    return 0
