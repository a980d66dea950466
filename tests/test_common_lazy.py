"""Stage packages import their names on first use: the ``dmloco`` parser imports neither torch nor the simulator."""

import subprocess
import sys

import pytest


def test_building_the_cli_parser_stays_light():
    code = (
        "import sys; from dmloco_algos.cli import build_parser; import dmloco_algos.experts as e; "
        "build_parser(); e.ExpertConfig; "
        "print([m for m in ('torch', 'mujoco', 'stable_baselines3', 'dmloco_gym.envs.core') if m in sys.modules])"
    )
    assert (
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "[]"
    )


def test_lazy_exports_resolve_and_refuse_unknown_names():
    import dmloco_algos.experts as experts

    assert experts.ExpertConfig().gait == "trot" and "train_expert" in dir(experts)
    with pytest.raises(AttributeError, match="has no attribute 'nope'"):
        getattr(experts, "nope")  # noqa: B009
