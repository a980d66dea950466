"""Running an exported artifact: :class:`ExportedPolicy`, and the batched policy the harness drives.

``load_artifact(DIR)`` checks, in order, before it returns anything:

1. ``artifact.json``: its format and version, its own digest (an edited spec is refused), every
   listed file's sha256 (a corrupt or replaced model file is refused);
2. the model's declared inputs against the spec's layout (an artifact whose graph reads another
   history length or frame size than its spec says is refused);
3. the probes: the model's actions on the recorded histories against the eager actions stored at
   export (a model that disagrees with the policy it came from is refused);
4. with ``checkpoint=``: that checkpoint's weights must be the ones the artifact was exported
   from (an artifact of another policy, or of an older version of this one, is refused).

``dmloco evaluate --policy DIR``, ``dmloco run --policy DIR`` and ``dmloco demo --policy DIR`` load an
artifact folder through :func:`load_exported`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from dmloco_algos.deploy.artifact import ArtifactError, ArtifactSpec, read_probes, read_spec
from dmloco_algos.deploy.backends import Runner, backend
from dmloco_algos.deploy.export import max_abs_diff, weights_sha256
from dmloco_algos.diffusion.batch_policy import DiffusionBatchPolicy
from dmloco_algos.diffusion.checkpoint import ObservationLayout

__all__ = ["ExportedPolicy", "load_artifact", "load_exported"]


class ExportedPolicy:
    """An artifact's model behind the interface :class:`DiffusionBatchPolicy` drives (``layout``,
    ``eval``, deterministic ``predict_action``), plus :meth:`actions` on plain arrays.

    :param spec: the verified ``artifact.json``.
    :param runner: the backend's runner of the model.
    :param directory: the artifact folder.
    """

    def __init__(self, spec: ArtifactSpec, runner: Runner, directory: Path) -> None:
        self.spec = spec
        self.runner = runner
        self.directory = directory
        self.layout = ObservationLayout.from_dict(spec.layout)
        steps = spec.sampler.get("action_steps")  # actions played per chunk, as the source policy did
        self.metadata: dict[str, Any] = {} if steps is None else {"action_steps": int(steps)}

    def eval(self) -> ExportedPolicy:
        """No modes: returns itself (the harness calls it on diffusion policies)."""
        return self

    def actions(self, state: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Raw ``state`` (B, To, Ds), ``goal`` (B, To, Dg) -> clipped action chunks (B, Ta, Da), float32."""
        return self.runner(np.ascontiguousarray(state, np.float32), np.ascontiguousarray(goal, np.float32))

    def predict_action(
        self, obs: dict[str, Any], deterministic: bool = True, generator: torch.Generator | None = None
    ) -> dict[str, torch.Tensor]:
        """``DiffusionPolicy.predict_action`` for deterministic sampling (the only kind an artifact holds)."""
        if not deterministic:
            raise ValueError(
                "an exported policy samples deterministically (fixed noise, eta = 0); pass deterministic=True"
            )
        action = torch.from_numpy(self.actions(_array(obs["state"]), _array(obs["goal"])))
        return {"action": action, "action_pred": action}


def _array(value: Any) -> np.ndarray:
    return value.numpy() if isinstance(value, torch.Tensor) else np.asarray(value)


def load_artifact(
    directory: str | Path, threads: int = 1, checkpoint: str | Path | None = None, check_probes: bool = True
) -> ExportedPolicy:
    """Open and check an exported policy (see the module docstring); :class:`ArtifactError` when it must not run.

    :param threads: CPU threads the backend may use (ONNX Runtime intra-op threads; torch threads).
    :param checkpoint: a ``.pt`` checkpoint the artifact must have been exported from.
    :param check_probes: replay the recorded probes (on by default; a few ms to a second).
    """
    directory = Path(directory)
    spec = read_spec(directory)
    chosen = backend(spec.backend)
    chosen.check_available()
    runner = chosen.open(directory, threads)
    _check_inputs(spec, runner, directory)
    if check_probes:
        _check_probes(spec, runner, directory)
    if checkpoint is not None:
        _check_checkpoint(spec, Path(checkpoint))
    return ExportedPolicy(spec, runner, directory)


def _check_inputs(spec: ArtifactSpec, runner: Runner, directory: Path) -> None:
    declared = getattr(runner, "input_shapes", None)
    if declared is None:
        return
    for name, shape in declared().items():
        expected = spec.inputs.get(name)
        if expected is None or len(expected) != len(shape) or expected[1:] != shape[1:]:
            raise ArtifactError(
                f"{directory}: the model reads {name} of shape {shape} but artifact.json says {expected} "
                f"(layout {spec.layout}): the spec and the model do not belong together"
            )


def _check_probes(spec: ArtifactSpec, runner: Runner, directory: Path) -> None:
    probes = read_probes(directory)
    layout = spec.layout
    expected_shape = (layout["history_length"], layout["state_dim"])
    if probes["state"].shape[1:] != expected_shape:
        raise ArtifactError(
            f"{directory}: probes of shape {probes['state'].shape[1:]}, the layout says {expected_shape}"
        )
    try:
        actions = runner(probes["state"], probes["goal"])
    except Exception as error:  # a model that cannot even run on its own probes
        raise ArtifactError(f"{directory}: the model fails on its recorded probes: {error}") from error
    diff = max_abs_diff(actions, probes["action"])
    tolerance = float(spec.parity["tolerance"])
    if not diff <= tolerance:
        raise ArtifactError(
            f"{directory}: the model disagrees with the eager policy it was exported from: max |delta action| = "
            f"{diff:.3g} > {tolerance:g} on {len(actions)} recorded histories; re-export it"
        )


def _check_checkpoint(spec: ArtifactSpec, checkpoint: Path) -> None:
    from dmloco_algos.diffusion.policy import DiffusionPolicy

    actual = weights_sha256(DiffusionPolicy.load_checkpoint(checkpoint))
    expected = spec.source.get("weights_sha256")
    if actual != expected:
        raise ArtifactError(
            f"the artifact was exported from other weights (weights_sha256 {expected}) than {checkpoint} "
            f"({actual}): re-export it with `dmloco export --policy {checkpoint}`"
        )


def load_exported(path: str | Path) -> DiffusionBatchPolicy:
    """An artifact folder as a batched policy (the registry's loader for directories)."""
    return DiffusionBatchPolicy(load_artifact(path))  # type: ignore[arg-type]  (duck-typed policy)


DEFAULT_CACHE_DIR = Path("runs/deploy")
"""Where :func:`policy_for_backend` keeps the artifacts it exports on the fly."""


def policy_for_backend(name_or_path: str, backend_name: str | None, cache_dir: Path = DEFAULT_CACHE_DIR) -> Any:
    """The batched policy ``name_or_path`` run by ``backend_name`` (``dmloco run --backend``).

    ``None`` or ``eager``: the policy as the registry loads it. An artifact folder: that artifact.
    Otherwise the policy's diffusion policy is exported once into ``cache_dir/<name>-<backend>``
    (again when its weights changed) and that artifact runs, wrapped like the original (a language
    policy keeps its encoder).
    """
    from dmloco_algos.deploy.artifact import is_artifact_dir
    from dmloco_algos.deploy.export import export_policy, source_facts, unwrap_diffusion_policy
    from dmloco_algos.registry import load_policy

    if is_artifact_dir(name_or_path):
        return load_exported(name_or_path)
    original = load_policy(name_or_path)
    if backend_name in (None, "eager"):
        return original
    policy = unwrap_diffusion_policy(original, name_or_path)
    source = source_facts(name_or_path, policy)
    slug = "".join(c if c.isalnum() or c in "-_" else "_" for c in Path(name_or_path).stem)
    directory = cache_dir / f"{slug}-{backend_name}"
    if not _is_current(directory, source["weights_sha256"], backend_name):
        print(f"exporting {name_or_path} for {backend_name} into {directory} (once)")
        command = f"dmloco export --policy {name_or_path} --backend {backend_name} --out {directory}"
        export_policy(policy, directory, backend_name, source, command=command)
    exported = load_exported(directory)
    encoder = getattr(original, "encoder", None)
    if encoder is not None:
        from dmloco_algos.language.policy import LanguagePolicy

        return LanguagePolicy(exported, encoder)
    return exported


def _is_current(directory: Path, weights_sha256: str, backend_name: str) -> bool:
    try:
        spec = read_spec(directory)
    except ArtifactError:
        return False
    return spec.backend == backend_name and spec.source.get("weights_sha256") == weights_sha256
