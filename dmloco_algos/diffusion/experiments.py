"""Helpers shared by the diffusion examples (``examples/ablation_*.py``, ``examples/bench_policy.py``).

* :func:`time_per_action`: wall time of one deterministic SB3 ``predict`` on one observation;
* :data:`SMOKE_UNET` / :func:`smoke_config`: a tiny network and budget that make every example
  run in a minute or two on the committed sample dataset (``--smoke``), before the real data exist;
* :func:`parse_args`: CleanRL-style ``--flag`` parsing of an ``Args`` dataclass;
* :func:`success_and_tracking`: the two figures the paper's ablations plot.
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import statistics
import time
from typing import Any, TypeVar

import numpy as np
import torch

from dmloco_algos.data.minari_io import SAMPLE_DATASET
from dmloco_algos.diffusion.network import UnetConfig
from dmloco_algos.diffusion.policy import DiffusionPolicy
from dmloco_algos.diffusion.pretrain import PretrainConfig

SMOKE_UNET = UnetConfig(down_dims=(16, 32, 64), n_groups=2, obs_hidden_dims=(64,), obs_embed_dim=32)
"""A ~0.4 M parameter network (8 channels per GroupNorm group, like the full one) for smoke runs."""

ArgsT = TypeVar("ArgsT")


def parse_args(cls: type[ArgsT], description: str | None = None) -> ArgsT:
    """Parse ``--field-name value`` for every field of the dataclass ``cls`` (booleans are flags)."""
    parser = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    for f in dataclasses.fields(cls):
        default = f.default
        flag = f"--{f.name.replace('_', '-')}"
        if isinstance(default, bool):
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=default)
        else:
            parser.add_argument(flag, type=type(default), default=default)
    return cls(**vars(parser.parse_args()))


def smoke_config(**overrides: Any) -> PretrainConfig:
    """A pretraining config that runs in seconds on the sample dataset (not a policy that walks)."""
    values: dict[str, Any] = dict(
        dataset=SAMPLE_DATASET,
        steps=40,
        batch_size=64,
        warmup_steps=5,
        val_every=20,
        val_batches=1,
        checkpoint_every=20,
        log_every=10,
        val_fraction=0.25,
        unet=SMOKE_UNET,
    )
    values.update(overrides)
    return PretrainConfig(**values)


def example_history(policy: DiffusionPolicy, seed: int = 0) -> dict[str, np.ndarray]:
    """One observation history (To, Ds) / (To, Dg) with plausible magnitudes (content does not change timing)."""
    rng = np.random.default_rng(seed)
    layout = policy.layout
    return {
        "state": rng.normal(0.0, 0.5, size=(layout.history_length, layout.state_dim)).astype(np.float32),
        "goal": rng.normal(0.0, 0.5, size=(layout.history_length, layout.goal_dim)).astype(np.float32),
    }


def time_per_action(policy: DiffusionPolicy, calls: int = 100, repeats: int = 5, warmup: int = 10) -> dict[str, float]:
    """Seconds per deterministic ``policy.predict`` of one observation, on the current torch threads.

    ``repeats`` windows of ``calls`` calls each; ``best_s`` is the median call of the fastest window
    (the machine's speed varies; this is what an idle core gives), ``median_s`` the median of all calls.
    """
    observation = example_history(policy)
    for _ in range(warmup):
        policy.predict(observation, deterministic=True)
    windows = []
    for _ in range(repeats):
        times = []
        for _ in range(calls):
            start = time.perf_counter()
            policy.predict(observation, deterministic=True)
            times.append(time.perf_counter() - start)
        windows.append(times)
    return {
        "best_s": min(statistics.median(times) for times in windows),
        "median_s": statistics.median(t for times in windows for t in times),
        "calls": calls * repeats,
        "torch_threads": torch.get_num_threads(),
    }


def success_and_tracking(result: dict[str, Any]) -> tuple[float, float]:
    """(success rate in %, tracking MSE in m^2/s^2) of an ``evaluate_velocity`` result."""
    total = result["total"]
    return 100.0 * total["success_rate"], total["tracking_mse"]


def machine() -> str:
    """A short description of the CPU and the torch build, for result files."""
    return f"{platform.processor() or platform.machine()}, {platform.system()}, torch {torch.__version__}"
