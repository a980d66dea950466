"""Shared pieces of the data-stage tests."""

from dataclasses import dataclass


@dataclass
class IdleDriver:
    """A driver policy that is only declared, never run (for specs and flag mapping)."""

    privileged_obs: bool = False
    history_length: int = 0

    def __call__(self, observation):
        raise AssertionError("an idle driver is not run")

    def reset(self, mask=None):
        pass
