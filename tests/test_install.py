"""A non-editable install works from another directory: package data (assets, manifest) and the ``dmloco`` script.

Slow (a venv and a wheel build, about a minute): ``python -m pytest -q -m slow tests/test_install.py``.
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
COMMANDS = (
    ["demo", "--seconds", "1"],
    ["evaluate", "--policy", "dmloco-pretrained", "--episodes", "1", "--gait", "trot"],
    ["evaluate", "--policy", "expert-trot", "--episodes", "1", "--gait", "trot"],
    ["run", "--instruction", "trot forward", "--seconds", "1"],
)


def _copy_checkout(target: Path) -> Path:
    """The checkout's tracked and unignored files (no build/ or egg-info left over from earlier builds)."""
    listed = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split("\n")
    for name in filter(None, listed):
        if (ROOT / name).is_file():
            (target / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, target / name)
    return target


@pytest.mark.slow
def test_non_editable_install_runs_from_another_directory(tmp_path):
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("needs the git checkout")
    source = _copy_checkout(tmp_path / "src")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv), "--system-site-packages"], check=True)
    python, dmloco = venv / "bin" / "python", venv / "bin" / "dmloco"
    subprocess.run([str(python), "-m", "pip", "install", "-q", "--no-deps", str(source)], check=True, cwd=tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": ""}
    where = subprocess.run(
        [str(python), "-c", "import dmloco_algos; print(dmloco_algos.__file__)"],
        cwd=elsewhere, env=env, capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    assert str(venv) in where, f"the checkout, not the install, was imported: {where}"
    for command in COMMANDS:
        done = subprocess.run([str(dmloco), *command], cwd=elsewhere, env=env, capture_output=True, text=True)
        assert done.returncode == 0, f"dmloco {' '.join(command)}:\n{done.stderr[-2000:]}"
