"""Exact rewrites of an exported ONNX graph that cut nodes (at batch 1, ONNX Runtime's time is per node).

:func:`fold_group_norm_affine` is the one pass: GroupNorm written as ``Reshape -> LayerNormalization ->
Reshape -> Mul(gamma) -> Add(beta)`` (what :class:`~dmloco_algos.deploy.graph.FlatChain` exports)
becomes ``Reshape -> LayerNormalization(scale = gamma, bias = beta as (G, C / G)) -> Reshape``.
ONNX Runtime broadcasts a LayerNormalization scale of shape (G, C / G) over the (B, G, C / G)
input, so the result is the same arithmetic, two nodes fewer per GroupNorm.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import onnx
from onnx import numpy_helper


def _constants(model: onnx.ModelProto) -> dict[str, np.ndarray]:
    """Every tensor the graph holds as a constant: initializers, ``Constant`` outputs and ``Identity`` copies of them
    (the TorchScript exporter shares equal initializers through Identity nodes)."""
    values = {init.name: numpy_helper.to_array(init) for init in model.graph.initializer}
    for node in model.graph.node:  # topologically sorted: a copy comes after what it copies
        if node.op_type == "Constant" and node.attribute and node.attribute[0].name == "value":
            values[node.output[0]] = numpy_helper.to_array(node.attribute[0].t)
        elif node.op_type == "Identity" and node.input[0] in values:
            values[node.output[0]] = values[node.input[0]]
    return values


def _only_user(tensor: str, op: str, consumers: dict) -> onnx.NodeProto | None:
    """The one node reading ``tensor`` if it is an ``op``, else ``None``."""
    users = consumers.get(tensor, [])
    return users[0] if len(users) == 1 and users[0].op_type == op else None


def _constant_operand(node: onnx.NodeProto, tensor: str, constants: dict) -> np.ndarray | None:
    """The constant that ``node`` combines with ``tensor`` (``None`` if its other operand is not one)."""
    others = [name for name in node.input if name != tensor]
    return constants.get(others[0]) if len(others) == 1 else None


def _affine_after(node: onnx.NodeProto, consumers: dict, constants: dict) -> tuple | None:
    """``(reshape, mul, add, gamma, beta)`` when ``node``'s only path is Reshape -> Mul(const) -> Add(const)."""
    reshape = _only_user(node.output[0], "Reshape", consumers)
    mul = reshape and _only_user(reshape.output[0], "Mul", consumers)
    add = mul and _only_user(mul.output[0], "Add", consumers)
    if add is None:
        return None
    gamma = _constant_operand(mul, reshape.output[0], constants)
    beta = _constant_operand(add, mul.output[0], constants)
    return None if gamma is None or beta is None else (reshape, mul, add, gamma, beta)


def fold_group_norm_affine(model: onnx.ModelProto) -> int:
    """Fold each GroupNorm's per-channel affine into its LayerNormalization (in place); returns how many.

    A LayerNormalization qualifies when its input is (B, G, S) from a Reshape, its scale and bias
    are constants of shape (S,), and its output's only path is ``Reshape -> Mul(gamma (G S,)) ->
    Add(beta (G S,))``. Anything else is left as it is.
    """
    graph, constants = model.graph, _constants(model)
    consumers: dict[str, list[onnx.NodeProto]] = defaultdict(list)
    for node in graph.node:
        for name in node.input:
            consumers[name].append(node)
    removed, folded = set(), 0
    for index, node in enumerate(list(graph.node)):
        if node.op_type != "LayerNormalization" or len(node.input) < 3:
            continue
        scale, bias = constants.get(node.input[1]), constants.get(node.input[2])
        path = _affine_after(node, consumers, constants)
        if scale is None or bias is None or path is None or scale.ndim != 1:
            continue
        reshape, mul, add, gamma, beta = path
        size = scale.shape[0]
        if gamma.ndim != 1 or beta.shape != gamma.shape or gamma.shape[0] % size:
            continue
        groups = gamma.shape[0] // size
        new_scale = (gamma.reshape(groups, size) * scale).astype(np.float32)
        new_bias = (beta.reshape(groups, size) + gamma.reshape(groups, size) * bias).astype(np.float32)
        names = (
            f"{node.name or 'layer_norm'}_{index}_folded_scale",
            f"{node.name or 'layer_norm'}_{index}_folded_bias",
        )
        graph.initializer.extend(
            [numpy_helper.from_array(new_scale, names[0]), numpy_helper.from_array(new_bias, names[1])]
        )
        node.input[1], node.input[2] = names
        reshape.output[0] = add.output[0]
        removed.update({id(mul), id(add)})
        folded += 1
    kept = [node for node in graph.node if id(node) not in removed]
    del graph.node[:]
    graph.node.extend(kept)
    if folded:
        _drop_unused_constants(graph)
    return folded


def _drop_unused_constants(graph: onnx.GraphProto) -> None:
    """Remove the initializers and ``Constant`` / ``Identity`` nodes no node or output reads any more."""
    while True:
        read = {name for node in graph.node for name in node.input} | {output.name for output in graph.output}
        dead = [
            node
            for node in graph.node
            if node.op_type in ("Constant", "Identity") and not any(name in read for name in node.output)
        ]
        if not dead:
            break
        for node in dead:
            graph.node.remove(node)
    unused = [init for init in graph.initializer if init.name not in read]
    for init in unused:
        graph.initializer.remove(init)
