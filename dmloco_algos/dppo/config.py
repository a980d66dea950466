"""The configuration of a DPPO finetuning run (no torch import: the ``dmloco`` parser reads it)."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

RESUMABLE_CHANGES: tuple[str, ...] = ("timesteps", "checkpoint_every", "eval_every", "eval_episodes", "train_threads")
"""Fields a resumed run may change; any other difference is refused (the run would not continue exactly).

``train_threads`` changes only the order of floating-point sums in the update (a run resumed with the
same thread count continues bit for bit; with another, it agrees to rounding)."""

MAX_TRANSITION_SPEED: float = 1.0
"""The fastest forward speed of the transition protocol, m/s (the top of the training speeds)."""


@dataclass(frozen=True)
class FinetuneConfig:
    """A DPPO finetuning run (defaults: the shipped run; the README says why each differs from the paper).

    :param policy: the pretrained policy: a name (``dmloco-pretrained``) or a ``.pt`` path.
    :param timesteps: env steps in total (the shipped run: 2.72 M).
    :param num_envs: robots simulated together.
    :param n_steps: env steps per robot per iteration, also the episode length (250: 5 s).
    :param batch_size: (env step, denoising step) pairs per minibatch.
    :param n_epochs: update epochs per iteration.
    :param pair_fraction: share of the pairs used in each epoch.
    :param learning_rate: actor step size (the paper: 1e-5).
    :param critic_learning_rate: critic step size (1e-3).
    :param gamma: discount over env steps (the paper: 0.9; 0.99 here: a fall 1 s ahead still counts).
    :param gae_lambda: GAE lambda (0.95).
    :param gamma_denoising: advantage discount over denoising steps (0.9).
    :param clip_base: clip range at the first finetuned denoising step.
    :param clip_final: clip range at the last one.
    :param target_kl: KL early stop per iteration (``None``: off).
    :param n_critic_warmup_itr: iterations that train only the critic (5; with 1 the first actor update
        met an untrained critic).
    :param min_sampling_std: floor of the sampling std (the paper: 0.04).
    :param min_logprob_std: floor of the log-prob std (0.1).
    :param ft_denoising_steps: finetuned last DDIM steps (5: all).
    :param velocity_share: share of omnidirectional velocity-protocol episodes.
    :param velocity_horizon: the velocity episodes' own length, seconds (truncated there, the value
        bootstrapped): more starts from standing in the same samples, where the velocity protocol's
        falls are. ``None``: ``n_steps`` long, as the transition episodes.
    :param instruction_share: share of the velocity episodes whose goal is a random instruction's of the
        language corpus' training split (:func:`~dmloco_gym.language.load_corpus`; commands at the ranges'
        edges, on one axis, as people give them), the rest the protocol's uniform goals (0: all uniform).
    :param speed_range: forward speeds of the transition episodes, m/s (the protocol's range).
    :param gait_keeping: the one gait-keeping term: this scale (a penalty, so <= 0) on both
        contact-schedule terms (foot force in swing, foot speed in stance) added to the tracking
        reward (0: the paper's simple reward).
    :param curriculum: draw the transition episodes' pair and speed bin from a failure curriculum
        (:class:`~dmloco_algos.dppo.curriculum.FailureCurriculum`: weights follow each cell's fall
        rate in the training rollouts) instead of uniformly.
    :param curriculum_floor: the curriculum's smallest cell weight.
    :param curriculum_decay: the curriculum's forgetting factor per iteration.
    :param curriculum_speed_bins: equal bins of ``speed_range`` per gait pair in the curriculum's
        cells (3: a cell is a third of the range; more bins single out the fastest speeds).
    :param curriculum_lateral_bins: with ``curriculum``, also draw the velocity episodes' gait and
        lateral command from a failure curriculum over every gait times this many equal bins of the
        lateral range (0: velocity episodes uniform, as in the protocol).
    :param first_switch: window of the first gait switch, seconds after reset.
    :param second_switch_share: share of transition episodes with a second switch.
    :param second_gap: window of the time from the first switch to the second, seconds.
    :param randomize: domain randomization (on: the env's training ranges).
    :param randomization_scale: with ``randomize``, each range's half-width times this about its
        midpoint (:meth:`~dmloco_gym.randomization.DomainRandomization.widened`; 1: the env's ranges).
    :param train_threads: PyTorch threads of the update.
    :param checkpoint_every: iterations between checkpoints.
    :param eval_every: iterations between transition evaluations at 1.0 m/s (0: none).
    :param eval_episodes: episodes per pair of those evaluations.
    :param eval_seed: their seed (not a reported evaluation seed).
    :param seed: the run's seed (not a reported evaluation seed).
    """

    policy: str = "dmloco-pretrained"
    timesteps: int = 2_720_000
    num_envs: int = 64
    n_steps: int = 250
    batch_size: int = 2048
    n_epochs: int = 2
    pair_fraction: float = 0.5
    learning_rate: float = 1e-5
    critic_learning_rate: float = 1e-3
    gamma: float = 0.99
    gae_lambda: float = 0.95
    gamma_denoising: float = 0.9
    clip_base: float = 1e-3
    clip_final: float = 1e-2
    target_kl: float | None = 1.0
    n_critic_warmup_itr: int = 5
    min_sampling_std: float = 0.04
    min_logprob_std: float = 0.1
    ft_denoising_steps: int = 5
    velocity_share: float = 0.2
    velocity_horizon: float | None = None
    instruction_share: float = 0.0
    speed_range: tuple[float, float] = (0.1, 1.0)
    gait_keeping: float = 0.0
    curriculum: bool = False
    curriculum_floor: float = 0.05
    curriculum_decay: float = 0.8
    curriculum_speed_bins: int = 3
    curriculum_lateral_bins: int = 0
    first_switch: tuple[float, float] = (2.0, 3.0)
    second_switch_share: float = 0.5
    second_gap: tuple[float, float] = (1.0, 2.0)
    randomize: bool = True
    randomization_scale: float = 1.0
    train_threads: int = 2
    checkpoint_every: int = 5
    eval_every: int = 10
    eval_episodes: int = 4
    eval_seed: int = 4242
    seed: int = 100

    def __post_init__(self) -> None:
        object.__setattr__(self, "first_switch", tuple(float(x) for x in self.first_switch))
        object.__setattr__(self, "second_gap", tuple(float(x) for x in self.second_gap))
        object.__setattr__(self, "speed_range", tuple(float(x) for x in self.speed_range))
        low, high = self.speed_range
        if not 0.0 <= low <= high <= MAX_TRANSITION_SPEED:
            raise ValueError(
                f"speed_range={self.speed_range} must satisfy 0 <= low <= high <= {MAX_TRANSITION_SPEED} m/s"
            )
        if not self.randomization_scale > 0.0:
            raise ValueError(f"randomization_scale={self.randomization_scale} must be positive")
        if not 0.0 <= self.instruction_share <= 1.0:
            raise ValueError(f"instruction_share={self.instruction_share} must be in [0, 1]")
        if self.velocity_horizon is not None and not 0.0 < self.velocity_horizon < float("inf"):
            raise ValueError(f"velocity_horizon={self.velocity_horizon} must be a positive number of seconds or None")
        if not self.gait_keeping <= 0.0:
            raise ValueError(f"gait_keeping={self.gait_keeping} must be <= 0 (it scales a penalty)")
        for name in (
            "timesteps",
            "num_envs",
            "n_steps",
            "batch_size",
            "n_epochs",
            "checkpoint_every",
            "curriculum_speed_bins",
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}={getattr(self, name)} must be at least 1")
        for name in ("seed", "eval_seed", "curriculum_lateral_bins"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name}={getattr(self, name)} must be a non-negative integer")
        if self.eval_every < 0 or self.eval_episodes < 1:
            raise ValueError(f"eval_every={self.eval_every} must be >= 0 and eval_episodes={self.eval_episodes} >= 1")

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> FinetuneConfig:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown finetune config field(s) {unknown}")
        return cls(**data)
