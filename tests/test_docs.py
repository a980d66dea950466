"""The README's tables list what the code defines (they are hand-written: this keeps them honest)."""

from pathlib import Path

import pytest

import dmloco_gym
from dmloco_gym.randomization import DomainRandomization
from dmloco_gym.rewards import DEFAULT_REWARD_SCALES, GAIT_REWARD_SCALES, REWARD_TERMS

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()


def _row(name: str) -> str:
    rows = [line for line in README.splitlines() if line.startswith(f"| `{name}` |")]
    assert rows, f"README has no table row for {name}"
    return rows[0]


@pytest.mark.parametrize("env_id", sorted(dmloco_gym.ENV_IDS))
def test_every_env_id_is_documented(env_id):
    _row(env_id)


def _number(cell: str) -> float:
    return float(cell.replace("−", "-"))


@pytest.mark.parametrize("term", sorted(REWARD_TERMS))
def test_reward_table_matches_scales(term):
    cells = [cell.strip() for cell in _row(term).split("|")[1:-1]]
    tracking, gait = cells[2], cells[3]
    assert (_number(tracking) if tracking else 0.0) == DEFAULT_REWARD_SCALES.get(term, 0.0)
    assert (_number(gait) if gait else 0.0) == GAIT_REWARD_SCALES.get(term, 0.0)


@pytest.mark.parametrize("name", sorted(DomainRandomization().as_dict()))
def test_randomization_table_lists_every_range(name):
    low, high = DomainRandomization().as_dict()[name]
    row = _row(name)
    if low == high:
        assert "off by default" in row
    else:
        assert f"{low:g}".replace("-", "−") in row and f"{high:g}" in row
