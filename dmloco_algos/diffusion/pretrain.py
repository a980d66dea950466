"""Offline pretraining of the diffusion policy on the expert dataset (behaviour cloning by denoising).

One flat loop: draw a batch of (history, action chunk) windows, inject noise at a random
diffusion step, regress the noise (``DiffusionPolicy.compute_loss``), AdamW step, cosine LR
with warm-up, EMA update. The EMA weights are what is validated, checkpointed as the policy and
shipped.

A run directory holds::

    checkpoint.pt   the run (atomic, every ``checkpoint_every`` steps and at the end): the EMA
                    policy, the raw weights, optimizer, LR scheduler, EMA, step counter, RNG
                    state, loss history; ``resume=True`` continues from it exactly
    policy.pt       the EMA policy alone (float32), at the end
    summary.json    config, losses, wall time, peak memory, sizes
    tb/             TensorBoard: train/loss, train/lr, val/loss

Every random draw of the loop (batch indices, noise, diffusion steps) comes from one
``torch.Generator`` whose state is checkpointed, and the network is initialised from
``torch.manual_seed(seed)``: on one CPU thread a resumed run repeats the uninterrupted one
bit for bit (``tests/test_diffusion_pretrain.py`` checks it).
"""

from __future__ import annotations

import copy
import json
import math
import resource
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch
from torch import nn

from dmloco_algos.common.manifest import is_shipped_path, record_artifact
from dmloco_algos.diffusion.checkpoint import (
    FORMAT_VERSION,
    POLICY_KIND,
    RUN_KIND,
    ObservationLayout,
    atomic_torch_save,
    check_layout,
    read_checkpoint,
    read_policy_payload,
)
from dmloco_algos.diffusion.config import RESUMABLE_CHANGES, PretrainConfig
from dmloco_algos.diffusion.data import HistoryWindows, load_episodes, split_episodes
from dmloco_algos.diffusion.network import count_parameters
from dmloco_algos.diffusion.policy import DiffusionPolicy
from dmloco_gym.io import atomic_write_json

if TYPE_CHECKING:
    from torch.utils.tensorboard import SummaryWriter
    from tqdm import tqdm

__all__ = ["EMA", "PretrainConfig", "cosine_with_warmup", "pretrain", "read_summary", "ship", "validation_loss"]


class EMA:
    """Exponential moving average of a network's weights: diffusers' ``EMAModel`` with the warm-up of Diffusion Policy.

    After n updates the decay is ``min(max_decay, 1 - (1 + n)^-power)`` (``EMAModel`` with
    ``use_ema_warmup=True, inv_gamma=1``): about 0.99 after 500 updates, 0.999 after 10,000
    (power 0.75), so short runs are not stuck near the initial weights. ``network`` holds the
    averages as a module (for validation, checkpoints and shipping).

    :param network: the network being trained (copied; the copy holds the averages).
    :param power: warm-up power.
    :param max_decay: upper bound of the decay.
    """

    def __init__(self, network: nn.Module, power: float = 0.75, max_decay: float = 0.9999) -> None:
        from diffusers.training_utils import EMAModel

        self.network = copy.deepcopy(network).requires_grad_(False).eval()
        self.average = EMAModel(
            self.network.parameters(), decay=max_decay, use_ema_warmup=True, inv_gamma=1.0, power=power, foreach=True
        )

    @property
    def updates(self) -> int:
        """Updates so far."""
        return int(self.average.optimization_step)

    def decay(self) -> float:
        """The decay the next update uses."""
        return float(self.average.get_decay(self.average.optimization_step + 1))

    @torch.no_grad()
    def update(self, network: nn.Module) -> None:
        """Move the averages towards ``network``'s weights."""
        self.average.step(network.parameters())
        # not ``EMAModel.copy_to``: it writes through ``.data``, which leaves the tensors' version
        # counters alone, and a later forward pass on CPU then ran on stale cached weights
        for average, shadow in zip(self.network.parameters(), self.average.shadow_params):
            average.copy_(shadow)

    def state_dict(self) -> dict[str, Any]:
        return {"weights": self.network.state_dict(), "updates": self.updates}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.network.load_state_dict(state["weights"])
        self.average.shadow_params = [param.detach().clone() for param in self.network.parameters()]
        self.average.optimization_step = int(state["updates"])


def cosine_with_warmup(
    optimizer: torch.optim.Optimizer, warmup_steps: int, total_steps: int
) -> torch.optim.lr_scheduler.LambdaLR:
    """LR factor: linear from 0 to 1 over ``warmup_steps``, then half a cosine down to 0 at ``total_steps``
    (diffusers' ``get_cosine_schedule_with_warmup``)."""
    from diffusers.optimization import get_cosine_schedule_with_warmup

    return get_cosine_schedule_with_warmup(optimizer, warmup_steps, total_steps)


@dataclass
class _Run:
    """Everything the loop updates (and a checkpoint holds)."""

    policy: DiffusionPolicy
    ema_policy: DiffusionPolicy
    ema: EMA
    optimizer: torch.optim.Optimizer
    lr_scheduler: torch.optim.lr_scheduler.LambdaLR
    generator: torch.Generator
    step: int = 0
    history: list[list[float]] = field(default_factory=list)
    """[step, mean train loss over the interval, val loss or NaN] per log point."""
    window: list[float] = field(default_factory=lambda: [0.0, 0.0])
    """[sum, count] of the train losses since the last log point."""
    wall_time_s: float = 0.0
    last_val_loss: float = float("nan")


def pretrain(
    config: PretrainConfig,
    run_dir: str | Path,
    resume: bool = False,
    progress: bool = True,
    halt_at_step: int | None = None,
) -> Path:
    """Train (or, with ``resume``, continue) a diffusion policy; returns the path of ``policy.pt``
    (of ``checkpoint.pt`` when halted by ``halt_at_step``).

    :param config: the run's hyperparameters; a resumed run must use the same ones (except
        :data:`RESUMABLE_CHANGES`).
    :param run_dir: where checkpoints, the summary and TensorBoard logs go.
    :param resume: continue from ``run_dir/checkpoint.pt``.
    :param progress: show a tqdm bar.
    :param halt_at_step: stop at this step without a final checkpoint, as if the process were
        killed there (for tests); the run can then be resumed.
    """
    from torch.utils.tensorboard import SummaryWriter
    from tqdm import tqdm

    torch.set_num_threads(config.num_threads)
    run_dir = Path(run_dir)
    started = time.perf_counter()
    train_set, val_set = _windows(config)
    run = _restore(config, run_dir, train_set) if resume else _start(config, train_set)
    writer = SummaryWriter(str(run_dir / "tb"), purge_step=run.step + 1 if resume else None)
    wall_before = run.wall_time_s
    bar = tqdm(total=config.steps, initial=run.step, desc="pretrain", unit="step", disable=not progress)
    run.policy.train()
    while run.step < config.steps:
        # one optimizer step on a fresh batch of windows
        loss = run.policy.compute_loss(train_set.sample(config.batch_size, run.generator), run.generator)
        run.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        run.optimizer.step()
        run.lr_scheduler.step()
        run.ema.update(run.policy.network)
        run.step += 1
        run.window[0] += loss.item()
        run.window[1] += 1
        bar.update(1)

        if val_set is not None and run.step % config.val_every == 0:
            run.last_val_loss = validation_loss(run.ema_policy, val_set, config)
            writer.add_scalar("val/loss", run.last_val_loss, run.step)
        if run.step % config.log_every == 0 or run.step == config.steps:
            _log(run, writer, bar)
        if halt_at_step is not None and run.step >= halt_at_step:
            break  # simulated kill: whatever was checkpointed last is what survives
        if run.step % config.checkpoint_every == 0 or run.step == config.steps:
            run.wall_time_s = wall_before + time.perf_counter() - started
            _save_run(run, config, run_dir)
    bar.close()
    writer.close()
    if run.step < config.steps:
        return run_dir / "checkpoint.pt"
    run.wall_time_s = wall_before + time.perf_counter() - started
    if val_set is not None and not math.isfinite(run.last_val_loss):
        run.last_val_loss = validation_loss(run.ema_policy, val_set, config)
    policy_path = run.ema_policy.save_checkpoint(run_dir / "policy.pt", metadata=_metadata(run, config))
    _write_summary(run, config, run_dir, train_set, val_set)
    return policy_path


def validation_loss(policy: DiffusionPolicy, windows: HistoryWindows, config: PretrainConfig) -> float:
    """Mean denoising loss over ``val_batches`` fixed batches (same windows, noise and steps each time)."""
    generator = torch.Generator().manual_seed(config.seed + 1)
    with torch.no_grad():
        losses = [
            float(policy.compute_loss(windows.sample(config.batch_size, generator), generator))
            for _ in range(config.val_batches)
        ]
    return sum(losses) / len(losses)


def _windows(config: PretrainConfig) -> tuple[HistoryWindows, HistoryWindows | None]:
    episodes = [episode for name in config.dataset_ids for episode in load_episodes(name)]
    train_ids, val_ids = split_episodes(len(episodes), config.val_fraction, config.seed)
    train = HistoryWindows([episodes[i] for i in train_ids], config.history_length, config.action_horizon)
    val = (
        HistoryWindows([episodes[i] for i in val_ids], config.history_length, config.action_horizon)
        if val_ids
        else None
    )
    return train, val


def _start(config: PretrainConfig, train_set: HistoryWindows) -> _Run:
    """A fresh run: seeded initial weights and the normalizer fitted on the training episodes
    (or both from ``config.init_from``)."""
    torch.manual_seed(config.seed)
    goal_dim = train_set.frames.shape[1] - train_set.state_dim
    layout = ObservationLayout(
        train_set.state_dim, goal_dim, config.history_length, config.action_horizon, train_set.actions.shape[1]
    )
    if config.init_from:
        policy = _initial_policy(config, layout)
    else:
        policy = DiffusionPolicy.build(layout, config.network_config, config.num_train_timesteps)
        policy.normalizer.fit(*train_set.real_frames(), train_set.actions)
    ema = EMA(policy.network, config.ema_power, config.ema_max_decay)
    optimizer = torch.optim.AdamW(
        policy.network.parameters(), lr=config.learning_rate, betas=config.adam_betas, weight_decay=config.weight_decay
    )
    return _Run(
        policy=policy,
        ema_policy=policy.with_network(ema.network).eval(),  # shares the normalizer
        ema=ema,
        optimizer=optimizer,
        lr_scheduler=cosine_with_warmup(optimizer, config.warmup_steps, config.steps),
        generator=torch.Generator().manual_seed(config.seed),
    )


def _initial_policy(config: PretrainConfig, layout: ObservationLayout) -> DiffusionPolicy:
    """The policy of ``config.init_from``, refused if it was made for another layout or network."""
    payload = read_policy_payload(config.init_from)
    check_layout(
        ObservationLayout.from_dict(payload["layout"]),
        asdict(layout),
        f"init_from {config.init_from}",
        "the data gives",
    )
    kind = payload["network"].get("kind", "unet")
    if kind != config.model:
        raise ValueError(f"init_from {config.init_from} has a {kind} network, not the --model {config.model}")
    for name, want in config.network_config.to_dict().items():
        if payload["network"].get(name) != want:
            raise ValueError(
                f"init_from {config.init_from} has {kind} {name}={payload['network'].get(name)!r}, not {want!r}"
            )
    if payload["scheduler"].get("num_train_timesteps") != config.num_train_timesteps:
        raise ValueError(
            f"init_from {config.init_from} has num_train_timesteps={payload['scheduler'].get('num_train_timesteps')}, "
            f"not {config.num_train_timesteps}"
        )
    return DiffusionPolicy.from_payload(payload).train()


def _restore(config: PretrainConfig, run_dir: Path, train_set: HistoryWindows) -> _Run:
    """The run saved in ``run_dir/checkpoint.pt``, after checking it was made with ``config``."""
    path = run_dir / "checkpoint.pt"
    if not path.exists():
        raise FileNotFoundError(f"resume: no checkpoint at {path}; start the run without --resume")
    state = read_checkpoint(path)
    saved = PretrainConfig.from_dict(state["config"]).to_dict()
    for name, value in config.to_dict().items():
        if name not in RESUMABLE_CHANGES and saved[name] != value:
            raise ValueError(
                f"resume: {path} was trained with {name}={saved[name]!r}, not {value!r}; "
                f"resume with the same setting or start a new run directory"
            )
    run = _start(config, train_set)
    run.policy.network.load_state_dict(state["model"])
    run.policy.normalizer.load_state_dict(state["policy"]["normalizer"])
    run.ema.load_state_dict(state["ema"])
    run.optimizer.load_state_dict(state["optimizer"])
    run.lr_scheduler.load_state_dict(state["lr_scheduler"])
    run.generator.set_state(state["rng"]["generator"])
    torch.set_rng_state(state["rng"]["torch"])
    run.step, run.history, run.window = int(state["step"]), state["history"], state["window"]
    run.wall_time_s, run.last_val_loss = float(state["wall_time_s"]), float(state["last_val_loss"])
    return run


def _save_run(run: _Run, config: PretrainConfig, run_dir: Path) -> None:
    atomic_torch_save(
        {
            "format_version": FORMAT_VERSION,
            "kind": RUN_KIND,
            "policy": run.ema_policy.checkpoint_payload(metadata=_metadata(run, config)),
            "model": run.policy.network.state_dict(),
            "ema": run.ema.state_dict(),
            "optimizer": run.optimizer.state_dict(),
            "lr_scheduler": run.lr_scheduler.state_dict(),
            "rng": {"generator": run.generator.get_state(), "torch": torch.get_rng_state()},
            "step": run.step,
            "history": run.history,
            "window": run.window,
            "wall_time_s": run.wall_time_s,
            "last_val_loss": run.last_val_loss,
            "config": config.to_dict(),
        },
        run_dir / "checkpoint.pt",
    )


def _log(run: _Run, writer: SummaryWriter, bar: tqdm) -> None:
    total, count = run.window
    mean = total / max(count, 1.0)
    lr = run.lr_scheduler.get_last_lr()[0]
    writer.add_scalar("train/loss", mean, run.step)
    writer.add_scalar("train/lr", lr, run.step)
    run.history.append([run.step, mean, run.last_val_loss])
    run.window = [0.0, 0.0]
    bar.set_postfix(loss=f"{mean:.4f}", val=f"{run.last_val_loss:.4f}", lr=f"{lr:.2e}")


def _metadata(run: _Run, config: PretrainConfig) -> dict[str, Any]:
    return {
        "dataset": config.dataset,
        "step": run.step,
        "ema_updates": run.ema.updates,
        "train_loss": run.history[-1][1] if run.history else float("nan"),
        "val_loss": run.last_val_loss,
        "action_steps": config.action_steps or config.action_horizon,
    }


def _write_summary(
    run: _Run, config: PretrainConfig, run_dir: Path, train_set: HistoryWindows, val_set: HistoryWindows | None
) -> None:
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # kilobytes on Linux
    atomic_write_json(
        run_dir / "summary.json",
        {
            "config": config.to_dict(),
            "step": run.step,
            "train_loss": run.history[-1][1] if run.history else None,
            "val_loss": run.last_val_loss if math.isfinite(run.last_val_loss) else None,
            "history": [[_finite_or_none(value) for value in point] for point in run.history],
            "wall_time_s": round(run.wall_time_s, 2),
            "peak_memory_mb": round(peak_kb / 1024, 1),
            "parameters": count_parameters(run.policy.network),
            "train_episodes": len(train_set.episodes),
            "train_windows": len(train_set),
            "epochs": round(run.step * config.batch_size / len(train_set), 2),
            "val_episodes": len(val_set.episodes) if val_set is not None else 0,
            "val_windows": len(val_set) if val_set is not None else 0,
            "torch_threads": torch.get_num_threads(),
        },
    )


def _finite_or_none(value: float) -> float | None:
    return value if math.isfinite(value) else None  # JSON has no NaN


def ship(
    run_dir_or_checkpoint: str | Path, path: str | Path, command: str = "", name: str = "dmloco-pretrained"
) -> Path:
    """Write a run's EMA policy as a float16 checkpoint (for ``dmloco_algos/assets``); a file shipped
    into the package assets is recorded as the artifact ``name`` in the manifest, with ``command``."""
    source = Path(run_dir_or_checkpoint)
    if source.is_dir():
        source = source / "checkpoint.pt"
    policy = DiffusionPolicy.from_payload(read_policy_payload(source))
    shipped = policy.save_checkpoint(path, fp16=True)
    if is_shipped_path(shipped):
        summary = source.parent / "summary.json"
        wall_time_s = json.loads(summary.read_text())["wall_time_s"] if summary.exists() else None
        record_artifact(
            name,
            shipped,
            kind=POLICY_KIND,
            steps=policy.metadata.get("step"),
            wall_time_s=wall_time_s,
            command=command or f"dmloco pretrain --run-dir {source.parent} --ship {path}",
            format_version=FORMAT_VERSION,
            dataset=policy.metadata.get("dataset"),
        )
    return shipped


def read_summary(run_dir: str | Path) -> dict[str, Any]:
    """The run's ``summary.json``."""
    return json.loads((Path(run_dir) / "summary.json").read_text())
