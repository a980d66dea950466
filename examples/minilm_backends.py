"""MiniLM in ONNX Runtime against PyTorch (and an int8 ONNX model) on every committed instruction set.

    python examples/minilm_backends.py

Decodes every instruction of ``datasets/instructions/*.tsv`` with the shipped encoder three ways: MiniLM in
PyTorch, in ONNX Runtime (fp32, the decoding default) and in ONNX Runtime with dynamic int8 weights. Prints how
many decodes differ from PyTorch's (goal beyond 1e-4 or other flags), the largest goal difference, and the median
time per instruction (one thread, the first 150 instructions).
"""

from __future__ import annotations

import csv
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from dmloco_algos.language.encoder import LanguageGoalEncoder
from dmloco_algos.language.features import MiniLMFeaturizer, minilm_onnx_path

ROOT = Path(__file__).resolve().parents[1]
ENCODER = ROOT / "dmloco_algos" / "assets" / "language_encoder.pt"


def instructions() -> list[str]:
    """Every instruction of the committed hand-written, held-out and flagged sets."""
    texts = []
    for path in sorted((ROOT / "datasets" / "instructions").glob("*.tsv")):
        with open(path, encoding="utf-8") as handle:
            texts += [row[1] for row in csv.reader(handle, delimiter="\t") if row and not row[0].startswith("#")]
    return texts


def int8_encoder() -> LanguageGoalEncoder:
    """The shipped encoder whose ONNX MiniLM has dynamic int8 weights."""
    import onnxruntime
    from onnxruntime.quantization import QuantType, quantize_dynamic

    encoder = LanguageGoalEncoder.load(ENCODER)
    featurizer = encoder.featurizer
    target = Path(tempfile.mkdtemp()) / "minilm-int8.onnx"
    quantize_dynamic(str(minilm_onnx_path(featurizer.model)), str(target), weight_type=QuantType.QInt8)
    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads, options.inter_op_num_threads = 1, 1
    featurizer._forward.session = onnxruntime.InferenceSession(str(target), options, providers=["CPUExecutionProvider"])
    return encoder


def median_ms(encoder: LanguageGoalEncoder, texts: list[str]) -> float:
    times = []
    for text in texts:
        start = time.perf_counter()
        encoder.interpret(text)
        times.append(time.perf_counter() - start)
    return 1000 * float(np.median(times))


def main() -> None:
    torch.set_num_threads(1)
    texts = instructions()
    reference = LanguageGoalEncoder.load(ENCODER, MiniLMFeaturizer(4, backend="torch"))
    decoded = reference.interpret_batch(texts)
    print(f"{len(texts)} instructions")
    encoders = {"torch": reference, "onnx": LanguageGoalEncoder.load(ENCODER), "onnx int8": int8_encoder()}
    for name, encoder in encoders.items():
        other = encoder.interpret_batch(texts)
        differ = sum(not np.allclose(a.goal, b.goal, atol=1e-4) or a.flags != b.flags for a, b in zip(decoded, other))
        largest = max(float(np.abs(a.goal - b.goal).max()) for a, b in zip(decoded, other))
        print(f"{name}: {differ} decodes differ from torch's, largest goal difference {largest:.1e}, "
              f"{median_ms(encoder, texts[:150]):.1f} ms median per instruction")  # fmt: skip


if __name__ == "__main__":
    main()
