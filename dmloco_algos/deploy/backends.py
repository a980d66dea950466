"""Backends: how the exported graph (:func:`~dmloco_algos.deploy.graph.export_graph`) is saved, and run again.

Each backend writes the model file(s) of an artifact (:meth:`Backend.save`) and opens them as a
:class:`Runner`, a function of raw ``state`` (B, To, Ds) and ``goal`` (B, To, Dg) float32 arrays
returning actions (B, Ta, Da):

* ``onnx``: ``torch.onnx.export`` (opset 17, one self-contained file, batch axis dynamic), run by ONNX Runtime on the CPU with its intra-op threads pinned
  (``threads``, default 1), sequential execution, all graph optimizations;
* ``inductor``: ``torch.export`` + AOTInductor (``aoti_compile_and_package``, freezing on): a
  compiled ``.pt2`` package, run with ``torch.set_num_threads(threads)``;
* ``tensorrt``: the ONNX graph built into a TensorRT engine (fp32, or fp16 where asked) and run on
  the CUDA GPU; without a CUDA GPU or the ``tensorrt`` package :meth:`Backend.unavailable` says why
  and :func:`~dmloco_algos.deploy.export.export_policy` raises :class:`BackendUnavailable`;
* ``eager``: the policy's versioned checkpoint, run by eager PyTorch (the reference).
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from dmloco_algos.deploy.graph import DeterministicChain, FlatChain
from dmloco_algos.diffusion.network import ConditionalUnet1D
from dmloco_algos.diffusion.policy import DiffusionPolicy

__all__ = ["BACKENDS", "Backend", "BackendUnavailable", "Runner", "backend"]

Runner = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""``runner(state, goal) -> action``: raw float32 histories (B, To, Ds), (B, To, Dg) -> (B, Ta, Da)."""

Example = tuple[torch.Tensor, torch.Tensor]
"""One (state, goal) input of the graph, the shapes export traces with."""

ONNX_OPSET = 17
"""LayerNormalization is native from opset 17 (Mish is exported as Softplus, Tanh, Mul, as ONNX Runtime runs it anyway)."""


class BackendUnavailable(ValueError):
    """The backend cannot run on this machine (no CUDA GPU, a package missing); the message says which.

    A ValueError, so that `dmloco` reports it in one line (`dmloco: error: ...`)."""


class Backend:
    """One way to save and run an exported policy (subclasses fill in the three methods)."""

    name: str = ""
    model_file: str = ""
    extra_files: dict[str, str] = {}  # noqa: RUF012  (role -> file name, read-only)

    def unavailable(self) -> str | None:
        """Why this backend cannot run here, or None when it can."""
        return None

    def save(self, policy: DiffusionPolicy, chain: nn.Module, example: Example, directory: Path) -> dict:
        """Write ``policy``'s model file(s) into ``directory`` (``chain``: its graph
        (:func:`~dmloco_algos.deploy.graph.export_graph`), ``example``: one input);
        returns extra facts for the spec's ``export`` field."""
        raise NotImplementedError

    def open(self, directory: Path, threads: int = 1) -> Runner:
        """A runner of the model saved in ``directory``."""
        raise NotImplementedError

    def check_available(self) -> None:
        """Raise :class:`BackendUnavailable` with the reason when :meth:`unavailable` gives one."""
        reason = self.unavailable()
        if reason is not None:
            raise BackendUnavailable(f"backend {self.name!r} skipped: {reason}")


def _missing(module: str) -> bool:
    return importlib.util.find_spec(module) is None


def _batch_dims() -> dict[str, dict[int, Any]]:
    batch = torch.export.Dim("batch", min=1, max=4096)
    return {"state": {0: batch}, "goal": {0: batch}}


class OnnxBackend(Backend):
    """ONNX Runtime on the CPU."""

    name = "onnx"
    model_file = "policy.onnx"

    def unavailable(self) -> str | None:
        for module in ("onnx", "onnxruntime"):  # (action chunks also need onnxscript: see write_onnx)
            if _missing(module):
                return f"the {module} package is not installed (pip install {module})"
        return None

    def save(self, policy: DiffusionPolicy, chain: nn.Module, example: Example, directory: Path) -> dict:
        write_onnx(chain, example, directory / self.model_file)
        import onnx

        return {"onnx_opset": ONNX_OPSET, "onnx": onnx.__version__}

    def open(self, directory: Path, threads: int = 1) -> Runner:
        return OnnxRunner(directory / self.model_file, threads)


def write_onnx(chain: nn.Module, example: Example, path: Path) -> Path:
    """Export ``chain`` to one self-contained ONNX file (weights inside, batch axis dynamic).

    The TorchScript-based exporter where it works: on :class:`~dmloco_algos.deploy.graph.FlatChain`
    it gives the leanest graph measured (fewer nodes than the torch.export-based exporter's, which
    also took ~80 s instead of ~5 s on this project's loaded 2-core machine), and on the 1-D UNet's
    own code at Ta = 1, after which each GroupNorm's affine is folded into its LayerNormalization
    (:mod:`dmloco_algos.deploy.onnx_passes`: two nodes fewer per GroupNorm). Everything else
    (action chunks, Ta > 1, run real convolutions on trimmed kernels that the TorchScript exporter
    cannot type; other denoisers) takes the torch.export-based one.
    """
    import warnings

    batch = {0: "batch"}
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if not _torchscript_exports(chain):
            if _missing("onnxscript"):
                raise BackendUnavailable(
                    "exporting action chunks (Ta > 1) to ONNX needs onnxscript (pip install onnxscript)"
                )
            program = torch.onnx.export(
                chain,
                example,
                input_names=["state", "goal"],
                output_names=["action"],
                opset_version=18,
                dynamo=True,
                dynamic_shapes=_batch_dims(),
                verbose=False,
            )
            program.save(str(path), external_data=False)
            return path
        torch.onnx.export(
            chain,
            example,
            str(path),
            input_names=["state", "goal"],
            output_names=["action"],
            opset_version=ONNX_OPSET,
            dynamo=False,
            dynamic_axes={"state": batch, "goal": batch, "action": batch},
        )
    _fold_in_place(path)
    return path


def _fold_in_place(path: Path) -> None:
    """Apply :func:`~dmloco_algos.deploy.onnx_passes.fold_group_norm_affine` to the file (export checks parity after)."""
    import onnx

    from dmloco_algos.deploy.onnx_passes import fold_group_norm_affine

    model = onnx.load(str(path))
    if fold_group_norm_affine(model):
        onnx.save(model, str(path))


def _torchscript_exports(chain: nn.Module) -> bool:
    """Whether the TorchScript-based exporter handles ``chain`` (see :func:`write_onnx`)."""
    if isinstance(chain, FlatChain):
        return True
    return (
        isinstance(chain, DeterministicChain)
        and isinstance(chain.network, ConditionalUnet1D)
        and chain.noise.shape[1] == 1
    )


class OnnxRunner:
    """An ONNX Runtime CPU session: ``threads`` intra-op threads, sequential, all graph optimizations.

    :param path: the ``.onnx`` file.
    :param threads: intra-op threads (1: the calling thread runs every kernel; pin it on a shared CPU).
    """

    def __init__(self, path: Path, threads: int = 1) -> None:
        import onnxruntime as ort

        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        options.log_severity_level = 3  # no warnings about kernels it could not constant-fold
        self.session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])

    def input_shapes(self) -> dict[str, list[int | None]]:
        """Input name -> shape (None for symbolic axes), as the graph declares them."""
        return {i.name: [d if isinstance(d, int) else None for d in i.shape] for i in self.session.get_inputs()}

    def __call__(self, state: np.ndarray, goal: np.ndarray) -> np.ndarray:
        return self.session.run(None, {"state": state, "goal": goal})[0]


class InductorBackend(Backend):
    """torch.export + AOTInductor: a compiled package run from Python with no graph capture at run time."""

    name = "inductor"
    model_file = "policy.pt2"

    def unavailable(self) -> str | None:
        import shutil

        if shutil.which("g++") is None and shutil.which("c++") is None:
            return "AOTInductor needs a C++ compiler (g++) on the PATH"
        return None

    def save(self, policy: DiffusionPolicy, chain: nn.Module, example: Example, directory: Path) -> dict:
        from torch._inductor import aoti_compile_and_package

        with torch.no_grad():
            program = torch.export.export(chain, example, dynamic_shapes=_batch_dims())
            aoti_compile_and_package(
                program, package_path=str(directory / self.model_file), inductor_configs={"freezing": True}
            )
        return {}

    def open(self, directory: Path, threads: int = 1) -> Runner:
        from torch._inductor import aoti_load_package

        model = aoti_load_package(str(directory / self.model_file))
        torch.set_num_threads(threads)

        def run(state: np.ndarray, goal: np.ndarray) -> np.ndarray:
            with torch.inference_mode():
                return model(torch.from_numpy(state), torch.from_numpy(goal)).numpy()

        return run


class TensorRTBackend(Backend):
    """TensorRT on a CUDA GPU, built from the ONNX graph (untested here: this project's machines have no GPU)."""

    name = "tensorrt"
    model_file = "policy.plan"
    extra_files = {"onnx": "policy.onnx"}  # noqa: RUF012

    def __init__(self, fp16: bool = False) -> None:
        self.fp16 = fp16

    def unavailable(self) -> str | None:
        if not torch.cuda.is_available():
            return "no CUDA GPU (torch.cuda.is_available() is False; this torch is " + torch.__version__ + ")"
        if _missing("tensorrt"):
            return "the tensorrt package is not installed (pip install tensorrt)"
        return OnnxBackend().unavailable()

    def save(self, policy: DiffusionPolicy, chain: nn.Module, example: Example, directory: Path) -> dict:
        import tensorrt as trt

        onnx_path = write_onnx(chain, example, directory / "policy.onnx")
        logger = trt.Logger(trt.Logger.WARNING)
        builder = trt.Builder(logger)
        network = builder.create_network(0)
        parser = trt.OnnxParser(network, logger)
        if not parser.parse(onnx_path.read_bytes()):
            raise RuntimeError(f"TensorRT could not parse {onnx_path}: {parser.get_error(0)}")
        config = builder.create_builder_config()
        if self.fp16:
            config.set_flag(trt.BuilderFlag.FP16)
        profile = builder.create_optimization_profile()
        for name, tensor in zip(("state", "goal"), example):
            shape = tuple(tensor.shape[1:])
            profile.set_shape(name, (1, *shape), (1, *shape), (256, *shape))
        config.add_optimization_profile(profile)
        engine = builder.build_serialized_network(network, config)
        if engine is None:
            raise RuntimeError("TensorRT failed to build the engine")
        (directory / self.model_file).write_bytes(bytes(engine))
        return {"tensorrt": trt.__version__, "precision": "fp16" if self.fp16 else "fp32"}

    def open(self, directory: Path, threads: int = 1) -> Runner:
        import tensorrt as trt

        runtime = trt.Runtime(trt.Logger(trt.Logger.WARNING))
        engine = runtime.deserialize_cuda_engine((directory / self.model_file).read_bytes())
        context = engine.create_execution_context()
        stream = torch.cuda.Stream()

        def run(state: np.ndarray, goal: np.ndarray) -> np.ndarray:
            inputs = {"state": torch.from_numpy(state).cuda(), "goal": torch.from_numpy(goal).cuda()}
            for name, tensor in inputs.items():
                context.set_input_shape(name, tuple(tensor.shape))
                context.set_tensor_address(name, tensor.data_ptr())
            output = torch.empty(tuple(context.get_tensor_shape("action")), device="cuda")
            context.set_tensor_address("action", output.data_ptr())
            context.execute_async_v3(stream.cuda_stream)
            stream.synchronize()
            return output.cpu().numpy()

        return run


class EagerBackend(Backend):
    """The policy's versioned checkpoint, sampled by eager PyTorch: the reference the others are checked against."""

    name = "eager"
    model_file = "policy.pt"

    def save(self, policy: DiffusionPolicy, chain: nn.Module, example: Example, directory: Path) -> dict:
        policy.save_checkpoint(directory / self.model_file)
        return {}

    def open(self, directory: Path, threads: int = 1) -> Runner:
        chain = DeterministicChain(DiffusionPolicy.load_checkpoint(directory / self.model_file)).eval()
        torch.set_num_threads(threads)

        def run(state: np.ndarray, goal: np.ndarray) -> np.ndarray:
            with torch.inference_mode():
                return chain(torch.from_numpy(state), torch.from_numpy(goal)).numpy()

        return run


BACKENDS: dict[str, Callable[[], Backend]] = {
    "onnx": OnnxBackend,
    "inductor": InductorBackend,
    "tensorrt": TensorRTBackend,
    "eager": EagerBackend,
}
"""Backend name -> factory (``dmloco export --backend``)."""


def backend(name: str) -> Backend:
    """The backend called ``name``; an error listing the known ones otherwise."""
    if name not in BACKENDS:
        raise ValueError(f"unknown backend {name!r}: one of {sorted(BACKENDS)}")
    return BACKENDS[name]()
