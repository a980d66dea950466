"""Training a gait expert with SB3 PPO (``dmloco train-expert``): checkpointed at rollout boundaries, resumed exactly."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.callbacks import BaseCallback

from dmloco_algos.experts.config import ALL_GAITS, ExpertConfig
from dmloco_algos.experts.residual import ResidualActionWrapper
from dmloco_algos.experts.resume import (
    LATEST_MODEL,
    MODEL,
    VECNORMALIZE,
    check_resumable,
    checkpoint_dir,
    load_resume_state,
    read_state,
    restore_env,
    restore_rng,
    save_run_checkpoint,
)
from dmloco_algos.experts.shipping import artifact_name, shipped_start
from dmloco_gym.registration import env_id
from dmloco_gym.tasks import TransitionMixTask

if TYPE_CHECKING:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize


def make_training_env(config: ExpertConfig, normalization: str | Path | None = None) -> VecNormalize:
    """The SB3 VecEnv an expert trains in: gait reward, randomization, residual actions, normalized rewards.

    :param normalization: a ``VecNormalize.save`` file whose statistics and settings to continue
        from (a resumed run); None: fresh statistics with ``config.gamma``.
    """
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from dmloco_algos.common.sb3 import SB3VecEnv

    env = gym.make_vec(
        env_id("multigait" if config.gait == ALL_GAITS else config.gait),
        num_envs=config.num_envs,
        vectorization_mode="vector_entry_point",
        autoreset_mode=AutoresetMode.SAME_STEP,
        privileged_obs=True,
        reward="gait",
        reward_scales=config.reward_scales or None,
        **({"task": wtw_task(config)} if config.gait == ALL_GAITS else {}),
    )
    env.reset(seed=config.seed)
    vec = SB3VecEnv(ResidualActionWrapper(env, config.residual_scale) if config.reference else env)
    vec = VecMonitor(config.wrap_training_env(vec))
    if normalization is not None:
        return VecNormalize.load(str(normalization), vec)
    return VecNormalize(vec, norm_obs=False, norm_reward=True, gamma=config.gamma)


def wtw_task(config: ExpertConfig) -> TransitionMixTask:
    """The goals the gait-conditioned (WTW) policy trains on: ``1 - switch_share`` of the episodes are the
    velocity protocol in one random gait (the paper's command ranges); the others walk forward at 0.1-1.0 m/s
    and switch gait once (at 1-2 s) or twice, as the transition protocol asks of it."""
    return TransitionMixTask(velocity_share=1.0 - config.switch_share, speed_range=(0.1, 1.0))


def train_expert(config: ExpertConfig, run_dir: Path, resume: bool = False, progress: bool = True) -> Path:
    """Train (or, with ``resume``, continue) one expert; returns the path of the latest model.

    Checkpoints (:mod:`dmloco_algos.experts.resume`: model, reward statistics, env and generator
    states, committed by ``state.json``) are written at rollout boundaries, the first after at
    least ``checkpoint_every`` steps, then every further ``checkpoint_every``, and at the end.
    TensorBoard logs go under ``run_dir/tb``.

    ``resume`` continues the committed checkpoint to ``config.timesteps``, bit for bit as the
    uninterrupted run would have; only ``timesteps`` and ``checkpoint_every`` may differ from the
    run's config (any other change is refused). A run directory without a checkpoint continues
    from the shipped expert of the gait (its weights and reward statistics; the envs start afresh,
    so that continuation is not the exact one).
    """
    import torch

    torch.set_num_threads(1)
    run_dir = Path(run_dir)
    if not resume:
        start = _fresh(config, run_dir)
    elif (run_dir / "state.json").exists():
        start = _resumed(config, run_dir)
    else:
        start = _from_shipped(config, run_dir)
    model, env = start.model, start.env
    remaining = config.timesteps - model.num_timesteps
    if remaining <= 0 and (run_dir / "state.json").exists():
        print(f"{run_dir} is at {model.num_timesteps} steps, --timesteps {config.timesteps}: nothing to train")
        env.close()
        return run_dir / LATEST_MODEL
    started = time.time()

    def save() -> None:
        wall_time_s = start.wall_time_s + time.time() - started
        save_run_checkpoint(model, env, config, run_dir, wall_time_s, start.started_from)

    if remaining > 0:
        model.learn(
            total_timesteps=remaining,
            callback=[RolloutCheckpoints(save, config.checkpoint_every), RolloutMetrics()],
            reset_num_timesteps=not resume,
            tb_log_name=f"expert_{config.gait}" if config.method == "ppo" else config.method,
            progress_bar=progress,
        )
    save()
    env.close()
    return run_dir / LATEST_MODEL


@dataclass
class _Start:
    """Where a run starts: the model, its env, the wall time already spent and, for a run continued
    from a shipped expert, which one."""

    model: PPO
    env: VecNormalize
    wall_time_s: float = 0.0
    started_from: dict[str, Any] | None = None


def _fresh(config: ExpertConfig, run_dir: Path) -> _Start:
    import torch
    from stable_baselines3 import PPO

    env = make_training_env(config)
    model = PPO(
        "MultiInputPolicy",
        env,
        n_steps=config.n_steps,
        batch_size=config.batch_size,
        n_epochs=config.n_epochs,
        learning_rate=config.learning_rate,
        gamma=config.gamma,
        gae_lambda=config.gae_lambda,
        clip_range=config.clip_range,
        ent_coef=config.ent_coef,
        seed=config.seed,
        device="cpu",
        tensorboard_log=str(run_dir / "tb"),
        verbose=0,
        policy_kwargs=dict(
            net_arch=dict(pi=config.net_arch, vf=config.net_arch),
            activation_fn=torch.nn.ELU,
            log_std_init=config.log_std_init,
        ),
    )
    return _Start(model, env)


def _resumed(config: ExpertConfig, run_dir: Path) -> _Start:
    """The committed checkpoint of ``run_dir``, with the env, statistics and generators as they were."""
    from stable_baselines3 import PPO

    state = read_state(run_dir)
    if state["config"]["gait"] != config.gait:
        raise ValueError(f"checkpoint {run_dir} is for gait {state['config']['gait']!r}, not {config.gait!r}")
    check_resumable(state["config"], config, str(run_dir))
    path = checkpoint_dir(run_dir, state)
    env = make_training_env(config, path / VECNORMALIZE)
    # force_reset=False: continue from the saved last observation (SB3 would reset the envs);
    # loading reseeds the generators, which are restored below
    model = PPO.load(path / MODEL, env=env, device="cpu", force_reset=False)
    model.tensorboard_log = str(run_dir / "tb")
    saved = load_resume_state(path)
    restore_env(env, saved["env"])
    env.returns = saved["vecnormalize_returns"]
    restore_rng(saved["rng"])
    return _Start(model, env, float(state["wall_time_s"]), state.get("started_from"))


def _from_shipped(config: ExpertConfig, run_dir: Path) -> _Start:
    """The shipped expert of ``config.gait`` as the start of ``run_dir``: its weights, optimizer and
    reward statistics, fresh envs (the package has no env or generator state)."""
    from stable_baselines3 import PPO

    start = shipped_start(config.gait) if config.method == "ppo" else None
    if start is None:
        raise FileNotFoundError(f"--resume: no checkpoint at {run_dir / 'state.json'}; start without --resume")
    path, entry = start
    check_resumable(entry["config"], config, f"the shipped expert {artifact_name(config.gait)!r}")
    env = make_training_env(config)
    _set_reward_stats(env, entry["reward_stats"])
    model = PPO.load(path, env=env, device="cpu")  # force_reset: the saved observation is another machine's
    model.tensorboard_log = str(run_dir / "tb")
    print(f"resuming {config.gait} from the shipped expert ({entry['steps']} steps; fresh envs, not an exact resume)")
    started_from = {
        "artifact": artifact_name(config.gait),
        "sha256": entry["sha256"],
        "steps": entry["steps"],
        "how": "its weights, optimizer and reward statistics; envs and generators started afresh",
    }
    return _Start(model, env, float(entry.get("wall_time_s") or 0.0), started_from)


def _set_reward_stats(env: VecNormalize, stats: dict[str, float]) -> None:
    """Reward statistics as the manifest of the shipped experts records them (mean, var, count)."""
    env.ret_rms.mean, env.ret_rms.var, env.ret_rms.count = stats["mean"], stats["var"], stats["count"]


class RolloutCheckpoints(BaseCallback):
    """Calls ``save()`` at the start of a rollout (the previous one trained on, the next not begun)
    once at least ``every`` env steps passed since the last save.

    :param save: writes a checkpoint.
    :param every: env steps between checkpoints (at least).
    """

    def __init__(self, save: Callable[[], None], every: int) -> None:
        super().__init__()
        self.save, self.every = save, every
        self._last = 0

    def _init_callback(self) -> None:
        self._last = self.model.num_timesteps

    def _on_rollout_start(self) -> None:
        if self.model.num_timesteps - self._last >= self.every:
            self._last = self.model.num_timesteps
            self.save()

    def _on_step(self) -> bool:
        return True


class RolloutMetrics(BaseCallback):
    """Logs, at the end of each rollout, the mean of every ``info["reward_<term>"]`` (as
    ``reward/<term>``, before scaling by the normalizer) and what any wrapper of the training env
    reports through a ``training_metrics()`` method (CASSI's discriminator losses, as
    ``<method>/<name>``). Logging only: it draws no random numbers, so resumed runs stay exact."""

    def __init__(self) -> None:
        super().__init__()
        self._sums: dict[str, float] = {}
        self._counts: dict[str, int] = {}
        self._terms: list[str] = []

    def _on_step(self) -> bool:
        infos = self.locals.get("infos", ())
        if infos and not self._terms:  # the env's reward terms, read once: this runs every env step
            self._terms = [key for key in infos[0] if key.startswith("reward_")]
        for key in self._terms:
            values = [info[key] for info in infos if key in info]
            self._sums[key] = self._sums.get(key, 0.0) + float(sum(values))
            self._counts[key] = self._counts.get(key, 0) + len(values)
        return True

    def _on_rollout_end(self) -> None:
        for key, total in self._sums.items():
            if self._counts[key]:
                self.logger.record(f"reward/{key.removeprefix('reward_')}", total / self._counts[key])
        self._sums, self._counts = {}, {}
        env = self.training_env
        while env is not None:
            if hasattr(env, "training_metrics"):
                for name, value in env.training_metrics().items():
                    self.logger.record(name, value)
            env = getattr(env, "venv", None)
