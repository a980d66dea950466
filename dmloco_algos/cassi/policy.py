"""A trained CASSI policy as a batched policy commanded by gait name, the skill-to-gait map that makes
that possible, and its loaders.

CASSI learns K latent skills without gait labels. :func:`map_skills` rolls each skill out (forward
commands, randomization on) and recognises the gait of its foot contacts with
``dmloco_gym.metrics.recognise_gait``: the share of stepping windows recognised as each gait. The
map gives every gait the skill that produces it most (``emerged`` when that share is at least
:data:`EMERGED_SHARE`). :class:`CassiPolicy` reads the commanded gait from the goal and acts with
its skill, so ``dmloco evaluate --policy cassi`` commands "bound" as for every other method.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dmloco_algos.cassi.wrapper import cassi_observation
from dmloco_gym.gaits import GAITS, split_goal

EMERGED_SHARE: float = 0.5
"""A gait has emerged when some skill's stepping windows are recognised as it at least this often."""
MAP_FILE: str = "skills.json"
"""The skill map beside a run's ``checkpoint.zip`` (written by ``dmloco ship-cassi``)."""


@dataclass
class CassiPolicy:
    """CASSI's PPO policy acting with the skill mapped to each robot's commanded gait.

    :param model: the SB3 PPO model.
    :param skill_of_gait: gait name -> skill index.
    :param skills: K.
    :param fixed_skill: act with this skill whatever the goal says (for :func:`map_skills`).
    """

    model: Any
    skill_of_gait: dict[str, int]
    skills: int
    fixed_skill: int | None = None
    privileged_obs: bool = True
    history_length: int = 0
    _table: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        missing = [gait for gait in GAITS if gait not in self.skill_of_gait]
        if missing and self.fixed_skill is None:
            raise ValueError(f"the skill map has no skill for {missing}; map the skills with `dmloco ship-cassi`")
        self._table = np.array([self.skill_of_gait.get(gait, 0) for gait in GAITS])

    def __call__(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """(N, 12) actions from a batch of privileged observations."""
        _, gait = split_goal(observation["goal"])
        skills = np.full(len(gait), self.fixed_skill) if self.fixed_skill is not None else self._table[gait]
        action, _ = self.model.predict(cassi_observation(observation, skills, self.skills), deterministic=True)
        return np.clip(action, -1.0, 1.0)

    def reset(self, mask: np.ndarray | None = None) -> None:
        pass


def skill_gait_shares(model: Any, skills: int, episodes: int = 8, seed: int = 0, steps: int = 250) -> np.ndarray:
    """(K, gaits) share of each skill's stepping windows recognised as each gait (rows may sum below 1:
    windows where the feet do not step are left out of the numerator, not the denominator).

    :param episodes: robots per skill, walking forward at 0.3-1.0 m/s with randomization on.
    """
    from dmloco_gym.evaluation import make_eval_env, rollout_batch
    from dmloco_gym.metrics import WINDOW, recognise_gait
    from dmloco_gym.registration import env_id

    shares = np.zeros((skills, len(GAITS)))
    speeds = np.linspace(0.3, 1.0, episodes)
    commands = np.stack([speeds, np.zeros(episodes), np.zeros(episodes)], axis=1)
    for skill in range(skills):
        policy = CassiPolicy(model, {}, skills, fixed_skill=skill)
        env = make_eval_env(env_id("multigait"), episodes, policy)
        rollouts = rollout_batch(
            policy, env, seed=seed, options={"command": commands, "gait": [0] * episodes}, steps=steps
        )
        env.close()
        recognised = recognise_gait(rollouts.contacts)
        alive = rollouts.alive[WINDOW - 1 :]
        for g in range(len(GAITS)):
            shares[skill, g] = ((recognised == g) & alive).sum() / max(alive.sum(), 1)
    return shares


def skill_map(shares: np.ndarray) -> dict[str, Any]:
    """The map :class:`CassiPolicy` uses, from :func:`skill_gait_shares`: per gait its best skill, that
    share and whether the gait emerged, and per skill its most recognised gait."""
    gaits = {
        gait: {
            "skill": int(np.argmax(shares[:, g])),
            "share": float(shares[:, g].max()),
            "emerged": bool(shares[:, g].max() >= EMERGED_SHARE),
        }
        for g, gait in enumerate(GAITS)
    }
    skills = [
        {"gait": GAITS[int(np.argmax(row))], "share": float(row.max()), "shares": row.round(3).tolist()}
        for row in shares
    ]
    return {"gaits": gaits, "skills": skills, "all_emerged": all(entry["emerged"] for entry in gaits.values())}


def policy_from_map(model: Any, mapping: dict[str, Any]) -> CassiPolicy:
    """A :class:`CassiPolicy` for ``model`` with the map written by :func:`skill_map`."""
    return CassiPolicy(
        model, {gait: entry["skill"] for gait, entry in mapping["gaits"].items()}, len(mapping["skills"])
    )


def load_cassi_file(path: str | Path, mapping: dict[str, Any] | None = None) -> CassiPolicy:
    """A CASSI checkpoint with its skill map (given; else its manifest entry's, or ``skills.json`` beside it).

    :raises FileNotFoundError: no map is found (``dmloco ship-cassi`` writes one).
    """
    from stable_baselines3 import PPO

    from dmloco_algos.common.manifest import file_sha256, find_by_sha256, verify_if_shipped

    path = Path(path)
    verify_if_shipped(path)
    if mapping is None:
        entry = find_by_sha256(file_sha256(path), kind="dmloco-gait-expert")
        beside = path.parent / MAP_FILE
        if entry is not None and "skill_map" in entry:
            mapping = entry["skill_map"]
        elif beside.exists():
            mapping = json.loads(beside.read_text())
        else:
            raise FileNotFoundError(
                f"{path} is a CASSI policy without a skill map (no manifest entry, no {beside}); "
                f"map its skills to gaits with `dmloco ship-cassi --run-dir {path.parent}`"
            )
    return policy_from_map(PPO.load(path, device="cpu"), mapping)


CASSI_PATH_NAME: str = "cassi.zip"
"""The shipped CASSI policy's file in the package assets (the named policy ``cassi``)."""


def load_cassi(path: str | Path | None = None) -> CassiPolicy:
    """The shipped CASSI policy (``dmloco evaluate --policy cassi``), checked against the manifest."""
    from dmloco_algos.common.assets import ASSETS_DIR
    from dmloco_algos.common.manifest import require_policy_file

    path = require_policy_file(
        path if path is not None else ASSETS_DIR / CASSI_PATH_NAME, "dmloco train-cassi, then dmloco ship-cassi"
    )
    return load_cassi_file(path)
