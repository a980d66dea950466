"""``export_policy``: a diffusion policy -> a self-contained, checked artifact folder.

What is exported is one graph (:func:`~dmloco_algos.deploy.graph.export_graph`): raw
histories in, the clipped action out, the whole deterministic DDIM chain unrolled inside with
its constants baked. Exporting the denoiser alone and looping in Python was the other design;
the measurements in ``examples/bench_inference.py`` compare them.

Export refuses to write an artifact that disagrees with the eager policy: the backend's actions
on histories recorded in a real rollout (:mod:`dmloco_algos.deploy.probes`) must match eager
PyTorch's within ``tolerance`` (1e-4 in fp32). The folder is written under a temporary name and
renamed into place, so a crash never leaves a half-written artifact behind.
"""

from __future__ import annotations

import copy
import hashlib
import platform
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dmloco_algos.deploy.artifact import (
    PROBES_FILE,
    ArtifactError,
    ArtifactSpec,
    is_artifact_dir,
    sha256_of,
    write_probes,
    write_spec,
)
from dmloco_algos.deploy.backends import Backend, BackendUnavailable, backend
from dmloco_algos.deploy.graph import ddim_grid_of, export_graph, fixed_noise
from dmloco_algos.deploy.probes import eager_actions, record_histories
from dmloco_algos.diffusion.policy import DiffusionPolicy

__all__ = [
    "PARITY_TOLERANCE",
    "BackendUnavailable",
    "export_policy",
    "load_diffusion_policy",
    "max_abs_diff",
    "source_facts",
    "unwrap_diffusion_policy",
    "weights_sha256",
]

PARITY_TOLERANCE = 1e-4
"""Max |action - eager action| an fp32 artifact may show on the probes."""


def load_diffusion_policy(name_or_path: str) -> tuple[DiffusionPolicy, dict[str, Any]]:
    """A diffusion policy by registered name (``dmloco-pretrained``, ``dmloco``) or ``.pt`` checkpoint path,
    with the facts about its source that the artifact records (:func:`source_facts`)."""
    from dmloco_algos.registry import load_policy

    policy = unwrap_diffusion_policy(load_policy(name_or_path), name_or_path)
    return policy, source_facts(name_or_path, policy)


def unwrap_diffusion_policy(policy: Any, name: str) -> DiffusionPolicy:
    """The :class:`DiffusionPolicy` inside a loaded policy (batch and language wrappers keep it as ``.policy``)."""
    inner = policy
    while not isinstance(inner, DiffusionPolicy) and hasattr(inner, "policy"):
        inner = inner.policy
    if not isinstance(inner, DiffusionPolicy):
        raise ValueError(f"{name!r} is not a diffusion policy ({type(policy).__name__}); export takes one")
    return inner


def source_facts(name_or_path: str, policy: DiffusionPolicy) -> dict[str, Any]:
    """Name, checkpoint path and file sha256 (for a file) and the weights' digest of an exported policy."""
    facts: dict[str, Any] = {"policy": str(name_or_path)}
    path = Path(name_or_path)
    if path.is_file():
        facts.update(path=str(path.resolve()), file_sha256=sha256_of(path))
    facts["weights_sha256"] = weights_sha256(policy)
    return facts


def weights_sha256(policy: DiffusionPolicy) -> str:
    """Digest of a policy's network and normalizer tensors (float32, by name): the same policy, however stored."""
    digest = hashlib.sha256()
    for prefix, module in (("network.", policy.network), ("normalizer.", policy.normalizer)):
        for name, tensor in sorted(module.state_dict().items()):
            digest.update((prefix + name).encode())
            digest.update(tensor.detach().cpu().float().contiguous().numpy().tobytes())
    return digest.hexdigest()


def max_abs_diff(actions: np.ndarray, reference: np.ndarray) -> float:
    """max |actions - reference|, float64."""
    return float(np.max(np.abs(np.asarray(actions, np.float64) - np.asarray(reference, np.float64))))


def export_policy(
    policy: DiffusionPolicy,
    out: str | Path,
    backend_name: str = "onnx",
    source: dict[str, Any] | None = None,
    probe_steps: int = 96,
    seed: int = 0,
    tolerance: float = PARITY_TOLERANCE,
    command: str = "",
) -> Path:
    """Export ``policy`` with ``backend_name`` into the folder ``out``; returns ``out``.

    :param policy: a diffusion policy sampling with DDIM, eta = 0.
    :param source: what the policy is (name, path, sha256s), recorded in the spec.
    :param probe_steps: control steps of the probe rollout (one history each).
    :param seed: seed of the probe rollout.
    :param tolerance: max |action - eager action| allowed on the probes; export fails above it.
    :param command: the command line that made it (re-export hint in error messages).
    :raises BackendUnavailable: the backend cannot run here (the message says why).
    :raises ArtifactError: the exported model disagrees with the eager policy; nothing is written.
    """
    out = Path(out)
    chosen = backend(backend_name)
    chosen.check_available()
    if out.exists() and not is_artifact_dir(out) and any(out.iterdir()):
        raise ValueError(f"{out} exists and is not an exported policy: refusing to overwrite it")
    policy = copy.deepcopy(policy).cpu().eval().requires_grad_(False)
    source = {"policy": "(in memory)", **(source or {}), "weights_sha256": weights_sha256(policy)}
    chain = export_graph(policy)
    probes = record_histories(policy, probe_steps, seed)
    probes["action"] = eager_actions(policy, probes["state"], probes["goal"])
    example = (torch.as_tensor(probes["state"][:2]), torch.as_tensor(probes["goal"][:2]))
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        facts = chosen.save(policy, chain, example, staging)
        write_probes(staging, probes)
        parity = check_parity(chosen, staging, probes, tolerance)
        files = {"model": chosen.model_file, **chosen.extra_files, "probes": PROBES_FILE}
        spec = _spec(policy, chosen, files, staging, source, parity, {**facts, "command": command})
        write_spec(staging, spec)
        if out.exists():
            shutil.rmtree(out)
        staging.chmod(0o755)  # mkdtemp makes it private
        staging.rename(out)
    finally:
        if staging.exists():
            shutil.rmtree(staging)
    return out


def check_parity(chosen: Backend, directory: Path, probes: dict[str, np.ndarray], tolerance: float) -> dict:
    """Run the saved model on the probes, in one batch and row by row; :class:`ArtifactError` above ``tolerance``."""
    runner = chosen.open(directory)
    batched = max_abs_diff(runner(probes["state"], probes["goal"]), probes["action"])
    rows = max(
        max_abs_diff(runner(probes["state"][i : i + 1], probes["goal"][i : i + 1]), probes["action"][i : i + 1])
        for i in range(len(probes["state"]))
    )
    reset_rows = int(probes["reset"].sum())
    if max(batched, rows) > tolerance or not np.isfinite(max(batched, rows)):
        raise ArtifactError(
            f"the {chosen.name} export disagrees with the eager policy: max |delta action| = {max(batched, rows):.3g} "
            f"(batched {batched:.3g}, batch 1 {rows:.3g}) > {tolerance:g} on {len(probes['state'])} recorded histories"
        )
    return {
        "max_abs_diff_batched": batched,
        "max_abs_diff_batch1": rows,
        "tolerance": tolerance,
        "probes": int(len(probes["state"])),
        "reset_probes": reset_rows,
    }


def _spec(
    policy: DiffusionPolicy,
    chosen: Backend,
    files: dict[str, str],
    directory: Path,
    source: dict[str, Any],
    parity: dict[str, Any],
    facts: dict[str, Any],
) -> ArtifactSpec:
    from dmloco_gym.envs.config import ActionConfig
    from dmloco_gym.robots.aliengo import DEFAULT_POSE

    layout = policy.layout
    grid = ddim_grid_of(policy)
    normalizer = {
        key: {"center": _floats(part.center), "spread": _floats(part.spread)}
        for key, part in (
            ("state", policy.normalizer.state),
            ("goal", policy.normalizer.goal),
            ("action", policy.normalizer.action),
        )
    }
    mapping = ActionConfig()
    return ArtifactSpec(
        backend=chosen.name,
        files=files,
        layout=layout.to_dict(),
        inputs={
            "state": [None, layout.history_length, layout.state_dim],
            "goal": [None, layout.history_length, layout.goal_dim],
        },
        outputs={"action": [None, layout.action_horizon, layout.action_dim]},
        normalizer=normalizer,
        sampler={**policy.sampler.to_dict(), "action_steps": policy.metadata.get("action_steps")},
        ddim_grid={
            "timesteps": [int(t) for t in grid.timesteps],
            "alpha_prod": _floats(grid.alpha_prod),
            "alpha_prod_prev": _floats(grid.alpha_prod_prev),
            "clip_sample": grid.clip_sample,
            "eta": 0.0,
        },
        initial_noise=fixed_noise(policy)[0].tolist(),
        action={
            "low": _floats(torch.as_tensor(policy.action_space.low)),
            "high": _floats(torch.as_tensor(policy.action_space.high)),
            "joint_target": "default_pose + scale * action (radians, joints FL FR RL RR x hip thigh calf)",
            "scale": [float(s) for s in mapping.scales()],
            "default_pose": [float(q) for q in DEFAULT_POSE],
        },
        source=source,
        parity=parity,
        export={
            "precision": "fp32",
            "threads": 1,
            "torch": torch.__version__,
            "machine": f"{platform.machine()}, {platform.system()}",
            **facts,
        },
        sha256={name: sha256_of(directory / name) for name in files.values()},
    )


def _floats(tensor: torch.Tensor) -> list[float]:
    return [float(v) for v in tensor.detach().cpu().reshape(-1)]
