"""``dmloco run``: drive the robot from English instructions."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``run``."""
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


def run_language(args: argparse.Namespace) -> int:
    """``dmloco run``: the decoded instruction is the goal; ``--interactive`` reads more from stdin."""
    import queue
    import sys
    import threading

    from dmloco_algos.language.encoder import LanguageGoalEncoder
    from dmloco_algos.registry import load_policy
    from dmloco_gym.live import drive, make_live_env, save_outputs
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
