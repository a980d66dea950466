"""Per-episode domain randomization: ranges, sampling and application to an MjModel."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from numbers import Real

import mujoco
import numpy as np

from dmloco_gym.robots import aliengo

Range = tuple[float, float]


@dataclass(frozen=True)
class DomainRandomization:
    """Ranges sampled uniformly once per episode (set a range to ``(x, x)`` to fix it).

    :param kp_factor: multiplier of the PD stiffness ``Kp``.
    :param kd_factor: multiplier of the PD damping ``Kd``.
    :param motor_strength: multiplier of the whole PD torque and of the torque limits.
    :param added_mass: mass added to the trunk, kg.
    :param com_offset: shift of the trunk's centre of mass along x, y and z, metres.
    :param friction: sliding friction coefficient of the ground.
    :param action_delay: actuation lag, seconds (rounded to whole 5 ms physics steps, at most
        ``MAX_DELAY_STEPS`` of them).
    :param obs_noise: scale of uniform observation noise (0 disables; 1 = legged_gym levels).
    :param obs_delay: observation lag in control steps (whole numbers, at most
        ``MAX_OBS_DELAY_STEPS``).

    Every range is two finite numbers ``low <= high``. Physical ranges cannot go below zero:
    the gain and strength factors, ``friction``, ``action_delay``, ``obs_noise`` and
    ``obs_delay`` (``added_mass`` and ``com_offset`` may be negative; the trunk's total mass
    after ``added_mass`` is checked against the model by :func:`check_against_model`).
    """

    kp_factor: Range = (0.9, 1.1)
    kd_factor: Range = (0.8, 1.3)
    motor_strength: Range = (0.9, 1.1)
    added_mass: Range = (-1.0, 3.0)
    com_offset: Range = (-0.05, 0.05)
    friction: Range = (0.5, 1.25)
    action_delay: Range = (0.0, 0.0)
    obs_noise: Range = (0.0, 0.0)
    obs_delay: Range = (0.0, 0.0)

    def __post_init__(self) -> None:
        for field in fields(self):
            low, high = _checked_range(field.name, getattr(self, field.name))
            if field.name in NON_NEGATIVE and low < 0:
                raise ValueError(f"randomization range {field.name}=({low}, {high}) must not go below 0")
        if self.action_delay[1] > MAX_DELAY_STEPS * aliengo.SIM_DT + 1e-9:
            raise ValueError(
                f"action_delay up to {self.action_delay[1]} s exceeds the supported "
                f"{MAX_DELAY_STEPS * aliengo.SIM_DT} s"
            )
        if self.obs_delay[1] > MAX_OBS_DELAY_STEPS:
            raise ValueError(
                f"obs_delay up to {self.obs_delay[1]} control steps exceeds the supported {MAX_OBS_DELAY_STEPS}"
            )

    @classmethod
    def nominal(cls) -> DomainRandomization:
        """No randomization: every factor 1, nothing added, friction 1."""
        return cls(
            kp_factor=(1.0, 1.0),
            kd_factor=(1.0, 1.0),
            motor_strength=(1.0, 1.0),
            added_mass=(0.0, 0.0),
            com_offset=(0.0, 0.0),
            friction=(1.0, 1.0),
        )

    def sample(self, rng: np.random.Generator) -> dict[str, np.ndarray | float]:
        """Draw one episode's values; ``com_offset`` is a 3-vector, the rest are scalars."""
        values: dict[str, np.ndarray | float] = {}
        for field in fields(self):
            low, high = getattr(self, field.name)
            size = 3 if field.name == "com_offset" else None
            values[field.name] = rng.uniform(low, high, size=size)
        values["obs_delay"] = float(np.round(values["obs_delay"]))
        return values

    def widened(self, scale: float) -> DomainRandomization:
        """These ranges with each half-width times ``scale`` about its midpoint (ranges that must not go
        below zero are cut at zero; a fixed range stays fixed)."""
        if not (np.isfinite(scale) and scale > 0):
            raise ValueError(f"randomization scale={scale} must be a positive, finite number")
        ranges = {}
        for field in fields(self):
            low, high = getattr(self, field.name)
            middle, half = (low + high) / 2, (high - low) / 2 * scale
            floor = 0.0 if field.name in NON_NEGATIVE else -np.inf
            ranges[field.name] = (float(max(floor, middle - half)), float(middle + half))
        return DomainRandomization(**ranges)

    def as_dict(self) -> dict[str, Range]:
        """The ranges as a plain dict (for dataset metadata and docs)."""
        return asdict(self)


MAX_DELAY_STEPS: int = 8
"""Largest actuation lag in physics steps (40 ms)."""
MAX_OBS_DELAY_STEPS: int = 50
"""Largest observation lag in control steps (1 s at 50 Hz); each robot keeps this many past frames at most."""
NON_NEGATIVE: frozenset[str] = frozenset(
    {"kp_factor", "kd_factor", "motor_strength", "friction", "action_delay", "obs_noise", "obs_delay"}
)
"""The ranges of :class:`DomainRandomization` that must not go below zero."""


def _checked_range(name: str, value: object) -> Range:
    """``value`` as a ``(low, high)`` pair of finite numbers with ``low <= high``, else ``ValueError`` naming ``name``."""
    pair = tuple(value) if isinstance(value, (tuple, list)) else None
    if pair is None or len(pair) != 2 or not all(isinstance(v, Real) and not isinstance(v, bool) for v in pair):
        raise ValueError(f"randomization range {name}={value!r} must be a (low, high) pair of numbers")
    low, high = pair
    if not (np.isfinite(low) and np.isfinite(high) and low <= high):
        raise ValueError(f"randomization range {name}=({low}, {high}) is not a valid range")
    return float(low), float(high)


def check_against_model(ranges: DomainRandomization, nominal: mujoco.MjModel) -> None:
    """Refuse ranges that would make ``nominal`` non-physical: a trunk whose mass after
    ``added_mass`` is not positive. Raises ``ValueError`` naming the field."""
    base_mass = float(nominal.body_mass[nominal.body(aliengo.BASE_BODY).id])
    low = ranges.added_mass[0]
    if base_mass + low <= 0:
        raise ValueError(
            f"randomization range added_mass={ranges.added_mass} would give the {base_mass:.3f} kg trunk "
            f"a mass of {base_mass + low:.3f} kg; the low end must be above {-base_mass:.3f} kg"
        )


def apply_to_model(model: mujoco.MjModel, nominal: mujoco.MjModel, values: dict, kp: float, kd: float) -> None:
    """Write sampled physical values into ``model`` (a per-robot copy of ``nominal``).

    The PD law of each position actuator is ``tau = s (kp' (q* - q) - kd' qdot)`` clipped to
    ``s * limit``, with ``kp' = kp * kp_factor``, ``kd' = kd * kd_factor`` and ``s`` the motor
    strength.
    """
    strength = values["motor_strength"]
    kp_eff = kp * values["kp_factor"] * strength
    kd_eff = kd * values["kd_factor"] * strength
    model.actuator_gainprm[:, 0] = kp_eff
    model.actuator_biasprm[:, 1] = -kp_eff
    model.actuator_biasprm[:, 2] = -kd_eff
    model.actuator_forcerange[:] = nominal.actuator_forcerange * strength
    base = model.body(aliengo.BASE_BODY).id
    model.body_mass[base] = nominal.body_mass[base] + values["added_mass"]
    model.body_ipos[base] = nominal.body_ipos[base] + values["com_offset"]
    # MuJoCo takes the larger friction of the two geoms in contact: set ground and robot alike.
    model.geom_friction[:, 0] = values["friction"]
