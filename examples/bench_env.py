"""Control steps per second of the single env loop and of the native vector env, in one run.

    python examples/bench_env.py [--steps 4000] [--num-envs 64]

Both are driven by the reference gait controller (robots that fall are reset, as in training);
only the time spent inside ``env.step`` is counted, not the controller's.
The issue's target on a 2-core machine: vector env >= 25,000 steps/s and >= 2.5x the single env.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import gymnasium as gym

import dmloco_gym  # noqa: F401
from dmloco_algos.experts.reference import ReferenceController


@dataclass
class Args:
    steps: int = 4000
    """control steps per measurement (single env); the vector env runs steps // num_envs * 16 batches"""
    num_envs: int = 64
    """robots in the vector env"""
    repeats: int = 3
    """measurements per env; the best is reported (the machine's speed varies)"""
    env_id: str = "DMLoco-Trot-v0"
    json: str = "examples/results/bench_env.json"
    """where to write the figures"""


def bench_single(env_id: str, steps: int) -> float:
    env = gym.make(env_id, privileged_obs=True)
    controller = ReferenceController()
    observation, _ = env.reset(seed=0)
    elapsed = 0.0
    for _ in range(steps):
        action = controller({key: value[None] for key, value in observation.items()})[0]
        start = time.perf_counter()
        observation, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            observation, _ = env.reset()
        elapsed += time.perf_counter() - start
    env.close()
    return steps / elapsed


def bench_vector(env_id: str, num_envs: int, batches: int) -> float:
    env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", privileged_obs=True)
    controller = ReferenceController()
    observation, _ = env.reset(seed=0)
    elapsed = 0.0
    for _ in range(batches):
        action = controller(observation)
        start = time.perf_counter()
        observation, *_ = env.step(action)
        elapsed += time.perf_counter() - start
    env.close()
    return num_envs * batches / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    for name, value in asdict(Args()).items():
        parser.add_argument(f"--{name.replace('_', '-')}", type=type(value), default=value)
    args = Args(**vars(parser.parse_args()))
    batches = max(1, args.steps * 16 // args.num_envs)
    single = max(bench_single(args.env_id, args.steps) for _ in range(args.repeats))
    vector = max(bench_vector(args.env_id, args.num_envs, batches) for _ in range(args.repeats))
    result = {
        "single_env_steps_per_s": round(single),
        "vector_env_steps_per_s": round(vector),
        "num_envs": args.num_envs,
        "speedup": round(vector / single, 2),
        "cpu_count": os.cpu_count(),
        "machine": platform.processor() or platform.machine(),
    }
    print(f"single env : {single:9.0f} control steps/s")
    print(f"vector env : {vector:9.0f} control steps/s  (N={args.num_envs}, {vector / single:.1f}x the single env)")
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
