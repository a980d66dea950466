"""Training a gait expert with SB3 PPO (``dmloco train-expert``): checkpointed, resumable."""

from __future__ import annotations

import json
import time
from dataclasses import asdict
from pathlib import Path

import gymnasium as gym
from gymnasium.vector import AutoresetMode

from dmloco_algos.experts.checkpoint import save_expert_checkpoint
from dmloco_algos.experts.config import ExpertConfig
from dmloco_algos.experts.residual import ResidualActionWrapper
from dmloco_algos.experts.shipping import restore_shipped
from dmloco_gym.io import atomic_write_json
from dmloco_gym.registration import env_id


def make_training_env(config: ExpertConfig):
    """The SB3 VecEnv an expert trains in: gait reward, randomization, residual actions."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from dmloco_algos.common.sb3 import SB3VecEnv

    env = gym.make_vec(
        env_id(config.gait),
        num_envs=config.num_envs,
        vectorization_mode="vector_entry_point",
        autoreset_mode=AutoresetMode.SAME_STEP,
        privileged_obs=True,
        reward="gait",
        reward_scales=config.reward_scales or None,
    )
    env.reset(seed=config.seed)
    vec = VecMonitor(SB3VecEnv(ResidualActionWrapper(env, config.residual_scale)))
    return VecNormalize(vec, norm_obs=False, norm_reward=True, gamma=config.gamma)


def train_expert(config: ExpertConfig, run_dir: Path, resume: bool = False, progress: bool = True) -> Path:
    """Train (or, with ``resume``, continue) one expert; returns the final model path.

    Writes ``run_dir/checkpoint.zip`` every ``checkpoint_every`` steps (atomically, with the
    optimizer state, the step count and its ``dmloco.json`` marker), ``run_dir/state.json``
    (config, steps, wall time) and TensorBoard logs under ``run_dir/tb``. ``resume`` reloads the
    checkpoint and continues to ``config.timesteps`` with the same TensorBoard run.
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(1)
    run_dir = Path(run_dir)
    checkpoint, state_path = run_dir / "checkpoint.zip", run_dir / "state.json"
    env = make_training_env(config)
    wall_before = 0.0
    if resume:
        if not checkpoint.exists() and not restore_shipped(config.gait, run_dir):
            raise FileNotFoundError(f"--resume: no checkpoint at {checkpoint}; start without --resume")
        saved = json.loads(state_path.read_text())
        if saved["config"]["gait"] != config.gait:
            raise ValueError(f"checkpoint {checkpoint} is for gait {saved['config']['gait']!r}, not {config.gait!r}")
        wall_before = saved["wall_time_s"]
        model = PPO.load(checkpoint, env=env, device="cpu")
        if (run_dir / "vecnormalize.json").exists():
            _load_reward_stats(env, run_dir / "vecnormalize.json")
    else:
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
    started = time.time()

    def save_state() -> None:
        save_expert_checkpoint(model, checkpoint, config)
        _save_reward_stats(env, run_dir / "vecnormalize.json")
        atomic_write_json(
            state_path,
            {
                "config": asdict(config),
                "timesteps": int(model.num_timesteps),
                "wall_time_s": wall_before + time.time() - started,
            },
        )

    class Checkpoint(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self._last = model.num_timesteps

        def _on_step(self) -> bool:
            if self.num_timesteps - self._last >= config.checkpoint_every:
                self._last = self.num_timesteps
                save_state()
            return True

    remaining = max(0, config.timesteps - model.num_timesteps)
    if remaining:
        model.learn(
            total_timesteps=remaining,
            callback=Checkpoint(),
            reset_num_timesteps=not resume,
            tb_log_name=f"expert_{config.gait}",
            progress_bar=progress,
        )
    save_state()
    env.close()
    return checkpoint


def _save_reward_stats(env, path: Path) -> None:
    stats = env.ret_rms
    atomic_write_json(path, {"mean": float(stats.mean), "var": float(stats.var), "count": float(stats.count)})


def _load_reward_stats(env, path: Path) -> None:
    data = json.loads(path.read_text())
    env.ret_rms.mean, env.ret_rms.var, env.ret_rms.count = data["mean"], data["var"], data["count"]
