"""The diffusion policy as a batched policy for the evaluation harness, with open-loop action chunks."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

if TYPE_CHECKING:
    from dmloco_algos.diffusion.policy import DiffusionPolicy

__all__ = ["DiffusionBatchPolicy"]


class DiffusionBatchPolicy:
    """A :class:`~dmloco_algos.diffusion.policy.DiffusionPolicy` as a ``dmloco_gym.policies.BatchPolicy``.

    Wrap a policy in this before handing it to the evaluation harness (a bare ``DiffusionPolicy``
    is an ``nn.Module`` whose ``forward`` takes tensors, not the env's arrays).

    ``policy(obs) -> actions`` with ``obs`` a dict of (N, To, ...) histories and actions (N, Da).
    With Ta > 1 every robot plays its sampled chunk open-loop, one action per call, and samples
    a new chunk after Ta calls (or after :meth:`reset` for its row), as in the paper's
    action-horizon ablation. With ``action_steps`` n < Ta only the first n actions of each
    chunk are played before sampling again (receding horizon, as DiffuseLoco runs its 8-step
    chunks). (An env that auto-resets a robot mid-chunk, after a fall, finishes
    the old chunk first; the evaluation no longer counts a fallen robot.)

    :param policy: the diffusion policy (put in eval mode).
    :param deterministic: fixed, seeded noise (the evaluation default); else stochastic sampling.
    :param seed: seeds the generator of stochastic sampling (reproducible runs).
    :param action_steps: actions played per sampled chunk, 1 .. Ta; None: the policy's
        ``metadata["action_steps"]`` (``dmloco pretrain --action-steps``), else the whole chunk.
    """

    privileged_obs: bool = False

    def __init__(
        self, policy: DiffusionPolicy, deterministic: bool = True, seed: int = 0, action_steps: int | None = None
    ) -> None:
        self.policy = policy.eval()
        horizon = policy.layout.action_horizon
        self.action_steps: int = int(action_steps or policy.metadata.get("action_steps") or horizon)
        if not 1 <= self.action_steps <= horizon:
            raise ValueError(f"action_steps={self.action_steps} must be in [1, action_horizon={horizon}]")
        self.history_length: int = policy.layout.history_length
        self.deterministic = deterministic
        self.generator = torch.Generator().manual_seed(seed)
        self._plan: np.ndarray | None = None
        self._cursor: np.ndarray | None = None

    def __call__(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        horizon = self.policy.layout.action_horizon
        rows = len(observation["state"])
        if self._plan is None or len(self._plan) != rows:
            self._plan = np.zeros((rows, horizon, self.policy.layout.action_dim), dtype=np.float32)
            self._cursor = np.full(rows, horizon)
        stale = np.flatnonzero(self._cursor >= self.action_steps)
        if stale.size:
            history = {key: torch.as_tensor(np.asarray(observation[key])[stale]) for key in ("state", "goal")}
            with torch.inference_mode():
                chunk = self.policy.predict_action(history, self.deterministic, self.generator)["action"]
            self._plan[stale] = chunk.cpu().numpy()
            self._cursor[stale] = 0
        action = self._plan[np.arange(rows), self._cursor]
        self._cursor += 1
        return action

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Drop the remaining chunk of the rows in ``mask`` (all rows when None)."""
        if self._cursor is not None:
            self._cursor[slice(None) if mask is None else np.asarray(mask, dtype=bool)] = (
                self.policy.layout.action_horizon
            )
