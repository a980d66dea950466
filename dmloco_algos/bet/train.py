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

import json
import math
import resource
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from dmloco_algos.bet.binning import ActionBins
from dmloco_algos.bet.config import RESUMABLE_CHANGES, BetTrainConfig
from dmloco_algos.bet.data import BetWindows
from dmloco_algos.bet.policy import FORMAT_VERSION, POLICY_KIND, RUN_KIND, BetPolicy, read_bet_payload
from dmloco_algos.common.manifest import is_shipped_path, record_artifact
from dmloco_algos.diffusion.checkpoint import ObservationLayout, atomic_torch_save
from dmloco_algos.diffusion.data import load_episodes, split_episodes
from dmloco_algos.diffusion.network import count_parameters
from dmloco_algos.diffusion.pretrain import cosine_with_warmup
from dmloco_gym.io import atomic_write_json

if TYPE_CHECKING:
    from torch.utils.tensorboard import SummaryWriter
    from tqdm import tqdm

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
    from torch.utils.tensorboard import SummaryWriter
    from tqdm import tqdm

    torch.set_num_threads(config.num_threads)
    run_dir = Path(run_dir)
    started = time.perf_counter()
    train_set, val_set = _windows(config)
    run = _restore(config, run_dir, train_set) if resume else _start(config, train_set)
    writer = SummaryWriter(str(run_dir / "tb"), purge_step=run.step + 1 if resume else None)
    wall_before = run.wall_time_s
    bar = tqdm(total=config.steps, initial=run.step, desc="train BeT", unit="step", disable=not progress)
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
        bar.update(1)

        if val_set is not None and run.step % config.val_every == 0:
            run.last_val = validate(run.policy, val_set, config)
            run.policy.train()
            for name, value in run.last_val.items():
                writer.add_scalar(f"val/{name}", value, run.step)
        if run.step % config.log_every == 0 or run.step == config.steps:
            _log(run, writer, bar)
        if halt_at_step is not None and run.step >= halt_at_step:
            break
        if run.step % config.checkpoint_every == 0 or run.step == config.steps:
            run.wall_time_s = wall_before + time.perf_counter() - started
            _save_run(run, config, run_dir)
    bar.close()
    writer.close()
    if run.step < config.steps:
        return run_dir / "checkpoint.pt"
    run.wall_time_s = wall_before + time.perf_counter() - started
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
    episodes = [episode for name in config.dataset_ids for episode in load_episodes(name)]
    train_ids, val_ids = split_episodes(len(episodes), config.val_fraction, config.seed)
    train = BetWindows([episodes[i] for i in train_ids], config.history_length)
    val = BetWindows([episodes[i] for i in val_ids], config.history_length) if val_ids else None
    return train, val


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
    path = run_dir / "checkpoint.pt"
    if not path.exists():
        raise FileNotFoundError(f"resume: no checkpoint at {path}; start the run without --resume")
    state = torch.load(path, map_location="cpu", weights_only=True)
    if state.get("kind") != RUN_KIND:
        raise ValueError(f"resume: {path} holds kind={state.get('kind')!r}, not a BeT run ({RUN_KIND!r})")
    saved = BetTrainConfig.from_dict(state["config"]).to_dict()
    for name, value in config.to_dict().items():
        if name not in RESUMABLE_CHANGES and saved[name] != value:
            raise ValueError(
                f"resume: {path} was trained with {name}={saved[name]!r}, not {value!r}; "
                f"resume with the same setting or start a new run directory"
            )
    run = _start(config, train_set)
    policy = BetPolicy.from_payload(read_bet_payload(path)).train()
    run.policy.load_state_dict(policy.state_dict())
    run.optimizer.load_state_dict(state["optimizer"])
    run.lr_scheduler.load_state_dict(state["lr_scheduler"])
    run.generator.set_state(state["rng"]["generator"])
    torch.set_rng_state(state["rng"]["torch"])
    run.step, run.history, run.window = int(state["step"]), state["history"], state["window"]
    run.wall_time_s, run.last_val = float(state["wall_time_s"]), dict(state["last_val"])
    return run


def _save_run(run: _Run, config: BetTrainConfig, run_dir: Path) -> None:
    atomic_torch_save(
        {
            "format_version": FORMAT_VERSION,
            "kind": RUN_KIND,
            "policy": run.policy.checkpoint_payload(metadata=_metadata(run, config)),
            "optimizer": run.optimizer.state_dict(),
            "lr_scheduler": run.lr_scheduler.state_dict(),
            "rng": {"generator": run.generator.get_state(), "torch": torch.get_rng_state()},
            "step": run.step,
            "history": run.history,
            "window": run.window,
            "wall_time_s": run.wall_time_s,
            "last_val": run.last_val,
            "config": config.to_dict(),
        },
        run_dir / "checkpoint.pt",
    )


def _log(run: _Run, writer: SummaryWriter, bar: tqdm) -> None:
    total, focal, offset, count = run.window
    count = max(count, 1.0)
    lr = run.lr_scheduler.get_last_lr()[0]
    for name, value in (("loss", total), ("focal", focal), ("offset", offset)):
        writer.add_scalar(f"train/{name}", value / count, run.step)
    writer.add_scalar("train/lr", lr, run.step)
    run.history.append([run.step, total / count, run.last_val["loss"], run.last_val["action_mse"]])
    run.window = [0.0, 0.0, 0.0, 0.0]
    bar.set_postfix(loss=f"{total / count:.4f}", val_mse=f"{run.last_val['action_mse']:.4f}", lr=f"{lr:.2e}")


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
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    atomic_write_json(
        run_dir / "summary.json",
        {
            "config": config.to_dict(),
            "step": run.step,
            "train_loss": run.history[-1][1] if run.history else None,
            "val_loss": _finite_or_none(run.last_val["loss"]),
            "val_action_mse": _finite_or_none(run.last_val["action_mse"]),
            "history": [[_finite_or_none(value) for value in point] for point in run.history],
            "wall_time_s": round(run.wall_time_s, 2),
            "peak_memory_mb": round(peak_kb / 1024, 1),
            "parameters": count_parameters(run.policy.network),
            "train_episodes": len(train_set.episodes),
            "train_windows": len(train_set),
            "epochs": round(run.step * config.batch_size / len(train_set), 2),
            "val_episodes": len(val_set.episodes) if val_set is not None else 0,
            "torch_threads": torch.get_num_threads(),
        },
    )


def _finite_or_none(value: float) -> float | None:
    return value if math.isfinite(value) else None


def ship(run_dir_or_checkpoint: str | Path, path: str | Path, command: str = "", name: str = "bet") -> Path:
    """Write a run's policy as a float16 checkpoint; a file shipped into the package assets is
    recorded as the artifact ``name`` in the manifest, with ``command``."""
    source = Path(run_dir_or_checkpoint)
    if source.is_dir():
        source = source / "checkpoint.pt"
    policy = BetPolicy.from_payload(read_bet_payload(source))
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
            command=command or f"dmloco pretrain-bet --run-dir {source.parent} --ship {path}",
            format_version=FORMAT_VERSION,
            dataset=policy.metadata.get("dataset"),
        )
    return shipped


def read_summary(run_dir: str | Path) -> dict[str, Any]:
    """The run's ``summary.json``."""
    return json.loads((Path(run_dir) / "summary.json").read_text())
