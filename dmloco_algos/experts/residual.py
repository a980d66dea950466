"""Gait experts: a PPO residual on top of the clock-driven reference controller (PMTG).

Plain PPO needs tens of millions of samples per gait on a GPU; this machine has 2 CPU cores. The
reference controller (:mod:`dmloco_algos.experts.reference`) already produces each gait's foot-contact
rhythm from the gait clock; PPO learns a bounded residual on its joint targets that keeps the
robot upright and tracks the command. An expert observes the privileged signals (gait clock,
base velocity, contacts); the diffusion policy trained on its data later does not.

    action = clip(reference(obs) + residual_scale * ppo(obs), -1, 1)
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorWrapper

from dmloco_algos.common.assets import ASSETS_DIR
from dmloco_algos.experts.reference import ReferenceController
from dmloco_gym.gaits import gait_index
from dmloco_gym.io import atomic_write, atomic_write_json

ASSETS = ASSETS_DIR / "experts"
"""Where the shipped experts and their manifest live."""
MANIFEST = ASSETS / "manifest.json"


class ResidualActionWrapper(VectorWrapper):
    """Vector env whose actions are residuals added to the reference controller's.

    :param env: a vector env with ``privileged_obs=True``.
    :param residual_scale: how much of the action range the residual may move.
    """

    def __init__(self, env: gym.vector.VectorEnv, residual_scale: float = 0.5) -> None:
        super().__init__(env)
        if "privileged" not in env.single_observation_space.spaces:
            raise ValueError("the residual expert needs an env made with privileged_obs=True")
        self.residual_scale = residual_scale
        self.controller = ReferenceController()
        self._observation: dict[str, np.ndarray] | None = None

    def reset(self, **kwargs: Any):
        observation, info = self.env.reset(**kwargs)
        self._observation = observation
        return observation, info

    def step(self, actions: np.ndarray):
        combined = compose_action(self.controller(self._observation), actions, self.residual_scale)
        observation, reward, terminated, truncated, info = self.env.step(combined)
        self._observation = observation
        return observation, reward, terminated, truncated, info


def compose_action(reference: np.ndarray, residual: np.ndarray, scale: float) -> np.ndarray:
    """The env action: reference plus scaled residual, clipped to [-1, 1]."""
    return np.clip(reference + scale * np.clip(residual, -1.0, 1.0), -1.0, 1.0)


@dataclass
class ExpertConfig:
    """Hyperparameters of one gait expert's PPO run (CleanRL-style: one field, one meaning).

    :param gait: trot, bound, pace or pronk.
    :param timesteps: total environment steps to train for.
    :param num_envs: robots simulated together.
    :param n_steps: rollout length per robot per PPO update (batch = num_envs * n_steps).
    :param batch_size: PPO minibatch size.
    :param n_epochs: PPO epochs per update.
    :param learning_rate: Adam step size.
    :param gamma: discount.
    :param gae_lambda: GAE lambda.
    :param clip_range: PPO ratio clip.
    :param ent_coef: entropy bonus.
    :param residual_scale: residual's share of the action range.
    :param log_std_init: initial log std of the Gaussian residual.
    :param net_arch: hidden sizes of the actor and the critic.
    :param checkpoint_every: environment steps between atomic checkpoints.
    :param seed: seeds PPO and the envs.
    :param reward_scales: overrides of the gait reward's scales (see ``dmloco_gym.rewards``).
    """

    gait: str = "trot"
    timesteps: int = 20_000_000
    num_envs: int = 64
    n_steps: int = 48
    batch_size: int = 3072
    n_epochs: int = 5
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    residual_scale: float = 0.5
    log_std_init: float = -1.0
    net_arch: list[int] = field(default_factory=lambda: [256, 128])
    checkpoint_every: int = 500_000
    seed: int = 0
    reward_scales: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        gait_index(self.gait)
        if self.timesteps < 1:
            raise ValueError(f"timesteps={self.timesteps} must be positive")


def make_training_env(config: ExpertConfig):
    """The SB3 VecEnv an expert trains in: gait reward, randomization, residual actions."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from dmloco_algos.common.sb3 import SB3VecEnv

    env = gym.make_vec(
        f"DMLoco-{config.gait.capitalize()}-v0",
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


def atomic_save(model: Any, path: Path) -> Path:
    """Save an SB3 model to ``path`` atomically."""
    return atomic_write(path, model.save)


def train_expert(config: ExpertConfig, run_dir: Path, resume: bool = False, progress: bool = True) -> Path:
    """Train (or, with ``resume``, continue) one expert; returns the final model path.

    Writes ``run_dir/checkpoint.zip`` every ``checkpoint_every`` steps (atomically, with the
    optimizer state and the step count), ``run_dir/state.json`` (config, steps, wall time) and
    TensorBoard logs under ``run_dir/tb``. ``resume`` reloads the checkpoint and continues to
    ``config.timesteps`` with the same TensorBoard run.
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
        atomic_save(model, checkpoint)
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


@dataclass
class ExpertPolicy:
    """A trained expert as a batched policy: reference controller + deterministic PPO residual."""

    model: Any
    residual_scale: float = 0.5
    privileged_obs: bool = True
    history_length: int = 0

    def __post_init__(self) -> None:
        self.controller = ReferenceController()

    def __call__(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        residual, _ = self.model.predict(observation, deterministic=True)
        return compose_action(self.controller(observation), residual, self.residual_scale)

    def reset(self, mask: np.ndarray | None = None) -> None:
        pass

    @classmethod
    def load(cls, path: str | Path, residual_scale: float | None = None) -> ExpertPolicy:
        from stable_baselines3 import PPO

        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"no expert at {path}; train one with `dmloco train-expert`")
        scale = residual_scale if residual_scale is not None else _manifest_entry(path.stem).get("residual_scale", 0.5)
        return cls(PPO.load(path, device="cpu"), residual_scale=scale)


def _manifest_entry(gait: str) -> dict[str, Any]:
    if not MANIFEST.exists():
        return {}
    return json.loads(MANIFEST.read_text()).get(gait, {})


def load_expert(gait: str) -> ExpertPolicy:
    """The shipped expert of ``gait`` (``dmloco evaluate --policy expert-<gait>``)."""
    gait_index(gait)
    path = ASSETS / f"{gait}.zip"
    if not path.exists():
        raise FileNotFoundError(
            f"no shipped expert for {gait!r} at {path}; train it with `dmloco train-expert --gait {gait}`"
        )
    entry = _manifest_entry(gait)
    if entry.get("sha256") and entry["sha256"] != sha256(path):
        raise ValueError(f"{path} does not match the checksum in {MANIFEST}; re-run `dmloco ship-expert --gait {gait}`")
    return ExpertPolicy.load(path)


def load_expert_file(path: str | Path) -> ExpertPolicy:
    """A gait-expert checkpoint (a run's ``checkpoint.zip``): the PPO residual on its reference controller."""
    return ExpertPolicy.load(path)


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def ship_expert(gait: str, run_dir: Path, evaluation: dict[str, Any] | None = None) -> Path:
    """Copy a run's checkpoint into the package assets and record it in the manifest."""
    run_dir = Path(run_dir)
    state = json.loads((run_dir / "state.json").read_text())
    target = ASSETS / f"{gait}.zip"
    atomic_write(target, lambda tmp: shutil.copyfile(run_dir / "checkpoint.zip", tmp))
    manifest = json.loads(MANIFEST.read_text()) if MANIFEST.exists() else {}
    manifest[gait] = {
        "file": target.name,
        "sha256": sha256(target),
        "timesteps": state["timesteps"],
        "wall_time_s": round(state["wall_time_s"], 1),
        "residual_scale": state["config"]["residual_scale"],
        "config": state["config"],
        "reward_stats": json.loads((run_dir / "vecnormalize.json").read_text()),
        "evaluation": evaluation or manifest.get(gait, {}).get("evaluation"),
    }
    atomic_write_json(MANIFEST, manifest)
    return target


def restore_shipped(gait: str, run_dir: Path) -> bool:
    """Lay out a run directory from the shipped expert, so that ``--resume`` continues its training
    on a machine that lacks the original run (returns False when nothing is shipped)."""
    entry = _manifest_entry(gait)
    source = ASSETS / f"{gait}.zip"
    if not entry or not source.exists():
        return False
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "checkpoint.zip").write_bytes(source.read_bytes())
    atomic_write_json(run_dir / "vecnormalize.json", entry["reward_stats"])
    atomic_write_json(
        run_dir / "state.json",
        {"config": entry["config"], "timesteps": entry["timesteps"], "wall_time_s": entry["wall_time_s"]},
    )
    print(f"resuming {gait} from the shipped expert ({entry['timesteps']} steps)")
    return True
