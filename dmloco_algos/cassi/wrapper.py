"""The CASSI layer of the training env: latent skills, motion windows, discriminator rewards and updates.

:class:`CassiVecEnv` sits on the SB3 env of the multi-gait task. Per robot and episode it draws a
one-hot skill and shows the policy :func:`cassi_observation` (no gait, no gait clock). Every step
it adds to the env's task reward (velocity tracking, survival, fall and the gait-free shaping terms)

    style_weight * style + skill_weight * skill + disagreement_weight * disagreement

from the window of the last ``horizon`` frames, reports each part in ``infos``, and keeps the
windows. After every ``n_steps`` steps (one PPO rollout) it trains both discriminators on them.

Every piece of its state (networks, optimizers, windows, its generator) is an attribute, so an
expert run's checkpoint (``dmloco_algos.experts.resume``) carries it and a resumed run repeats the
uninterrupted one exactly.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnvWrapper

from dmloco_algos.cassi.discriminators import SkillEnsemble, StyleDiscriminator
from dmloco_algos.cassi.motions import FEATURE_SIZE, ExpertMotions, motion_features
from dmloco_gym.envs.observation import PRIVILEGED_SLICES

UNLABELLED_PRIVILEGED: slice = slice(0, PRIVILEGED_SLICES["foot_force"].stop)
"""The privileged signals CASSI's policy may see: base velocity and height, foot contacts and forces
(12); the foot phases and desired contacts encode the env's gait and are hidden."""


def cassi_observation(observation: dict[str, np.ndarray], skills: np.ndarray, count: int) -> dict[str, np.ndarray]:
    """What CASSI's policy observes, from an env observation (batched, privileged).

    :param skills: (N,) skill indices.
    :param count: K.
    """
    return {
        "state": observation["state"],
        "command": observation["goal"][..., :3],
        "privileged": observation["privileged"][..., UNLABELLED_PRIVILEGED],
        "skill": np.eye(count, dtype=np.float32)[skills],
    }


def cassi_observation_space(space: spaces.Dict, count: int) -> spaces.Dict:
    """The space of :func:`cassi_observation` for an env's (single) observation space."""
    size = UNLABELLED_PRIVILEGED.stop - UNLABELLED_PRIVILEGED.start
    return spaces.Dict(
        {
            "state": space["state"],
            "command": spaces.Box(-np.inf, np.inf, (3,), np.float32),
            "privileged": spaces.Box(-np.inf, np.inf, (size,), np.float32),
            "skill": spaces.Box(0.0, 1.0, (count,), np.float32),
        }
    )


class CassiVecEnv(VecEnvWrapper):
    """Latent skills and CASSI's rewards over an SB3 env of the multi-gait task (``privileged_obs=True``).

    :param venv: the SB3 env.
    :param config: the run's :class:`~dmloco_algos.cassi.config.CassiConfig` (not imported here:
        the config builds this layer).
    :param motions: the expert's windows (default: ``config.dataset``'s).
    """

    def __init__(self, venv: Any, config: Any, motions: ExpertMotions | None = None) -> None:
        if "privileged" not in venv.observation_space.spaces:
            raise ValueError("CASSI needs an env made with privileged_obs=True")
        super().__init__(venv, observation_space=cassi_observation_space(venv.observation_space, config.skills))
        self.config = config
        self.motions = motions or ExpertMotions(config.dataset, config.horizon)
        self.rng = np.random.default_rng(config.seed + 7919)
        inputs = config.horizon * FEATURE_SIZE
        with torch.random.fork_rng():  # seeded initial weights, leaving PPO's generator as it was
            torch.manual_seed(config.seed + 7919)
            self.style = StyleDiscriminator(inputs, config.disc_hidden)
            self.skill_model = SkillEnsemble(inputs, config.disc_hidden, config.skills, config.ensemble)
        self.style_optimizer = torch.optim.Adam(self.style.parameters(), lr=config.disc_learning_rate)
        self.skill_optimizer = torch.optim.Adam(self.skill_model.parameters(), lr=config.disc_learning_rate)
        self.skills = self.rng.integers(config.skills, size=self.num_envs)
        self.frames = np.zeros((self.num_envs, config.horizon, FEATURE_SIZE), np.float32)
        self.steps = 0
        self.rollout_windows: list[np.ndarray] = []
        self.rollout_skills: list[np.ndarray] = []
        self.last_update: dict[str, float] = {}

    # ------------------------------------------------------------------ env interface

    def reset(self):
        observation = self.venv.reset()
        self.skills = self.rng.integers(self.config.skills, size=self.num_envs)
        self.frames[:] = motion_features(observation["state"])[:, None, :]
        return cassi_observation(observation, self.skills, self.config.skills)

    def step_wait(self):
        observation, reward, done, infos = self.venv.step_wait()
        last = motion_features(observation["state"]).copy()
        for i in np.flatnonzero(done):
            last[i] = motion_features(infos[i]["terminal_observation"]["state"])
        self.frames = np.concatenate([self.frames[:, 1:], last[:, None, :]], axis=1)
        windows = self.motions.normalize(self.frames.reshape(self.num_envs, -1))
        style, skill, disagreement = self._rewards(windows, self.skills)
        c = self.config
        reward = reward + c.style_weight * style + c.skill_weight * skill + c.disagreement_weight * disagreement
        self.rollout_windows.append(windows)
        self.rollout_skills.append(self.skills.copy())
        for i, info in enumerate(infos):
            info.update(reward_style=style[i], reward_skill=skill[i], reward_disagreement=disagreement[i])
            info["skill"] = int(self.skills[i])
            if done[i]:
                terminal = {key: value[None] for key, value in info["terminal_observation"].items()}
                info["terminal_observation"] = {
                    key: value[0]
                    for key, value in cassi_observation(terminal, self.skills[i : i + 1], c.skills).items()
                }
        self._start_episodes(done, observation)
        self.steps += 1
        if self.steps % c.n_steps == 0:
            self.last_update = self.update_discriminators()
        return cassi_observation(observation, self.skills, c.skills), reward.astype(np.float32), done, infos

    def _start_episodes(self, done: np.ndarray, observation: dict[str, np.ndarray]) -> None:
        """New skills and windows for the robots whose episode ended (their observation is the next one's first)."""
        ended = np.flatnonzero(done)
        if len(ended):
            self.skills[ended] = self.rng.integers(self.config.skills, size=len(ended))
            self.frames[ended] = motion_features(observation["state"][ended])[:, None, :]

    def _rewards(self, windows: np.ndarray, skills: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x = torch.from_numpy(windows)
        style = self.style.reward(x)
        skill, disagreement = self.skill_model.rewards(x, torch.from_numpy(skills).long())
        return (
            style.numpy().astype(np.float64),
            skill.numpy().astype(np.float64),
            disagreement.numpy().astype(np.float64),
        )

    def training_metrics(self) -> dict[str, float]:
        """The last discriminator update's mean losses (read by the trainer's logger): ``cassi/style_loss``
        and its parts ``cassi/style_expert``, ``cassi/style_policy``, ``cassi/gradient_penalty``, and
        ``cassi/skill_loss`` (the ensemble's cross-entropy, summed over members)."""
        names = {"loss": "style_loss", "expert": "style_expert", "policy": "style_policy", "skill": "skill_loss"}
        return {f"cassi/{names.get(name, name)}": value for name, value in self.last_update.items()}

    # ------------------------------------------------------------------ discriminator training

    def update_discriminators(self) -> dict[str, float]:
        """Train both discriminators on the rollout's windows (``disc_epochs`` passes of minibatches); returns mean losses."""
        c = self.config
        policy = torch.from_numpy(np.concatenate(self.rollout_windows))
        skills = torch.from_numpy(np.concatenate(self.rollout_skills)).long()
        self.rollout_windows, self.rollout_skills = [], []
        batch = min(c.disc_batch_size, len(policy))
        totals: dict[str, float] = {}
        count = 0
        for _ in range(c.disc_epochs):
            orders = [self.rng.permutation(len(policy)) for _ in range(1 + c.ensemble)]
            for start in range(0, len(policy) - batch + 1, batch):
                index = orders[0][start : start + batch]
                expert = torch.from_numpy(self.motions.sample(self.rng, batch))
                parts = self.style.loss(expert, policy[index], c.gradient_penalty)
                self.style_optimizer.zero_grad()
                parts["loss"].backward()
                self.style_optimizer.step()
                member_index = [order[start : start + batch] for order in orders[1:]]
                skill_loss = self.skill_model.loss([policy[i] for i in member_index], [skills[i] for i in member_index])
                self.skill_optimizer.zero_grad()
                skill_loss.backward()
                self.skill_optimizer.step()
                for name, value in {**parts, "skill": skill_loss}.items():
                    totals[name] = totals.get(name, 0.0) + float(value.detach())
                count += 1
        return {name: value / max(count, 1) for name, value in totals.items()}
