"""An expert run's checkpoint: everything that exact resumption needs, written as one atomic unit.

``dmloco train-expert`` checkpoints at rollout boundaries (after a rollout was trained on, before
the next one starts). A run directory holds::

    state.json                    the commit record, written last: format_version, config,
                                  timesteps, wall_time_s and the committed checkpoint's directory
    checkpoints/<timesteps>-<id>/ one complete checkpoint, fsync'd before state.json names it:
        model.zip                 PPO.save (weights, optimizer, counters, last observation) with
                                  its dmloco.json marker
        vecnormalize.pkl          VecNormalize.save (reward statistics, gamma, clipping)
        resume.pkl                what neither saves: VecNormalize's running returns, the state
                                  of every env layer below it (simulator, episode clocks, goals,
                                  randomization, env generators, VecMonitor counters) and the
                                  torch / numpy / random generator states
    checkpoint.zip                a hard link to the committed model.zip (for ``dmloco evaluate``)

A kill at any moment leaves ``state.json`` naming a complete checkpoint (the old one until the
new one is durable), and a resumed run repeats the uninterrupted one bit for bit
(``tests/test_experts_resume.py`` kills a run with SIGKILL and checks it).

SB3's ``CheckpointCallback`` is not used: it saves from ``_on_step``, i.e. in the middle of a
rollout whose transitions are then lost, and writes the model and the statistics as separate,
non-atomic files without the env or generator states.
"""

from __future__ import annotations

import io
import json
import os
import pickle
import random
import shutil
import tempfile
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from dmloco_algos.experts.checkpoint import MARKER_NAME, marker
from dmloco_algos.experts.config import ExpertConfig

RUN_FORMAT_VERSION: int = 2
"""Version of the run-directory layout (1: ``checkpoint.zip`` + ``vecnormalize.json``, saved mid-rollout)."""
STATE = "state.json"
CHECKPOINTS = "checkpoints"
MODEL = "model.zip"
VECNORMALIZE = "vecnormalize.pkl"
RESUME = "resume.pkl"
LATEST_MODEL = "checkpoint.zip"
RESUMABLE_CHANGES: frozenset[str] = frozenset({"timesteps", "checkpoint_every"})
"""Config fields a resumed run may change: the total budget and the checkpoint cadence (neither
alters the optimisation). Any other change is refused rather than recorded and ignored."""


# ---------------------------------------------------------------------- generator states


def capture_rng() -> dict[str, Any]:
    """The global torch, numpy and ``random`` generator states (SB3 samples actions from torch's,
    shuffles minibatches with numpy's, and reseeds all three when it loads a model)."""
    import torch

    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "random": random.getstate()}


def restore_rng(state: dict[str, Any]) -> None:
    """Set the generators captured by :func:`capture_rng`."""
    import torch

    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["random"])


# ---------------------------------------------------------------------- env-stack state


def env_layers(venv: Any) -> list[Any]:
    """The env stack from ``venv`` down to the simulator: SB3 wrappers (``.venv``), the SB3 adapter
    and Gymnasium wrappers (``.env``), the native vector env last."""
    layers, layer = [], venv
    while layer is not None:
        layers.append(layer)
        attributes = vars(layer)
        layer = attributes.get("venv", attributes.get("env"))
    return layers


def _layer_state(layer: Any, inner: Any) -> dict[str, Any]:
    """A layer's attributes, less its link to the next layer (and SB3's class-attribute cache)."""
    return {key: value for key, value in vars(layer).items() if value is not inner and key != "class_attributes"}


class _Pickler(pickle.Pickler):
    """Pickles MuJoCo's rollout thread pools (not picklable; they hold no state) by reference."""

    def __init__(self, file: Any) -> None:
        super().__init__(file, protocol=pickle.HIGHEST_PROTOCOL)
        self.pools: list[Any] = []

    def persistent_id(self, obj: Any) -> str | None:
        from mujoco import rollout

        if isinstance(obj, rollout.Rollout):
            self.pools.append(obj)
            return f"rollout-pool-{len(self.pools) - 1}"
        return None


class _Unpickler(pickle.Unpickler):
    """Resolves the pools :class:`_Pickler` referenced to the live env's pools."""

    def __init__(self, file: Any, pools: list[Any]) -> None:
        super().__init__(file)
        self.pools = pools

    def persistent_load(self, pid: str) -> Any:
        return self.pools[int(pid.rsplit("-", 1)[1])]


def _stack_state(layers: list[Any]) -> list[tuple[str, dict[str, Any]]]:
    inner = [*layers[1:], None]
    return [(type(layer).__qualname__, _layer_state(layer, below)) for layer, below in zip(layers, inner)]


def capture_env(venv: Any) -> bytes:
    """The state of every layer below ``venv`` (a ``VecNormalize``; its own state goes through
    ``VecNormalize.save``), pickled."""
    buffer = io.BytesIO()
    _Pickler(buffer).dump(_stack_state(env_layers(venv)[1:]))
    return buffer.getvalue()


def restore_env(venv: Any, blob: bytes) -> None:
    """Put the state captured by :func:`capture_env` into ``venv``'s layers (built the same way).

    :raises ValueError: the stack has other layers than the one captured.
    """
    layers = env_layers(venv)[1:]
    live = _Pickler(io.BytesIO())
    live.dump(_stack_state(layers))  # collects the live pools in the order capture_env met them
    saved = _Unpickler(io.BytesIO(blob), live.pools).load()
    names, want = [name for name, _ in saved], [type(layer).__qualname__ for layer in layers]
    if names != want:
        raise ValueError(f"the checkpoint's env stack is {names}, this run builds {want}")
    for layer, (_, state) in zip(layers, saved):
        vars(layer).update(state)


# ---------------------------------------------------------------------- durable writes


def _fsync(path: Path) -> None:
    """Flush a file's (or a directory's entries') data to disk."""
    descriptor = os.open(path, os.O_RDONLY)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)


def _write_durable_json(path: Path, data: Any) -> None:
    """Write JSON to a temporary file, fsync it, rename it over ``path`` and fsync the directory."""
    handle, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(handle, "w") as file:
            file.write(json.dumps(data, indent=2) + "\n")
            file.flush()
            os.fsync(file.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    _fsync(path.parent)


def _write_model(model: Any, path: Path, config: ExpertConfig) -> None:
    import zipfile

    model.save(path)
    with zipfile.ZipFile(path, "a") as archive:
        archive.writestr(MARKER_NAME, json.dumps(marker(config), indent=2))


# ---------------------------------------------------------------------- checkpoints


def read_state(run_dir: Path) -> dict[str, Any]:
    """``run_dir/state.json`` of a run in the current layout.

    :raises FileNotFoundError: there is none.
    :raises ValueError: it was written by an older ``dmloco train-expert`` (refused for resuming:
        that layout lacks the env and generator states, and its checkpoint was taken mid-rollout).
    """
    path = Path(run_dir) / STATE
    if not path.exists():
        raise FileNotFoundError(f"--resume: no checkpoint at {path}; start without --resume")
    state = json.loads(path.read_text())
    if state.get("format_version") != RUN_FORMAT_VERSION:
        raise ValueError(
            f"--resume: {run_dir} was written by an older dmloco train-expert (run format "
            f"{state.get('format_version', 1)}, this code resumes format {RUN_FORMAT_VERSION}): its checkpoint was "
            "taken mid-rollout without the env and generator states, so it cannot be continued exactly. Start a new "
            "run directory; its checkpoint.zip still evaluates and ships"
        )
    return state


def save_run_checkpoint(
    model: Any,
    venv: Any,
    config: ExpertConfig,
    run_dir: Path,
    wall_time_s: float,
    started_from: dict[str, Any] | None = None,
) -> Path:
    """Write a checkpoint of the run at ``model.num_timesteps`` and commit it; returns its directory.

    Order: a new directory ``checkpoints/<timesteps>-<random>`` with the three files, each
    fsync'd; ``state.json`` naming it (the commit); the ``checkpoint.zip`` link; every other
    checkpoint directory removed (older ones, and any a kill left uncommitted). Call it at a
    rollout boundary.

    :param started_from: recorded in ``state.json`` when the run continued a shipped expert.
    """
    run_dir = Path(run_dir)
    root = run_dir / CHECKPOINTS
    root.mkdir(parents=True, exist_ok=True)
    target = Path(tempfile.mkdtemp(dir=root, prefix=f"{int(model.num_timesteps):012d}-"))
    _write_model(model, target / MODEL, config)
    venv.save(str(target / VECNORMALIZE))
    resume = {"env": capture_env(venv), "vecnormalize_returns": venv.returns, "rng": capture_rng()}
    (target / RESUME).write_bytes(pickle.dumps(resume, protocol=pickle.HIGHEST_PROTOCOL))
    for part in (MODEL, VECNORMALIZE, RESUME):
        _fsync(target / part)
    _fsync(target)
    _fsync(root)
    state = {
        "format_version": RUN_FORMAT_VERSION,
        "config": asdict(config),
        "timesteps": int(model.num_timesteps),
        "wall_time_s": wall_time_s,
        "checkpoint": f"{CHECKPOINTS}/{target.name}",
    }
    if started_from:
        state["started_from"] = started_from
    _write_durable_json(run_dir / STATE, state)
    _link_latest(target / MODEL, run_dir / LATEST_MODEL)
    for other in root.iterdir():
        if other.name != target.name:
            shutil.rmtree(other, ignore_errors=True)
    return target


def _link_latest(source: Path, link: Path) -> None:
    """Point ``link`` at ``source`` atomically (a hard link; a copy where links are not possible)."""
    tmp = link.with_name(f".{link.name}.{os.getpid()}.tmp")
    if tmp.exists():
        tmp.unlink()
    try:
        os.link(source, tmp)
    except OSError:
        shutil.copyfile(source, tmp)
    os.replace(tmp, link)


def checkpoint_dir(run_dir: Path, state: dict[str, Any]) -> Path:
    """The committed checkpoint directory named by ``state`` (checked complete)."""
    path = Path(run_dir) / state["checkpoint"]
    missing = [part for part in (MODEL, VECNORMALIZE, RESUME) if not (path / part).exists()]
    if missing:
        raise ValueError(f"--resume: the checkpoint {path} that {Path(run_dir) / STATE} names lacks {missing}")
    return path


def check_resumable(saved: dict[str, Any], config: ExpertConfig, source: str) -> None:
    """Refuse a resumed run whose config differs from the saved one outside :data:`RESUMABLE_CHANGES`.

    :param saved: the run's saved config (a dict, as in ``state.json`` or a manifest entry).
    :param source: what ``saved`` comes from, for the message.
    :raises ValueError: naming each changed field, its flag and both values.
    """
    kind = type(config)  # ExpertConfig, or a subclass with fields of its own (CassiConfig)
    known = {key: value for key, value in saved.items() if key in kind.__dataclass_fields__}
    before, now = asdict(kind(**known)), asdict(config)
    changed = [name for name in now if name not in RESUMABLE_CHANGES and before[name] != now[name]]
    if changed:
        listed = ", ".join(
            f"{name}={now[name]!r} (--{name.replace('_', '-')}; run: {before[name]!r})" for name in changed
        )
        raise ValueError(
            f"--resume: {source} was trained with other settings: {listed}. A resumed run keeps its settings (only "
            f"{', '.join(sorted(RESUMABLE_CHANGES))} may change); resume with the run's values or start a new run directory"
        )


def load_resume_state(path: Path) -> dict[str, Any]:
    """The ``resume.pkl`` of a checkpoint directory."""
    return pickle.loads((path / RESUME).read_bytes())
