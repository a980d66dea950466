"""``import dmloco_gym`` only gives environment variables defaults: a value the user set survives."""

import os
import subprocess
import sys

import pytest

SCRIPT = "import os, dmloco_gym; print(os.environ.get('MUJOCO_GL')); print(os.environ.get('MINARI_DATASETS_PATH'))"


def _import_with(env: dict[str, str]) -> list[str]:
    result = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env, timeout=120)
    assert result.returncode == 0, result.stderr
    return result.stdout.splitlines()[-2:]


@pytest.mark.parametrize("display", [None, ":0"], ids=["headless", "display"])
def test_preset_values_survive_the_import(tmp_path, display):
    env = {**os.environ, "MUJOCO_GL": "osmesa", "MINARI_DATASETS_PATH": str(tmp_path)}
    env.pop("DISPLAY", None)
    if display:
        env["DISPLAY"] = display
    assert _import_with(env) == ["osmesa", str(tmp_path)]


def test_defaults_are_set_when_absent():
    import dmloco_gym

    env = {
        key: value for key, value in os.environ.items() if key not in ("MUJOCO_GL", "MINARI_DATASETS_PATH", "DISPLAY")
    }
    mujoco_gl, datasets = _import_with(env)
    assert mujoco_gl == "egl"
    assert datasets == (str(dmloco_gym.DATASETS_DIR) if dmloco_gym.DATASETS_DIR.is_dir() else "None")
