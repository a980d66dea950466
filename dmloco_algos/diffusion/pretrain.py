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
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import nn

from dmloco_algos.common.runs import (
    LoopRun,
    RunProgress,
    check_resume_config,
    finite_or_none,
    load_loop_state,
    loop_state,
    read_summary,
    resume_checkpoint,
    run_checkpoint,
    run_sizes,
    ship_policy,
)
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

__all__ = [
    "EMA",
    "PretrainConfig",
    "cosine_with_warmup",
    "pretrain",
    "read_summary",
    "save_run_checkpoint",
    "ship",
    "split_run_episodes",
    "validation_loss",
]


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
    torch.set_num_threads(config.num_threads)
    run_dir = Path(run_dir)
    started = time.perf_counter()
    train_set, val_set = _windows(config)
    run = _restore(config, run_dir, train_set) if resume else _start(config, train_set)
    live = RunProgress(run, run_dir, total=config.steps, desc="pretrain", show=progress, resume=resume, started=started)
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
        live.bar.update(1)

        if val_set is not None and run.step % config.val_every == 0:
            run.last_val_loss = validation_loss(run.ema_policy, val_set, config)
            live.writer.add_scalar("val/loss", run.last_val_loss, run.step)
        if run.step % config.log_every == 0 or run.step == config.steps:
            _log(run, live)
        if halt_at_step is not None and run.step >= halt_at_step:
            break  # simulated kill: whatever was checkpointed last is what survives
        if run.step % config.checkpoint_every == 0 or run.step == config.steps:
            run.wall_time_s = live.wall_time_s()
            _save_run(run, config, run_dir)
    live.close()
    if run.step < config.steps:
        return run_dir / "checkpoint.pt"
    run.wall_time_s = live.wall_time_s()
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


def split_run_episodes(dataset_ids: list[str], val_fraction: float, seed: int) -> tuple[list[Any], list[Any]]:
    """The episodes of the datasets ``dataset_ids`` (pooled), split by episode into training and
    validation ones (:func:`~dmloco_algos.diffusion.data.split_episodes`, seeded)."""
    episodes = [episode for name in dataset_ids for episode in load_episodes(name)]
    train_ids, val_ids = split_episodes(len(episodes), val_fraction, seed)
    return [episodes[i] for i in train_ids], [episodes[i] for i in val_ids]


def _windows(config: PretrainConfig) -> tuple[HistoryWindows, HistoryWindows | None]:
    train, val = split_run_episodes(config.dataset_ids, config.val_fraction, config.seed)
    windows = HistoryWindows(train, config.history_length, config.action_horizon)
    return windows, HistoryWindows(val, config.history_length, config.action_horizon) if val else None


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
    path = resume_checkpoint(run_dir)
    state = read_checkpoint(path)
    check_resume_config(path, PretrainConfig.from_dict(state["config"]).to_dict(), config.to_dict(), RESUMABLE_CHANGES)
    run = _start(config, train_set)
    run.policy.network.load_state_dict(state["model"])
    run.policy.normalizer.load_state_dict(state["policy"]["normalizer"])
    run.ema.load_state_dict(state["ema"])
    load_loop_state(run, state)
    run.last_val_loss = float(state["last_val_loss"])
    return run


def _save_run(run: _Run, config: PretrainConfig, run_dir: Path) -> None:
    save_run_checkpoint(
        run,
        run_dir,
        config.to_dict(),
        format_version=FORMAT_VERSION,
        kind=RUN_KIND,
        policy=run.ema_policy.checkpoint_payload(metadata=_metadata(run, config)),
        model=run.policy.network.state_dict(),
        ema=run.ema.state_dict(),
        last_val_loss=run.last_val_loss,
    )


def save_run_checkpoint(
    run: LoopRun, run_dir: Path, config: dict[str, Any], *, format_version: int, kind: str, **entries: Any
) -> Path:
    """Write ``run_dir/checkpoint.pt`` atomically: ``format_version``, ``kind``, the trainer's own
    ``entries`` (the policy payload first), the loop state (:func:`~dmloco_algos.common.runs.loop_state`)
    and ``config``."""
    return atomic_torch_save(
        {"format_version": format_version, "kind": kind, **entries, **loop_state(run), "config": config},
        run_dir / "checkpoint.pt",
    )


def _log(run: _Run, live: RunProgress) -> None:
    total, count = run.window
    mean = total / max(count, 1.0)
    lr = run.lr_scheduler.get_last_lr()[0]
    live.writer.add_scalar("train/loss", mean, run.step)
    live.writer.add_scalar("train/lr", lr, run.step)
    run.history.append([run.step, mean, run.last_val_loss])
    run.window = [0.0, 0.0]
    live.bar.set_postfix(loss=f"{mean:.4f}", val=f"{run.last_val_loss:.4f}", lr=f"{lr:.2e}")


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
    atomic_write_json(
        run_dir / "summary.json",
        {
            "config": config.to_dict(),
            "step": run.step,
            "train_loss": run.history[-1][1] if run.history else None,
            "val_loss": finite_or_none(run.last_val_loss),
            "history": [[finite_or_none(value) for value in point] for point in run.history],
            **run_sizes(run, count_parameters(run.policy.network), config.batch_size, train_set, val_set),
            "val_windows": len(val_set) if val_set is not None else 0,
            "torch_threads": torch.get_num_threads(),
        },
    )


def ship(
    run_dir_or_checkpoint: str | Path, path: str | Path, command: str = "", name: str = "dmloco-pretrained"
) -> Path:
    """Write a run's EMA policy as a float16 checkpoint (for ``dmloco_algos/assets``); a file shipped
    into the package assets is recorded as the artifact ``name`` in the manifest, with ``command``."""
    source = run_checkpoint(run_dir_or_checkpoint)
    return ship_policy(
        DiffusionPolicy.from_payload(read_policy_payload(source)),
        source,
        path,
        name=name,
        kind=POLICY_KIND,
        format_version=FORMAT_VERSION,
        command=command or f"dmloco pretrain --run-dir {source.parent} --ship {path}",
    )
