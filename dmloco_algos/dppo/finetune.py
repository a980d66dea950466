"""``dmloco finetune``'s run: DPPO on gait transitions, checkpointed atomically, resumable, shipped as a ``.pt`` policy.

A run directory holds ``checkpoint.zip`` (SB3's format: policy, critic, both optimizers, the
reward scale, the iteration and step counters), ``config.json``, ``progress.jsonl`` (one line per
iteration: rollout success, transition success, return, evaluation), ``policy.pt`` (the
finetuned policy in the diffusion-policy format that ``dmloco evaluate`` loads) and ``tb/``
(TensorBoard). ``resume=True`` continues from the last checkpoint exactly (see
:mod:`dmloco_algos.dppo.dppo` on per-iteration seeding).
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch
from stable_baselines3.common.callbacks import BaseCallback

from dmloco_algos.common.manifest import is_shipped_path, record_artifact
from dmloco_algos.common.sb3 import SB3VecEnv
from dmloco_algos.diffusion.batch_policy import DiffusionBatchPolicy
from dmloco_algos.diffusion.checkpoint import FORMAT_VERSION, POLICY_KIND
from dmloco_algos.diffusion.policy import DiffusionPolicy, SamplerConfig, scheduler_config
from dmloco_algos.dppo.config import RESUMABLE_CHANGES, FinetuneConfig
from dmloco_algos.dppo.curriculum import FailureCurriculum
from dmloco_algos.dppo.dppo import DPPO
from dmloco_algos.dppo.policy import DenoisingNoise
from dmloco_gym.evaluation import evaluate_transition
from dmloco_gym.io import atomic_write, atomic_write_json
from dmloco_gym.randomization import DomainRandomization
from dmloco_gym.registration import env_id
from dmloco_gym.tasks import TransitionMixTask
from dmloco_gym.wrappers import VectorFrameHistory

CHECKPOINT = "checkpoint.zip"
POLICY = "policy.pt"
PROGRESS = "progress.jsonl"
CURRICULUM = "curriculum.json"
START_POLICY = "start_policy.json"


def gait_keeping_scales(scale: float) -> dict[str, float] | None:
    """The reward overrides of the gait-keeping term (``None`` at 0: the tracking reward alone)."""
    if scale == 0.0:
        return None
    return {"contact_schedule_force": scale, "contact_schedule_vel": scale}


def instruction_goals(split: str = "train") -> list[tuple[tuple[float, float, float], str]]:
    """The ``((vx, vy, wz), gait)`` goals of the language corpus' instructions in ``split``."""
    from dmloco_gym.language import load_corpus

    return [((item.vx, item.vy, item.wz), item.gait) for item in load_corpus()[split]]


def make_training_task(config: FinetuneConfig) -> TransitionMixTask:
    """The finetuning task: gait switches at random times and forward speeds, velocity episodes beside."""
    return TransitionMixTask(
        velocity_share=config.velocity_share,
        velocity_horizon=config.velocity_horizon,
        goal_pool=instruction_goals() if config.instruction_share > 0.0 else (),
        goal_pool_share=config.instruction_share,
        first_switch=config.first_switch,
        second_switch_share=config.second_switch_share,
        second_gap=config.second_gap,
        speed_range=config.speed_range,
        speed_bins=config.curriculum_speed_bins,
        lateral_bins=config.curriculum_lateral_bins or TransitionMixTask.lateral_bins,
    )


def training_randomization(config: FinetuneConfig) -> DomainRandomization | None:
    """The finetuning env's randomization ranges (``None``: the env's own)."""
    return None if config.randomization_scale == 1.0 else DomainRandomization().widened(config.randomization_scale)


def make_training_env(config: FinetuneConfig, history_length: int, task: TransitionMixTask | None = None) -> SB3VecEnv:
    """The finetuning env: the transition-mix task, tracking reward, falls terminate, SAME_STEP autoreset.

    :param task: the task object the env draws its goals from (``None``: :func:`make_training_task`);
        a curriculum changes its cell weights between iterations.
    """
    env = gym.make_vec(
        env_id("multigait"),
        num_envs=config.num_envs,
        vectorization_mode="vector_entry_point",
        autoreset_mode="SameStep",
        max_episode_steps=config.n_steps,
        task=task if task is not None else make_training_task(config),
        reward="tracking",
        reward_scales=gait_keeping_scales(config.gait_keeping),
        randomize=config.randomize,
        randomization=training_randomization(config),
        num_threads=1,
    )
    return SB3VecEnv(VectorFrameHistory(env, history_length))


def pretrained_diffusion_policy(name_or_path: str) -> DiffusionPolicy:
    """The stage-1 policy DPPO starts from (a registered name or a ``.pt`` file)."""
    from dmloco_algos.registry import load_policy

    loaded = load_policy(name_or_path)
    policy = getattr(loaded, "policy", None)
    if not isinstance(policy, DiffusionPolicy):
        raise ValueError(f"--policy {name_or_path!r} is not a diffusion policy; DPPO finetunes one")
    return policy


def weights_digest(policy: DiffusionPolicy) -> str:
    """sha256 of a policy's weights and buffers (normalizer included), in ``state_dict`` order."""
    digest = hashlib.sha256()
    for name, tensor in policy.state_dict().items():
        digest.update(name.encode())
        digest.update(tensor.detach().to("cpu", torch.float32).contiguous().numpy().tobytes())
    return digest.hexdigest()


def _checked_start_policy(run_dir: Path, config: FinetuneConfig, pretrained: DiffusionPolicy, resume: bool) -> None:
    """Record the weights the run starts from; on ``--resume``, refuse others (a name such as ``dmloco``
    may have been re-shipped since the run began, which would change the export's frozen reference)."""
    path, digest = run_dir / START_POLICY, weights_digest(pretrained)
    if resume and path.exists() and (run_dir / CHECKPOINT).exists():
        started = json.loads(path.read_text())
        if started["weights_sha256"] != digest:
            raise ValueError(
                f"--resume with --policy {config.policy!r} whose weights (sha256 {digest[:12]}) are not the ones "
                f"this run started from ({started['policy']!r}, sha256 {started['weights_sha256'][:12]}); "
                "pass the file the run started from"
            )
        return
    atomic_write_json(path, {"policy": config.policy, "weights_sha256": digest})


def build_model(
    config: FinetuneConfig, env: SB3VecEnv, pretrained: DiffusionPolicy, tensorboard_log: str | None
) -> DPPO:
    """A fresh DPPO whose actor is a copy of ``pretrained``."""
    model = DPPO(
        "DiffusionActorCriticPolicy",
        env,
        learning_rate=config.learning_rate,
        critic_learning_rate=config.critic_learning_rate,
        n_steps=config.n_steps,
        batch_size=config.batch_size,
        n_epochs=config.n_epochs,
        pair_fraction=config.pair_fraction,
        gamma=config.gamma,
        gae_lambda=config.gae_lambda,
        gamma_denoising=config.gamma_denoising,
        clip_base=config.clip_base,
        clip_final=config.clip_final,
        target_kl=config.target_kl,
        n_critic_warmup_itr=config.n_critic_warmup_itr,
        num_inference_steps=pretrained.sampler.num_inference_steps,
        ft_denoising_steps=config.ft_denoising_steps,
        noise=DenoisingNoise(min_sampling_std=config.min_sampling_std, min_logprob_std=config.min_logprob_std),
        train_threads=config.train_threads,
        tensorboard_log=tensorboard_log,
        policy_kwargs={
            "network_config": pretrained.network.config.to_dict(),
            "scheduler_config": scheduler_config(pretrained.noise_scheduler),
            "action_horizon": pretrained.layout.action_horizon,
            "noise_seed": pretrained.sampler.noise_seed,
        },
        seed=config.seed,
    )
    model.policy.load_pretrained(pretrained.network, pretrained.normalizer)
    return model


def export_policy(model: DPPO, pretrained: DiffusionPolicy) -> DiffusionPolicy:
    """The finetuned actor as a :class:`DiffusionPolicy` (deterministic DDIM on the training grid)."""
    actor = model.policy
    if actor.frozen is not None:
        raise ValueError(
            f"ft_denoising_steps={actor.ft_denoising_steps} < {actor.num_inference_steps}: the diffusion-policy "
            "format holds one network; export needs all DDIM steps finetuned"
        )
    network = type(pretrained.network)(
        pretrained.layout.action_dim, pretrained.layout.obs_dim, actor.history_length, pretrained.network.config
    )
    network.load_state_dict(actor.actor.state_dict())
    policy = DiffusionPolicy(
        pretrained.observation_space,
        pretrained.action_space,
        pretrained.network.config,
        scheduler_config(pretrained.noise_scheduler),
        actor.normalizer.state_dict(),
        action_horizon=actor.action_horizon,
        sampler=SamplerConfig("ddim", actor.num_inference_steps, 0.0, actor.noise_seed),
        network=network,
    )
    return policy.eval()


class FinetuneCallback(BaseCallback):
    """Checkpoints, the progress log, the periodic evaluation and the progress bar of a run."""

    def __init__(
        self,
        run_dir: Path,
        config: FinetuneConfig,
        pretrained: DiffusionPolicy,
        bar: Any = None,
        curriculum: FailureCurriculum | None = None,
        task: TransitionMixTask | None = None,
    ) -> None:
        super().__init__()
        self.run_dir, self.config, self.pretrained, self.bar = run_dir, config, pretrained, bar
        self.curriculum, self.task = curriculum, task
        self.started = time.time()
        self.wall_before = 0.0

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        model: DPPO = self.model
        if model.iteration and model.iteration % self.config.checkpoint_every == 0:
            save_checkpoint(model, self.run_dir, self.wall_time(), self.curriculum)

    def _on_rollout_end(self) -> None:
        model: DPPO = self.model
        row = {"iteration": model.iteration, "timesteps": model.num_timesteps, **model.rollout_stats}
        if self.curriculum is not None:
            self.curriculum.update(self.locals["episodes"].transitions)
            self.curriculum.steer(self.task)
            row["curriculum_max_fall_rate"] = round(float(self.curriculum.fall_rates.max()), 4)
            if self.curriculum.velocity is not None:
                row["curriculum_max_velocity_fall_rate"] = round(float(self.curriculum.velocity.fall_rates.max()), 4)
        if self.config.eval_every and model.iteration % self.config.eval_every == 0:
            row["eval_transition_success_1.0"] = self.evaluate()
            model.logger.record("eval/transition_success_1.0", row["eval_transition_success_1.0"])
        row["wall_time_s"] = round(self.wall_time(), 1)
        with open(self.run_dir / PROGRESS, "a") as handle:
            handle.write(json.dumps(row) + "\n")
        if self.bar is not None:
            self.bar.update(model.num_timesteps - self.bar.n)
            shown = {key: f"{row[key]:.2f}" for key in ("success", "transition_success") if key in row}
            if "eval_transition_success_1.0" in row:
                shown["eval@1.0"] = f"{row['eval_transition_success_1.0']:.2f}"
            self.bar.set_postfix(shown)

    def evaluate(self) -> float:
        """Transition success at 1.0 m/s of the current deterministic policy, on the run's eval seed."""
        policy = DiffusionBatchPolicy(export_policy(self.model, self.pretrained), deterministic=True)
        result = evaluate_transition(
            policy, speeds=(1.0,), episodes=self.config.eval_episodes, seed=self.config.eval_seed, randomize=True
        )
        torch.set_num_threads(1)
        return float(result["total"]["success_rate"])

    def wall_time(self) -> float:
        return self.wall_before + time.time() - self.started


def save_checkpoint(
    model: DPPO, run_dir: Path, wall_time_s: float, curriculum: FailureCurriculum | None = None
) -> Path:
    """Write the model (networks, optimizers, reward scale, counters), the curriculum and the wall time atomically."""

    def write(tmp: str) -> None:
        with open(tmp, "wb") as handle:
            model.save(handle)

    path = atomic_write(run_dir / CHECKPOINT, write)
    if curriculum is not None:
        atomic_write_json(run_dir / CURRICULUM, curriculum.state_dict())
    atomic_write_json(
        run_dir / "state.json",
        {"iteration": model.iteration, "timesteps": model.num_timesteps, "wall_time_s": round(wall_time_s, 1)},
    )
    return path


def _checked_config(run_dir: Path, config: FinetuneConfig, resume: bool) -> None:
    path = run_dir / "config.json"
    if resume and path.exists():
        saved = FinetuneConfig.from_dict(json.loads(path.read_text()))
        changed = [f.name for f in fields(FinetuneConfig) if getattr(saved, f.name) != getattr(config, f.name)]
        refused = [name for name in changed if name not in RESUMABLE_CHANGES]
        if refused:
            raise ValueError(
                f"--resume with changed {', '.join(f'{n}={getattr(config, n)!r} (run: {getattr(saved, n)!r})' for n in refused)}; "
                f"only {RESUMABLE_CHANGES} may change"
            )
    atomic_write_json(path, asdict(config))


def _curriculum(config: FinetuneConfig, run_dir: Path, resume: bool) -> FailureCurriculum | None:
    """The run's failure curriculum (``None`` when off): fresh, or the checkpointed one on ``--resume``."""
    if not config.curriculum:
        return None
    path = run_dir / CURRICULUM
    if resume and (run_dir / CHECKPOINT).exists():
        if not path.exists():
            raise ValueError(f"--resume of a curriculum run, but {path} is missing (the checkpoint has no curriculum)")
        return FailureCurriculum.from_state_dict(json.loads(path.read_text()))
    return FailureCurriculum(
        config.speed_range,
        config.curriculum_speed_bins,
        floor=config.curriculum_floor,
        decay=config.curriculum_decay,
        lateral_bins=config.curriculum_lateral_bins,
    )


def finetune(config: FinetuneConfig, run_dir: str | Path, resume: bool = False, progress: bool = True) -> Path:
    """Run (or resume) DPPO finetuning; returns the exported ``policy.pt``."""
    from tqdm import tqdm

    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    _checked_config(run_dir, config, resume)
    pretrained = pretrained_diffusion_policy(config.policy)
    _checked_start_policy(run_dir, config, pretrained, resume)
    task = make_training_task(config)
    env = make_training_env(config, pretrained.layout.history_length, task)
    curriculum = _curriculum(config, run_dir, resume)
    if curriculum is not None:
        curriculum.steer(task)
    checkpoint = run_dir / CHECKPOINT
    wall_before = 0.0
    if resume and checkpoint.exists():
        model = DPPO.load(checkpoint, env=env, device="cpu")
        model.train_threads = config.train_threads
        model.tensorboard_log = str(run_dir / "tb")  # the checkpoint holds the path of the run it came from
        wall_before = json.loads((run_dir / "state.json").read_text())["wall_time_s"]
        print(f"resuming at iteration {model.iteration} ({model.num_timesteps} steps)")
    else:
        if not resume and (run_dir / PROGRESS).exists():
            (run_dir / PROGRESS).unlink()
        model = build_model(config, env, pretrained, str(run_dir / "tb"))
    remaining = config.timesteps - model.num_timesteps
    bar = tqdm(total=config.timesteps, initial=model.num_timesteps, desc="finetune", unit="step", disable=not progress)
    callback = FinetuneCallback(run_dir, config, pretrained, bar, curriculum, task)
    callback.wall_before = wall_before
    if remaining > 0:
        model.learn(remaining, callback=callback, reset_num_timesteps=False, tb_log_name="dppo")
    bar.close()
    save_checkpoint(model, run_dir, callback.wall_time(), curriculum)
    policy = export_policy(model, pretrained)
    metadata = {"finetuned_from": config.policy, "timesteps": model.num_timesteps, "iterations": model.iteration}
    env.close()
    return policy.save_checkpoint(run_dir / POLICY, metadata=metadata)


def read_progress(run_dir: str | Path) -> list[dict[str, Any]]:
    """The run's per-iteration log rows."""
    path = Path(run_dir) / PROGRESS
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.exists() else []


def ship(run_dir: str | Path, path: str | Path, command: str = "", name: str = "dmloco") -> Path:
    """Write a run's finetuned policy as a float16 checkpoint; one shipped into the package assets is
    recorded as the artifact ``name`` in the manifest, with ``command``."""
    run_dir = Path(run_dir)
    policy = DiffusionPolicy.load_checkpoint(run_dir / POLICY)
    shipped = policy.save_checkpoint(path, fp16=True, metadata=policy.metadata)
    if is_shipped_path(shipped):
        state = json.loads((run_dir / "state.json").read_text())
        record_artifact(
            name,
            shipped,
            kind=POLICY_KIND,
            steps=state["timesteps"],
            wall_time_s=state["wall_time_s"],
            command=command or f"dmloco finetune --run-dir {run_dir} --ship {path}",
            format_version=FORMAT_VERSION,
            finetuned_from=policy.metadata.get("finetuned_from"),
            config=json.loads((run_dir / "config.json").read_text()),
        )
    return shipped
