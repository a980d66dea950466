"""Offline training of BeT on an expert dataset: k-means bins, then the GPT on focal + offset loss.

One flat loop: fit the normalizer and the k-means bins on the training episodes, then per step
draw a batch of windows, compute BeT's loss on every frame with an action
(:meth:`BetPolicy.compute_loss`), AdamW step (weight decay on the weight matrices), cosine LR with
warm-up. A run directory holds::

    checkpoint.pt   the run (atomic, every ``checkpoint_every`` steps and at the end): the policy,
                    optimizer, LR scheduler, step, RNG states, loss history; ``resume=True``
                    continues from it exactly (on one thread, bit for bit)
    policy.pt       the policy alone (float32), at the end
    summary.json    config, losses, validation action MSE, wall time, peak memory, sizes
    tb/             TensorBoard: train/loss, train/focal, train/offset, train/lr, val/loss, val/action_mse

The validation's ``action_mse`` (most likely bin plus its offset against the demonstrated action,
normalized units, at the newest frame) compares runs with different bin counts and windows (the
focal loss does not: it depends on K); it is what the sweep in the README picks by.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from dmloco_algos.bet.binning import ActionBins
from dmloco_algos.bet.config import RESUMABLE_CHANGES, BetTrainConfig
from dmloco_algos.bet.data import BetWindows
from dmloco_algos.bet.policy import FORMAT_VERSION, POLICY_KIND, RUN_KIND, BetPolicy, read_bet_payload
from dmloco_algos.common.runs import (
    RunProgress,
    check_resume_config,
    finite_or_none,
    load_loop_state,
    read_summary,
    resume_checkpoint,
    run_checkpoint,
    run_sizes,
    ship_policy,
)
from dmloco_algos.diffusion.checkpoint import ObservationLayout
from dmloco_algos.diffusion.network import count_parameters
from dmloco_algos.diffusion.pretrain import cosine_with_warmup, save_run_checkpoint, split_run_episodes
from dmloco_gym.io import atomic_write_json

__all__ = ["BetTrainConfig", "read_summary", "ship", "train_bet", "validate"]


@dataclass
class _Run:
    """Everything the loop updates (and a checkpoint holds)."""

    policy: BetPolicy
    optimizer: torch.optim.Optimizer
    lr_scheduler: torch.optim.lr_scheduler.LambdaLR
    generator: torch.Generator
    step: int = 0
    history: list[list[float]] = field(default_factory=list)
    """[step, mean train loss over the interval, val loss or NaN, val action MSE or NaN] per log point."""
    window: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0])
    """[loss sum, focal sum, offset sum, count] since the last log point."""
    wall_time_s: float = 0.0
    last_val: dict[str, float] = field(default_factory=lambda: {"loss": math.nan, "action_mse": math.nan})


def train_bet(
    config: BetTrainConfig,
    run_dir: str | Path,
    resume: bool = False,
    progress: bool = True,
    halt_at_step: int | None = None,
) -> Path:
    """Train (or, with ``resume``, continue) a BeT policy; returns the path of ``policy.pt``
    (of ``checkpoint.pt`` when halted by ``halt_at_step``, a simulated kill for tests).

    :param config: the run's hyperparameters; a resumed run must use the same ones (except
        :data:`~dmloco_algos.bet.config.RESUMABLE_CHANGES`).
    :param run_dir: where checkpoints, the summary and TensorBoard logs go.
    :param resume: continue from ``run_dir/checkpoint.pt``.
    :param progress: show a tqdm bar.
    :param halt_at_step: stop at this step without a final checkpoint.
    """
    torch.set_num_threads(config.num_threads)
    run_dir = Path(run_dir)
    started = time.perf_counter()
    train_set, val_set = _windows(config)
    run = _restore(config, run_dir, train_set) if resume else _start(config, train_set)
    live = RunProgress(
        run, run_dir, total=config.steps, desc="train BeT", show=progress, resume=resume, started=started
    )
    run.policy.train()
    while run.step < config.steps:
        batch = train_set.sample(config.batch_size, run.generator)
        loss = run.policy.compute_loss(batch, config.focal_gamma, config.offset_loss_scale)
        run.optimizer.zero_grad(set_to_none=True)
        loss.total.backward()
        run.optimizer.step()
        run.lr_scheduler.step()
        run.step += 1
        for i, value in enumerate((loss.total, loss.focal, loss.offset)):
            run.window[i] += value.item()
        run.window[3] += 1
        live.bar.update(1)

        if val_set is not None and run.step % config.val_every == 0:
            run.last_val = validate(run.policy, val_set, config)
            run.policy.train()
            for name, value in run.last_val.items():
                live.writer.add_scalar(f"val/{name}", value, run.step)
        if run.step % config.log_every == 0 or run.step == config.steps:
            _log(run, live)
        if halt_at_step is not None and run.step >= halt_at_step:
            break
        if run.step % config.checkpoint_every == 0 or run.step == config.steps:
            run.wall_time_s = live.wall_time_s()
            _save_run(run, config, run_dir)
    live.close()
    if run.step < config.steps:
        return run_dir / "checkpoint.pt"
    run.wall_time_s = live.wall_time_s()
    if val_set is not None and not math.isfinite(run.last_val["action_mse"]):
        run.last_val = validate(run.policy, val_set, config)
    policy_path = run.policy.save_checkpoint(run_dir / "policy.pt", metadata=_metadata(run, config))
    _write_summary(run, config, run_dir, train_set, val_set)
    return policy_path


@torch.no_grad()
def validate(policy: BetPolicy, windows: BetWindows, config: BetTrainConfig) -> dict[str, float]:
    """Over ``val_batches`` fixed batches: BeT's loss and ``action_mse``, the most likely bin plus its
    offset against the demonstrated action at the newest frame (normalized units, mean over Da)."""
    policy.eval()
    generator = torch.Generator().manual_seed(config.seed + 1)
    losses, errors = [], []
    for _ in range(config.val_batches):
        batch = windows.sample(config.batch_size, generator)
        losses.append(float(policy.compute_loss(batch, config.focal_gamma, config.offset_loss_scale).total))
        predicted = policy.predict_action(batch, deterministic=True)["action_pred"][:, 0]
        target = policy.normalizer.action.normalize(batch["action"][:, 0])
        errors.append(float(((policy.normalizer.action.normalize(predicted) - target) ** 2).mean()))
    return {"loss": sum(losses) / len(losses), "action_mse": sum(errors) / len(errors)}


def _windows(config: BetTrainConfig) -> tuple[BetWindows, BetWindows | None]:
    train, val = split_run_episodes(config.dataset_ids, config.val_fraction, config.seed)
    return BetWindows(train, config.history_length), BetWindows(val, config.history_length) if val else None


def _fit_bins(config: BetTrainConfig, policy: BetPolicy, train_set: BetWindows) -> ActionBins:
    """k-means on (a seeded subset of) the training actions, normalized."""
    actions = policy.normalizer.action.normalize(train_set.actions)
    if len(actions) > config.kmeans_samples:
        subset = torch.randperm(len(actions), generator=torch.Generator().manual_seed(config.seed))
        actions = actions[subset[: config.kmeans_samples]]
    return ActionBins.fit(actions, config.n_bins, config.kmeans_iterations, config.seed)


def _start(config: BetTrainConfig, train_set: BetWindows) -> _Run:
    """A fresh run: normalizer and bins fitted on the training episodes, seeded initial weights."""
    goal_dim = train_set.frames.shape[1] - train_set.state_dim
    layout = ObservationLayout(train_set.state_dim, goal_dim, config.history_length, 1, train_set.actions.shape[1])
    torch.manual_seed(config.seed)
    policy = BetPolicy(layout.observation_space(), layout.action_space(), config.model)
    policy.normalizer.fit(*train_set.real_frames(), train_set.actions)
    policy.bins.centers.copy_(_fit_bins(config, policy, train_set).centers)
    decay, rest = [], []  # weight decay on the weight matrices, not on biases, norms or positions
    for name, parameter in policy.network.named_parameters():
        (decay if parameter.ndim >= 2 and name != "position" else rest).append(parameter)
    optimizer = torch.optim.AdamW(
        [{"params": decay, "weight_decay": config.weight_decay}, {"params": rest, "weight_decay": 0.0}],
        lr=config.learning_rate,
        betas=config.adam_betas,
    )
    return _Run(
        policy=policy,
        optimizer=optimizer,
        lr_scheduler=cosine_with_warmup(optimizer, config.warmup_steps, config.steps),
        generator=torch.Generator().manual_seed(config.seed),
    )


def _restore(config: BetTrainConfig, run_dir: Path, train_set: BetWindows) -> _Run:
    """The run saved in ``run_dir/checkpoint.pt``, after checking it was made with ``config``."""
    path = resume_checkpoint(run_dir)
    state = torch.load(path, map_location="cpu", weights_only=True)
    if state.get("kind") != RUN_KIND:
        raise ValueError(f"resume: {path} holds kind={state.get('kind')!r}, not a BeT run ({RUN_KIND!r})")
    check_resume_config(path, BetTrainConfig.from_dict(state["config"]).to_dict(), config.to_dict(), RESUMABLE_CHANGES)
    run = _start(config, train_set)
    policy = BetPolicy.from_payload(read_bet_payload(path)).train()
    run.policy.load_state_dict(policy.state_dict())
    load_loop_state(run, state)
    run.last_val = dict(state["last_val"])
    return run


def _save_run(run: _Run, config: BetTrainConfig, run_dir: Path) -> None:
    save_run_checkpoint(
        run,
        run_dir,
        config.to_dict(),
        format_version=FORMAT_VERSION,
        kind=RUN_KIND,
        policy=run.policy.checkpoint_payload(metadata=_metadata(run, config)),
        last_val=run.last_val,
    )


def _log(run: _Run, live: RunProgress) -> None:
    total, focal, offset, count = run.window
    count = max(count, 1.0)
    lr = run.lr_scheduler.get_last_lr()[0]
    for name, value in (("loss", total), ("focal", focal), ("offset", offset)):
        live.writer.add_scalar(f"train/{name}", value / count, run.step)
    live.writer.add_scalar("train/lr", lr, run.step)
    run.history.append([run.step, total / count, run.last_val["loss"], run.last_val["action_mse"]])
    run.window = [0.0, 0.0, 0.0, 0.0]
    live.bar.set_postfix(loss=f"{total / count:.4f}", val_mse=f"{run.last_val['action_mse']:.4f}", lr=f"{lr:.2e}")


def _metadata(run: _Run, config: BetTrainConfig) -> dict[str, Any]:
    return {
        "dataset": config.dataset,
        "step": run.step,
        "train_loss": run.history[-1][1] if run.history else float("nan"),
        "val_loss": run.last_val["loss"],
        "val_action_mse": run.last_val["action_mse"],
    }


def _write_summary(
    run: _Run, config: BetTrainConfig, run_dir: Path, train_set: BetWindows, val_set: BetWindows | None
) -> None:
    atomic_write_json(
        run_dir / "summary.json",
        {
            "config": config.to_dict(),
            "step": run.step,
            "train_loss": run.history[-1][1] if run.history else None,
            "val_loss": finite_or_none(run.last_val["loss"]),
            "val_action_mse": finite_or_none(run.last_val["action_mse"]),
            "history": [[finite_or_none(value) for value in point] for point in run.history],
            **run_sizes(run, count_parameters(run.policy.network), config.batch_size, train_set, val_set),
            "torch_threads": torch.get_num_threads(),
        },
    )


def ship(run_dir_or_checkpoint: str | Path, path: str | Path, command: str = "", name: str = "bet") -> Path:
    """Write a run's policy as a float16 checkpoint; a file shipped into the package assets is
    recorded as the artifact ``name`` in the manifest, with ``command``."""
    source = run_checkpoint(run_dir_or_checkpoint)
    return ship_policy(
        BetPolicy.from_payload(read_bet_payload(source)),
        source,
        path,
        name=name,
        kind=POLICY_KIND,
        format_version=FORMAT_VERSION,
        command=command or f"dmloco pretrain-bet --run-dir {source.parent} --ship {path}",
    )
