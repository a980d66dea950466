"""``dmloco distill``: a diffusion policy distilled by DAgger into a smaller diffusion policy that deploys faster.

At batch 1 on one CPU thread the exported DDIM-5 chain of the authors' UNet spends most of its time
dispatching the ~1,000 small nodes of its 12 residual blocks x 5 steps, not in arithmetic
(``examples/onnx_floor.py``). A UNet with one level (4 residual blocks) has a third of the nodes.
This module trains one to act as the teacher does (Ross et al. 2011's DAgger, with the teacher as
the expert):

* each round restarts every robot on the finetuning task (gait switches at random times and
  speeds, velocity episodes beside, domain randomization; :func:`make_env`) from seeds no
  evaluation uses, and rolls out the teacher (round 0) or the student, the teacher still driving a
  share of the robots (:attr:`DistillConfig.teacher_share`);
* every visited history is labelled with the teacher's deterministic DDIM action, the one its
  evaluation and export run;
* the student trains on the labels of every round so far with the ordinary denoising loss
  (:meth:`DiffusionPolicy.compute_loss`), an EMA of its weights acting and shipping.

The student keeps the teacher's layout, normalizer, noise schedule and DDIM grid, so ``dmloco
evaluate``, ``dmloco export`` and ``dmloco finetune`` take it unchanged.

A run directory holds ``checkpoint.pt`` (student, EMA, optimizer, generator, the round counter and
the per-round log), ``labels.npz`` (every round's frames and labels, from which the histories are
rebuilt), ``progress.jsonl``, ``config.json`` and, at the end, ``policy.pt`` and ``summary.json`` (the
wall time ``ship`` records). The checkpoint and the labels are written atomically after every round, and
``resume=True`` continues the run exactly.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dmloco_algos.common.runs import check_resume_config, finite_or_none, ship_policy
from dmloco_algos.deploy.distill_config import RESUMABLE_CHANGES, DistillConfig
from dmloco_algos.diffusion.checkpoint import FORMAT_VERSION, POLICY_KIND, atomic_torch_save
from dmloco_algos.diffusion.policy import DiffusionPolicy
from dmloco_algos.diffusion.pretrain import EMA
from dmloco_gym.io import atomic_write, atomic_write_json, atomic_write_text
from dmloco_gym.wrappers import VectorFrameHistory

RUN_KIND = "dmloco-distill-run"
CHECKPOINT = "checkpoint.pt"
LABELS = "labels.npz"
PROGRESS = "progress.jsonl"
POLICY = "policy.pt"
SUMMARY = "summary.json"
SEED_BASE: int = 1_500_000_000
"""Round r's robot j resets with seed ``SEED_BASE + seed * 1_000_003 + r * 10_007 + j``: far above every
evaluation seed (``dmloco_gym.evaluation.episode_seed`` of protocol seeds below 150)."""


def round_seeds(config: DistillConfig, round_index: int) -> list[int]:
    """The reset seed of every robot in round ``round_index``."""
    base = SEED_BASE + config.seed * 1_000_003 + round_index * 10_007
    return [base + j for j in range(config.num_envs)]


def make_env(config: DistillConfig, history_length: int) -> VectorFrameHistory:
    """The rollout env: ``dmloco finetune``'s (the transition-mix task, tracking reward, falls terminate, SAME_STEP
    autoreset, histories of the policy's length) with this run's robots, episode length and randomization."""
    from dmloco_algos.dppo.config import FinetuneConfig
    from dmloco_algos.dppo.finetune import make_training_env

    finetune = FinetuneConfig(
        num_envs=config.num_envs,
        n_steps=config.episode_steps,
        velocity_share=config.velocity_share,
        randomize=config.randomize,
    )
    return make_training_env(finetune, history_length).env


def make_student(teacher: DiffusionPolicy, config: DistillConfig) -> DiffusionPolicy:
    """A UNet of the config's widths (the teacher's other sizes) inside a policy with the teacher's spaces, normalizer, schedule and sampler
    (its encoders copied from the teacher's with ``init_encoders``; a size mismatch is refused by name)."""
    params = teacher._get_constructor_parameters()
    params["unet"] = replace(teacher.network.config, down_dims=config.down_dims, obs_hidden_dims=config.obs_hidden_dims)
    params["metadata"] = {"teacher": config.teacher}
    student = DiffusionPolicy(**params)
    if config.init_encoders:
        for name in ("obs_encoder", "step_encoder"):
            getattr(student.network, name).load_state_dict(getattr(teacher.network, name).state_dict())
    return student


class LabelledFrames:
    """The frames of every round with the teacher's labels; histories are rebuilt from them as the
    history wrapper builds them (zero-filled before an episode's first frame).

    :param history_length: To, frames per history.
    """

    KEYS: tuple[str, ...] = ("state", "goal", "action", "start")

    def __init__(self, history_length: int) -> None:
        self.history_length = history_length
        self.rounds: list[dict[str, np.ndarray]] = []
        self._flat: dict[str, np.ndarray] | None = None

    def add(self, frames: dict[str, np.ndarray]) -> None:
        """Append one round: ``state`` (T, N, Ds), ``goal`` (T, N, Dg), ``action`` (T, N, Da) labels and
        ``start`` (T, N), the step at which each frame's episode began (0 for the round's first)."""
        self.rounds.append({key: np.asarray(frames[key]) for key in self.KEYS})
        self._flat = None

    def __len__(self) -> int:
        return sum(r["action"].shape[0] * r["action"].shape[1] for r in self.rounds)

    def _arrays(self) -> dict[str, np.ndarray]:
        if self._flat is None:
            offsets = np.cumsum([0] + [r["start"].shape[0] for r in self.rounds[:-1]])
            flat = {key: np.concatenate([r[key] for r in self.rounds]) for key in ("state", "goal", "action")}
            flat["start"] = np.concatenate([r["start"] + offset for r, offset in zip(self.rounds, offsets)])
            self._flat = flat
        return self._flat

    def histories(self, steps: np.ndarray, robots: np.ndarray) -> dict[str, np.ndarray]:
        """``state`` (B, To, Ds) and ``goal`` (B, To, Dg) histories ending at (step, robot), and the labels (B, 1, Da)."""
        flat = self._arrays()
        frames = steps[:, None] - self.history_length + 1 + np.arange(self.history_length)
        valid = frames >= flat["start"][steps, robots][:, None]
        rows = np.maximum(frames, 0), robots[:, None]
        out = {key: flat[key][rows] * valid[..., None] for key in ("state", "goal")}
        out["action"] = flat["action"][steps, robots][:, None]
        return out

    def sample(self, batch_size: int, generator: torch.Generator) -> dict[str, torch.Tensor]:
        """A minibatch of histories and labels, uniform over every labelled frame."""
        robots = self._arrays()["action"].shape[1]
        index = torch.randint(len(self), (batch_size,), generator=generator).numpy()
        batch = self.histories(index // robots, index % robots)
        return {key: torch.as_tensor(value, dtype=torch.float32) for key, value in batch.items()}

    def save(self, path: Path) -> None:
        """Write every round to ``path`` (``.npz``) atomically."""
        arrays = {f"r{i}_{key}": value for i, r in enumerate(self.rounds) for key, value in r.items()}

        def write(tmp: str) -> None:
            with open(tmp, "wb") as handle:
                np.savez(handle, **arrays)

        atomic_write(path, write)

    @classmethod
    def load(cls, path: Path, history_length: int, rounds: int) -> LabelledFrames:
        """The first ``rounds`` rounds of ``path`` (a file written after a later round may hold more)."""
        data = cls(history_length)
        with np.load(path) as arrays:
            for i in range(rounds):
                data.add({key: arrays[f"r{i}_{key}"] for key in cls.KEYS})
        return data


@dataclass
class _Run:
    """Everything a round updates (and a checkpoint holds)."""

    student: DiffusionPolicy
    ema: EMA
    optimizer: torch.optim.Optimizer
    generator: torch.Generator
    labels: LabelledFrames
    round: int = 0
    log: list[dict[str, Any]] = field(default_factory=list)
    wall_time_s: float = 0.0

    @property
    def acting(self) -> DiffusionPolicy:
        """The EMA student: what acts in the rollouts, and what ships."""
        return self.student.with_network(self.ema.network).eval()


def _actions(policy: DiffusionPolicy, obs: dict[str, np.ndarray], rows: np.ndarray) -> np.ndarray:
    """Deterministic DDIM actions (len(rows), Da) of ``policy`` for the histories of ``rows``."""
    history = {key: torch.as_tensor(obs[key][rows]) for key in ("state", "goal")}
    with torch.inference_mode():
        return policy.predict_action(history, deterministic=True)["action"][:, 0].numpy()


def collect_round(
    env: VectorFrameHistory, teacher: DiffusionPolicy, student: DiffusionPolicy, config: DistillConfig, round_index: int
) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """One round's frames and teacher labels (see :meth:`LabelledFrames.add`), and what the student did.

    Round 0: the teacher drives every robot. Later rounds: the first ``teacher_share`` of the
    robots are the teacher's and the others the student's. The stats are over the student's robots:
    ``falls`` / ``episodes`` (finished or running at the end), and ``action_gap``, the mean squared
    difference between its action and the teacher's label.
    """
    n = config.num_envs
    teacher_rows = n if round_index == 0 else int(round(config.teacher_share * n))
    student_rows = np.arange(teacher_rows, n)
    obs, _ = env.reset(seed=round_seeds(config, round_index))
    start = np.zeros(n, dtype=np.int64)
    record: dict[str, list[np.ndarray]] = {key: [] for key in LabelledFrames.KEYS}
    falls = episodes = 0
    gap, gap_count = 0.0, 0
    for t in range(config.steps_per_round):
        label = _actions(teacher, obs, np.arange(n))
        executed = label.copy()
        if student_rows.size:
            executed[student_rows] = _actions(student, obs, student_rows)
            gap += float(((executed[student_rows] - label[student_rows]) ** 2).mean()) * student_rows.size
            gap_count += student_rows.size
        for key, value in (("state", obs["state"][:, -1]), ("goal", obs["goal"][:, -1]), ("action", label)):
            record[key].append(np.asarray(value, dtype=np.float32))
        record["start"].append(start.copy())
        obs, _, terminated, truncated, _ = env.step(executed)
        done = terminated | truncated
        falls += int(terminated[student_rows].sum())
        episodes += int(done[student_rows].sum())
        start[done] = t + 1
    episodes += student_rows.size  # the episodes still running at the end
    stats = {
        "student_robots": int(student_rows.size),
        "falls": falls,
        "episodes": episodes,
        "fall_rate": falls / episodes if student_rows.size else float("nan"),
        "action_gap": gap / gap_count if gap_count else float("nan"),
    }
    return {key: np.stack(value) for key, value in record.items()}, stats


def train_round(run: _Run, config: DistillConfig) -> float:
    """``grad_steps`` optimizer steps on every label so far; returns the mean loss."""
    run.student.train()
    total = 0.0
    for _ in range(config.grad_steps):
        loss = run.student.compute_loss(run.labels.sample(config.batch_size, run.generator), run.generator)
        run.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        run.optimizer.step()
        run.ema.update(run.student.network)
        total += float(loss.item())
    run.student.eval()
    return total / config.grad_steps


def _start(teacher: DiffusionPolicy, config: DistillConfig) -> _Run:
    torch.manual_seed(config.seed)
    student = make_student(teacher, config)
    return _Run(
        student=student,
        ema=EMA(student.network),
        optimizer=torch.optim.AdamW(student.network.parameters(), lr=config.learning_rate, weight_decay=1e-6),
        generator=torch.Generator().manual_seed(config.seed),
        labels=LabelledFrames(teacher.layout.history_length),
    )


def _save(run: _Run, config: DistillConfig, run_dir: Path) -> None:
    """``labels.npz`` first, then the checkpoint that says how many of its rounds count."""
    run.labels.save(run_dir / LABELS)
    atomic_torch_save(
        {
            "format_version": FORMAT_VERSION,
            "kind": RUN_KIND,
            "policy": run.acting.checkpoint_payload(metadata=_metadata(run, config)),
            "model": run.student.network.state_dict(),
            "ema": run.ema.state_dict(),
            "optimizer": run.optimizer.state_dict(),
            "generator": run.generator.get_state(),
            "round": run.round,
            "log": run.log,
            "wall_time_s": run.wall_time_s,
            "config": config.to_dict(),
        },
        run_dir / CHECKPOINT,
    )


def _restore(teacher: DiffusionPolicy, config: DistillConfig, run_dir: Path) -> _Run:
    state = torch.load(run_dir / CHECKPOINT, map_location="cpu", weights_only=False)
    if state.get("kind") != RUN_KIND:
        raise ValueError(f"{run_dir / CHECKPOINT} is not a distillation run checkpoint (kind {state.get('kind')!r})")
    check_resume_config(run_dir / CHECKPOINT, state["config"], config.to_dict(), RESUMABLE_CHANGES)
    run = _start(teacher, config)
    run.student.network.load_state_dict(state["model"])
    run.ema.load_state_dict(state["ema"])
    run.optimizer.load_state_dict(state["optimizer"])
    run.generator.set_state(state["generator"])
    run.round, run.log, run.wall_time_s = int(state["round"]), list(state["log"]), float(state["wall_time_s"])
    run.labels = LabelledFrames.load(run_dir / LABELS, teacher.layout.history_length, run.round)
    return run


def _metadata(run: _Run, config: DistillConfig) -> dict[str, Any]:
    return {
        "teacher": config.teacher,
        "distill_rounds": run.round,
        "step": run.ema.updates,
        "labels": len(run.labels),
        "train_loss": run.log[-1]["loss"] if run.log else float("nan"),
    }


def distill(
    config: DistillConfig,
    run_dir: str | Path,
    resume: bool = False,
    progress: bool = True,
    teacher: DiffusionPolicy | None = None,
) -> Path:
    """Run (or, with ``resume``, continue) a distillation to ``config.rounds`` rounds; returns ``policy.pt``.

    :param teacher: the teacher policy itself (``None``: load ``config.teacher``; tests pass a tiny one).
    """
    from tqdm import tqdm

    torch.set_num_threads(config.num_threads)
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    if teacher is None:
        from dmloco_algos.dppo.finetune import pretrained_diffusion_policy

        teacher = pretrained_diffusion_policy(config.teacher)
    teacher = teacher.eval().requires_grad_(False)
    started = time.perf_counter()
    run = _restore(teacher, config, run_dir) if resume else _start(teacher, config)
    atomic_write_json(run_dir / "config.json", config.to_dict())
    env = make_env(config, teacher.layout.history_length)
    bar = tqdm(total=config.rounds, initial=run.round, desc="distill", unit="round", disable=not progress)
    wall_before = run.wall_time_s
    try:
        while run.round < config.rounds:
            frames, stats = collect_round(env, teacher, run.acting, config, run.round)
            run.labels.add(frames)
            loss = train_round(run, config)
            run.round += 1
            run.wall_time_s = wall_before + time.perf_counter() - started
            entry = {
                "round": run.round,
                "labels": len(run.labels),
                "loss": loss,
                **stats,
                "wall_time_s": run.wall_time_s,
            }
            run.log.append(entry)
            _save(run, config, run_dir)
            _write_progress(run.log, run_dir / PROGRESS)
            bar.update(1)
            bar.set_postfix(loss=f"{loss:.4f}", gap=f"{stats['action_gap']:.4f}", falls=f"{stats['fall_rate']:.2f}")
    finally:
        bar.close()
        env.close()
    atomic_write_json(run_dir / SUMMARY, {"wall_time_s": run.wall_time_s, **_metadata(run, config)})
    return run.acting.save_checkpoint(run_dir / POLICY, metadata=_metadata(run, config))


def _write_progress(log: list[dict[str, Any]], path: Path) -> None:
    """``progress.jsonl``: one JSON line per round (NaN, e.g. round 0's student stats, as null)."""
    lines = [json.dumps({k: finite_or_none(v) if isinstance(v, float) else v for k, v in e.items()}) for e in log]
    atomic_write_text(path, "".join(line + "\n" for line in lines))


def read_progress(run_dir: str | Path) -> list[dict[str, Any]]:
    """The per-round log of a run (``progress.jsonl``)."""
    path = Path(run_dir) / PROGRESS
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def ship(run_dir: str | Path, path: str | Path, command: str = "", name: str = "dmloco-fast") -> Path:
    """Write a finished run's student (``policy.pt``) as a float16 policy file; a file in the package
    assets is recorded in the manifest as the artifact ``name``."""
    source = Path(run_dir) / POLICY
    if not source.exists():
        raise FileNotFoundError(f"{source} does not exist: finish the run first (dmloco distill --run-dir {run_dir})")
    return ship_policy(
        DiffusionPolicy.load_checkpoint(source),
        source,
        path,
        name=name,
        kind=POLICY_KIND,
        format_version=FORMAT_VERSION,
        command=command or f"dmloco distill --run-dir {run_dir} --ship {path}",
    )


__all__ = ["DistillConfig", "LabelledFrames", "collect_round", "distill", "make_student", "read_progress", "ship"]
