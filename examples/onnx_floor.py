"""Where one DDIM-5 action's time goes in ONNX Runtime, and the floor that sets for this graph on this CPU.

    python examples/onnx_floor.py        # ~2 min; examples/results/onnx_floor.{json,md}

It exports ``dmloco-pretrained`` as ``dmloco export`` does and, in one process on one thread (pin it:
``taskset -c 0``), times:

* the exported chain, as the artifact runtime opens it (``OnnxRunner``: one intra-op thread,
  sequential, all graph optimizations);
* its matrix products alone: every Gemm of the graph ONNX Runtime runs after its own optimizations,
  with its own weights, shared as the chain shares them (five denoising steps, one UNet), in its
  order, at batch 1 (M = 1), minus the cost of an empty run. The rest of the chain's time is its
  other nodes (normalizations, activations, FiLM, the DDIM arithmetic);
* the cost of dispatching one node that does almost nothing: a chain of Add nodes on a (1, 256) row;
* weight-only int8 (``MatMulNBits``, 8 bits, blocks of 32, symmetric, int8 compute): the quantization
  built for batch-1 matrix-vector products, as it reads a quarter of the weight bytes.

When the products alone take longer than the bar, no export of this network in fp32 meets it,
whatever is fused: only fewer weight bytes (a smaller network, or a quantization whose parity holds)
would.
"""

from __future__ import annotations

import collections
import json
import statistics
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import torch
from bench_inference import cpu_state, time_calls
from onnx import TensorProto, helper, numpy_helper

from dmloco_algos.deploy.backends import OnnxRunner
from dmloco_algos.deploy.export import export_policy, max_abs_diff, source_facts
from dmloco_algos.diffusion import PRETRAINED_PATH, DiffusionPolicy
from dmloco_algos.diffusion.experiments import parse_args

BAR_MS = 1.0
"""Issue 13's bar: p50 <= 1 ms (>= 1,000 actions/s) on one CPU thread."""
ROW = 256
"""The width of the row the dispatch cost is timed on (the UNet's widest level)."""


@dataclass
class Args:
    calls: int = 1000
    """timed calls of the chain and of each micro-graph"""
    chain: int = 200
    """Add nodes in the chain that times a dispatch"""
    out: str = "examples/results/onnx_floor"
    """results prefix: .json, .md"""


def session(model: onnx.ModelProto, directory: Path, name: str) -> Any:
    """``model`` opened as the artifact runtime opens a graph (one thread, sequential, all optimizations): an ORT session."""
    path = directory / f"{name}.onnx"
    onnx.save(model, str(path))
    return OnnxRunner(path).session


def median_call_us(run: Callable[[], Any], calls: int) -> float:
    """Median wall time of one call, microseconds (after 50 warm-up calls)."""
    for _ in range(50):
        run()
    times = []
    for _ in range(calls):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return 1e6 * statistics.median(times)


def _model(nodes: list, inputs: dict[str, list[int]], output: str, initializers: list) -> onnx.ModelProto:
    graph = helper.make_graph(
        nodes,
        "micro",
        [helper.make_tensor_value_info(name, TensorProto.FLOAT, shape) for name, shape in inputs.items()],
        [helper.make_tensor_value_info(output, TensorProto.FLOAT, None)],
        initializer=initializers,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 9
    return model


def dispatch_us(args: Args, directory: Path) -> float:
    """Time per node of a chain of ``args.chain`` Add nodes on a (1, ROW) row: dispatching a node that does almost nothing."""
    operand = [numpy_helper.from_array(np.full(ROW, 0.5, np.float32), "c")]

    def chain(length: int) -> float:
        nodes = [helper.make_node("Add", [f"x{i}", "c"], [f"x{i + 1}"]) for i in range(length)]
        run = session(_model(nodes, {"x0": [1, ROW]}, f"x{length}", operand), directory, f"add{length}")
        x = np.zeros((1, ROW), np.float32)
        return median_call_us(lambda: run.run(None, {"x0": x}), args.calls)

    return (chain(args.chain) - chain(1)) / (args.chain - 1)


def products_only(graph: onnx.ModelProto) -> tuple[onnx.ModelProto, dict[str, np.ndarray]]:
    """Every matrix product of ``graph`` with a constant weight (its own weights, shared as the graph shares them, in its order) fed from
    one input row per input width, their outputs joined by one Concat; and a feed for it.

    Timing it against an empty run gives what the products cost inside the chain, with the chain's pattern of
    weight reuse (the five denoising steps read the same UNet weights)."""
    constants = {t.name: t for t in graph.graph.initializer}
    nodes, used, widths = [], {}, set()
    for node in graph.graph.node:
        if node.op_type not in ("Gemm", "MatMul") or node.input[1] not in constants:
            continue
        weight = constants[node.input[1]]
        transposed = _transposed(node)
        width = int(weight.dims[1] if transposed else weight.dims[0])
        widths.add(width)
        for name in node.input[1:]:
            used[name] = constants[name]
        output = f"product{len(nodes)}"
        if node.op_type == "MatMul":
            nodes.append(helper.make_node("MatMul", [f"row{width}", node.input[1]], [output]))
        else:
            nodes.append(helper.make_node("Gemm", [f"row{width}", *node.input[1:]], [output], transB=int(transposed)))
    nodes.append(helper.make_node("Concat", [n.output[0] for n in nodes], ["joined"], axis=1))
    model = _model(nodes, {f"row{w}": [1, w] for w in sorted(widths)}, "joined", list(used.values()))
    rng = np.random.default_rng(0)
    return model, {f"row{w}": rng.standard_normal((1, w)).astype(np.float32) for w in widths}


def optimized_graph(path: Path, directory: Path) -> onnx.ModelProto:
    """The graph ONNX Runtime runs for ``path`` after its own optimizations (saved by the session)."""
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    options.optimized_model_filepath = str(directory / "optimized.onnx")
    options.log_severity_level = 3
    ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    return onnx.load(str(directory / "optimized.onnx"))


def _transposed(node: onnx.NodeProto) -> bool:
    """Whether a Gemm holds its weight as (n, k) (``transB = 1``)."""
    return any(a.name == "transB" and a.i == 1 for a in node.attribute)


def product_shapes(model: onnx.ModelProto) -> list[tuple[int, int]]:
    """(k, n) of every Gemm / MatMul with a constant weight, in graph order."""
    constants = {t.name: t.dims for t in model.graph.initializer}
    shapes = []
    for node in model.graph.node:
        if node.op_type in ("Gemm", "MatMul") and node.input[1] in constants:
            k, n = constants[node.input[1]]
            shapes.append((int(n), int(k)) if _transposed(node) else (int(k), int(n)))
    return shapes


def gemms_as_matmuls(model: onnx.ModelProto) -> onnx.ModelProto:
    """``model`` with every Gemm (constant weight) written as MatMul + Add, the form the weight-only quantizer reads."""
    values = {t.name: numpy_helper.to_array(t) for t in model.graph.initializer}
    values.update(
        {n.output[0]: numpy_helper.to_array(n.attribute[0].t) for n in model.graph.node if n.op_type == "Constant"}
    )
    nodes, added = [], {}
    for node in model.graph.node:
        if node.op_type != "Gemm":
            nodes.append(node)
            continue
        name = f"{node.input[1]}_k_by_n"  # one copy per weight, shared as the Gemms share it
        if name not in added:
            weight = values[node.input[1]]
            added[name] = numpy_helper.from_array(np.ascontiguousarray(weight.T if _transposed(node) else weight), name)
        product = f"{node.output[0]}_product"
        nodes.append(helper.make_node("MatMul", [node.input[0], name], [product]))
        nodes.append(helper.make_node("Add", [product, node.input[2]], [node.output[0]]))
    converted = onnx.ModelProto.FromString(model.SerializeToString())
    del converted.graph.node[:]
    converted.graph.node.extend(nodes)
    converted.graph.initializer.extend(added.values())
    return converted


def weight_only_int8(
    path: Path, probes: dict[str, np.ndarray], one: dict[str, np.ndarray], args: Args, directory: Path
):
    """Time and parity of the chain with every product as MatMulNBits (8 bits, blocks of 32, int8 compute)."""
    from onnxruntime.quantization.matmul_nbits_quantizer import MatMulNBitsQuantizer

    quantizer = MatMulNBitsQuantizer(
        gemms_as_matmuls(onnx.load(str(path))), bits=8, block_size=32, is_symmetric=True, accuracy_level=4
    )
    quantizer.process()
    run = session(quantizer.model.model, directory, "int8_weight_only")
    actions = run.run(None, {"state": probes["state"], "goal": probes["goal"]})[0]
    return {
        **time_calls(lambda: run.run(None, one), args.calls),
        "parity_max_abs_diff": max_abs_diff(actions, probes["action"]),
        "bar": 1e-3,
    }


def empty_run_us(args: Args, directory: Path) -> float:
    """One session run of a one-node graph: the fixed cost of a call, which the products-only time excludes."""
    run = session(_model([helper.make_node("Identity", ["x"], ["y"])], {"x": [1, ROW]}, "y", []), directory, "empty")
    x = np.zeros((1, ROW), np.float32)
    return median_call_us(lambda: run.run(None, {"x": x}), args.calls)


def main() -> None:
    args = parse_args(Args, __doc__)
    torch.set_num_threads(1)
    before = cpu_state()
    policy = DiffusionPolicy.load_checkpoint(PRETRAINED_PATH).requires_grad_(False)
    with tempfile.TemporaryDirectory() as scratch:
        directory = Path(scratch)
        artifact = export_policy(policy, directory / "onnx", "onnx", source_facts(str(PRETRAINED_PATH), policy))
        path = artifact / "policy.onnx"
        probes = dict(np.load(artifact / "probes.npz"))
        one = {"state": probes["state"][-1:], "goal": probes["goal"][-1:]}
        runner = OnnxRunner(path)
        chain = time_calls(lambda: runner(one["state"], one["goal"]), args.calls)
        graph = optimized_graph(path, directory)
        model, feed = products_only(graph)
        products_run = session(model, directory, "products")
        empty = empty_run_us(args, directory)
        products = median_call_us(lambda: products_run.run(None, feed), args.calls) - empty
        dispatch = dispatch_us(args, directory)
        quantized = weight_only_int8(path, probes, one, args, directory)
    counts = collections.Counter(node.op_type for node in graph.graph.node)
    shapes = collections.Counter(product_shapes(graph))
    result = {
        "chain": chain,
        "optimized_nodes": dict(counts.most_common()),
        "nodes": sum(counts.values()),
        "products": {f"{k}x{n}": count for (k, n), count in sorted(shapes.items(), key=lambda s: -s[0][0] * s[0][1])},
        "product_count": sum(shapes.values()),
        "weight_bytes_per_action": 4 * sum(count * k * n for (k, n), count in shapes.items()),
        "products_ms": round(products / 1e3, 3),
        "empty_run_us": round(empty, 2),
        "dispatch_us": round(dispatch, 3),
        "other_nodes_ms": round(chain["p50_ms"] - products / 1e3, 3),
        "bar_ms": BAR_MS,
        "weight_only_int8": quantized,
        "cpu_before": before,
        "cpu_after": cpu_state(),
        "versions": {"onnxruntime": __import__("onnxruntime").__version__, "onnx": onnx.__version__},
        "args": asdict(args),
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(result, indent=2) + "\n")
    out.with_suffix(".md").write_text(markdown(result))
    print(out.with_suffix(".md").read_text())


def markdown(result: dict[str, Any]) -> str:
    """The chain's time split into its matrix products and everything else, against the bar."""
    chain, quantized = result["chain"], result["weight_only_int8"]
    others = result["nodes"] - result["product_count"]
    lines = [
        "| | ms per action |",
        "|---|---|",
        f"| the exported chain, p50 (ONNX Runtime, 1 thread, batch 1; {result['nodes']} nodes after its optimizations) "
        f"| {chain['p50_ms']:.2f} |",
        f"| its {result['product_count']} matrix products alone, in its order, its weights "
        f"({result['weight_bytes_per_action'] / 1e6:.1f} MB read per action) | {result['products_ms']:.2f} |",
        f"| the other {others} nodes (the difference) | {result['other_nodes_ms']:.2f} |",
        f"| {others} nodes x the cost of dispatching one Add ({result['dispatch_us']:.2f} us) "
        f"| {others * result['dispatch_us'] / 1e3:.2f} |",
        f"| issue 13's bar | {result['bar_ms']:.2f} |",
        f"| weight-only int8 chain (MatMulNBits, 8 bits, blocks of 32), p50 | {quantized['p50_ms']:.2f} "
        f"(parity {quantized['parity_max_abs_diff']:.1e}; bar 1e-3) |",
        "",
        f"Products by shape (k x n: count): {', '.join(f'{s} {c}' for s, c in result['products'].items())}. "
        f"Load average before / after: {result['cpu_before']['loadavg_1_5_15']} / {result['cpu_after']['loadavg_1_5_15']}; "
        f"busiest processes: {'; '.join(result['cpu_before']['busiest_processes'])}.",
    ]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
